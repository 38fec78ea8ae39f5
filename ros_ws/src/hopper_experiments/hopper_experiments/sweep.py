"""Hyperparameter sweeps of the episode retuner (``hopper sweep``): Ray Tune trials, Optuna's TPE search.

Each trial is one setting of :class:`~hopper_core.learning.retune.RetuneConfig` played through the adaptation
experiment of ``hopper adapt`` (every wear profile, every tuning seed: the retuner from the hand-tuned gains,
the robot worn half-way). Its objective is the mean over profiles of the retuner's return minus the unchanged
gains' over all episodes, before the wear (exploration's price) and after it (the adaptation) alike.

The sweep tunes on its own seeds (100, 101, ...), never on ``hopper adapt``'s (0 .. 9), so a setting it picks is
then measured on starts it has not seen. What every trial shares (the prior sweeps, the retune's choice, the
fixed gains' runs) runs once, first, in a few batches on the same Ray instance and is handed to the trials through
Ray's object store; each trial needs one CPU. The retuner's defaults are one more trial, run first (when the
space holds them), so the table shows what the sweep found against them on the same seeds. Runs are repeatable
with one trial at a time (``--concurrent 1``): with more, Optuna's suggestions depend on the order trials finish in.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.learning.retune import RetuneConfig
from hopper_experiments.adapt import PROFILES, AdaptConfig, adaptation_runs, online_runs, summarise
from hopper_experiments.experiment_cli import on_backend

TUNING_SEED = 100
"""The first tuning seed; ``hopper adapt`` measures on seeds 0 .. 9."""

SPACE: dict[str, tuple[float, float, str]] = {
    "beta": (0.01, 2.0, "log"), "memory": (10.0, 200.0, "log"), "length_scale": (0.1, 0.6, "uniform"),
    "forget": (1.0, 50.0, "log"), "change_threshold": (3.0, 10.0, "uniform"), "change_reference": (5, 30, "int")}
"""The default search space: RetuneConfig field -> (low, high, how: log, uniform, or int for integer fields,
both ends included)."""


@dataclass(frozen=True)
class SweepConfig:
    adapt: AdaptConfig = field(default_factory=lambda: AdaptConfig(seeds=(TUNING_SEED, TUNING_SEED + 1,
                                                                          TUNING_SEED + 2)))
    space: dict[str, tuple[float, float, str]] = field(default_factory=lambda: dict(SPACE))
    trials: int = 16
    concurrent: int = 0  # trials at once (0 = one per CPU of the Ray instance)
    search_seed: int = 0  # Optuna's sampler

    @classmethod
    def quick(cls) -> SweepConfig:
        return cls(adapt=replace(AdaptConfig.quick(), seeds=(TUNING_SEED,)),
                   space={"beta": SPACE["beta"], "forget": SPACE["forget"]}, trials=2)


def parse_space(texts: list[str]) -> dict[str, tuple[float, float, str]]:
    """``NAME=LOW:HIGH[:log]`` items as a search space over RetuneConfig's numeric fields (ValueError naming the
    bad item); an integer field's range is of integers."""
    numeric = {k: type(v) for k, v in RetuneConfig().__dict__.items() if isinstance(v, int | float)}
    fields = set(numeric)
    space = {}
    for text in texts:
        name, _, bounds = text.partition("=")
        parts = bounds.split(":")
        if name not in fields:
            raise ValueError(f"{text!r}: {name!r} is not a numeric setting of the retuner "
                             f"({', '.join(sorted(fields))})")
        try:
            low, high = float(parts[0]), float(parts[1])
        except (IndexError, ValueError):
            raise ValueError(f"{text!r}: expected NAME=LOW:HIGH or NAME=LOW:HIGH:log") from None
        kind = parts[2] if len(parts) > 2 else "uniform"
        if kind not in ("uniform", "log") or len(parts) > 3:
            raise ValueError(f"{text!r}: the third part, if any, must be 'log'")
        if not (math.isfinite(low) and math.isfinite(high) and low < high) or (kind == "log" and low <= 0):
            raise ValueError(f"{text!r}: needs finite LOW < HIGH (LOW > 0 for log)")
        if numeric[name] is int:
            if kind == "log" or low != int(low) or high != int(high):
                raise ValueError(f"{text!r}: {name} is an integer setting: integer LOW:HIGH, no log")
            low, high, kind = int(low), int(high), "int"
        space[name] = (low, high, kind)
    return space


def objective(config: AdaptConfig, runs: list[dict[str, Any]]) -> float:
    """Mean over profiles of the retuner's return minus the unchanged gains' over every episode of every seed."""
    return float(np.mean([np.mean([np.subtract(r["gp_ucb"], r["unchanged"]) for r in runs if r["profile"] == name])
                          for name in config.profiles]))


def trial_result(config: AdaptConfig, params: dict[str, float], shared: dict[str, Any]) -> dict[str, Any]:
    """The retuner with ``params`` on every (profile, seed): the objective and each profile's adapt summary."""
    config = replace(config, retuner=replace(config.retuner, **params))
    learned = {seed: online_runs(config, seed, shared["baseline"], *shared["priors"][seed]) for seed in config.seeds}
    runs = [{**fixed, **learned[fixed["seed"]][fixed["profile"]]} for fixed in shared["runs"]]
    return {"objective": objective(config, runs),
            "profiles": {name: summarise(config, runs, name, shared["retunes"][name]) for name in config.profiles}}


def _trial(params: dict[str, float], config: AdaptConfig, shared: dict[str, Any]) -> None:
    from ray import tune

    result = trial_result(config, params, shared)
    tune.report({"objective": result["objective"], "result": json.dumps(result)})


def search_space(space: dict[str, tuple[float, float, str]]) -> dict[str, Any]:
    from ray import tune

    how = {"log": tune.loguniform, "uniform": tune.uniform, "int": lambda lo, hi: tune.randint(lo, hi + 1)}
    return {name: how[kind](low, high) for name, (low, high, kind) in space.items()}


def run(config: SweepConfig, out_dir: Path, workers: int = 0, cache: Path | None = None,
        storage: str | None = None) -> dict[str, Any]:
    """The trials on the Ray instance :func:`~hopper_core.task.parallel.using` connected; writes sweep.json, .md."""
    import ray
    from ray import tune
    from ray.tune.search.optuna import OptunaSearch

    start = time.perf_counter()
    retunes, priors, runs, baseline = adaptation_runs(config.adapt, workers, cache, online=False)
    shared = {"retunes": {name: gains for name, (gains, _) in retunes.items()}, "priors": priors, "runs": runs,
              "baseline": baseline and baseline.as_dict()}
    concurrent = config.concurrent or max(1, int(ray.cluster_resources().get("CPU", 1)))
    defaults = {k: getattr(config.adapt.retuner, k) for k in config.space}
    inside = all(low <= defaults[k] <= high for k, (low, high, _) in config.space.items())
    search = OptunaSearch(metric="objective", mode="max", seed=config.search_seed,
                          points_to_evaluate=[defaults] if inside else None)  # the defaults: a trial like the rest
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(_trial, config=config.adapt, shared=shared), {"cpu": 1}),
        param_space=search_space(config.space),
        tune_config=tune.TuneConfig(search_alg=search, num_samples=config.trials + inside,
                                    max_concurrent_trials=concurrent),
        run_config=tune.RunConfig(name="retuner", storage_path=storage or str((out_dir / "tune").resolve()),
                                  verbose=0))
    grid = tuner.fit()
    trials = []
    for result in grid:
        if result.error is not None:
            raise RuntimeError(f"a sweep trial failed: {result.error}")
        trials.append({"params": {k: result.config[k] for k in config.space},
                       **json.loads(result.metrics["result"])})
    trials.sort(key=lambda t: -t["objective"])
    found = [t for t in trials if t["params"] == defaults]
    baseline = found[0] if found else {"params": defaults, **trial_result(config.adapt, {}, shared)}
    trials = [t for t in trials if t is not baseline]
    summary = {"wall_s": round(time.perf_counter() - start, 1), "seeds": list(config.adapt.seeds),
               "profiles": list(config.adapt.profiles), "space": {k: list(v) for k, v in config.space.items()},
               "search": f"Optuna TPE (seed {config.search_seed}) in Ray Tune", "concurrent": concurrent,
               "episodes_before": config.adapt.episodes_before, "episodes_after": config.adapt.episodes_after,
               "defaults": baseline,
               "best": trials[0], "trials": trials}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "sweep.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    (out_dir / "sweep.md").write_text(table(summary) + "\n")
    return summary


def table(summary: dict[str, Any]) -> str:
    """The trials best first, the retuner's defaults on top: parameters, objective, each profile's fraction."""
    names = list(summary["space"])
    profiles = summary["profiles"]
    fraction = next(k for k in summary["best"]["profiles"][profiles[0]] if k.startswith("fraction_of_retune_at"))
    head = "| trial | " + " | ".join(names) + " | objective | " + " | ".join(
        f"{p}: after / {fraction.removeprefix('fraction_of_')}" for p in profiles) + " |"
    rows = [head, "|" + "---|" * (len(names) + 2 + len(profiles))]

    def row(label: str, t: dict[str, Any]) -> str:
        cells = [f"{t['params'][n]:.3g}" for n in names]
        per = []
        for p in profiles:
            s = t["profiles"][p]
            frac = "n/a" if s[fraction] is None else f"{s[fraction]:.2f}"
            per.append(f"{s['diff_online_vs_unchanged']:+.1f} / {frac}")
        return f"| {label} | " + " | ".join(cells) + f" | {t['objective']:+.1f} | " + " | ".join(per) + " |"

    rows.append(row("defaults", summary["defaults"]))
    rows += [row(str(k + 1), t) for k, t in enumerate(summary["trials"])]
    return (f"Retuner sweep: {len(summary['trials'])} trials, seeds {summary['seeds']}, {summary['search']}; "
            "objective = mean over profiles of (retuner - unchanged gains) over every episode\n\n" + "\n".join(rows))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopper sweep", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/sweep"))
    parser.add_argument("--cache", type=Path, default=Path("results/cache"),
                        help="hopper adapt's cache (the prior sweeps, the retune's choice, the fixed gains' runs)")
    parser.add_argument("--no-cache", action="store_true", help="simulate everything again")
    parser.add_argument("--profiles", help=f"comma-separated, of {', '.join(PROFILES)} (default: all)")
    parser.add_argument("--seeds", type=int, help=f"tuning seeds {TUNING_SEED}, {TUNING_SEED + 1}, ... (default 3)")
    default_space = ", ".join(f"{k}={lo:g}:{hi:g}{':log' if kind == 'log' else ''}"
                              for k, (lo, hi, kind) in SPACE.items())
    parser.add_argument("--param", action="append", default=[], metavar="NAME=LOW:HIGH[:log]",
                        help=f"a retuner setting to search (repeat; default: {default_space})")
    parser.add_argument("--trials", type=int, help="trials (default 16)")
    parser.add_argument("--concurrent", type=int, help="trials at once (default: one per CPU; 1 = repeatable)")
    parser.add_argument("--quick", action="store_true", help="a tiny sweep to check the pipeline")
    parser.add_argument("--workers", type=int, default=0, help="CPUs of the local Ray instance (0 = one per core)")
    parser.add_argument("--ray-address", metavar="ADDR", help="a running Ray cluster (default: a local instance)")
    parser.add_argument("--storage", help="Ray Tune's storage (a path or URI every node reaches; default OUT/tune)")
    args = parser.parse_args(argv)
    config = SweepConfig.quick() if args.quick else SweepConfig()
    try:
        if args.param:
            config = replace(config, space=parse_space(args.param))
    except ValueError as error:
        parser.error(str(error))
    if args.profiles:
        unknown = [p for p in args.profiles.split(",") if p not in PROFILES]
        if unknown:
            parser.error(f"unknown profile {unknown[0]!r}; the profiles are {', '.join(PROFILES)}")
        config = replace(config, adapt=replace(config.adapt, profiles=tuple(args.profiles.split(","))))
    for option, value in (("--seeds", args.seeds), ("--trials", args.trials), ("--concurrent", args.concurrent)):
        if value is not None and value < 1:
            parser.error(f"{option} must be >= 1")
    if args.seeds:
        config = replace(config, adapt=replace(config.adapt, seeds=tuple(range(TUNING_SEED, TUNING_SEED + args.seeds))))
    if args.trials:
        config = replace(config, trials=args.trials)
    if args.concurrent:
        config = replace(config, concurrent=args.concurrent)
    args.backend = "ray"  # the trials are Ray Tune's; what they share runs on the same instance
    with on_backend(parser, args):
        summary = run(config, args.out, args.workers, None if args.no_cache else args.cache, args.storage)
    print(table(summary))
    print(f"wrote {args.out}/sweep.json, sweep.md ({summary['wall_s']:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
