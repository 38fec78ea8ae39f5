"""ATR evaluation: the average total reward per episode over a fixed set of initial conditions.

Episode ``i`` of an evaluation always runs initial condition ``i`` with ``policy.begin_episode(i)``, on a
freshly reset world, so the result does not depend on the number of workers or their order: same
policy, same conditions, same numbers, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hopper_core.control.policy import GainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.simulator import Simulator
from hopper_core.task.episode import EpisodeConfig, EpisodeResult, run_episode
from hopper_core.task.parallel import current, parallel_map, progress_bar, width


@dataclass(frozen=True)
class Evaluation:
    """Per-case outcomes of one policy on one set of conditions."""

    totals: np.ndarray  # total reward of each episode
    fallen: np.ndarray  # bool, each episode ended in a fall
    steps: np.ndarray  # reward steps each episode lasted

    @property
    def atr(self) -> float:
        """Average total reward per episode."""
        return float(np.mean(self.totals))

    @property
    def fall_rate(self) -> float:
        return float(np.mean(self.fallen))

    def summary(self) -> dict[str, float]:
        return {"atr": self.atr, "fall_rate": self.fall_rate, "episodes": len(self.totals)}


_worker_sim: Simulator | None = None

Job = tuple[int, InitialCondition, GainsPolicy] | tuple[int, InitialCondition, GainsPolicy, EpisodeConfig]
"""One episode to run: (episode index given to the policy, initial condition, policy[, its own configuration,
as a scenario's episodes have])."""


def _episode_job(args: tuple[Job, EpisodeConfig]) -> EpisodeResult:
    global _worker_sim
    job, config = args
    index, ic, policy = job[:3]
    config = job[3] if len(job) > 3 else config
    if _worker_sim is None:
        from hopper_core.robot.sim import HopperSim

        _worker_sim = HopperSim(config.robot)
    return run_episode(ic, policy, config, sim=_worker_sim, episode=index)


def run_jobs(jobs: Sequence[Job], config: EpisodeConfig | None = None, workers: int = 1,
             progress: str | None = None) -> list[EpisodeResult]:
    """Run the episodes, in order or over ``workers`` (0 = every CPU) of the current backend
    (:mod:`hopper_core.task.parallel`); results in job order. With ``progress`` (a label), a progress bar."""
    config = config if config is not None else EpisodeConfig()
    at_once = width(workers)
    if current().kind == "local" and (at_once <= 1 or len(jobs) <= 1):
        from hopper_core.robot.sim import HopperSim

        bar = progress_bar(len(jobs), progress)
        try:
            with HopperSim(config.robot) as sim:
                results = []
                for job in jobs:
                    index, ic, policy = job[:3]
                    own = job[3] if len(job) > 3 else config
                    results.append(run_episode(ic, policy, own, sim=sim, episode=index))
                    bar.update(1)
        finally:
            bar.close()
        return results
    # fork: workers need no __main__ guard in the caller; each opens its own DIRECT PyBullet world
    chunk = max(1, min(8, len(jobs) // (4 * at_once)))
    return parallel_map(_episode_job, [(job, config) for job in jobs], at_once, chunksize=chunk, progress=progress)


def run_episodes(
    policy: GainsPolicy,
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
    progress: str | None = None,
) -> list[EpisodeResult]:
    """Run one episode per condition (episode ``i`` on condition ``i``), in order or over ``workers``."""
    return run_jobs([(i, ic, policy) for i, ic in enumerate(conditions)], config, workers, progress)


def evaluation_of(results: Sequence[EpisodeResult]) -> Evaluation:
    """The per-case outcomes of finished episodes."""
    return Evaluation(
        totals=np.array([r.total_reward for r in results]),
        fallen=np.array([r.fallen for r in results]),
        steps=np.array([r.steps for r in results]),
    )


def evaluate(
    policy: GainsPolicy,
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
) -> Evaluation:
    """ATR, fall rate and per-case totals of ``policy`` on ``conditions``."""
    return evaluation_of(run_episodes(policy, conditions, config, workers))


def evaluate_many(
    policies: Sequence[GainsPolicy],
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
    progress: str | None = None,
) -> list[Evaluation]:
    """:func:`evaluate` of several policies on the same conditions, sharing one pool of workers."""
    jobs = [(i, ic, policy) for policy in policies for i, ic in enumerate(conditions)]
    results = run_jobs(jobs, config, workers, progress)
    n = len(conditions)
    return [evaluation_of(results[k * n:(k + 1) * n]) for k in range(len(policies))]


def same_choices(policy: GainsPolicy, episode: EpisodeResult) -> bool:
    """Would a deterministic, memoryless ``policy`` choose the recorded gains at every decision of ``episode``?

    If it would, running it from the same start gives the same episode bit for bit (the simulation is
    deterministic, and each decision fixes the trajectory up to the next decision).
    """
    return all(policy.choose_at(b.state, b.index, b.command) == b.gains for b in episode.bounds)


def evaluate_deterministic(
    policies: Sequence[GainsPolicy],
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
    progress: str | None = None,
) -> tuple[list[Evaluation], int]:
    """:func:`evaluate_many` for deterministic, memoryless policies (a greedy schedule, fixed gains), that
    reuses an episode instead of running it when a policy makes the same choices as one already run from
    that start. Policies are taken in order; returns the evaluations and the number of episodes run."""
    done: list[list[EpisodeResult]] = []
    ran = 0
    for policy in policies:
        results: list[EpisodeResult | None] = []
        for i in range(len(conditions)):
            # newest first: a schedule that is still learning most often chooses like the one just before it
            match = next((prev[i] for prev in reversed(done) if same_choices(policy, prev[i])), None)
            results.append(match)
        todo = [i for i, r in enumerate(results) if r is None]
        fresh = run_jobs([(i, conditions[i], policy) for i in todo], config, workers, progress)
        ran += len(todo)
        for i, r in zip(todo, fresh, strict=True):
            results[i] = r
        done.append(results)  # type: ignore[arg-type]
    return [evaluation_of(r) for r in done], ran  # type: ignore[arg-type]
