"""How much a gain schedule could win on each scenario, measured before any learning (``make headroom``).

Per scenario, on its held-out episodes:

* **hand-tuned** gains, and the **best fixed** gains (CMA-ES on training episodes, the budget a learner gets, then
  the best on further training episodes of the CMA-ES optimum, the hand-tuned gains and the best grid vectors);
* an **operating-point oracle**: the best vector of a designed grid per operating point (the scenario's main
  drawn context: command speed, push size, block height, payload, patch friction or wear level, in three buckets
  cut at the training episodes' terciles), chosen on training episodes and told the context on held-out ones;
* a **per-bound lookahead oracle** (:mod:`hopper_experiments.oracle`) on a random subset of ``n_oracle`` held-out
  episodes, paired with the best fixed gains on the same episodes.

A scenario **qualifies** when the per-bound oracle beats the best fixed gains by at least ``min_gain`` points per
500 steps or with at least ``min_fall_cut`` fewer falls (relative), the paired 95% bootstrap CI above 0. Scores
are the tracking reward per 500 steps (:attr:`~hopper_core.task.episode.EpisodeResult.score`); falls and the
score of the episodes that did not fall are reported apart. Episode results are cached by what they depend on.
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.tuning import from_unit, to_unit
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.parallel import parallel_map
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.experiment_cli import add_backend_options, on_backend
from hopper_experiments.oracle import oracle_episode
from hopper_experiments.oracle_choices import choice_rows, explain
from hopper_experiments.stats import bootstrap_ci

DESIGNED_GRID = tuple(Gains(k, p, d) for k, p, d in product((0.04, 0.1, 0.18), (10.0, 25.0, 45.0), (0.05, 0.3, 0.7)))
"""27 vectors over the part of the safe ranges where this robot hops (k_foot s, kp_att 1/s, kd_att)."""


def oracle_grid(best: Gains) -> tuple[Gains, ...]:
    """The oracle's candidates: the designed grid and the best fixed gains (once: they may be a grid vector)."""
    return tuple(dict.fromkeys((*DESIGNED_GRID, best)))

CACHE_VERSION = "3"


@dataclass(frozen=True)
class HeadroomConfig:
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    n_heldout: int = 300
    n_oracle: int = 60
    n_train: int = 15  # training episodes for the operating-point oracle's choice (every grid vector on each)
    cma_budget: int = 294  # training episodes CMA-ES may spend (7 generations of 7 candidates x 6 episodes)
    cma_batch: int = 6  # training episodes per candidate and generation (common random numbers)
    n_finalists: int = 3  # the best grid vectors on the training episodes that compete for the best fixed gains
    n_select: int = 40  # further training episodes on which the finalists are compared
    horizon: int = 2  # bounds each oracle candidate is played, holding its gains
    refine: int = 8  # candidates (the best after one bound) played over the whole horizon
    tail: int = 2  # bounds of the best fixed gains after the horizon, for the 3 best and the best fixed gains
    min_gain: float = 5.0  # points per 500 steps
    min_fall_cut: float = 0.2  # of the best fixed gains' falls
    seed: int = 0
    duration_s: float | None = None  # episodes this long instead of each scenario's own (quick runs)

    @classmethod
    def quick(cls) -> HeadroomConfig:
        """A tiny run for tests (numbers not meaningful)."""
        return cls(scenarios=("push", "payload"), n_heldout=4, n_oracle=2, n_train=2, cma_budget=12, cma_batch=2,
                   n_finalists=1, n_select=2, duration_s=3.0)


# --- running episodes, cached ---
@dataclass(frozen=True)
class Outcome:
    score: float
    fallen: bool
    speed_rms: float
    attitude_rms: float
    apex_rms: float
    choices: list | None = None  # the oracle's: one row per decision (oracle_choices.CHOICE_FIELDS)


def _digest(*modules: Any) -> str:
    """What a cached outcome depends on: the core's source (every episode) and, for the oracle, its own."""
    import hopper_core

    h = hashlib.sha256(CACHE_VERSION.encode())
    for path in sorted(Path(hopper_core.__file__).parent.rglob("*.py")):
        h.update(path.read_bytes())
    for module in modules:
        h.update(inspect.getsource(module).encode())
    return h.hexdigest()[:12]


@dataclass
class Runner:
    """Runs (scenario, split, episode, gains) jobs over worker processes, caching every outcome on disk."""

    workers: int = 0
    cache: Path | None = None
    _memo: dict[str, dict[str, Any]] = field(default_factory=dict)

    def _store(self, scenario: Scenario) -> tuple[Path | None, dict[str, Any]]:
        key = hashlib.sha256(json.dumps([scenario.to_dict(), _digest()], sort_keys=True).encode()).hexdigest()
        path = self.cache / f"{scenario.name}-{key[:12]}.json" if self.cache else None
        if key not in self._memo:
            self._memo[key] = json.loads(path.read_text()) if path and path.exists() else {}
        return path, self._memo[key]

    def fixed(self, scenario: Scenario, split: str, indices: Sequence[int], gains: Sequence[Gains]
              ) -> list[list[Outcome]]:
        """Outcomes[g][i] of fixed gains ``gains[g]`` on episode ``indices[i]``."""
        return self._run(scenario, [("fixed", split, i, g) for g in gains for i in indices], len(indices))

    def oracle(self, scenario: Scenario, indices: Sequence[int], tail: Gains, config: HeadroomConfig
               ) -> list[Outcome]:
        """The per-bound oracle on these held-out episodes, each with the context and choice of every decision."""
        import hopper_experiments.oracle as oracle_module
        import hopper_experiments.oracle_choices as choices_module

        digest = _digest(oracle_module, choices_module)  # tail: the best fixed gains, added to the grid
        jobs = [("oracle", "heldout", i, tail, config.horizon, config.refine, config.tail, digest) for i in indices]
        return self._run(scenario, jobs, len(indices))[0]

    def _run(self, scenario: Scenario, jobs: list[tuple], width: int) -> list[list[Outcome]]:
        outcomes = [Outcome(*values) for values in self._raw(scenario, jobs)]
        return [outcomes[k:k + width] for k in range(0, len(outcomes), width)]

    def _raw(self, scenario: Scenario, jobs: list[tuple]) -> list[Any]:
        path, store = self._store(scenario)
        keys = [json.dumps([j[0], j[1], j[2], list(j[3].as_array()), *j[4:]]) for j in jobs]
        todo = [(scenario, job) for job, key in zip(jobs, keys, strict=True) if key not in store]
        if todo:
            label = f"{scenario.name}: {todo[0][1][0]} episodes"
            for (_, job), outcome in zip(todo, parallel_map(_job, todo, self.workers, progress=label), strict=True):
                store[keys[jobs.index(job)]] = outcome
            _close_worker_sim()  # a batch run here (one job, or one worker) opened it: a later fork must not inherit it
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps(store))
        return [store[key] for key in keys]


_worker_sim: HopperSim | None = None


def _close_worker_sim() -> None:
    global _worker_sim
    if _worker_sim is not None:
        _worker_sim.close()
        _worker_sim = None


def _job(args: tuple[Scenario, tuple]) -> list:
    global _worker_sim
    scenario, (kind, split, index, gains, *oracle_args) = args
    if _worker_sim is None:
        _worker_sim = HopperSim()
    ic, config = scenario.episode(split, index)
    if kind == "fixed":
        result = run_episode(ic, FixedGainsPolicy(gains), config, sim=_worker_sim)
        return [result.score, result.fallen, result.speed_rms, result.attitude_rms, result.apex_height_rms]
    horizon, refine, tail, _version = oracle_args  # the version is part of the cache key only
    result, chosen = oracle_episode(_worker_sim, ic, config, oracle_grid(gains), horizon, refine, base=gains, tail=tail)
    return [result.score, result.fallen, result.speed_rms, result.attitude_rms, result.apex_height_rms,
            choice_rows(_worker_sim, ic, config, chosen)]


# --- the baselines ---
def cma_gains(runner: Runner, scenario: Scenario, config: HeadroomConfig) -> Gains:
    """CMA-ES over the gains (scaled to [0, 1]) on training episodes, from the hand-tuned gains."""
    import cma

    es = cma.CMAEvolutionStrategy(to_unit(HAND_TUNED.as_array()), 0.15,
                                  {"bounds": [0.0, 1.0], "seed": config.seed + 1, "verbose": -9})
    used, generation = 0, 0
    while used + es.popsize * config.cma_batch <= config.cma_budget:
        xs = es.ask()
        batch = [1000 + generation * config.cma_batch + j for j in range(config.cma_batch)]
        outcomes = runner.fixed(scenario, "train", batch, [from_unit(x) for x in xs])
        es.tell(xs, [-np.mean([o.score for o in row]) for row in outcomes])
        used += es.popsize * config.cma_batch
        generation += 1
    return from_unit(es.result.xfavorite)


def best_fixed(runner: Runner, scenario: Scenario, config: HeadroomConfig, candidates: Sequence[Gains],
               train_means: np.ndarray) -> tuple[Gains, dict[str, Any]]:
    """The best fixed gains: of the CMA-ES optimum, the hand-tuned gains and the best grid vectors on the
    training episodes (``train_means`` of ``candidates``), the one that scores best on ``n_select`` further
    training episodes. CMA-ES on a few episodes per candidate can end worse than where it started (falls are
    noisy): this keeps the baseline honest, the gains the oracle must beat the best a fixed tuner finds."""
    finalists = list(dict.fromkeys([candidates[-2], HAND_TUNED, *(candidates[i] for i in
                                                                  np.argsort(-train_means)[:config.n_finalists])]))
    validation = list(range(2000, 2000 + config.n_select))
    means = [float(np.mean([o.score for o in row])) for row in runner.fixed(scenario, "train", validation, finalists)]
    best = finalists[int(np.argmax(means))]
    source = "cma" if best == candidates[-2] else "hand_tuned" if best == HAND_TUNED else "grid"
    return best, {"best_fixed_source": source, "cma_gains": candidates[-2].as_dict(),
                  "best_fixed_selection": [{"gains": g.as_dict(), "train_score": m} for g, m in
                                           zip(finalists, means, strict=True)]}


def heldout_fingerprint(scenario: Scenario, n: int) -> str:
    """A digest of the held-out episodes as drawn (starts and configurations): results carry it, so a test can
    tell that they were measured on the held-out set the code draws today."""
    h = hashlib.sha256()
    for ic, config in scenario.episodes("heldout", n):
        h.update(repr((ic, config)).encode())
    return h.hexdigest()[:16]


def operating_point(scenario: Scenario, split: str, index: int) -> float:
    """The scenario's main drawn context of an episode (what an operating-point schedule would key on)."""
    _ic, config = scenario.episode(split, index)
    if scenario.wear:
        return float(config.robot.spring_stiffness)
    if config.payloads:
        return config.payloads[0].kg
    patches = [b.friction for b in config.terrain.blocks if b.friction is not None]
    if patches:
        return min(patches)
    if config.terrain.blocks:
        return max(b.top_end for b in config.terrain.blocks)
    if config.pushes:
        return sum(p.size for p in config.pushes)
    if config.command is not None:
        return float(np.mean([math.hypot(vx, vy) for _, vx, vy in config.command.points]))
    return 0.0


def buckets(values: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    return np.searchsorted(cuts, values)


# --- one scenario ---
def paired(a: np.ndarray, b: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    ci = bootstrap_ci(a - b, seed=seed)
    return ci.mean, ci.low, ci.high


def oracle_episodes(scenario: Scenario, config: HeadroomConfig) -> list[int]:
    """The held-out episodes the per-bound oracle plays: a seeded random subset of ``n_oracle``."""
    rng = np.random.default_rng([config.seed, scenario.seed])
    return sorted(int(i) for i in rng.choice(config.n_heldout, size=min(config.n_oracle, config.n_heldout),
                                             replace=False))


def measure(runner: Runner, scenario: Scenario, config: HeadroomConfig) -> dict[str, Any]:
    heldout = list(range(config.n_heldout))
    oracle_ids = oracle_episodes(scenario, config)
    # every vector of the grid, the CMA-ES optimum and the hand-tuned gains on the same training episodes: for
    # the choice of the best fixed gains and of the operating-point oracle's vectors
    train = list(range(config.n_train))
    grid = [*DESIGNED_GRID, cma_gains(runner, scenario, config), HAND_TUNED]
    train_scores = np.array([[o.score for o in row] for row in runner.fixed(scenario, "train", train, grid)])
    tuned, selection = best_fixed(runner, scenario, config, grid, train_scores.mean(axis=1))
    hand, fixed = runner.fixed(scenario, "heldout", heldout, [HAND_TUNED, tuned])
    # operating-point oracle: the best of those vectors per context tercile, chosen on the training episodes
    train_ctx = np.array([operating_point(scenario, "train", i) for i in train])
    cuts = np.unique(np.quantile(train_ctx, [1 / 3, 2 / 3]))
    train_bucket = buckets(train_ctx, cuts)
    choice = {}
    for b in range(len(cuts) + 1):
        mask = train_bucket == b
        choice[b] = int(np.argmax(train_scores[:, mask].mean(axis=1))) if mask.any() else grid.index(tuned)
    held_bucket = buckets(np.array([operating_point(scenario, "heldout", i) for i in heldout]), cuts)
    op_scores = {}
    for v in set(choice.values()):  # each held-out episode with the vector of its context's bucket
        if ids := [i for i, b in zip(heldout, held_bucket, strict=True) if choice[b] == v]:
            op_scores |= dict(zip(ids, runner.fixed(scenario, "heldout", ids, [grid[v]])[0], strict=True))
    operating = [op_scores[i] for i in heldout]
    oracle = runner.oracle(scenario, oracle_ids, tuned, config)
    fixed_on_oracle = [fixed[i] for i in oracle_ids]

    def parts(label: str, outcomes: Sequence[Outcome]) -> dict[str, float]:
        """The reward's parts, each averaged over the episodes (over the upright steps of each; m/s, rad, m)."""
        return {f"{part}_{label}": float(np.nanmean([getattr(o, part) for o in outcomes]))
                for part in ("speed_rms", "attitude_rms", "apex_rms")}

    def stats(outcomes: Sequence[Outcome]) -> tuple[float, int, float]:
        scores = np.array([o.score for o in outcomes])
        falls = np.array([o.fallen for o in outcomes])
        return float(scores.mean()), int(falls.sum()), float(scores[~falls].mean()) if (~falls).any() else math.nan

    o_scores, f_scores = np.array([o.score for o in oracle]), np.array([o.score for o in fixed_on_oracle])
    diff, low, high = paired(o_scores, f_scores)
    o_falls, f_falls = np.array([o.fallen for o in oracle], float), np.array([o.fallen for o in fixed_on_oracle], float)
    fall_diff, fall_low, fall_high = paired(f_falls, o_falls)  # falls the oracle avoids, per episode
    qualifies = bool((diff >= config.min_gain and low > 0) or (
        f_falls.sum() > 0 and fall_diff >= config.min_fall_cut * f_falls.mean() and fall_low > 0))
    out: dict[str, Any] = {"n_heldout": config.n_heldout, "n_oracle": len(oracle_ids), **selection,
                           "heldout_fingerprint": heldout_fingerprint(scenario, config.n_heldout),
                           "scenario": scenario.to_dict(),
                           "best_fixed_gains": tuned.as_dict()}
    for label, outcomes in (("hand_tuned", hand), ("best_fixed", fixed), ("oracle_operating_point", operating)):
        atr, falls, nonfall = stats(outcomes)
        out |= {f"atr_{label}": atr, f"falls_{label}": falls, f"nonfall_score_{label}": nonfall,
                **parts(label, outcomes)}
    atr, falls, nonfall = stats(oracle)
    out |= {"atr_oracle_per_bound": atr, "falls_oracle_per_bound": falls, "nonfall_score_oracle_per_bound": nonfall,
            **parts("oracle_per_bound", oracle), **parts("best_fixed_on_oracle_subset", fixed_on_oracle),
            "nonfall_score_best_fixed_on_oracle_subset": stats(fixed_on_oracle)[2],
            "atr_best_fixed_on_oracle_subset": float(f_scores.mean()),
            "falls_best_fixed_on_oracle_subset": int(f_falls.sum()),
            "diff_oracle_per_bound_vs_best_fixed": diff, "diff_oracle_per_bound_vs_best_fixed_ci_low": low,
            "diff_oracle_per_bound_vs_best_fixed_ci_high": high, "falls_avoided_per_episode": fall_diff,
            "falls_avoided_ci_low": fall_low, "falls_avoided_ci_high": fall_high, "qualifies": qualifies,
            "operating_point_cuts": cuts.tolist(),
            "oracle_choices": explain(scenario.name, [o.choices for o in oracle]),
            "operating_point_choice": {str(b): grid[v].as_dict() for b, v in choice.items()}}
    return out


def run(config: HeadroomConfig, out_dir: Path, cache: Path | None, workers: int = 0) -> dict[str, Any]:
    start = time.perf_counter()
    runner = Runner(workers, cache)
    results = {}
    for name in config.scenarios:
        scenario = SCENARIOS[name]
        if config.duration_s is not None:
            scenario = replace(scenario, duration_s=config.duration_s)
        results[name] = measure(runner, scenario, config)
        r = results[name]
        print(f"{name}: hand-tuned {r['atr_hand_tuned']:.1f} ({r['falls_hand_tuned']} falls), best fixed "
              f"{r['atr_best_fixed']:.1f} ({r['falls_best_fixed']}), per-bound oracle minus best fixed "
              f"{r['diff_oracle_per_bound_vs_best_fixed']:.1f} [{r['diff_oracle_per_bound_vs_best_fixed_ci_low']:.1f}, "
              f"{r['diff_oracle_per_bound_vs_best_fixed_ci_high']:.1f}] -> "
              f"{'qualifies' if r['qualifies'] else 'does not qualify'}", file=sys.stderr, flush=True)
    summary = {"wall_s": round(time.perf_counter() - start, 1), "config": replace(config).__dict__ | {
        "scenarios": list(config.scenarios)}, "scenarios": results}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "headroom.json").write_text(json.dumps(_json_ready(summary), indent=1, allow_nan=False) + "\n")
    (out_dir / "headroom.md").write_text(table(summary) + "\n")
    _plot(summary, out_dir)
    return summary


def headroom_figure(summary: dict[str, Any]):  # -> matplotlib Figure (imported only when drawing)
    """Left: the per-bound oracle minus the best fixed gains per scenario, paired 95% CI, the gate's 5 points.
    Right: falls per 100 episodes, each method on its own episodes (the oracle on its subset)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["scenarios"])
    rows = [summary["scenarios"][n] for n in names]
    y = np.arange(len(names))[::-1]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 0.6 * len(names) + 1.8), sharey=True)
    diff = np.array([r["diff_oracle_per_bound_vs_best_fixed"] for r in rows])
    low = np.array([r["diff_oracle_per_bound_vs_best_fixed_ci_low"] for r in rows])
    high = np.array([r["diff_oracle_per_bound_vs_best_fixed_ci_high"] for r in rows])
    colours = ["tab:green" if r["qualifies"] else "tab:gray" for r in rows]
    ax.barh(y, diff, color=colours, height=0.6)
    ax.errorbar(diff, y, xerr=[diff - low, high - diff], fmt="none", ecolor="k", capsize=3, lw=1)
    ax.axvline(0, color="k", lw=0.8)
    ax.axvline(summary["config"]["min_gain"], color="k", ls="--", lw=0.8)
    ax.set_yticks(y, names)
    ax.set_xlabel("per-bound oracle minus best fixed gains\n(points per 500 steps, paired 95% CI; green: qualifies)")
    for k, (label, key, colour) in enumerate((("hand-tuned", "hand_tuned", "tab:blue"),
                                              ("best fixed", "best_fixed", "tab:orange"),
                                              ("per-bound oracle", "oracle_per_bound", "tab:green"))):
        share = [100 * r[f"falls_{key}"] / (r["n_oracle"] if key == "oracle_per_bound" else r["n_heldout"])
                 for r in rows]
        ax2.barh(y + 0.25 - 0.25 * k, share, height=0.25, color=colour, label=label)
    ax2.set_xlabel("falls per 100 episodes")
    ax2.legend(fontsize=8, loc="lower right")
    fig.suptitle("Headroom for a gain schedule, before any learning (held-out episodes)", fontsize=10)
    fig.tight_layout()
    return fig


def _plot(summary: dict[str, Any], out_dir: Path) -> None:
    import matplotlib.pyplot as plt

    fig = headroom_figure(summary)
    fig.savefig(out_dir / "headroom.png", dpi=110)
    plt.close(fig)


def _json_ready(value: Any) -> Any:
    """Plain JSON: a missing number (NaN, e.g. the non-fall score when every episode fell) becomes null."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def table(summary: dict[str, Any]) -> str:
    rows = ["| scenario | hand-tuned (falls) | best fixed (falls) | operating-point oracle (falls) | per-bound oracle, "
            "its subset (falls) | best fixed, same subset (falls) | oracle minus best fixed, paired | qualifies |",
            "|---|---:|---:|---:|---:|---:|---:|---|"]
    for name, r in summary["scenarios"].items():
        rows.append(
            f"| {name} | {r['atr_hand_tuned']:.1f} ({r['falls_hand_tuned']}) | {r['atr_best_fixed']:.1f} "
            f"({r['falls_best_fixed']}) | {r['atr_oracle_operating_point']:.1f} ({r['falls_oracle_operating_point']}) "
            f"| {r['atr_oracle_per_bound']:.1f} ({r['falls_oracle_per_bound']}) | "
            f"{r['atr_best_fixed_on_oracle_subset']:.1f} ({r['falls_best_fixed_on_oracle_subset']}) | "
            f"{r['diff_oracle_per_bound_vs_best_fixed']:.1f} [{r['diff_oracle_per_bound_vs_best_fixed_ci_low']:.1f}, "
            f"{r['diff_oracle_per_bound_vs_best_fixed_ci_high']:.1f}] | {'yes' if r['qualifies'] else 'no'} |")
    rows += ["", "The reward's parts on the oracle's subset, best fixed gains -> per-bound oracle (means over "
             "episodes; the score of the episodes that did not fall; speed, attitude and apex-height RMS errors):", "",
             "| scenario | non-fall score | speed RMS, m/s | attitude RMS, deg | apex height RMS, cm |",
             "|---|---:|---:|---:|---:|"]
    for name, r in summary["scenarios"].items():
        def pair(key: str, scale: float = 1.0, r: dict = r) -> str:
            a, b = r.get(f"{key}_best_fixed_on_oracle_subset"), r.get(f"{key}_oracle_per_bound")
            return "-" if a is None or b is None else f"{a * scale:.2f} -> {b * scale:.2f}"
        rows.append(f"| {name} | {pair('nonfall_score')} | {pair('speed_rms')} | "
                    f"{pair('attitude_rms', math.degrees(1))} | {pair('apex_rms', 100.0)} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopper headroom", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/scenarios"))
    parser.add_argument("--cache", type=Path, default=Path("results/cache/headroom"))
    parser.add_argument("--scenarios", help=f"comma-separated, from {', '.join(SCENARIOS)} (default: all)")
    parser.add_argument("--quick", action="store_true", help="a tiny run to check the pipeline")
    parser.add_argument("--workers", type=int, default=0)
    add_backend_options(parser)
    parser.add_argument("--n-oracle", type=int)
    args = parser.parse_args(argv)
    config = HeadroomConfig.quick() if args.quick else HeadroomConfig()
    if args.scenarios:
        unknown = set(args.scenarios.split(",")) - set(SCENARIOS)
        if unknown:
            print(f"hopper headroom: unknown scenario(s) {', '.join(sorted(unknown))}; the scenarios are "
                  f"{', '.join(SCENARIOS)}", file=sys.stderr)
            return 2
        config = replace(config, scenarios=tuple(args.scenarios.split(",")))
    if args.n_oracle is not None:
        config = replace(config, n_oracle=args.n_oracle)
    with on_backend(parser, args):
        summary = run(config, args.out, args.cache, args.workers)
    print(table(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
