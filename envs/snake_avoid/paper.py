"""Reproduce the paper's Fig. 6 (body against the serpenoid trace, 4L = 5 m and 10 m), Fig. 7 vs
Fig. 9 (a switch with the naive and with the continuity-preserving phase) and Fig. 8's two ways
of joining the serpenoids: Case 1 (angle continuous, slope reversed) and Case 2 (eq. 12).

    python -m snake_avoid.paper --out DIR

writes DIR/fig6.png, DIR/switch.png, DIR/torque.png and DIR/results.json with, per case, the
largest distance of every wheel (head first) from the designed trace over a steady window and,
per switch rule, the largest distance of wheel 1 from the designed post-switch trace after the
switch, the peak joint torque |u_i| before and after the switch and its jump across the switch.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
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


#: The switch rules compared (Simulator.switch's `rule`) and the paper's name for each.
RULES = {
    "naive": "naive phase (paper Fig. 7)",
    "slope_reversed": "Case 1: slope reversed (Fig. 8)",
    "continuous": "Case 2: eq. 12 phase (Figs. 8-9)",
}


@dataclass
class SwitchRun:
    """One switch: the head's deviation from the post-switch trace and the joint torques."""

    rule: str
    #: Largest distance of wheel 1 from the designed trace after the switch, m.
    deviation: float
    sim: Simulator
    #: Wheel 1's path, sampled every SAMPLE s (k x 2).
    path: np.ndarray
    #: Time of every step and the joint torques after it ((steps,) and (steps, n - 1)).
    times: np.ndarray
    torques: np.ndarray
    #: Time at which the switch fired.
    t_switch: float

    def peak_before(self) -> float:
        """Peak |u_i| before the switch (a whole period of the steady gait's torques)."""
        return float(np.abs(self.torques[self.times < self.t_switch]).max())

    def peak_after(self) -> float:
        """Peak |u_i| from the switch on."""
        return float(np.abs(self.torques[self.times >= self.t_switch]).max())

    def jump(self) -> float:
        """Largest change of one joint's torque over the step across the switch."""
        i = int(np.argmax(self.times >= self.t_switch))
        return float(np.abs(self.torques[i] - self.torques[i - 1]).max())

    def summary(self) -> dict[str, Any]:
        return {
            "max_head_deviation": self.deviation,
            "peak_torque_before": self.peak_before(),
            "peak_torque_after": self.peak_after(),
            "torque_jump": self.jump(),
            "t_switch": self.t_switch,
            "eta_switch": ETA_SWITCH,
            "to": list(SWITCH_TO),
        }


def switch_run(rule: str, after: float = AFTER) -> SwitchRun:
    """Switch at ETA_SWITCH with `rule` and run `after` s past it, recording every step's torques."""
    sim = Simulator(n=N_LINKS, l=HALF_LENGTH, w=W, L=2.5)
    sim.switch(*SWITCH_TO, at_eta=ETA_SWITCH, rule=rule)
    path = [sim.wheel_positions[0].copy()]
    times, torques = [], []
    deviation, t_switch = 0.0, math.inf
    per_sample = int(round(SAMPLE / sim.dt))
    for _ in range(int(round((ETA_SWITCH / 0.5 + after) / SAMPLE))):
        for _ in range(per_sample):
            sim.step()
            times.append(sim.time)
            torques.append(sim.diagnostics()["torques"])
            if sim.pending_switch is None:
                t_switch = min(t_switch, sim.time)
        path.append(sim.wheel_positions[0].copy())
        if sim.eta > ETA_SWITCH + 1e-6:
            deviation = max(deviation, float(sim.trace_gaps[0]))
    return SwitchRun(rule, deviation, sim, np.array(path), np.array(times), np.array(torques), t_switch)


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

    fig, axes = plt.subplots(1, 3, figsize=(9, 8), sharey=True)
    runs = [switch_run(rule) for rule in RULES]
    for ax, run_ in zip(axes, runs, strict=True):
        sim, path = run_.sim, run_.path
        results["switch"][run_.rule] = run_.summary()
        seg = sim.segments[-1]
        designed = sim.trace_curve(seg["eta_start"], sim.eta, 0.02)
        before = sim.trace_curve(-2.0, seg["eta_start"], 0.02)
        ax.plot(before[:, 0], before[:, 1], ":", color="gray", lw=2, label="trace before switch")
        ax.plot(designed[:, 0], designed[:, 1], ":", color="goldenrod", lw=2.5, label="designed trace after switch")
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:blue", lw=1.2, label="wheel 1")
        ax.plot(*sim.trace_curve(seg["eta_start"], seg["eta_start"] + 1e-3, 1e-3)[0], "r*", ms=12, label="switch point")
        ax.set_aspect("equal")
        ax.set_title(f"{RULES[run_.rule]}\nmax head deviation {run_.deviation:.3f} m")
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "switch.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [2, 1]})
    t_switch = runs[0].t_switch
    for ax, span in zip(axes, ((-4.0, 16.0), (-0.3, 2.0)), strict=True):
        for run_, color in zip(runs, ("tab:red", "tab:orange", "tab:green"), strict=True):
            shown = (run_.times >= t_switch + span[0]) & (run_.times <= t_switch + span[1])
            peak = np.abs(run_.torques[shown]).max(axis=1)
            label = f"{RULES[run_.rule]}: peak {run_.peak_after():.2f} N m"
            ax.plot(run_.times[shown] - t_switch, peak, color=color, lw=1.3, label=label)
        ax.axhline(runs[0].peak_before(), color="gray", ls="--", lw=1, label="steady peak before the switch")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("time since the switch [s]")
        ax.set_ylim(bottom=0.0)
    axes[0].set_ylabel("largest joint torque max_i |u_i| [N m]")
    axes[0].set_title("Joint torques across the switch")
    axes[1].set_title("zoom on the switch")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "torque.png", dpi=110)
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
    for rule in RULES:
        r = results["switch"][rule]
        print(
            f"switch, {rule:14s}: max head deviation {r['max_head_deviation']:.4f} m, peak |u| "
            f"{r['peak_torque_before']:.3f} -> {r['peak_torque_after']:.3f} N m, jump {r['torque_jump']:.3f} N m"
        )
    print(f"wrote {args.out}/fig6.png, switch.png, torque.png, results.json")


if __name__ == "__main__":
    main()
