"""The oracle's imitation with one leaf size and shrink per scenario, chosen on the validation episodes of every
training seed together, played on the held-out episodes.

``make imitate`` chooses the leaf size and shrink per seed, on that seed's 80 validation episodes. In terrain a fall
or two decides that choice (a fall costs ~430 points, and whether an episode falls turns on gains a percent apart:
``tools/nudged_gains.py``), so the choice is noise. Pooling the five seeds' validation episodes (400) gives the
choice five times the data; it is still made on training-split episodes only. Each seed's forest is its own, fitted
to its own oracle episodes (read from ``make imitate``'s cache, so nothing is simulated but the held-out runs).

    python tools/imitation_pooled_choice.py --scenario terrain --out results/scenarios/imitation_terrain_pooled.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.imitation import ImitationSchedule, fit_imitation, imitation_features
from hopper_core.task.scenarios import SCENARIOS
from hopper_experiments.imitation import PER_SEED, TRAIN_FROM, ImitationConfig, oracle_data, scores
from hopper_experiments.stats import bootstrap_ci


def variant_key(leaf: int, shrink: float) -> str:
    """How ``learning.json`` names a (leaf, shrink) variant in each seed's ``validation_diff``."""
    return f"leaf {leaf}, shrink {shrink:g}"


def pooled_choice(choices: list[dict], config: ImitationConfig) -> tuple[tuple[int, float], dict[str, float]]:
    """The (leaf, shrink) of best mean validation difference over the seeds (each seed's validation episodes are
    as many, so this is the mean over all of them), ties to the smoother and nearer the best fixed gains as in
    ``make imitate``; and every variant's pooled difference."""
    pooled = {(leaf, shrink): float(np.mean([c["validation_diff"][variant_key(leaf, shrink)] for c in choices]))
              for leaf in config.leaves for shrink in config.shrinks}
    best = max(pooled, key=lambda c: (pooled[c], c[0], -c[1]))
    return best, {variant_key(*c): v for c, v in pooled.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="terrain", choices=sorted(SCENARIOS))
    parser.add_argument("--learning", type=Path, default=Path("results/scenarios/learning.json"))
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--cache", type=Path, default=Path("results/cache/learn"))
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    start = time.perf_counter()
    entry = json.loads(args.learning.read_text())["scenarios"][args.scenario]["learners"]["imitation"]
    config = ImitationConfig(oracle_episodes=entry["oracle_episodes"], lookahead=entry["lookahead"])
    seeds = range(entry["n_seeds"])
    (leaf, shrink), pooled = pooled_choice(entry["per_seed_choice"], config)
    scenario = SCENARIOS[args.scenario]
    best = Gains(**json.loads(args.headroom.read_text())["scenarios"][args.scenario]["best_fixed_gains"])
    heldout = range(config.n_heldout)
    fixed, fixed_falls = scores(scenario, "heldout", heldout, FixedGainsPolicy(best), args.workers)
    learned, falls = [], []
    for seed in seeds:
        data = oracle_data(scenario, best, TRAIN_FROM + PER_SEED * seed, config.oracle_episodes, args.cache,
                           args.workers)
        features = np.vstack([imitation_features(np.array(d["state"]), np.array(d["command"]),
                                                 np.array(d["ahead"]) if config.lookahead else None) for d in data])
        forest = fit_imitation(features, np.vstack([np.array(d["gains"]) for d in data]), config.n_estimators, leaf,
                               seed)
        score, fell = scores(scenario, "heldout", heldout, ImitationSchedule(forest, best, shrink, config.lookahead),
                             args.workers)
        learned.append(score)
        falls.append(fell)
        print(f"{args.scenario}, seed {seed}: {(score - fixed).mean():+.2f} over the best fixed gains, {fell} falls",
              flush=True)
    diff = bootstrap_ci(np.array(learned) - fixed[None, :])
    out = {"scenario": args.scenario, "min_samples_leaf": leaf, "shrink": shrink, "pooled_validation_diff": pooled,
           "n_seeds": len(seeds), "training_episodes": entry["training_episodes"],
           "atr": float(np.mean(learned)), "falls": float(np.mean(falls)), "atr_best_fixed": float(fixed.mean()),
           "falls_best_fixed": int(fixed_falls), "diff_vs_best_fixed": diff.mean,
           "diff_vs_best_fixed_ci_low": diff.low, "diff_vs_best_fixed_ci_high": diff.high,
           "per_seed_diff": (np.array(learned) - fixed[None, :]).mean(axis=1).tolist(), "per_seed_falls": falls}
    gap_file = args.learning.parent / f"oracle_gap_{args.scenario}.json"
    if gap_file.is_file():  # like for like: the oracle on the same held-out episodes
        gap = json.loads(gap_file.read_text())["diff_oracle_vs_best_fixed"]
        out["captured_fraction_like_for_like"] = diff.mean / gap if gap > 0 else None
    out["wall_s"] = round(time.perf_counter() - start, 1)
    args.out.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    print(f"{args.scenario}: leaf {leaf}, shrink {shrink:g} for every seed (pooled validation); "
          f"{diff.mean:+.2f} [{diff.low:+.2f}, {diff.high:+.2f}] over the best fixed gains, "
          f"{out['falls']:.1f} falls per seed against {fixed_falls}; like for like "
          f"{out.get('captured_fraction_like_for_like')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
