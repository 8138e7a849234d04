"""Training and tuning scripts of SnakeAvoid (run as `python -m train.<script>`)."""
