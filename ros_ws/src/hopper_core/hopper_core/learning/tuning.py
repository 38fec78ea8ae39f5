"""The best fixed gains a black-box optimiser finds: CMA-ES (package ``cma``) on training conditions.

This is the baseline a learned schedule has to beat to show that *scheduling* helps, not just better
constants. CMA-ES searches the gains scaled to [0, 1] over their safe ranges, starting at the hand-tuned
gains. Each generation scores every candidate on the same fresh batch of training conditions (common
random numbers: candidates are compared on equal terms), and the search stops when the episode budget is
spent; the answer is the mean of the final search distribution (CMA-ES's estimate of the optimum, less
noisy than the best single sample).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.task.evaluation import evaluate_many


def to_unit(gains: np.ndarray) -> np.ndarray:
    low, high = gain_bounds()
    return (np.asarray(gains, float) - low) / (high - low)


def from_unit(x: np.ndarray) -> Gains:
    low, high = gain_bounds()
    return Gains.clipped(low + np.clip(np.asarray(x, float), 0.0, 1.0) * (high - low))


@dataclass(frozen=True)
class TuningResult:
    gains: Gains
    episodes: int  # simulation budget used
    generations: int
    history: list[tuple[float, float]]  # per generation: (mean training ATR of the population, best)


def best_fixed_gains(
    conditions: Sequence[InitialCondition],
    budget_episodes: int = 1000,
    conditions_per_candidate: int = 10,
    sigma0: float = 0.1,
    seed: int = 0,
    workers: int = 0,
    start: Gains = HAND_TUNED,
    progress: str | None = None,
) -> TuningResult:
    """CMA-ES over fixed gains, scored by training ATR, within ``budget_episodes`` episodes.

    ``conditions`` is consumed in order, ``conditions_per_candidate`` per generation, wrapping around.
    """
    import cma

    options = {"bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9, "verb_log": 0, "verb_disp": 0}
    es = cma.CMAEvolutionStrategy(to_unit(start.as_array()), sigma0, options)
    used, generation, history = 0, 0, []
    per_generation = es.popsize * conditions_per_candidate
    while used + per_generation <= budget_episodes:
        xs = es.ask()
        offset = (generation * conditions_per_candidate) % max(1, len(conditions))
        batch = [conditions[(offset + j) % len(conditions)] for j in range(conditions_per_candidate)]
        label = f"{progress} gen {generation + 1}" if progress else None
        scores = [ev.atr for ev in evaluate_many([FixedGainsPolicy(from_unit(x)) for x in xs], batch,
                                                 workers=workers, progress=label)]
        es.tell(xs, [-s for s in scores])
        used += per_generation
        generation += 1
        history.append((float(np.mean(scores)), float(np.max(scores))))
    return TuningResult(from_unit(es.result.xfavorite), used, generation, history)
