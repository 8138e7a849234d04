"""Reproduce the paper's Fig. 6 (body against the serpenoid trace, 4L = 5 m and 10 m) and Fig. 7
vs Fig. 9 (a switch with the naive and with the continuity-preserving phase).

    python -m snake_avoid.paper --out DIR

writes DIR/fig6.png, DIR/switch.png and DIR/results.json with, per case, the largest distance
of every wheel (head first) from the designed trace over a steady window, and the largest
distance of wheel 1 from the designed post-switch trace after the switch.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from snake_avoid import Simulator

#: The paper's robot and gait: n = 10 links of 1.0 m, w = pi/4.
#: The paper's robot: 10 links of 2l = 1 m.
N_LINKS, HALF_LENGTH = 10, 0.5
W = math.pi / 4
#: Steady window: seconds simulated before and during the measurement, and the sampling period.
SETTLE, WINDOW, SAMPLE = 10.0, 20.0, 0.1
#: The switch: from the Fig. 6(b) gait to (w_b, L_b) at eta_sw, then watched for AFTER seconds.
SWITCH_TO = (math.pi / 6, 1.5)
ETA_SWITCH = 6.0
AFTER = 30.0


def steady_gaps(quarter_length: float) -> tuple[np.ndarray, Simulator]:
    """Largest gap of each wheel to the trace over the steady window."""
    sim = Simulator(n=N_LINKS, l=HALF_LENGTH, w=W, L=quarter_length)
    sim.run(SETTLE)
    worst = np.zeros(sim.n)
    for _ in range(int(round(WINDOW / SAMPLE))):
        sim.run(SAMPLE)
        worst = np.maximum(worst, sim.trace_gaps)
    return worst, sim


def switch_run(rule: str) -> tuple[float, Simulator, np.ndarray]:
    """Max distance of wheel 1 from the post-switch trace, and the head's path."""
    sim = Simulator(n=N_LINKS, l=HALF_LENGTH, w=W, L=2.5)
    sim.switch(*SWITCH_TO, at_eta=ETA_SWITCH, rule=rule)
    path = [sim.wheel_positions[0].copy()]
    deviation = 0.0
    for _ in range(int(round((ETA_SWITCH / 0.5 + AFTER) / SAMPLE))):
        sim.run(SAMPLE)
        path.append(sim.wheel_positions[0].copy())
        if sim.eta > ETA_SWITCH + 1e-6:
            deviation = max(deviation, float(sim.trace_gaps[0]))
    return deviation, sim, np.array(path)


def draw_body(ax: Any, sim: Simulator, title: str) -> None:
    curve = sim.trace_curve(sim.eta - 14.0, sim.eta + 2.0, 0.02)
    ax.plot(curve[:, 0], curve[:, 1], ":", color="goldenrod", lw=2, label="serpenoid trace")
    body = sim.body_points
    ax.plot(body[:, 0], body[:, 1], "-", color="tab:blue", lw=3, label="links")
    wheels = sim.wheel_positions
    ax.plot(wheels[:, 0], wheels[:, 1], "o", color="k", ms=3, label="wheels")
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def run(out: Path) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"fig6": {}, "switch": {}}
    fig, axes = plt.subplots(1, 3, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1, 1.3]})
    for ax, cycle in zip(axes[:2], (5, 10), strict=True):
        gaps, sim = steady_gaps(cycle / 4)
        results["fig6"][f"4L={cycle}"] = {"gap_per_link": gaps.tolist(), "w": W, "L": cycle / 4}
        draw_body(ax, sim, f"w = pi/4, 4L = {cycle} m")
    for cycle in (5, 10):
        axes[2].plot(range(1, 11), results["fig6"][f"4L={cycle}"]["gap_per_link"], "o-", label=f"4L = {cycle} m")
    axes[2].set_xlabel("wheel (1 = head)")
    axes[2].set_ylabel("largest gap to the trace [m]")
    axes[2].set_title("Steady gap per link (paper Fig. 6)")
    axes[2].legend()
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig6.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 7), sharey=True)
    for ax, rule, title in zip(
        axes,
        ("naive", "continuous"),
        ("naive phase (paper Fig. 7)", "eq. 12 phase (paper Fig. 9)"),
        strict=True,
    ):
        deviation, sim, path = switch_run(rule)
        results["switch"][rule] = {"max_head_deviation": deviation, "eta_switch": ETA_SWITCH, "to": list(SWITCH_TO)}
        seg = sim.segments[-1]
        designed = sim.trace_curve(seg["eta_start"], sim.eta, 0.02)
        before = sim.trace_curve(-2.0, seg["eta_start"], 0.02)
        ax.plot(before[:, 0], before[:, 1], ":", color="gray", lw=2, label="trace before switch")
        ax.plot(designed[:, 0], designed[:, 1], ":", color="goldenrod", lw=2.5, label="designed trace after switch")
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:blue", lw=1.2, label="wheel 1")
        ax.plot(*sim.trace_curve(seg["eta_start"], seg["eta_start"] + 1e-3, 1e-3)[0], "r*", ms=12, label="switch point")
        ax.set_aspect("equal")
        ax.set_title(f"{title}\nmax head deviation {deviation:.3f} m")
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "switch.png", dpi=110)
    plt.close(fig)
    (out / "results.json").write_text(json.dumps(results, indent=2))
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("paper_out"), help="output folder (default: paper_out)")
    args = parser.parse_args(argv)
    results = run(args.out)
    for cycle in (5, 10):
        gaps = results["fig6"][f"4L={cycle}"]["gap_per_link"]
        print(f"Fig. 6, 4L = {cycle:2d} m: gap per wheel [m] " + " ".join(f"{g:.3f}" for g in gaps))
    for rule in ("naive", "continuous"):
        print(f"switch, {rule:10s}: max head deviation {results['switch'][rule]['max_head_deviation']:.4f} m")
    print(f"wrote {args.out}/fig6.png, switch.png, results.json")


if __name__ == "__main__":
    main()
