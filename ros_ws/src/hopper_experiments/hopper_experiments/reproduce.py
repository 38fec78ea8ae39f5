"""Reproduce the report's batch experiments, with baselines and confidence intervals (``make reproduce``).

Per training seed:

1. Data: ``n_episodes`` episodes from random training starts (seeded by ``(TRAIN_SEED, seed)``), each
   bound's gains drawn around the hand-tuned gains (the report's "random controllers"). Cached on disk
   under a key of every setting that shapes the data and the source of the simulation code.
2. Experiment 1 (the report): kernels as in the report (N = 200, sigma^2 = 25, its normalising constant),
   its kernel-weighted rule, alpha(i) = 0.8 exp(-i) for passes i = 0..4, gamma = 0.9; the greedy policy's
   test ATR after every pass. Experiment 2: alpha = 0.01 for 50 passes, evaluated after every pass as
   well (schedules that choose like an earlier one reuse its episodes exactly, so this is cheap while the
   greedy choices do not change; ``exp2_eval_every`` thins it out if they do).
3. An extension: fitted Q iteration to the fixed point of the report's rule with partition-normalised
   kernels (a stable averager, see :mod:`hopper_core.learning.batch`), sigma^2 = ``fqi_sigma2``.
4. Baselines: random gains per bound (the data-collecting policy); the best fixed gains CMA-ES finds on
   training starts with the same episode budget as the data (``n_episodes``).

The hand-tuned gains are evaluated once (they do not depend on a seed). Every policy meets the same 30
test starts. The table reports mean ATR and fall rate with two-level bootstrap CIs (:mod:`hopper_experiments.stats`)
and paired per-case comparisons against the hand-tuned and the best fixed gains.
"""

from __future__ import annotations

import csv
import hashlib
import inspect
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy, RandomGainsPolicy
from hopper_core.learning.batch import (
    TRANSITION_FIELDS,
    Transitions,
    batch_pass,
    fitted_q_iteration,
    transitions_from_episodes,
)
from hopper_core.learning.qfunction import GreedyQPolicy, RBFQFunction
from hopper_core.learning.tuning import best_fixed_gains
from hopper_core.robot.initial_conditions import SET_SPEED_SD, TRAIN_SEED, sample_initial_conditions, test_set
from hopper_core.task.evaluation import Evaluation, evaluate_deterministic, evaluate_many, run_episodes
from hopper_experiments.experiment_cli import at_least_one, experiment_config, experiment_parser, run_and_show
from hopper_experiments.stats import bootstrap_ci, paired_comparison

METHODS = ("hand_tuned", "best_fixed", "random", "learned_exp1", "learned_exp2", "learned_fqi")
LABELS = {
    "hand_tuned": "hand-tuned gains (0.08, 30, 0.1)",
    "best_fixed": "best fixed gains (CMA-ES, same budget)",
    "random": "random gains per bound (the data policy)",
    "learned_exp1": "learned, exp. 1 (report: alpha 0.8 exp(-i), 5 passes)",
    "learned_exp2": "learned, exp. 2 (report: alpha 0.01, 50 passes)",
    "learned_fqi": "learned, fitted Q iteration (extension)",
}


@dataclass(frozen=True)
class ReproduceConfig:
    """Every setting of a run; the defaults are the report's where it gives one."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    n_episodes: int = 1000  # training episodes per seed (the report: 1000)
    data_noise: tuple[float, float, float] = (0.04, 10.0, 0.1)  # sd of the per-bound gain noise
    n_test: int = 30  # test starts (the report: 30)
    n_kernels: int = 200
    sigma2: float = 25.0
    gamma: float = 0.9
    exp1_passes: int = 5
    exp1_alpha0: float = 0.8
    exp2_passes: int = 50
    exp2_alpha: float = 0.01
    exp2_eval_every: int = 1
    fqi_iterations: int = 60
    fqi_sigma2: float = 1.0
    cma_conditions_per_candidate: int = 10
    cma_sigma0: float = 0.1

    @classmethod
    def quick(cls) -> ReproduceConfig:
        """A small run for tests and a first look (minutes to seconds, numbers not meaningful)."""
        return cls(seeds=(0, 1), n_episodes=24, n_test=6, n_kernels=12, exp1_passes=2, exp2_passes=4,
                   exp2_eval_every=2, fqi_iterations=10, cma_conditions_per_candidate=2)

    def data_key(self, seed: int) -> str:
        return _digest({"seed": seed, "n_episodes": self.n_episodes, "noise": self.data_noise,
                        "code": source_digest(SIMULATION_MODULES)})

    def seed_key(self, seed: int) -> str:
        return _digest({"config": asdict(self), "seed": seed, "data": self.data_key(seed),
                        "code": source_digest(SIMULATION_MODULES + LEARNING_MODULES)})


SIMULATION_MODULES = tuple(f"hopper_core.robot.{m}" for m in ("params", "model", "sim", "phase", "initial_conditions",
                                                              "pushes", "types", "bullet")) \
    + tuple(f"hopper_core.control.{m}" for m in ("controller", "gains", "policy")) \
    + tuple(f"hopper_core.task.{m}" for m in ("episode", "reward", "evaluation"))
LEARNING_MODULES = ("hopper_core.learning.qfunction", "hopper_core.learning.batch", "hopper_core.learning.tuning",
                    "hopper_experiments.reproduce")
"""The code a cached result depends on: a change of any of these files makes the cache miss."""


def source_digest(modules: tuple[str, ...]) -> str:
    import importlib

    h = hashlib.sha256()
    for name in modules:
        h.update(inspect.getsource(importlib.import_module(name)).encode())
    return h.hexdigest()


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# --- data ---
def training_starts(seed: int, n: int) -> list:
    """The training starts of one seed (disjoint from the test set, which has its own generator seed)."""
    return sample_initial_conditions(n, [TRAIN_SEED, seed], speed_sd=SET_SPEED_SD)


def data_policy(config: ReproduceConfig, seed: int) -> RandomGainsPolicy:
    return RandomGainsPolicy(seed=seed, center=HAND_TUNED, scale=np.array(config.data_noise))


def collect_dataset(config: ReproduceConfig, seed: int, cache: Path | None, workers: int = 0) -> Transitions:
    """The training transitions of one seed, from the cache when the same data was made before."""
    path = cache / f"data-{config.data_key(seed)}.npz" if cache else None
    if path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            return Transitions(**{k: z[k] for k in TRANSITION_FIELDS})
    results = run_episodes(data_policy(config, seed), training_starts(seed, config.n_episodes), workers=workers,
                           progress=f"seed {seed}: data")
    data = transitions_from_episodes(results)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **data.as_arrays())
        tmp.replace(path)
    return data


# --- one seed ---
def experiment1(config: ReproduceConfig, data: Transitions, seed: int) -> list[RBFQFunction]:
    """The report's experiment 1: its Q-function and rule, alpha(i) = 0.8 exp(-i) for passes i = 0 .. 4;
    the Q-function after each pass."""
    q = RBFQFunction.fit(data.states, data.actions, config.n_kernels, config.sigma2, seed=seed, kernel_norm="report")
    snapshots = []
    for i in range(config.exp1_passes):
        batch_pass(q, data, alpha=config.exp1_alpha0 * math.exp(-i), gamma=config.gamma)
        snapshots.append(replace(q, weights=q.weights.copy()))
    return snapshots


def _record(ev: Evaluation) -> dict:
    return {"atr": ev.atr, "fall_rate": ev.fall_rate, "totals": ev.totals.tolist(), "fallen": ev.fallen.tolist()}


def run_seed(config: ReproduceConfig, seed: int, cache: Path | None, workers: int = 0) -> dict:
    """All learned schedules and baselines of one training seed, evaluated on the test set."""
    path = cache / f"seed-{config.seed_key(seed)}.json" if cache else None
    if path is not None and path.is_file():
        return json.loads(path.read_text())
    tests = test_set()[: config.n_test]
    timings, out = {}, {"seed": seed}
    t0 = time.perf_counter()
    data = collect_dataset(config, seed, cache, workers)
    timings["data_s"] = time.perf_counter() - t0
    out["transitions"] = len(data)

    t0 = time.perf_counter()
    snapshots = experiment1(config, data, seed)
    # experiment 2: alpha = 0.01, evaluated every exp2_eval_every passes (same centres, Q_i from 0)
    q2 = replace(snapshots[0], weights=np.zeros_like(snapshots[0].weights))
    exp2_iters, exp2_snaps = [], []
    for i in range(1, config.exp2_passes + 1):
        batch_pass(q2, data, alpha=config.exp2_alpha, gamma=config.gamma)
        if i % config.exp2_eval_every == 0 or i == config.exp2_passes:
            exp2_iters.append(i)
            exp2_snaps.append(replace(q2, weights=q2.weights.copy()))
    # extension: fitted Q iteration, partition kernels
    qf = RBFQFunction.fit(data.states, data.actions, config.n_kernels, config.fqi_sigma2, seed=seed,
                          kernel_norm="partition")
    fqi_changes = fitted_q_iteration(qf, data, config.fqi_iterations, gamma=config.gamma)
    timings["learning_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    tuned = best_fixed_gains(training_starts(seed, config.n_episodes), budget_episodes=config.n_episodes,
                             conditions_per_candidate=config.cma_conditions_per_candidate,
                             sigma0=config.cma_sigma0, seed=seed, workers=workers, progress=f"seed {seed}: CMA-ES")
    timings["cma_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    policies: list[GainsPolicy] = [GreedyQPolicy(s) for s in snapshots + exp2_snaps]
    policies += [GreedyQPolicy(qf)]
    # deterministic schedules that choose alike share episodes (exact: see evaluate_deterministic)
    evals, out["test_episodes_run"] = evaluate_deterministic([*policies, FixedGainsPolicy(tuned.gains)], tests,
                                                             workers=workers, progress=f"seed {seed}: test set")
    evals[-1:-1] = evaluate_many([data_policy(config, seed + 1000)], tests, workers=workers)  # a fresh stream
    timings["evaluation_s"] = time.perf_counter() - t0
    n1, n2 = len(snapshots), len(exp2_snaps)
    out["exp1_curve"] = [_record(e) for e in evals[:n1]]
    out["exp2_curve"] = [_record(e) for e in evals[n1:n1 + n2]]
    out["exp2_iterations"] = exp2_iters
    out["methods"] = {"learned_exp1": out["exp1_curve"][-1], "learned_exp2": out["exp2_curve"][-1],
                      "learned_fqi": _record(evals[n1 + n2]), "random": _record(evals[n1 + n2 + 1]),
                      "best_fixed": _record(evals[n1 + n2 + 2])}
    out["best_fixed_gains"] = tuned.gains.as_array().tolist()
    out["cma"] = {"episodes": tuned.episodes, "generations": tuned.generations, "history": tuned.history}
    out["fqi_last_change"] = fqi_changes[-1]
    out["greedy_gains_exp1"] = _greedy_summary(snapshots[-1], data)
    out["greedy_gains_fqi"] = _greedy_summary(qf, data)
    out["timings"] = timings
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out))
    return out


def _greedy_summary(q: RBFQFunction, data: Transitions) -> dict:
    """What the schedule does on the training states: mean and sd of the gains it picks, distinct choices."""
    idx = np.argmax(q.candidate_values(data.states), axis=1)
    chosen = q.candidates[idx]
    return {"mean": chosen.mean(axis=0).tolist(), "sd": chosen.std(axis=0).tolist(),
            "distinct": len(np.unique(idx))}


# --- the whole run ---
def run(config: ReproduceConfig, out_dir: Path, cache: Path | None, workers: int = 0) -> dict:
    start = time.perf_counter()
    tests = test_set()[: config.n_test]
    hand = evaluate_many([FixedGainsPolicy(HAND_TUNED)], tests, workers=workers, progress="hand-tuned")[0]
    seeds = []
    for seed in config.seeds:
        t0 = time.perf_counter()
        seeds.append(run_seed(config, seed, cache, workers))
        print(f"seed {seed}: done in {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - start
    summary = write_outputs(config, out_dir, hand, seeds, wall)
    return summary


def _per_case(seeds: list[dict], method: str, key: str = "totals") -> np.ndarray:
    return np.array([s["methods"][method][key] for s in seeds], dtype=float)


def write_outputs(config: ReproduceConfig, out_dir: Path, hand: Evaluation, seeds: list[dict], wall: float) -> dict:
    """summary.json, results.md, results.csv, per_case.csv and the two figures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    totals = {"hand_tuned": hand.totals[None, :]} | {m: _per_case(seeds, m) for m in METHODS[1:]}
    falls = {"hand_tuned": hand.fallen[None, :].astype(float)} | {m: _per_case(seeds, m, "fallen")
                                                                 for m in METHODS[1:]}
    summary: dict[str, float | int | str] = {"n_seeds": len(seeds), "n_test_cases": config.n_test,
                                             "n_train_episodes": config.n_episodes, "wall_s": round(wall, 1)}
    rows = []
    for m in METHODS:
        atr, fall = bootstrap_ci(totals[m]), bootstrap_ci(falls[m])
        vs_hand = paired_comparison(totals[m], totals["hand_tuned"])
        vs_best = paired_comparison(totals[m], totals["best_fixed"])
        summary |= {f"atr_{m}": atr.mean, f"atr_{m}_ci_low": atr.low, f"atr_{m}_ci_high": atr.high,
                    f"fall_rate_{m}": fall.mean, f"fall_rate_{m}_ci_low": fall.low,
                    f"fall_rate_{m}_ci_high": fall.high}
        if m != "hand_tuned":
            summary |= {f"diff_{m}_vs_hand_tuned": vs_hand.difference.mean,
                        f"diff_{m}_vs_hand_tuned_ci_low": vs_hand.difference.low,
                        f"diff_{m}_vs_hand_tuned_ci_high": vs_hand.difference.high}
        if m not in ("hand_tuned", "best_fixed"):
            summary |= {f"diff_{m}_vs_best_fixed": vs_best.difference.mean,
                        f"diff_{m}_vs_best_fixed_ci_low": vs_best.difference.low,
                        f"diff_{m}_vs_best_fixed_ci_high": vs_best.difference.high}
        rows.append((m, atr, fall, vs_hand, vs_best))
    summary["best_fixed_gains_per_seed"] = [Gains.from_array(s["best_fixed_gains"]).as_dict() for s in seeds]
    summary = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in summary.items()}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    _write_tables(out_dir, rows, totals, config, seeds, wall)
    _write_figures(out_dir, seeds, hand, totals)
    return summary


def _write_tables(out_dir: Path, rows: list, totals: dict, config: ReproduceConfig, seeds: list[dict],
                  wall: float) -> None:
    lines = [f"Test ATR over {config.n_test} test starts (max {500}), {len(seeds)} training seeds x "
             f"{config.n_episodes} training episodes; 95% bootstrap CIs over seeds and test cases. "
             f"Paired differences: total reward per test case, method minus reference; W/L = cases won/lost; "
             f"p = Wilcoxon signed-rank. Wall time {wall / 60:.1f} min.", "",
             "| method | ATR | fall rate | vs hand-tuned: diff, W/L, p | vs best fixed: diff, W/L, p |",
             "|---|---:|---:|---:|---:|"]
    with open(out_dir / "results.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "atr", "atr_ci_low", "atr_ci_high", "fall_rate", "fall_ci_low", "fall_ci_high",
                         "diff_vs_hand", "diff_vs_hand_low", "diff_vs_hand_high", "wins_vs_hand", "losses_vs_hand",
                         "p_vs_hand", "diff_vs_best", "diff_vs_best_low", "diff_vs_best_high", "wins_vs_best",
                         "losses_vs_best", "p_vs_best"])
        for m, atr, fall, vh, vb in rows:
            def cmp(c) -> str:
                return f"{c.difference} , {c.wins}/{c.losses}, {c.p_value:.2g}"
            hand_cell = "-" if m == "hand_tuned" else cmp(vh)
            best_cell = "-" if m in ("hand_tuned", "best_fixed") else cmp(vb)
            lines.append(f"| {LABELS[m]} | {atr} | {100 * fall.mean:.1f}% [{100 * fall.low:.1f}, "
                         f"{100 * fall.high:.1f}] | {hand_cell} | {best_cell} |")
            writer.writerow([m, atr.mean, atr.low, atr.high, fall.mean, fall.low, fall.high,
                             vh.difference.mean, vh.difference.low, vh.difference.high, vh.wins, vh.losses,
                             vh.p_value, vb.difference.mean, vb.difference.low, vb.difference.high, vb.wins,
                             vb.losses, vb.p_value])
    gains = "; ".join(f"seed {s['seed']}: ({', '.join(f'{g:.3g}' for g in s['best_fixed_gains'])})" for s in seeds)
    lines += ["", f"Best fixed gains found by CMA-ES: {gains}."]
    for key, name in (("greedy_gains_exp1", "exp. 1"), ("greedy_gains_fqi", "fitted Q iteration")):
        picks = "; ".join(f"seed {s['seed']}: mean ({', '.join(f'{g:.3g}' for g in s[key]['mean'])}), "
                          f"{s[key]['distinct']} distinct" for s in seeds)
        lines.append(f"Gains the {name} schedule picks on the training states: {picks}.")
    (out_dir / "results.md").write_text("\n".join(lines) + "\n")
    with open(out_dir / "per_case.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "seed", *[f"case_{i}" for i in range(config.n_test)]])
        for m in METHODS:
            for row, seed in zip(totals[m], ["-"] if m == "hand_tuned" else [s["seed"] for s in seeds], strict=True):
                writer.writerow([m, seed, *(f"{v:.4f}" for v in row)])


def _write_figures(out_dir: Path, seeds: list[dict], hand: Evaluation, totals: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = float(totals["best_fixed"].mean())
    for name, key, xs, title in (
        ("fig2_exp1.png", "exp1_curve", list(range(1, len(seeds[0]["exp1_curve"]) + 1)),
         "Experiment 1: alpha(i) = 0.8 exp(-i)"),
        ("fig3_exp2.png", "exp2_curve", seeds[0]["exp2_iterations"], "Experiment 2: alpha = 0.01"),
    ):
        fig, ax = plt.subplots(figsize=(6, 4))
        curves = np.array([[p["atr"] for p in s[key]] for s in seeds])
        for _s, c in zip(seeds, curves, strict=True):
            ax.plot(xs, c, color="tab:blue", alpha=0.3, lw=1, marker=".", label=None)
        ax.plot(xs, curves.mean(axis=0), color="tab:blue", lw=2, marker="o", label=f"learned, mean of {len(seeds)}")
        ax.axhline(hand.atr, color="tab:red", ls="--", label=f"hand-tuned ({hand.atr:.1f})")
        ax.axhline(best, color="tab:green", ls=":", label=f"best fixed, CMA-ES ({best:.1f})")
        ax.set_xlabel("pass over the batch")
        ax.set_ylabel("test-set ATR")
        ax.set_title(title)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = experiment_parser("hopper reproduce", "Reproduce the report's batch Q-learning experiments with "
                               "baselines and confidence intervals.", Path("results/reproduce"),
                               out_help="run folder for the outputs",
                               cache_help="cache of simulated data and per-seed results (content-keyed)",
                               seeds_help="number of training seeds (default 5)",
                               workers_help="worker processes (0 = one per core)")
    parser.add_argument("--no-cache", action="store_true", help="simulate everything again")
    parser.add_argument("--episodes", type=int, default=None, help="training episodes per seed (default 1000)")
    args = parser.parse_args(argv)
    config = experiment_config(parser, args, ReproduceConfig)
    if at_least_one(parser, "--episodes", args.episodes) is not None:
        config = replace(config, n_episodes=args.episodes)
    summary = run_and_show(parser, run, config, args, None if args.no_cache else args.cache)
    print(f"wrote {args.out}/summary.json, results.md, results.csv, per_case.csv, fig2_exp1.png, fig3_exp2.png "
          f"({summary['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
