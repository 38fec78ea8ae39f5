"""The tables the table bandit (``q_scheduler_node policy:=table_bandit``) starts from, as its file (``bandit_file``).

Ground's designed tables: the best fixed gains of ``results/scenarios/headroom.json`` in every mode, then the same
with k_foot 0.04, 0.02 or 0 while a slippery patch lies 0.15-0.6 m ahead (rows 2 and 3 of the patch tests: the rule
the mode search found, docs/learning.md). The prior puts every table at the best fixed gains' held-out level, in
return units (the score per 500 steps times the episode's steps), worth ``--prior-episodes`` episodes.

    python tools/bandit_tables.py --scenario ground \
        --out ros_ws/src/hopper_bringup/hopper_bringup/schedules/ground-bandit.npz
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hopper_core.control.gains import Gains
from hopper_core.learning.modes import PATCH_TESTS
from hopper_core.learning.table_bandit import ModeTableBandit, level_tables
from hopper_core.task.reward import EPISODE_STEPS
from hopper_core.task.scenarios import SCENARIOS

REPO = Path(__file__).resolve().parent.parent
DESIGNS = {"ground": (PATCH_TESTS, (2, 3), (0.04, 0.02, 0.0))}
"""Per scenario: the told tests, the rows whose k_foot changes, and its levels."""


def starting_bandit(scenario: str, headroom: dict, prior_episodes: float = 2.0, noise_sd: float = 240.0,
                    seed: int = 0) -> ModeTableBandit:
    """A bandit over ``scenario``'s designed tables that has seen nothing, its prior from the headroom's entry."""
    if scenario not in DESIGNS:
        raise ValueError(f"no designed tables for scenario {scenario!r} (there are for {', '.join(DESIGNS)})")
    tests, modes, levels = DESIGNS[scenario]
    best = Gains(**headroom["best_fixed_gains"])
    prior_mean = headroom["atr_best_fixed"] * SCENARIOS[scenario].steps / EPISODE_STEPS
    return ModeTableBandit(level_tables(tests, best, modes, levels), prior_mean, prior_episodes, noise_sd, seed)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ground", choices=sorted(DESIGNS))
    parser.add_argument("--headroom", type=Path, default=REPO / "results" / "scenarios" / "headroom.json")
    parser.add_argument("--prior-episodes", type=float, default=2.0)
    parser.add_argument("--noise-sd", type=float, default=240.0, help="of one episode's return (a fall's spread)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    headroom = json.loads(args.headroom.read_text())["scenarios"][args.scenario]
    bandit = starting_bandit(args.scenario, headroom, args.prior_episodes, args.noise_sd)
    print(f"wrote {bandit.save(args.out)}: {len(bandit.tables)} tables, prior {bandit.prior_mean:.1f} worth "
          f"{bandit.prior_episodes:g} episodes, noise sd {bandit.noise_sd:g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
