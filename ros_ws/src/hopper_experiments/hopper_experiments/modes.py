"""A schedule over told context modes, searched on training episodes (``hopper learn --learner modes``; issue 13).

Per scenario and training seed: a :class:`~hopper_core.learning.modes.ModeSchedule` over the scenario's told modes
(:data:`MODE_TESTS`; ground: a slippery patch under the body, one 0.15-0.6 m ahead; terrain: a step up ahead, one
down; four modes each) starts from the best fixed gains of ``results/scenarios/headroom.json`` in every mode, and
:func:`~hopper_core.learning.modes.coordinate_search` fills its table on ``train_episodes`` training-split episodes
(each table tried on the same episodes). Its ``validation_episodes`` further training episodes then check it against
the best fixed gains (paired): a table that does not beat them there is dropped for the best fixed gains (the guard
a user would apply before shipping it). Each seed's schedule and the best fixed gains play the scenario's held-out
episodes. The search runs every episode once per table tried, in simulation (``episode_runs``): like the oracle's
imitation, its data need the simulator, so a robot would learn it in simulation and be told the context.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.modes import (
    PATCH_TESTS,
    STEP_TESTS,
    ModeSchedule,
    ModeTest,
    coordinate_search,
    save_modes,
)
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.learn import against_headroom, episodes

MODE_TESTS: dict[str, tuple[ModeTest, ...]] = {"ground": PATCH_TESTS, "terrain": STEP_TESTS}
"""The told modes of each scenario this learner runs on."""


@dataclass(frozen=True)
class ModesConfig:
    """How the mode schedule is searched and measured. The four modes, one pass and the margin were chosen on seed 0's
    training and validation episodes of ground (docs/learning.md): eight modes (a fast command besides) and a second
    pass did no better on validation."""

    scenarios: tuple[str, ...] = ("ground",)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_episodes: int = 100  # per seed: the episodes every table is scored on
    validation_episodes: int = 100  # per seed, further training episodes: the table against the best fixed gains
    levels: tuple[tuple[float, ...], ...] = ((0.0, 0.02, 0.04, 0.1, 0.18), (10.0, 25.0, 45.0), (0.05, 0.3, 0.7))
    passes: int = 1  # a second pass moved rows back and forth by less than a fall's worth (seed 0's probe)
    margin: float = 5.0  # a row changes only for more than this mean gain on the training episodes: a fall less in
    # 100 episodes is worth about 4
    n_heldout: int = 300

    @classmethod
    def quick(cls) -> ModesConfig:
        return cls(seeds=(0,), train_episodes=3, validation_episodes=2, levels=((0.0, 0.1), (25.0,), (0.3,)),
                   passes=1, n_heldout=4)

    @property
    def budget(self) -> int:
        """Distinct episodes of the scenario before the schedule is fixed: training plus validation."""
        return self.train_episodes + self.validation_episodes


def scores(scenario: Scenario, split: str, indices: range, policy: GainsPolicy, workers: int
           ) -> tuple[np.ndarray, int]:
    results = run_jobs(episodes(scenario, split, indices, policy), workers=workers)
    return np.array([r.score for r in results]), sum(r.fallen for r in results)


def learn_one(scenario: Scenario, tests: tuple[ModeTest, ...], best: Gains, seed: int, config: ModesConfig,
              workers: int) -> tuple[ModeSchedule, dict[str, Any]]:
    """One seed's schedule: the table searched on its training episodes, kept if it beats the best fixed gains on
    its validation episodes; and what the search and the check saw."""
    first = 10_000 * (seed + 1)  # as tree FQI's: each seed its own training and validation episodes
    train = range(first, first + config.train_episodes)
    start = ModeSchedule(tests, np.tile(best.as_array(), (1 << len(tests), 1)))
    table, steps = coordinate_search(lambda s: scores(scenario, "train", train, s, workers)[0], start,
                                     config.levels, passes=config.passes, margin=config.margin)
    validation = range(first + config.train_episodes, first + config.budget)
    fixed, _ = scores(scenario, "train", validation, FixedGainsPolicy(best), workers)
    searched, _ = scores(scenario, "train", validation, table, workers)
    diff = float((searched - fixed).mean())
    return (table if diff > 0 else start), {
        "table": table.table.tolist(), "validation_diff": diff, "kept": diff > 0,
        "training_diff": float(sum(s.diff for s in steps if s.kept)), "tables_tried": 1 + len(steps),
        "episode_runs": (1 + len(steps)) * config.train_episodes + 2 * config.validation_episodes}


def measure(name: str, headroom: dict[str, Any], config: ModesConfig, workers: int,
            schedules: Path | None = None) -> dict[str, Any]:
    """The mode schedule's entry of ``learning.json`` for one scenario (the same fields as the other learners')."""
    if name not in MODE_TESTS:
        raise ValueError(f"the mode schedule has no told modes for scenario {name!r} (it has {', '.join(MODE_TESTS)})")
    start = time.perf_counter()
    scenario, best = SCENARIOS[name], Gains(**headroom["best_fixed_gains"])
    heldout = range(config.n_heldout)
    fixed, fixed_falls = scores(scenario, "heldout", heldout, FixedGainsPolicy(best), workers)
    learned, falls, chosen = [], [], []
    for seed in config.seeds:
        policy, choice = learn_one(scenario, MODE_TESTS[name], best, seed, config, workers)
        if schedules is not None and seed == config.seeds[0]:
            schedules.mkdir(parents=True, exist_ok=True)
            save_modes(policy, schedules / f"{name}-modes.npz", provenance=(
                f"hopper learn --learner modes --scenarios {name}: training seed {seed}, {config.budget} episodes "
                f"of the scenario's training split; {config}"))
        score, fell = scores(scenario, "heldout", heldout, policy, workers)
        learned.append(score)
        falls.append(fell)
        chosen.append(choice)
    learned_arr = np.array(learned)
    return {"atr": float(learned_arr.mean()), "falls": float(np.mean(falls)), "atr_best_fixed": float(fixed.mean()),
            "falls_best_fixed": int(fixed_falls), **against_headroom(learned_arr, fixed, scenario, headroom),
            "training_episodes": config.budget, "episode_runs": int(np.mean([c["episode_runs"] for c in chosen])),
            "n_seeds": len(config.seeds), "per_seed_diff": (learned_arr - fixed[None, :]).mean(axis=1).tolist(),
            "per_seed_falls": falls, "per_seed_choice": chosen, "tests": [
                {"names": list(t.names), "threshold": t.threshold, "above": t.above} for t in MODE_TESTS[name]],
            "wall_s": round(time.perf_counter() - start, 1)}
