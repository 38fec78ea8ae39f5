"""Adaptation under wear (``make wear``): does online learning keep up when the robot changes?

The report's case for learning online: actuators and sensors wear, so the best gains change. Here, per seed,
one sequence of training starts is run by each method on the same simulated robot; after
``episodes_before`` episodes a wear profile is applied (:class:`WearProfile`, any of the :data:`WEAR_ITEMS`;
default :data:`DEFAULT_WEAR`: leg spring stiffness -30%, hip torque limit -40%, a 3 deg roll bias of the IMU)
and the run goes on for ``episodes_after`` episodes. Methods:

* ``hand_tuned``: the hand-tuned gains throughout;
* ``batch_frozen``: the greedy schedule of the report's experiment 1 (batch-trained on that seed's
  ``make reproduce`` data, before any wear), never updated;
* ``sarsa`` and ``q_learning``: :class:`~hopper_core.learning.online.OnlineLearner` with its defaults, from scratch
  (its warm-up runs in the first episodes), learning through the wear.

Measured for each: the mean return of the last block before the wear and of every block after it, fall
rates, and the recovery time: episodes after the wear until the trailing block mean is back within
``recovery_tolerance`` of the method's own pre-wear block mean (none if it never is). Means over seeds and
episodes with 95% bootstrap intervals (seeds and episodes resampled, see :mod:`hopper_experiments.stats`).

The runs are in-process: the graph gives the same returns episode for episode (bench_online_graph.py checks
it), and 5 seeds x 4 methods x 250 episodes through the graph would take hours on two cores.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.online import LearnerConfig, OnlineLearner
from hopper_core.learning.qfunction import GreedyQPolicy, RBFQFunction
from hopper_core.robot.initial_conditions import SET_SPEED_SD, sample_initial_conditions
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.wear import DEFAULT_WEAR, WEAR_ITEMS, WearProfile
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.parallel import parallel_map
from hopper_experiments.experiment_cli import experiment_config, experiment_parser, run_and_show
from hopper_experiments.reproduce import ReproduceConfig, collect_dataset, experiment1
from hopper_experiments.stats import bootstrap_ci

WEAR_SEED = 20_240_503  # the generator of the wear runs' starts (not the training or test sets')
METHODS = ("hand_tuned", "batch_frozen", "sarsa", "q_learning")
LABELS = {"hand_tuned": "hand-tuned gains", "batch_frozen": "batch-learned schedule (exp. 1), frozen",
          "sarsa": "online SARSA", "q_learning": "online Q-learning"}


@dataclass(frozen=True)
class WearConfig:
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    episodes_before: int = 100
    episodes_after: int = 150
    block: int = 25  # episodes per reported block
    recovery_tolerance: float = 0.02  # recovered: trailing block mean >= (1 - tol) * pre-wear block mean
    profile: WearProfile = DEFAULT_WEAR
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    batch: ReproduceConfig = field(default_factory=ReproduceConfig)  # the frozen schedule's data and fit
    methods: tuple[str, ...] = METHODS

    @classmethod
    def quick(cls) -> WearConfig:
        """A tiny run for tests (numbers not meaningful)."""
        return cls(seeds=(0, 1), episodes_before=6, episodes_after=6, block=3,
                   learner=LearnerConfig(n_kernels=10, warmup_bounds=20), batch=ReproduceConfig.quick())

    @property
    def episodes(self) -> int:
        return self.episodes_before + self.episodes_after


def wear_starts(seed: int, n: int) -> list:
    return sample_initial_conditions(n, [WEAR_SEED, seed], speed_sd=SET_SPEED_SD)


def run_method(config: WearConfig, seed: int, method: str, frozen: RBFQFunction | None) -> dict:
    """One method through the episode sequence of one seed, the wear applied at ``episodes_before``."""
    if method == "hand_tuned":
        policy: GainsPolicy = FixedGainsPolicy()
    elif method == "batch_frozen":
        if frozen is None:
            raise ValueError("batch_frozen needs the batch-trained Q-function")
        policy = GreedyQPolicy(frozen)
    elif method in ("sarsa", "q_learning"):
        policy = OnlineLearner(replace(config.learner, algorithm=method, seed=seed))
    else:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    healthy = EpisodeConfig()
    worn = replace(healthy, robot=config.profile.apply(DEFAULT_PARAMS))
    returns, falls = [], []
    with HopperSim(healthy.robot) as sim:
        for episode, ic in enumerate(wear_starts(seed, config.episodes)):
            result = run_episode(ic, policy, worn if episode >= config.episodes_before else healthy, sim=sim,
                                 episode=episode)
            returns.append(result.total_reward)
            falls.append(result.fallen)
    return {"seed": seed, "method": method, "returns": returns, "falls": falls}


def _job(args: tuple[WearConfig, int, str, RBFQFunction | None]) -> dict:
    return run_method(*args)


def frozen_schedules(config: WearConfig, cache: Path | None, workers: int) -> dict[int, RBFQFunction]:
    """The report's experiment-1 Q-function of every seed (its data come from the reproduce cache if there)."""
    out = {}
    for seed in config.seeds:
        data = collect_dataset(config.batch, seed, cache, workers)
        out[seed] = experiment1(config.batch, data, seed)[-1]
    return out


def recovery_episodes(returns: np.ndarray, config: WearConfig) -> float:
    """Episodes after the wear until the trailing block mean is back near the pre-wear block mean (nan: never)."""
    b, w = config.block, config.episodes_before
    before = returns[w - b:w].mean()
    for k in range(b, config.episodes_after + 1):
        if returns[w + k - b:w + k].mean() >= (1 - config.recovery_tolerance) * before:
            return float(k)
    return math.nan


def _returns(runs: list[dict], method: str) -> np.ndarray:
    """(seeds, episodes) returns of one method, in seed order."""
    return np.array([run["returns"] for run in sorted(runs, key=lambda x: x["seed"]) if run["method"] == method])


def summarise(config: WearConfig, runs: list[dict]) -> tuple[dict, list[list[str]]]:
    b, w = config.block, config.episodes_before
    summary: dict[str, float | int] = {"n_seeds": len(config.seeds), "episodes_before": w,
                                       "episodes_after": config.episodes_after, "block": b}
    rows = []
    n_blocks = config.episodes_after // b
    reference = _returns(runs, "hand_tuned") if "hand_tuned" in config.methods else None
    for m in config.methods:
        r = _returns(runs, m)
        f = np.array([run["falls"] for run in sorted(runs, key=lambda x: x["seed"]) if run["method"] == m], dtype=float)
        before, after = bootstrap_ci(r[:, w - b:w]), bootstrap_ci(r[:, w:])
        last = bootstrap_ci(r[:, -b:])
        fb, fa = bootstrap_ci(f[:, w - b:w]), bootstrap_ci(f[:, w:])
        rec = [recovery_episodes(x, config) for x in r]
        recovered = [x for x in rec if not math.isnan(x)]
        summary |= {f"{m}_return_before": before.mean, f"{m}_return_before_ci_low": before.low,
                    f"{m}_return_before_ci_high": before.high, f"{m}_return_after": after.mean,
                    f"{m}_return_after_ci_low": after.low, f"{m}_return_after_ci_high": after.high,
                    f"{m}_return_last_block": last.mean, f"{m}_return_last_block_ci_low": last.low,
                    f"{m}_return_last_block_ci_high": last.high, f"{m}_fall_rate_before": fb.mean,
                    f"{m}_fall_rate_after": fa.mean, f"{m}_recovered_seeds": len(recovered),
                    f"{m}_recovery_episodes_median": float(np.median(recovered)) if recovered else None}
        blocks = [f"{r[:, w + i * b:w + (i + 1) * b].mean():.1f}" for i in range(n_blocks)]
        versus = "-"
        if reference is not None and m != "hand_tuned":  # paired: the same starts, the same robot
            diff = bootstrap_ci(r[:, w:] - reference[:, w:])
            summary |= {f"{m}_minus_hand_tuned_after": diff.mean, f"{m}_minus_hand_tuned_after_ci_low": diff.low,
                        f"{m}_minus_hand_tuned_after_ci_high": diff.high}
            versus = str(diff)
        rows.append([LABELS[m], str(before), f"{100 * fb.mean:.0f}%", *blocks, str(after), f"{100 * fa.mean:.0f}%",
                     versus,
                     f"{len(recovered)}/{len(rec)}" + (f", median {np.median(recovered):.0f}" if recovered else "")])
    summary = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in summary.items()}
    return summary, rows


def write_outputs(config: WearConfig, out_dir: Path, runs: list[dict], wall: float) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    summary, rows = summarise(config, runs)
    summary["wear_profile"] = config.profile.changes()
    summary["wall_s"] = round(wall, 1)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out_dir / "runs.json").write_text(json.dumps(runs) + "\n")  # every return and fall, to re-make the tables
    b, w = config.block, config.episodes_before
    p = config.profile
    blocks = [f"after {i * b + 1}-{(i + 1) * b}" for i in range(config.episodes_after // b)]
    lines = [f"Wear after episode {w}: {p.describe()}. {len(config.seeds)} seeds; mean episode return (max 500) "
             f"with 95% bootstrap CIs over seeds and episodes; blocks of {b} episodes; recovered = trailing "
             f"{b}-episode mean back within {100 * config.recovery_tolerance:.0f}% of the method's own pre-wear "
             f"block (seeds, median episodes after the wear). Wall time {wall / 60:.1f} min.", "",
             "| method | last block before | falls | " + " | ".join(blocks)
             + " | all after | falls | after, minus hand-tuned (paired) | recovered |",
             "|---|" + "---:|" * (len(blocks) + 6)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    (out_dir / "results.md").write_text("\n".join(lines) + "\n")
    with open(out_dir / "returns.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "seed", *[f"ep_{i}" for i in range(config.episodes)]])
        for run in runs:
            writer.writerow([run["method"], run["seed"], *(f"{x:.3f}" for x in run["returns"])])
    _plot(config, out_dir, runs)
    return summary


COLOURS = {"hand_tuned": "tab:blue", "batch_frozen": "tab:orange", "sarsa": "tab:green", "q_learning": "tab:red"}
"""One colour per method in both panels of the figure (the lower panel has no hand-tuned line of its own: its
zero line is the hand-tuned gains, in their colour)."""


def wear_figure(config: WearConfig, runs: list[dict]):  # -> matplotlib Figure (imported only when drawing)
    """Returns over episodes (upper) and minus the hand-tuned gains on the same episodes (lower)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, height_ratios=(3, 2))
    window = max(1, config.block // 2)
    kernel = np.ones(window) / window
    reference = _returns(runs, "hand_tuned").mean(axis=0) if "hand_tuned" in config.methods else None
    for m in config.methods:
        r = _returns(runs, m).mean(axis=0)
        x = np.arange(window - 1, len(r))
        ax.plot(x, np.convolve(r, kernel, mode="valid"), lw=1.8, label=LABELS[m], color=COLOURS[m])
        if reference is not None and m != "hand_tuned":
            ax2.plot(x, np.convolve(r - reference, kernel, mode="valid"), lw=1.5, label=LABELS[m], color=COLOURS[m])
    for a in (ax, ax2):
        a.axvline(config.episodes_before - 0.5, color="k", ls="--", lw=1)
    ax.text(config.episodes_before + 1, ax.get_ylim()[0] + 5, "wear", fontsize=9)
    ax2.axhline(0, color=COLOURS["hand_tuned"], lw=1)
    ax2.set_ylabel("minus hand-tuned\n(same episodes)")
    ax2.set_xlabel("episode")
    ax.set_ylabel(f"return, mean of {len(config.seeds)} seeds,\n{window}-episode average")
    ax.set_title(f"Adaptation under wear: {config.profile.describe()}", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return fig


def _plot(config: WearConfig, out_dir: Path, runs: list[dict]) -> None:
    import matplotlib.pyplot as plt

    fig = wear_figure(config, runs)
    fig.savefig(out_dir / "wear_returns.png", dpi=110)
    plt.close(fig)


def run(config: WearConfig, out_dir: Path, cache: Path | None, workers: int = 0) -> dict:
    start = time.perf_counter()
    frozen = frozen_schedules(config, cache, workers) if "batch_frozen" in config.methods else {}
    jobs = [(config, seed, m, frozen.get(seed)) for seed in config.seeds for m in config.methods]
    # spawn, not fork: the online learners fit K-means (OpenMP) in the workers, and OpenMP's thread pool,
    # already started in this process by the frozen schedules' K-means, does not survive a fork
    runs = parallel_map(_job, jobs, workers, start="spawn")
    for run_ in runs:
        print(f"seed {run_['seed']} {run_['method']}: mean return {np.mean(run_['returns']):.1f}",
              file=sys.stderr, flush=True)
    return write_outputs(config, out_dir, runs, time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = experiment_parser("hopper wear", "Adaptation under wear: fixed, frozen batch-learned and "
                               "online-learning gain schedules before and after wear.", Path("results/wear"),
                               cache_help="the reproduce cache (the frozen schedule's training data)",
                               seeds_help="number of seeds (default 5)")
    names = ", ".join(f"{n} ({'x' if i.how == 'scale' else '+'}{i.unit or ''}, {i.low:g}..{i.high:g})"
                      for n, i in WEAR_ITEMS.items())
    parser.add_argument("--profile", help=f"the wear, NAME=VALUE,... (default: {DEFAULT_WEAR.describe()}); "
                        f"names: {names}")
    parser.add_argument("--at", type=int, help="episodes before the wear (default 100)")
    parser.add_argument("--episodes", type=int, help="episodes in all, before and after the wear (default 250)")
    parser.add_argument("--block", type=int, help="episodes per reported block (default 25)")
    args = parser.parse_args(argv)
    try:
        config = wear_options(args, experiment_config(parser, args, WearConfig))
    except ValueError as exc:
        print(f"hopper wear: {exc}", file=sys.stderr)
        return 2
    run_and_show(parser, run, config, args, args.cache)
    return 0


def wear_options(args: argparse.Namespace, config: WearConfig) -> WearConfig:
    """``--profile``, ``--at``, ``--episodes`` and ``--block`` applied to ``config``; raises ValueError naming
    a bad value."""
    for option in ("at", "episodes", "block"):
        if getattr(args, option) is not None and getattr(args, option) < 1:
            raise ValueError(f"--{option} must be >= 1, got {getattr(args, option)}")
    if args.profile is not None:
        try:
            config = replace(config, profile=WearProfile.parse(args.profile))
        except ValueError as exc:
            raise ValueError(f"--profile: {exc}") from None
    before = args.at or config.episodes_before
    total = args.episodes or before + config.episodes_after
    if total <= before:
        raise ValueError(f"--episodes ({total}) must be more than --at ({before}): some episodes must follow the wear")
    block = args.block or min(config.block, before, total - before)
    if block > before or block > total - before:
        raise ValueError(f"--block ({block}) must fit before the wear ({before}) and after it ({total - before})")
    return replace(config, episodes_before=before, episodes_after=total - before, block=block)


if __name__ == "__main__":
    raise SystemExit(main())
