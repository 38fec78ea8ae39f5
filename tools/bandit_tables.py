"""The tables the table bandit (``q_scheduler_node policy:=table_bandit``) starts from, as its file (``bandit_file``).

Ground's designed tables (``hopper_experiments.table_bandit``, the ones ``make bandit`` measures): the best fixed
gains of ``results/scenarios/headroom.json`` in every mode, then the same with k_foot 0.04, 0.02 or 0 while a slippery
patch lies 0.15-0.6 m ahead (rows 2 and 3 of the patch tests: the rule the mode search found, docs/learning.md). The
prior puts every table at the best fixed gains' held-out level, in return units (the score per 500 steps times the
episode's steps), worth ``--prior-episodes`` episodes.

    python tools/bandit_tables.py --scenario ground \
        --out ros_ws/src/hopper_bringup/hopper_bringup/schedules/ground-bandit.npz
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from hopper_experiments.table_bandit import BANDIT_TESTS, TableBanditConfig, starting_bandit

REPO = Path(__file__).resolve().parent.parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ground", choices=sorted(BANDIT_TESTS))
    parser.add_argument("--headroom", type=Path, default=REPO / "results" / "scenarios" / "headroom.json")
    parser.add_argument("--prior-episodes", type=float, default=TableBanditConfig.prior_episodes)
    parser.add_argument("--noise-sd", type=float, default=TableBanditConfig.noise_sd,
                        help="of one episode's return (a fall's spread)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    headroom = json.loads(args.headroom.read_text())["scenarios"][args.scenario]
    config = replace(TableBanditConfig(), prior_episodes=args.prior_episodes, noise_sd=args.noise_sd)
    bandit = starting_bandit(args.scenario, headroom, config)
    print(f"wrote {bandit.save(args.out)}: {len(bandit.tables)} tables, prior {bandit.prior_mean:.1f} worth "
          f"{bandit.prior_episodes:g} episodes, noise sd {bandit.noise_sd:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
