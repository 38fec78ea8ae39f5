"""`make demo`: hop one test case with the hand-tuned gains, print a per-hop table and the test-set ATR."""

from __future__ import annotations

import argparse
import math
import sys
import time

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, EpisodeResult, run_episode
from hopper_core.task.evaluation import evaluate


def hop_table(result: EpisodeResult) -> str:
    """One row per bound: apex height, velocity and attitude at the apex, the gains used."""
    header = (
        f"{'hop':>4} {'t [s]':>6} {'apex z [m]':>10} {'vx [m/s]':>8} {'vy [m/s]':>8} {'roll [deg]':>10}"
        f" {'pitch [deg]':>11}"
        f" {'k_foot':>7} {'kp_att':>7} {'kd_att':>7} {'reward':>7}"
    )
    rows = [header, "-" * len(header)]
    for b in result.bounds:
        g = b.gains
        rows.append(
            f"{b.index:>4} {b.start_time:>6.2f} {b.apex_height:>10.3f} {b.apex_vx:>8.3f} {b.apex_vy:>8.3f}"
            f" {math.degrees(b.apex_roll):>10.2f} {math.degrees(b.apex_pitch):>11.2f}"
            f" {g.k_foot:>7.3f} {g.kp_att:>7.2f} {g.kd_att:>7.3f} {b.reward:>7.2f}"
            + ("  FELL" if b.fallen else "")
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--case", type=int, default=0, help="test case to show hop by hop (0-29)")
    parser.add_argument("--gains", type=float, nargs=3, metavar=("K_FOOT", "KP_ATT", "KD_ATT"),
                        default=HAND_TUNED.as_array().tolist(), help="gains to run (default: hand-tuned)")
    parser.add_argument("--workers", type=int, default=0, help="processes for the test-set ATR (0 = all cores)")
    parser.add_argument("--gui", action="store_true", help="show the shown case in the PyBullet GUI")
    args = parser.parse_args(argv)
    conditions = test_set()
    if not 0 <= args.case < len(conditions):
        parser.error(f"--case must be in 0..{len(conditions) - 1}, got {args.case}")
    try:
        gains = Gains(*args.gains)
    except ValueError as exc:
        parser.error(str(exc))
    policy = FixedGainsPolicy(gains)
    config = EpisodeConfig()
    ic = conditions[args.case]
    print(f"Test case {args.case}: roll {math.degrees(ic.roll):.1f} deg, pitch {math.degrees(ic.pitch):.1f} deg, "
          f"drop {ic.drop_height:.3f} m; gains {gains}")
    try:
        sim = HopperSim(config.robot, gui=args.gui)
    except RuntimeError as exc:
        parser.error(str(exc))
    with sim:
        result = run_episode(ic, policy, config, sim=sim, episode=args.case)
    print(hop_table(result))
    print(f"total reward {result.total_reward:.2f} of {config.max_steps}"
          + (f", fell at {result.fall_time:.2f} s" if result.fallen else ", no fall"))
    start = time.perf_counter()
    ev = evaluate(policy, conditions, config, workers=args.workers)
    wall = time.perf_counter() - start
    print(f"\nTest set ({len(conditions)} conditions): ATR {ev.atr:.2f} of {config.max_steps}, "
          f"fall rate {ev.fall_rate:.1%}, worst case {ev.totals.min():.2f} ({wall:.1f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
