"""How the hand-tuned gains were chosen: a grid of fixed gains scored on training conditions.

Two things a person tuning by hand looks at: the ATR on the training conditions (the test set is never
used here) and whether the robot settles after a push (mean speed over the last 2 s of a 5 s episode that
starts with a 0.5 m/s diagonal push). Prints a Markdown table sorted by ATR (docs/robot.md quotes it).
Usage: .venv/bin/python tools/gain_sweep.py [--conditions N] [--workers W]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition, training_set
from hopper_core.task.episode import run_episode
from hopper_core.task.evaluation import evaluate

PUSH = InitialCondition(vx=0.5 / np.sqrt(2), vy=0.5 / np.sqrt(2), drop_height=0.2)


def residual_speed(gains: Gains) -> float:
    """Mean horizontal speed over the last 2 s after a push (inf if it falls)."""
    result = run_episode(PUSH, FixedGainsPolicy(gains), record=True)
    if result.fallen:
        return float("inf")
    return float(np.hypot(result.column("vx"), result.column("vy"))[-200:].mean())

K_FOOT = (0.03, 0.05, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25)
KP_ATT = (10.0, 20.0, 30.0, 50.0)
KD_ATT = (0.1, 0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--conditions", type=int, default=30, help="training conditions per gain vector")
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    conditions = training_set(args.conditions)
    start = time.perf_counter()
    rows = []
    for k_foot, kp, kd in itertools.product(K_FOOT, KP_ATT, KD_ATT):
        gains = Gains(k_foot, kp, kd)
        ev = evaluate(FixedGainsPolicy(gains), conditions, workers=args.workers)
        rows.append((ev.atr, ev.fall_rate, residual_speed(gains), gains))
    rows.sort(key=lambda r: -r[0])
    print(f"{len(rows)} gain vectors x {len(conditions)} training conditions, {time.perf_counter() - start:.0f} s")
    print("| rank | k_foot | kp_att | kd_att | training ATR | falls | speed after push [m/s] |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for rank, (atr, falls, speed, g) in enumerate(rows, 1):
        mark = " (hand-tuned)" if g == HAND_TUNED else ""
        print(f"| {rank} | {g.k_foot:.2f} | {g.kp_att:.0f} | {g.kd_att:.1f} | {atr:.1f}{mark} | {falls:.0%} "
              f"| {speed:.3f} |")


if __name__ == "__main__":
    main()
