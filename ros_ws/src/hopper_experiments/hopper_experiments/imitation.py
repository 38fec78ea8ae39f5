"""Imitation of the per-bound oracle on the scenarios (``hopper learn --learner imitation``; issue 13, target 1).

Per scenario and training seed: the oracle of ``make headroom`` (the designed grid plus the best fixed gains, a look
of 2 bounds, the best fixed gains for 2 more) plays ``oracle_episodes`` training-split episodes in simulation;
:func:`~hopper_core.learning.imitation.fit_imitation` maps each decision's features (with what lies ahead of it) to
the gains it chose; one leaf size and shrink toward the best fixed gains, for every seed, is chosen on all seeds'
``validation_episodes`` further training episodes together (paired with the best fixed gains there); each seed's
schedule and the best fixed gains then play the scenario's held-out episodes. The oracle's episodes are kept in the
cache (they are most of the cost). Its training data cost simulation only: the oracle needs the simulator as a model,
so a robot could not collect them itself (the budget counts them as episodes, as the retuner's prior sweep does).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.imitation import ImitationSchedule, fit_imitation, imitation_features, save_imitation
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.lookahead import COMMAND_AND_HEIGHT_NAMES
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.learn import against_headroom, episodes
from hopper_experiments.oracle_data import PER_SEED, TRAIN_FROM, VALIDATION_FROM, oracle_data


@dataclass(frozen=True)
class ImitationConfig:
    """How the imitation is learned and measured. The lookahead, the leaves and the 100 oracle episodes were
    chosen on seed 0's training episodes of ``speed`` (``tools/oracle_imitation.py``; docs/learning.md)."""

    scenarios: tuple[str, ...] = ("speed", "push", "terrain", "payload", "ground")
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    oracle_episodes: int = 100  # per seed: the oracle's training episodes imitated (about 1,600 decisions)
    validation_episodes: int = 80  # per seed, training-split episodes; all seeds' together choose leaf and shrink
    shrinks: tuple[float, ...] = (0.5, 1.0)
    leaves: tuple[int, ...] = (1, 20)  # min_samples_leaf candidates: the oracle's own choices, or smoothed over 20
    ahead: tuple[str, ...] = COMMAND_AND_HEIGHT_NAMES  # what lies ahead the forest reads besides the state
    # (hopper_core.task.lookahead; the command's change and the ground's height; () for the present state only)
    n_heldout: int = 300
    n_estimators: int = 50

    @classmethod
    def quick(cls) -> ImitationConfig:
        return cls(scenarios=("speed",), seeds=(0,), oracle_episodes=2, validation_episodes=2, shrinks=(0.5, 1.0),
                   leaves=(1,), n_heldout=4, n_estimators=5)

    @property
    def budget(self) -> int:
        """Episodes of the scenario before the schedule is fixed: the oracle's plus validation."""
        return self.oracle_episodes + self.validation_episodes


def scores(scenario: Scenario, split: str, indices: range, policy, workers: int) -> tuple[np.ndarray, int]:
    results = run_jobs(episodes(scenario, split, indices, policy), workers=workers)
    return np.array([r.score for r in results]), sum(r.fallen for r in results)


def variant_key(leaf: int, shrink: float) -> str:
    """How ``learning.json`` names a (leaf, shrink) variant."""
    return f"leaf {leaf}, shrink {shrink:g}"


def learn_one(scenario: Scenario, best: Gains, seed: int, config: ImitationConfig, cache: Path | None,
              workers: int) -> tuple[dict[int, Any], dict[str, Any]]:
    """One seed's forests (one per leaf size), fitted to its oracle episodes, and every (leaf, shrink) variant's
    mean difference from the best fixed gains on its validation episodes (paired)."""
    data = oracle_data(scenario, best, TRAIN_FROM + PER_SEED * seed, config.oracle_episodes, cache, workers)
    features = np.vstack([imitation_features(np.array(d["state"]), np.array(d["command"]),
                                             np.array(d["ahead"]) if config.ahead else None, config.ahead)
                          for d in data])
    chosen = np.vstack([np.array(d["gains"]) for d in data])
    forests = {leaf: fit_imitation(features, chosen, config.n_estimators, leaf, seed) for leaf in config.leaves}
    first = VALIDATION_FROM + PER_SEED * seed
    validation = range(first, first + config.validation_episodes)
    fixed, _ = scores(scenario, "train", validation, FixedGainsPolicy(best), workers)
    return forests, {
        "validation_diff": {variant_key(leaf, s): float((scores(
            scenario, "train", validation, ImitationSchedule(forest, best, s, config.ahead), workers)[0]
            - fixed).mean()) for leaf, forest in forests.items() for s in config.shrinks},
        "decisions": len(features), "oracle_training_score": float(np.mean([d["score"] for d in data]))}


def pooled_choice(choices: list[dict[str, Any]], config: ImitationConfig) -> tuple[tuple[int, float], dict[str, float]]:
    """The (leaf, shrink) of best mean validation difference over all seeds' validation episodes (each seed has
    as many, so it is the mean of the seeds' means), ties to the smoother and nearer the best fixed gains; and
    every variant's pooled difference. One choice for every seed: in terrain a fall or two decides one seed's
    80 episodes (a fall costs ~430), so a choice per seed is noise (docs/learning.md)."""
    pooled = {(leaf, shrink): float(np.mean([c["validation_diff"][variant_key(leaf, shrink)] for c in choices]))
              for leaf in config.leaves for shrink in config.shrinks}
    best = max(pooled, key=lambda c: (pooled[c], c[0], -c[1]))
    return best, {variant_key(*c): v for c, v in pooled.items()}


def measure(name: str, headroom: dict[str, Any], config: ImitationConfig, workers: int, cache: Path | None,
            schedules: Path | None = None) -> dict[str, Any]:
    """The imitation's entry of ``learning.json`` for one scenario (the same fields as tree FQI's)."""
    start = time.perf_counter()
    scenario, best = SCENARIOS[name], Gains(**headroom["best_fixed_gains"])
    heldout = range(config.n_heldout)
    fixed, fixed_falls = scores(scenario, "heldout", heldout, FixedGainsPolicy(best), workers)
    fitted = [learn_one(scenario, best, seed, config, cache, workers) for seed in config.seeds]
    (leaf, shrink), pooled = pooled_choice([choice for _, choice in fitted], config)
    learned, falls = [], []
    for seed, (forests, _) in zip(config.seeds, fitted, strict=True):
        policy = ImitationSchedule(forests[leaf], best, shrink, config.ahead)
        if schedules is not None and seed == config.seeds[0]:
            schedules.mkdir(parents=True, exist_ok=True)
            save_imitation(policy, schedules / f"{name}-imitation.npz", provenance=(
                f"hopper learn --learner imitation --scenarios {name}: training seed {seed} of {list(config.seeds)}, "
                f"{config.budget} episodes of the scenario's training split per seed, leaf {leaf} and shrink "
                f"{shrink:g} chosen on all seeds' validation episodes; {config}"))
        score, fell = scores(scenario, "heldout", heldout, policy, workers)
        learned.append(score)
        falls.append(fell)
    learned_arr = np.array(learned)
    return {"atr": float(learned_arr.mean()), "falls": float(np.mean(falls)), "atr_best_fixed": float(fixed.mean()),
            "falls_best_fixed": int(fixed_falls), **against_headroom(learned_arr, fixed, scenario, headroom),
            "training_episodes": config.budget, "oracle_episodes": config.oracle_episodes,
            "lookahead": bool(config.ahead), "ahead": list(config.ahead),
            "n_seeds": len(config.seeds),
            "per_seed_diff": (learned_arr - fixed[None, :]).mean(axis=1).tolist(),
            "min_samples_leaf": leaf, "shrink": shrink, "pooled_validation_diff": pooled,
            "pooled_validation_episodes": config.validation_episodes * len(config.seeds),
            "per_seed_falls": falls,
            "per_seed_choice": [{"min_samples_leaf": leaf, "shrink": shrink, **c} for _, c in fitted],
            "wall_s": round(time.perf_counter() - start, 1)}
