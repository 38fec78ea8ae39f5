"""The README's opening picture: the gains of the shipped schedule over one demo episode, beside the fixed gains'.

    python tools/schedule_picture.py [--episode I] [--out docs/images/schedule_demo.png]

Both runs play the same held-out episode of the demo scenario (two speed steps and a kick) in-process (the graph
plays it bit for bit alike: tests/integration/test_scenarios_graph.py). Top: the commanded and the actual forward
speed; below: each gain per bound, the schedule's and the hand-tuned gains'.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.fqi import load_schedule
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import DEMO

ROOT = Path(__file__).resolve().parents[1]
SCHEDULE = ROOT / "ros_ws/src/hopper_bringup/hopper_bringup/schedules/demo.npz"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episode", type=int, default=0, help="held-out episode of the demo scenario")
    parser.add_argument("--out", type=Path, default=ROOT / "docs/images/schedule_demo.png")
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ic, config = DEMO.episode("heldout", args.episode)
    runs = {"learned schedule": run_episode(ic, load_schedule(SCHEDULE), config, record=True),
            "hand-tuned gains": run_episode(ic, FixedGainsPolicy(HAND_TUNED), config, record=True)}
    colours = {"learned schedule": "tab:red", "hand-tuned gains": "tab:blue"}
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True, height_ratios=(1.4, 1, 1, 1))
    t = np.linspace(0.0, DEMO.duration_s, 400)
    axes[0].plot(t, [config.command.at(x)[0] for x in t], color="k", lw=1.2, ls="--", label="commanded")
    for name, result in runs.items():
        bounds = result.bounds
        times = np.array([b.start_time for b in bounds])
        axes[0].plot([b.start_time + b.duration for b in bounds], [b.apex_vx for b in bounds], "o-", ms=3,
                     color=colours[name], label=f"{name}: score {result.score:.1f}" + (" (fell)" if result.fallen
                                                                                     else ""))
        for ax, gain in zip(axes[1:], ("k_foot", "kp_att", "kd_att"), strict=True):
            ax.step(times, [getattr(b.gains, gain) for b in bounds], where="post", color=colours[name], lw=1.6)
            ax.set_ylabel(gain)
    for push in config.pushes:
        for ax in axes:
            ax.axvline(push.time, color="tab:orange", lw=1, alpha=0.7)
    axes[0].text(config.pushes[0].time, axes[0].get_ylim()[1], " kick", color="tab:orange", va="top", fontsize=8)
    axes[0].set_ylabel("forward speed\nat apex [m/s]")
    axes[0].legend(fontsize=8, loc="lower right")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"Demo scenario, held-out episode {args.episode}: the gains of each bound", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}: " + ", ".join(f"{n} {r.score:.1f}" for n, r in runs.items()))


if __name__ == "__main__":
    main()
