"""How q_scheduler_node's learners start: the online learner (checkpoint, initial Q-file or warm-up), the retuner
(checkpoint, prior sweep or the hand-tuned gains alone) and the table bandit (checkpoint or its tables file), apart
from the node's message handling."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TypeVar

from hopper_core.control.gains import HAND_TUNED
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.online import OnlineLearner, learning_paths_problem, move_aside, q_digest
from hopper_core.learning.qfunction import QFileError, RBFQFunction
from hopper_core.learning.retune import EpisodeRetuner, RetuneConfig, sweep_prior
from hopper_core.learning.table_bandit import ModeTableBandit
from hopper_ros import interfaces as hi
from q_scheduler import parameters as p

T = TypeVar("T")


def retune_config(values: dict[str, Any], base: RetuneConfig | None = None) -> RetuneConfig:
    """The retuner's settings from the node's parameters (the live ones over ``base``)."""
    return replace(base or RetuneConfig(), beta=values["retune_beta"], memory=values["retune_memory"],
                   change_threshold=values["retune_change_threshold"], forget=values["retune_forget"],
                   prior_offset_sd=values["retune_prior_offset_sd"])


def resume(checkpoint: Path | None, load: Callable[[Path], T], log_error) -> T | None:
    """What ``checkpoint`` holds, if there is one and it reads; an unreadable one is moved aside, and said so, so the
    next checkpoint can be written to the same path without destroying it."""
    if checkpoint is None or not checkpoint.exists():
        return None
    try:
        return load(checkpoint)
    except QFileError as exc:
        log_error(f"checkpoint unusable: {exc}; moved it to {move_aside(checkpoint)} and starting without it")
        return None


def make_retuner(values: dict[str, Any], checkpoint: Path | None, log_info, log_error) -> EpisodeRetuner:
    """Resume the checkpoint, else start from the prior sweep file, else from the hand-tuned gains alone (with the
    worn robot's sweep, if given, for a flagged change).

    An unreadable checkpoint is moved aside (and said so); an unreadable prior file refuses to start (QFileError)."""
    config = retune_config(values)
    if (retuner := resume(checkpoint, lambda path: EpisodeRetuner.load(path, config), log_error)) is not None:
        baseline = "a start baseline" if retuner.baseline is not None else "no start baseline"
        log_info(f"retune resumed from checkpoint {checkpoint}: {retuner.episodes} episodes, "
                 f"{len(retuner.observed)} observations, a worn prior of {len(retuner.worn_prior)}, {baseline}; "
                 f"next gains {retuner.gains} (the prior and baseline files are not read: the checkpoint holds "
                 f"what they gave)")
        return retuner
    baseline_file = values["retune_baseline_file"]
    baseline = StartBaseline.load(Path(baseline_file).expanduser()) if baseline_file else None
    if values["retune_prior_file"]:
        prior = sweep_prior(Path(values["retune_prior_file"]).expanduser(), baseline)
        source = f"the prior sweep {values['retune_prior_file']} ({len(prior)} episodes)"
    else:
        prior = [(HAND_TUNED, values["retune_prior_return"])]
        source = f"the hand-tuned gains alone at {values['retune_prior_return']:g}"
    worn_file = values["retune_worn_prior_file"]
    worn = sweep_prior(Path(worn_file).expanduser(), baseline) if worn_file else []
    if worn:
        source += f", and at a flagged change the worn robot's sweep {worn_file}"
    if baseline is not None:
        source += f", every return adjusted for its start by the baseline {baseline_file}"
    retuner = EpisodeRetuner(prior, config, worn_prior=worn, baseline=baseline)
    sensing = (f"a change of the robot flagged at {config.change_threshold:g} standard errors of its hops, "
               f"then what was before counts {config.forget:g} times noisier" if config.change_threshold
               else "no change detection")
    log_info(f"retune from {source}: {len(retuner.candidates)} candidates, beta {config.beta:g}, memory "
             f"{config.memory:g} episodes, {sensing}; first gains {retuner.gains}")
    return retuner


def make_table_bandit(values: dict[str, Any], checkpoint: Path | None, log_info, log_error) -> ModeTableBandit:
    """Resume the checkpoint, else start from bandit_file's tables with the node's seed (ValueError without one;
    QFileError if it cannot be read); an unreadable checkpoint is moved aside (and said so)."""
    if (bandit := resume(checkpoint, ModeTableBandit.load, log_error)) is not None:
        log_info(f"table bandit resumed from checkpoint {checkpoint}: {bandit.episodes} episodes, counts "
                 f"{bandit.counts.astype(int).tolist()}, seed {bandit.seed} (bandit_file is not read: the checkpoint "
                 f"holds its tables)")
        return bandit
    if not values["bandit_file"]:
        raise ValueError(f"{hi.SCHEDULER_NODE}: policy table_bandit needs bandit_file (a .npz of "
                         f"tools/bandit_tables.py) or a checkpoint_path that exists")
    bandit = ModeTableBandit.load(Path(values["bandit_file"]).expanduser(), seed=values["seed"])
    log_info(f"table bandit from {values['bandit_file']}: {len(bandit.tables)} tables over "
             f"{len(bandit.tables[0].tests)} told tests, prior {bandit.prior_mean:g} worth {bandit.prior_episodes:g} "
             f"episodes, noise sd {bandit.noise_sd:g}, seed {bandit.seed}, {bandit.episodes} episodes seen")
    return bandit


def make_learner(values: dict[str, Any], checkpoint: Path | None, log_info, log_error) -> OnlineLearner:
    """Resume the checkpoint, else start from initial_q_file, else warm up (see scheduler_node's docstring).

    A typo in a path is a ValueError in one line; an unreadable checkpoint is moved aside (and said so); an
    unreadable initial_q_file refuses to start (QFileError)."""
    config = p.learner_config(values)
    # checked when learning starts (at start, or when policy switches to learning): a typo fails in one line
    if problem := learning_paths_problem(values["checkpoint_path"], values["initial_q_file"]):
        raise ValueError(f"{hi.SCHEDULER_NODE}: {problem}")
    if (learner := resume(checkpoint, lambda path: OnlineLearner.resume(path, config), log_error)) is not None:
        log_info(f"resumed from checkpoint {checkpoint}: {describe(learner)}")
        return learner
    if values["initial_q_file"]:
        learner = OnlineLearner(config, RBFQFunction.load(Path(values["initial_q_file"]).expanduser()))
        log_info(f"learning from {values['initial_q_file']}: {describe(learner)}")
        return learner
    log_info(f"learning from scratch: {config.warmup_bounds} warm-up bounds with random gains around "
             f"{HAND_TUNED}, then {config.n_kernels} kernels ({config.kernel_norm}, sigma2 {config.sigma2}); "
             f"{config.algorithm}, alpha {config.alpha}, gamma {config.gamma}, rule {config.rule}")
    import sklearn.cluster  # noqa: F401  # imported now (about 1 s), not during the fit at the end of warm-up

    return OnlineLearner(config)


def describe(learner: OnlineLearner) -> str:
    """What a running learner holds, in one line (its Q_i digest lets a test check a resume)."""
    q, c = learner.q, learner.config
    assert q is not None
    return (f"{q.n_kernels} kernels ({q.kernel_norm}), {len(q.candidates)} candidate gains, Q_i digest "
            f"{q_digest(q)}, episodes_seen {learner.episodes_seen}, updates {learner.total_updates}, "
            f"epsilon {learner.epsilon:.4f}; {c.algorithm}, alpha {c.alpha}, gamma {c.gamma}, rule {c.rule}")
