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
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.fqi import ExplorePolicy, GreedyFQIPolicy, TreeFQI, save_schedule, transitions
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.experiment_cli import add_backend_options, at_least_one, known_names, on_backend
from hopper_experiments.headroom import HeadroomConfig, oracle_episodes, oracle_grid
from hopper_experiments.stats import bootstrap_ci

if TYPE_CHECKING:
    from hopper_experiments.imitation import ImitationConfig
    from hopper_experiments.modes import ModesConfig
    from hopper_experiments.table_bandit import TableBanditConfig


@dataclass(frozen=True)
class LearnConfig:
    scenarios: tuple[str, ...] = ("speed", "push", "terrain", "payload", "ground")  # those that qualify
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_episodes: int = 200  # per seed: what a robot would run to learn (8 s each: 27 min of hopping)
    validation_episodes: int = 40  # per seed, training-split episodes that choose the margin (in the budget)
    margins: tuple[float, ...] = (0.0, 3.0, 10.0)  # the candidates for GreedyFQIPolicy's margin, return units
    epsilon: float = 0.2  # share of exploring bounds while collecting
    n_heldout: int = 300
    gamma: float = 0.995  # per 10 ms reward step: a horizon of 2 s, four bounds
    iterations: int = 25
    n_estimators: int = 30
    min_samples_leaf: int = 10

    @classmethod
    def quick(cls) -> LearnConfig:
        return cls(scenarios=("speed",), seeds=(0,), train_episodes=6, validation_episodes=2, margins=(0.0, 3.0),
                   n_heldout=4, iterations=2, n_estimators=5)

    @property
    def budget(self) -> int:
        """Episodes of the scenario a robot runs before the schedule is fixed: training plus validation."""
        return self.train_episodes + self.validation_episodes


def _scores(jobs: list, workers: int) -> np.ndarray:
    return np.array([r.score for r in run_jobs(jobs, workers=workers)])


def episodes(scenario: Scenario, split: str, indices: range, policy: GainsPolicy) -> list:
    """Jobs for :func:`~hopper_core.task.evaluation.run_jobs`: each episode with its own configuration."""
    jobs = []
    for i in indices:
        ic, episode_config = scenario.episode(split, i)
        jobs.append((i, ic, policy, episode_config))
    return jobs


def candidate_set(best: Gains) -> np.ndarray:
    """The designed grid and the best fixed gains (last, unless the grid has them)."""
    return np.array([g.as_array() for g in oracle_grid(best)])


def learn_one(scenario: Scenario, best: Gains, seed: int, config: LearnConfig, workers: int
              ) -> tuple[GreedyFQIPolicy, dict[str, Any]]:
    """The FQI schedule learned from one seed's training episodes, its margin chosen on its validation episodes
    (paired with the best fixed gains there); and what the choice saw."""
    candidates = candidate_set(best)
    baseline = next(i for i, c in enumerate(candidates) if np.array_equal(c, best.as_array()))
    explore = ExplorePolicy(candidates, best, config.epsilon, seed)
    first = 10_000 * (seed + 1)  # each seed its own training and validation episodes
    results = run_jobs(episodes(scenario, "train", range(first, first + config.train_episodes), explore),
                       workers=workers)
    q = TreeFQI(candidates, config.gamma, config.iterations, config.n_estimators, config.min_samples_leaf,
                seed).fit(transitions(results))
    validation = range(first + config.train_episodes, first + config.budget)
    fixed = _scores(episodes(scenario, "train", validation, FixedGainsPolicy(best)), workers)
    gains_at = {m: float((_scores(episodes(scenario, "train", validation, GreedyFQIPolicy(q, baseline, m)), workers)
                          - fixed).mean()) for m in config.margins}
    margin = max(config.margins, key=lambda m: (gains_at[m], m))  # ties: the more careful
    return GreedyFQIPolicy(q, baseline, margin), {"margin": margin, "validation_diff": gains_at}


def against_headroom(learned: np.ndarray, fixed: np.ndarray, scenario: Scenario, headroom: dict[str, Any]
                     ) -> dict[str, float | None]:
    """The learned schedule's scores (seeds x held-out episodes) minus the best fixed gains' (paired), with its CI,
    on every held-out episode and on the subset the headroom's oracle played, and the shares of the oracle's gap
    they are. None where a figure does not exist: a gap not above 0, or a subset beyond the held-out episodes
    (a ``--quick`` run's four)."""
    diff = bootstrap_ci(learned - fixed[None, :])
    subset = oracle_episodes(scenario, HeadroomConfig(n_heldout=headroom["n_heldout"], n_oracle=headroom["n_oracle"]))
    on_subset = float((learned[:, subset] - fixed[None, subset]).mean()) if max(subset) < len(fixed) else None
    gap = headroom["diff_oracle_per_bound_vs_best_fixed"]
    return {"diff_vs_best_fixed": diff.mean, "diff_vs_best_fixed_ci_low": diff.low,
            "diff_vs_best_fixed_ci_high": diff.high, "captured_fraction": diff.mean / gap if gap > 0 else None,
            "diff_vs_best_fixed_on_oracle_subset": on_subset,
            "captured_fraction_on_oracle_subset": on_subset / gap if gap > 0 and on_subset is not None else None}


def measure(name: str, headroom: dict[str, Any], config: LearnConfig, workers: int,
            schedules: Path | None = None) -> dict[str, Any]:
    scenario = SCENARIOS[name]
    best = Gains(**headroom["best_fixed_gains"])
    heldout = range(config.n_heldout)
    fixed_results = run_jobs(episodes(scenario, "heldout", heldout, FixedGainsPolicy(best)), workers=workers)
    fixed = np.array([r.score for r in fixed_results])
    learned, falls, chosen = [], [], []
    for seed in config.seeds:
        policy, choice = learn_one(scenario, best, seed, config, workers)
        if schedules is not None and seed == config.seeds[0]:
            schedules.mkdir(parents=True, exist_ok=True)
            save_schedule(policy, schedules / f"{name}.npz", provenance=f"hopper learn --scenarios {name}: training "
                          f"seed {seed}, {config.budget} episodes of the scenario's training split; {config}")
        results = run_jobs(episodes(scenario, "heldout", heldout, policy), workers=workers)
        learned.append([r.score for r in results])
        falls.append(sum(r.fallen for r in results))
        chosen.append(choice)
    learned_arr = np.array(learned)
    return {"learners": {"tree_fqi": {
        "atr": float(learned_arr.mean()), "falls": float(np.mean(falls)), "atr_best_fixed": float(fixed.mean()),
        "falls_best_fixed": int(sum(r.fallen for r in fixed_results)),
        **against_headroom(learned_arr, fixed, scenario, headroom),
        "training_episodes": config.budget, "per_seed_diff": (learned_arr - fixed[None, :]).mean(axis=1).tolist(),
        "per_seed_choice": chosen}}}


LEARNERS = ("tree_fqi", "imitation", "modes", "table_bandit")


def run(config: Any, headroom_path: Path, out_dir: Path, workers: int = 0, schedules: Path | None = None,
        cache: Path | None = None) -> dict[str, Any]:
    """Measure one learner (tree FQI for a :class:`LearnConfig`, the oracle's imitation for an
    ``ImitationConfig``, the told modes' schedule for a ``ModesConfig``, the online bandit over designed mode
    tables for a ``TableBanditConfig``) on its scenarios; its entries of
    ``learning.json`` are replaced, the other learners' kept. The file is written after each scenario: a stopped
    run keeps what it measured."""
    from hopper_experiments import imitation, modes, table_bandit

    start = time.perf_counter()
    headroom = json.loads(headroom_path.read_text())["scenarios"]
    learner = ("imitation" if isinstance(config, imitation.ImitationConfig)
               else "modes" if isinstance(config, modes.ModesConfig)
               else "table_bandit" if isinstance(config, table_bandit.TableBanditConfig) else "tree_fqi")
    path = out_dir / "learning.json"
    summary = json.loads(path.read_text()) if path.is_file() else {"scenarios": {}}
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in config.scenarios:
        if learner == "imitation":
            r = imitation.measure(name, headroom[name], config, workers, cache, schedules)
        elif learner == "modes":
            r = modes.measure(name, headroom[name], config, workers, schedules)
        elif learner == "table_bandit":
            r = table_bandit.measure(name, headroom[name], config, workers, cache)
        else:
            r = measure(name, headroom[name], config, workers, schedules)["learners"]["tree_fqi"]
        summary["scenarios"].setdefault(name, {"learners": {}})["learners"][learner] = r
        print(f"{name}: {learner} minus best fixed {r['diff_vs_best_fixed']:.1f} "
              f"[{r['diff_vs_best_fixed_ci_low']:.1f}, {r['diff_vs_best_fixed_ci_high']:.1f}], "
              f"captured {'n/a' if r['captured_fraction'] is None else format(r['captured_fraction'], '.2f')}",
              file=sys.stderr, flush=True)
        about = {"n_seeds": len(config.seeds), "wall_s": round(time.perf_counter() - start, 1),
                 "config": replace(config).__dict__ | {"scenarios": list(config.scenarios),
                                                       "seeds": list(config.seeds)}}
        if learner != "tree_fqi":
            summary[learner] = about
        else:
            summary.update(about)
        tmp = path.with_suffix(".tmp")  # whole or not at all: the file holds both learners' results
        tmp.write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
        tmp.replace(path)
    return summary


def config_of(parser: argparse.ArgumentParser, args: argparse.Namespace
              ) -> LearnConfig | ImitationConfig | ModesConfig | TableBanditConfig:
    """The learner's default or ``--quick`` config with the command line's scenarios, seeds and oracle episodes;
    a bad value exits with a usage error (code 2) naming it."""
    from hopper_experiments.imitation import ImitationConfig
    from hopper_experiments.modes import MODE_TESTS, ModesConfig
    from hopper_experiments.table_bandit import BANDIT_TESTS, TableBanditConfig

    kind = {"imitation": ImitationConfig, "modes": ModesConfig, "table_bandit": TableBanditConfig}.get(
        args.learner, LearnConfig)
    config = kind.quick() if args.quick else kind()
    if args.scenarios:
        scenarios, what = {"modes": (MODE_TESTS, "scenario with told modes"),
                           "table_bandit": (BANDIT_TESTS, "scenario with designed mode tables")}.get(
            args.learner, (SCENARIOS, "scenario"))
        config = replace(config, scenarios=known_names(parser, args.scenarios, scenarios, what))
    if args.first_seed < 0:
        parser.error(f"--first-seed must be 0 or more, not {args.first_seed}")
    n_seeds = at_least_one(parser, "--seeds", args.seeds)
    if n_seeds is not None or args.first_seed:
        n_seeds = len(config.seeds) if n_seeds is None else n_seeds
        config = replace(config, seeds=tuple(range(args.first_seed, args.first_seed + n_seeds)))
    if args.oracle_episodes is not None:
        if args.learner != "imitation":
            parser.error("--oracle-episodes is an option of --learner imitation")
        config = replace(config, oracle_episodes=at_least_one(parser, "--oracle-episodes", args.oracle_episodes))
    if args.save_schedules is not None and args.learner == "table_bandit":
        parser.error("--save-schedules is not an option of --learner table_bandit (it ships one of its designed "
                     "tables: learning.json names each seed's)")
    return config


def parser_of() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hopper learn", description=__doc__.splitlines()[0])
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--out", type=Path, default=Path("results/scenarios"))
    parser.add_argument("--learner", choices=LEARNERS, default="tree_fqi",
                        help="tree_fqi (from exploration episodes), imitation (of the per-bound oracle), modes "
                        "(gains per told context mode, searched on training episodes) or table_bandit (online: "
                        "one designed mode table per episode by Thompson sampling)")
    parser.add_argument("--scenarios", help="comma-separated (default: the five that qualify)")
    parser.add_argument("--seeds", type=int, help="training seeds (default 5)")
    parser.add_argument("--first-seed", type=int, default=0, metavar="K",
                        help="the training seeds are K .. K + seeds - 1 (a replication on fresh training episodes)")
    parser.add_argument("--oracle-episodes", type=int, metavar="N",
                        help="imitation: the oracle's training episodes per seed (default 100; the cache keeps them)")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--cache", type=Path, default=Path("results/cache/learn"),
                        help="where the oracle's episodes (imitation) or the bandit's runs (table_bandit) are kept")
    parser.add_argument("--no-cache", action="store_true")
    add_backend_options(parser)
    parser.add_argument("--save-schedules", type=Path, metavar="DIR",
                        help="write each scenario's schedule of the first seed to DIR (policy:=schedule)")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = parser_of()
    args = parser.parse_args(argv)
    config = config_of(parser, args)
    with on_backend(parser, args):
        run(config, args.headroom, args.out, args.workers, args.save_schedules, None if args.no_cache else args.cache)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
