"""ATR evaluation: the average total reward per episode over a fixed set of initial conditions.

Episode ``i`` of an evaluation always runs initial condition ``i`` with ``policy.begin_episode(i)``, on a
freshly reset world, so the result does not depend on the number of workers or their order: same
policy, same conditions, same numbers, bit for bit.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from hopper_core.episode import EpisodeConfig, EpisodeResult, run_episode
from hopper_core.initial_conditions import InitialCondition
from hopper_core.policy import GainsPolicy
from hopper_core.sim import HopperSim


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


_worker_sim: HopperSim | None = None


def _episode_job(args: tuple[int, InitialCondition, GainsPolicy, EpisodeConfig]) -> EpisodeResult:
    global _worker_sim
    index, ic, policy, config = args
    if _worker_sim is None:
        _worker_sim = HopperSim(config.robot)
    return run_episode(ic, policy, config, sim=_worker_sim, episode=index)


def run_episodes(
    policy: GainsPolicy,
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
) -> list[EpisodeResult]:
    """Run one episode per condition, in order or over ``workers`` processes (0 = one per core)."""
    config = config if config is not None else EpisodeConfig()
    jobs = [(i, ic, policy, config) for i, ic in enumerate(conditions)]
    if workers == 0:
        workers = os.cpu_count() or 1
    if workers <= 1 or len(jobs) <= 1:
        with HopperSim(config.robot) as sim:
            return [run_episode(ic, policy, config, sim=sim, episode=i) for i, ic, _, _ in jobs]
    # fork: workers need no __main__ guard in the caller; each opens its own DIRECT PyBullet world
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
        return list(pool.map(_episode_job, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def evaluate(
    policy: GainsPolicy,
    conditions: Sequence[InitialCondition],
    config: EpisodeConfig | None = None,
    workers: int = 1,
) -> Evaluation:
    """ATR, fall rate and per-case totals of ``policy`` on ``conditions``."""
    results = run_episodes(policy, conditions, config, workers)
    return Evaluation(
        totals=np.array([r.total_reward for r in results]),
        fallen=np.array([r.fallen for r in results]),
        steps=np.array([r.steps for r in results]),
    )
