"""Batch Q-learning over recorded bounds: the report's sequential passes, and ridge fitted Q iteration.

A transition is one bound (a semi-MDP step): the state at its decision, the gains used, the reward summed
over the bound, the number of 10 ms reward steps it lasted, and the state at the next decision. A bound that
ends in a fall is terminal; the last bound of an episode that reached its 5 s limit is cut off mid-bound and
has no next decision, so it is left out (there is nothing to bootstrap from).

Two batch learners:

* :func:`batch_pass`, the report's method: one pass over the transitions in recorded order, one update per
  transition, each target computed with the Q-function as it is at that moment (exactly sequential; the
  kernels that do not change between updates are computed once per pass, not once per transition).
* :func:`fitted_q_iteration` (Ernst et al. 2005), an extension: each iteration computes all targets with the
  current Q and refits every Q_i at once by ridge regression. It has no step size to tune and does not
  depend on the order of the data.

With unscaled kernels the report's rule diverges (the bootstrap grows by gamma * sum_i k_i > 1, see
:mod:`hopper_core.learning.qfunction`); docs/learning.md has the measurements.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hopper_core.learning.qfunction import (
    Algorithm,
    RBFQFunction,
    UpdateRule,
    apply_rule,
    report_constant,
    semi_mdp_discount,
)
from hopper_core.task.episode import EpisodeResult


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

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in TRANSITION_FIELDS}


TRANSITION_FIELDS = ("states", "actions", "rewards", "steps", "next_states", "next_actions", "terminal")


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


def discounts(data: Transitions, gamma: float = 0.9, per_step_discount: bool = False) -> np.ndarray:
    """The discount of each transition (gamma per decision, or gamma^steps)."""
    return np.array([semi_mdp_discount(gamma, int(n), per_step_discount) for n in data.steps])


# --- Q over the candidates of many next states, through the factorised kernels ---
@dataclass(frozen=True)
class NextStateKernels:
    """What the max over candidates needs for each next state, computed once per batch."""

    state: np.ndarray  # (M, N) raw state kernels of s'
    partition: np.ndarray | None  # (M, C) sum_i k_i(s', c) for kernel_norm "partition", else None
    factor: float  # the constant in front of every kernel (1, or the report's)

    @classmethod
    def of(cls, q: RBFQFunction, next_states: np.ndarray) -> NextStateKernels:
        ks = q.state_kernels(next_states)
        partition = ks @ q.candidate_kernels.T if q.kernel_norm == "partition" else None
        factor = report_constant(q.centres.shape[1], q.sigma2) if q.kernel_norm == "report" else 1.0
        return cls(ks, partition, factor)

    def candidate_values(self, q: RBFQFunction, rows: slice | int) -> np.ndarray:
        """Q(s'_m, c) for the selected rows and every candidate."""
        values = (self.state[rows] * q.weights) @ q.candidate_kernels.T
        return values / self.partition[rows] if self.partition is not None else values * self.factor


def max_next_values(q: RBFQFunction, next_states: np.ndarray) -> np.ndarray:
    """max over the candidate gains of Q(s', a') for every next state."""
    return NextStateKernels.of(q, next_states).candidate_values(q, slice(None)).max(axis=1)


def bellman_targets(q: RBFQFunction, data: Transitions, gamma: float = 0.9, per_step_discount: bool = False,
                    algorithm: Algorithm = "q_learning", next_kernels: NextStateKernels | None = None) -> np.ndarray:
    """r + discount * (max_a' Q(s', a') for Q-learning, or Q(s', a'_taken) for SARSA); r alone if terminal.

    ``next_kernels`` (from :meth:`NextStateKernels.of` on ``data.next_states``) saves recomputing them when
    only the weights changed since.
    """
    if algorithm == "q_learning":
        nxt_kernels = next_kernels if next_kernels is not None else NextStateKernels.of(q, data.next_states)
        nxt = nxt_kernels.candidate_values(q, slice(None)).max(axis=1)
    elif algorithm == "sarsa":
        nxt = q.pair_features(data.next_states, data.next_actions) @ q.weights
    else:
        raise ValueError(f"algorithm must be q_learning or sarsa, got {algorithm!r}")
    return data.rewards + np.where(data.terminal, 0.0, discounts(data, gamma, per_step_discount) * nxt)


def bellman_error(q: RBFQFunction, data: Transitions, gamma: float = 0.9, algorithm: Algorithm = "q_learning") -> float:
    """Mean squared TD error over the batch."""
    values = q.pair_features(data.states, data.actions) @ q.weights
    return float(np.mean((bellman_targets(q, data, gamma, algorithm=algorithm) - values) ** 2))


# --- the report's method ---
def batch_pass(q: RBFQFunction, data: Transitions, alpha: float, gamma: float = 0.9,
               rule: UpdateRule = "kernel_weighted", algorithm: Algorithm = "q_learning",
               per_step_discount: bool = False) -> float:
    """One pass over the batch in order, one update per transition, targets from the current Q.

    Updates ``q.weights`` in place; returns the mean absolute TD error seen during the pass.
    """
    if algorithm not in ("q_learning", "sarsa"):
        raise ValueError(f"algorithm must be q_learning or sarsa, got {algorithm!r}")
    taken = q.pair_features(data.states, data.actions)
    disc = discounts(data, gamma, per_step_discount)
    nxt = NextStateKernels.of(q, data.next_states) if algorithm == "q_learning" else None
    nxt_taken = q.pair_features(data.next_states, data.next_actions) if algorithm == "sarsa" else None
    w = q.weights.copy()
    errors = np.empty(len(data))
    for m in range(len(data)):
        q.weights = w
        target = float(data.rewards[m])
        if not data.terminal[m]:
            bootstrap = nxt.candidate_values(q, m).max() if nxt is not None else nxt_taken[m] @ w
            target += disc[m] * float(bootstrap)
        k = taken[m]
        errors[m] = target - float(k @ w)
        w = apply_rule(rule, w, k, target, alpha)
    q.weights = w
    return float(np.mean(np.abs(errors)))


# --- an extension: fitted Q iteration ---
def averaging_weights(features: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Q_i = sum_m k_i(x_m) y_m / sum_m k_i(x_m): where the report's rule settles for fixed targets and a small
    step (each Q_i is the kernel-weighted average of the targets near its centre)."""
    mass = features.sum(axis=0)
    return (features.T @ targets) / np.maximum(mass, 1e-300)


def ridge_weights(features: np.ndarray, targets: np.ndarray, ridge: float = 1e-3) -> np.ndarray:
    """argmin_w |K w - y|^2 + lambda |w|^2, with lambda = ``ridge`` * mean diagonal of K^T K (scale-free)."""
    gram = features.T @ features
    lam = ridge * float(np.mean(np.diag(gram)))
    return np.linalg.solve(gram + lam * np.eye(len(gram)), features.T @ targets)


FITS = ("average", "ridge")


def fitted_q_iteration(q: RBFQFunction, data: Transitions, iterations: int = 30, gamma: float = 0.9,
                       fit: str = "average", ridge: float = 1e-3, algorithm: Algorithm = "q_learning",
                       per_step_discount: bool = False) -> list[float]:
    """Repeat: all targets from the current Q, then every Q_i at once. Returns the largest change of a Q_i
    at each iteration; ``q.weights`` ends at the last fit.

    ``fit="average"`` (the default) is the report's rule solved to its fixed point for the current targets.
    With ``kernel_norm="partition"`` Q(s', a') is a convex combination of the Q_i and each Q_i a convex
    combination of targets, so an iteration is a gamma-contraction in the max norm (an "averager", Gordon
    1995): it converges from any start. ``fit="ridge"`` is least squares; it has no such guarantee, and with
    sigma^2 = 25 (near-collinear kernels) it overestimates through the max over candidates.
    """
    if fit not in FITS:
        raise ValueError(f"fit must be one of {FITS}, got {fit!r}")
    features = q.pair_features(data.states, data.actions)
    next_kernels = NextStateKernels.of(q, data.next_states) if algorithm == "q_learning" else None
    changes = []
    for _ in range(iterations):
        targets = bellman_targets(q, data, gamma, per_step_discount, algorithm, next_kernels)
        new = averaging_weights(features, targets) if fit == "average" else ridge_weights(features, targets, ridge)
        changes.append(float(np.max(np.abs(new - q.weights))))
        q.weights = new
    return changes
