"""Learners on the scenarios, measured against the headroom (``make learn``; issue 13, first learner).

Per scenario and training seed: ``train_episodes`` training episodes of an exploring policy (the best fixed gains
of ``results/scenarios/headroom.json``, and with probability ``epsilon`` a candidate drawn uniformly, per bound),
tree-based fitted Q iteration (:mod:`hopper_core.learning.fqi`) over the designed grid plus the best fixed gains,
then the greedy schedule on the scenario's held-out episodes, paired with the best fixed gains on the same ones.
``captured_fraction`` is (learned - best fixed) / (per-bound oracle - best fixed), the oracle's gap as measured by
``make headroom`` on its subset.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.fqi import ExplorePolicy, GreedyFQIPolicy, TreeFQI, transitions
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.headroom import DESIGNED_GRID
from hopper_experiments.stats import bootstrap_ci


@dataclass(frozen=True)
class LearnConfig:
    scenarios: tuple[str, ...] = ("speed", "push", "payload", "ground")
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_episodes: int = 200  # per seed: what a robot would run to learn (8 s each: 27 min of hopping)
    epsilon: float = 0.5  # share of exploring bounds while collecting
    n_heldout: int = 300
    gamma: float = 0.99  # per 10 ms reward step
    iterations: int = 15
    n_estimators: int = 30
    min_samples_leaf: int = 10

    @classmethod
    def quick(cls) -> LearnConfig:
        return cls(scenarios=("speed",), seeds=(0,), train_episodes=6, n_heldout=4, iterations=2, n_estimators=5)


def _scores(jobs: list, workers: int) -> np.ndarray:
    return np.array([r.score for r in run_jobs(jobs, workers=workers)])


def episodes(scenario: Scenario, split: str, indices: range, policy: GainsPolicy) -> list:
    """Jobs for :func:`~hopper_core.task.evaluation.run_jobs`: each episode with its own configuration."""
    jobs = []
    for i in indices:
        ic, episode_config = scenario.episode(split, i)
        jobs.append((i, ic, policy, episode_config))
    return jobs


def learn_one(scenario: Scenario, best: Gains, seed: int, config: LearnConfig, workers: int
              ) -> tuple[GreedyFQIPolicy, int]:
    """The greedy FQI schedule learned from one seed's training episodes, and how many it took."""
    candidates = np.array([g.as_array() for g in dict.fromkeys([*DESIGNED_GRID, best])])
    explore = ExplorePolicy(candidates, best, config.epsilon, seed)
    first = 10_000 * (seed + 1)  # each seed its own training episodes
    results = run_jobs(episodes(scenario, "train", range(first, first + config.train_episodes), explore),
                       workers=workers)
    q = TreeFQI(candidates, config.gamma, config.iterations, config.n_estimators, config.min_samples_leaf,
                seed).fit(transitions(results))
    return GreedyFQIPolicy(q), config.train_episodes


def measure(name: str, headroom: dict[str, Any], config: LearnConfig, workers: int) -> dict[str, Any]:
    scenario = SCENARIOS[name]
    best = Gains(**headroom["best_fixed_gains"])
    heldout = range(config.n_heldout)
    fixed = _scores(episodes(scenario, "heldout", heldout, FixedGainsPolicy(best)), workers)
    learned, falls, used = [], [], 0
    for seed in config.seeds:
        policy, used = learn_one(scenario, best, seed, config, workers)
        results = run_jobs(episodes(scenario, "heldout", heldout, policy), workers=workers)
        learned.append([r.score for r in results])
        falls.append(sum(r.fallen for r in results))
    learned_arr = np.array(learned)
    diff = bootstrap_ci(learned_arr - fixed[None, :])
    gap = headroom["diff_oracle_per_bound_vs_best_fixed"]
    return {"learners": {"tree_fqi": {
        "atr": float(learned_arr.mean()), "falls": float(np.mean(falls)), "atr_best_fixed": float(fixed.mean()),
        "diff_vs_best_fixed": diff.mean, "diff_vs_best_fixed_ci_low": diff.low, "diff_vs_best_fixed_ci_high": diff.high,
        "captured_fraction": diff.mean / gap if gap > 0 else math.nan, "training_episodes": used,
        "per_seed_diff": (learned_arr - fixed[None, :]).mean(axis=1).tolist()}}}


def run(config: LearnConfig, headroom_path: Path, out_dir: Path, workers: int = 0) -> dict[str, Any]:
    start = time.perf_counter()
    headroom = json.loads(headroom_path.read_text())["scenarios"]
    results = {}
    for name in config.scenarios:
        results[name] = measure(name, headroom[name], config, workers)
        r = results[name]["learners"]["tree_fqi"]
        print(f"{name}: tree FQI minus best fixed {r['diff_vs_best_fixed']:.1f} [{r['diff_vs_best_fixed_ci_low']:.1f}, "
              f"{r['diff_vs_best_fixed_ci_high']:.1f}], captured {r['captured_fraction']:.2f}", file=sys.stderr,
              flush=True)
    summary = {"n_seeds": len(config.seeds), "wall_s": round(time.perf_counter() - start, 1),
               "config": replace(config).__dict__ | {"scenarios": list(config.scenarios), "seeds": list(config.seeds)},
               "scenarios": results}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "learning.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopper learn", description=__doc__.splitlines()[0])
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--out", type=Path, default=Path("results/scenarios"))
    parser.add_argument("--scenarios", help="comma-separated (default: speed, push, payload, ground)")
    parser.add_argument("--seeds", type=int, help="training seeds (default 5)")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args(argv)
    config = LearnConfig.quick() if args.quick else LearnConfig()
    if args.scenarios:
        config = replace(config, scenarios=tuple(args.scenarios.split(",")))
    if args.seeds:
        config = replace(config, seeds=tuple(range(args.seeds)))
    run(config, args.headroom, args.out, args.workers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
