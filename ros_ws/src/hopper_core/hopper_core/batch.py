"""Batch Q-learning over recorded bounds, as in the report: transitions from episodes, passes over the batch.

A transition is one bound (a semi-MDP step): the state at its decision, the gains used, the reward summed
over the bound, the number of 10 ms reward steps it lasted, and the state at the next decision. A bound that
ends in a fall is terminal; the last bound of an episode that reached its 5 s limit is cut off mid-bound and
has no next decision, so it is left out (there is nothing to bootstrap from).

Work in progress (issue 4). Measured on 6 training episodes with 10 kernels, five passes: the report's
kernel-weighted rule with unnormalised kernels diverges (each Q_i is pulled to the target while
Q = sum k_i Q_i, so the bootstrap grows by gamma * sum k_i > 1); with the report's normalising constant
the steps are about 5e-5 of the error and Q barely moves; the semi-gradient rule with alpha |k|^2 = 0.5 stays
finite but raised the mean squared Bellman error from 2.1e3 to 4.0e3. The experiments need a better-posed
batch method (ridge-regularised fitted Q iteration, LSPI) beside the report's rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hopper_core.episode import EpisodeResult
from hopper_core.qfunction import RBFQFunction, kernel_features, semi_mdp_discount, standardise


@dataclass(frozen=True)
class Transitions:
    states: np.ndarray  # (M, 6)
    actions: np.ndarray  # (M, 3) gains used in the bound
    rewards: np.ndarray  # (M,) sum of step rewards over the bound
    steps: np.ndarray  # (M,) reward steps in the bound
    next_states: np.ndarray  # (M, 6) state at the next decision (zeros if terminal)
    next_actions: np.ndarray  # (M, 3) gains chosen at the next decision (for SARSA; zeros if terminal)
    terminal: np.ndarray  # (M,) bool, the bound ended in a fall

    def __len__(self) -> int:
        return len(self.rewards)


def transitions_from_episodes(results: Sequence[EpisodeResult]) -> Transitions:
    """Every usable bound of every episode, in order."""
    rows = []
    for result in results:
        bounds = result.bounds
        for i, b in enumerate(bounds):
            if b.fallen:
                rows.append((b.state, b.gains.as_array(), b.reward, b.steps, np.zeros(6), np.zeros(3), True))
            elif i + 1 < len(bounds):
                nxt = bounds[i + 1]
                rows.append((b.state, b.gains.as_array(), b.reward, b.steps, nxt.state, nxt.gains.as_array(), False))
    if not rows:
        raise ValueError("no usable transitions in these episodes")
    cols = list(zip(*rows, strict=True))
    return Transitions(*(np.array(c, dtype=float) for c in cols[:6]), terminal=np.array(cols[6], dtype=bool))


def max_next_values(q: RBFQFunction, next_states: np.ndarray, chunk: int = 256) -> np.ndarray:
    """max over the candidate gains of Q(s', a') for every next state (chunked: M x C x N can be large)."""
    out = np.empty(len(next_states))
    c = len(q.candidates)
    for start in range(0, len(next_states), chunk):
        s = next_states[start:start + chunk]
        x = np.hstack([np.repeat(s, c, axis=0), np.tile(q.candidates, (len(s), 1))])
        k = kernel_features(standardise(x, q.mean, q.scale), q.centres, q.sigma2, q.kernel_norm)
        out[start:start + len(s)] = (k @ q.weights).reshape(len(s), c).max(axis=1)
    return out


def bellman_targets(q: RBFQFunction, data: Transitions, gamma: float = 0.9, per_step_discount: bool = False,
                    algorithm: str = "q_learning") -> np.ndarray:
    """r + discount * (max_a' Q(s', a') for Q-learning, or Q(s', a'_taken) for SARSA); r alone if terminal."""
    discounts = np.array([semi_mdp_discount(gamma, int(n), per_step_discount) for n in data.steps])
    if algorithm == "q_learning":
        nxt = max_next_values(q, data.next_states)
    elif algorithm == "sarsa":
        x = np.hstack([data.next_states, data.next_actions])
        nxt = kernel_features(standardise(x, q.mean, q.scale), q.centres, q.sigma2, q.kernel_norm) @ q.weights
    else:
        raise ValueError(f"algorithm must be q_learning or sarsa, got {algorithm!r}")
    return data.rewards + np.where(data.terminal, 0.0, discounts * nxt)


def bellman_error(q: RBFQFunction, data: Transitions, gamma: float = 0.9, algorithm: str = "q_learning") -> float:
    """Mean squared TD error over the batch."""
    x = np.hstack([data.states, data.actions])
    values = kernel_features(standardise(x, q.mean, q.scale), q.centres, q.sigma2, q.kernel_norm) @ q.weights
    return float(np.mean((bellman_targets(q, data, gamma, algorithm=algorithm) - values) ** 2))


def batch_pass(q: RBFQFunction, data: Transitions, alpha: float, gamma: float = 0.9, rule: str = "kernel_weighted",
               algorithm: str = "q_learning", per_step_discount: bool = False) -> float:
    """One pass over the batch in order, one update per transition (the report's batch Q-learning).

    Returns the mean absolute TD error seen during the pass.
    """
    errors = []
    for i in range(len(data)):
        one = Transitions(data.states[i:i + 1], data.actions[i:i + 1], data.rewards[i:i + 1], data.steps[i:i + 1],
                          data.next_states[i:i + 1], data.next_actions[i:i + 1], data.terminal[i:i + 1])
        target = float(bellman_targets(q, one, gamma, per_step_discount, algorithm)[0])
        errors.append(abs(q.update(data.states[i], data.actions[i], target, alpha, rule)))
    return float(np.mean(errors))
