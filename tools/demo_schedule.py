"""Train the schedule ``make demo`` ships (hopper_bringup/schedules/demo.npz) and measure it.

    python tools/demo_schedule.py [--workers N]

Tree FQI (``hopper_experiments.learn.learn_one``) on the demo scenario's training split, seed 0, around the
hand-tuned gains, with a fixed margin of 3 over them (chosen on validation episodes the margin would be 10, and the
schedule would never leave the hand-tuned gains: validation -23.2 at margin 0, -0.07 at 3, 0 at 10); then the
schedule and the hand-tuned gains on the first 100 held-out episodes, paired. Prints the
figures the README quotes and writes them to results/scenarios/demo_schedule.json.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.fqi import save_schedule
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.scenarios import DEMO
from hopper_experiments.learn import LearnConfig, episodes, learn_one
from hopper_experiments.stats import bootstrap_ci

ROOT = Path(__file__).resolve().parents[1]
SCHEDULE = ROOT / "ros_ws/src/hopper_bringup/hopper_bringup/schedules/demo.npz"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--heldout", type=int, default=100)
    parser.add_argument("--margin", type=float, default=3.0,
                        help="the margin over the hand-tuned gains (default 3; a margin chosen on validation, as in "
                        "make learn, is 10 here: a schedule that never leaves the hand-tuned gains shows nothing)")
    args = parser.parse_args()
    config = replace(LearnConfig(), margins=(args.margin,))
    policy, choice = learn_one(DEMO, HAND_TUNED, 0, config, args.workers)
    SCHEDULE.parent.mkdir(parents=True, exist_ok=True)
    save_schedule(policy, SCHEDULE, provenance=f"python tools/demo_schedule.py: scenario demo, training seed 0, "
                  f"{config.budget} training-split episodes around the hand-tuned gains; {config}")
    heldout = range(args.heldout)
    learned = run_jobs(episodes(DEMO, "heldout", heldout, policy), workers=args.workers)
    fixed = run_jobs(episodes(DEMO, "heldout", heldout, FixedGainsPolicy(HAND_TUNED)), workers=args.workers)
    diff = bootstrap_ci(np.array([a.score - b.score for a, b in zip(learned, fixed, strict=True)]))
    changes = np.mean([len({b.gains for b in r.bounds}) > 1 for r in learned])
    share = np.mean([b.gains != HAND_TUNED for r in learned for b in r.bounds])
    out = {"schedule": str(SCHEDULE.relative_to(ROOT)), "margin": choice["margin"],
           "validation_diff": choice["validation_diff"], "n_heldout": args.heldout,
           "atr_schedule": float(np.mean([r.score for r in learned])),
           "atr_hand_tuned": float(np.mean([r.score for r in fixed])),
           "falls_schedule": int(sum(r.fallen for r in learned)), "falls_hand_tuned": int(sum(r.fallen for r in fixed)),
           "diff": diff.mean, "diff_ci_low": diff.low, "diff_ci_high": diff.high,
           "episodes_with_changing_gains": float(changes), "bounds_off_the_hand_tuned_gains": float(share)}
    (ROOT / "results/scenarios/demo_schedule.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
