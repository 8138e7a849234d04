#!/usr/bin/env bash
# The RLlib example (examples/rllib_ppo.py: one PPO training iteration on SnakeAvoid through
# snake_avoid.ray) in a virtualenv of its own: RLlib pins an older gymnasium (ray[rllib] 2.61:
# gymnasium==1.2.2) while the main test suite runs on the newest gymnasium the project supports.
#
# The virtualenv sees the main environment's packages (--system-site-packages: snake_avoid as
# .ci/run installed it, torch, numpy, ray) and installs over them only what RLlib adds or pins,
# so the native module is not built again and torch is not downloaded twice. It is kept in
# target/ (RLLIB_VENV to move it) and reused by the next run.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${RLLIB_VENV:-target/rllib-venv}"
if ! python -c "import snake_avoid" 2>/dev/null; then
    echo "rllib_example: snake_avoid is not installed in $(command -v python): pip install \".[train,ray]\" first" >&2
    exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
    python -m venv --system-site-packages "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "ray[rllib]>=2.50,<3"
"$venv/bin/python" -c "import gymnasium, ray, snake_avoid; print(f'rllib_example: ray {ray.__version__}, gymnasium {gymnasium.__version__}, snake_avoid from {snake_avoid.__file__}')"
"$venv/bin/python" examples/rllib_ppo.py "$@"
