"""A short batch Q-learning run end to end: real episodes, transitions, passes that reduce the Bellman error."""

import numpy as np
import pytest

from hopper_core.control.policy import RandomGainsPolicy
from hopper_core.learning.batch import (
    batch_pass,
    bellman_error,
    bellman_targets,
    fitted_q_iteration,
    transitions_from_episodes,
)
from hopper_core.learning.qfunction import RBFQFunction
from hopper_core.robot.initial_conditions import training_set
from hopper_core.task.evaluation import run_episodes


@pytest.fixture(scope="module")
def data():
    results = run_episodes(RandomGainsPolicy(seed=3), training_set(6), workers=2)
    return results, transitions_from_episodes(results)


def test_transitions_are_the_bounds_with_a_next_decision_or_a_fall(data):
    results, t = data
    usable = sum(sum(1 for i, b in enumerate(r.bounds) if b.fallen or i + 1 < len(r.bounds)) for r in results)
    assert len(t) == usable
    assert t.states.shape == (usable, 6) and t.actions.shape == (usable, 3)
    assert np.all(t.rewards[~t.terminal] > 0)  # upright bounds earn reward
    first = results[0].bounds
    assert np.array_equal(t.next_states[0], first[1].state)  # chained to the next decision


def test_bellman_error_of_a_zero_q_is_the_mean_squared_target(data):
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0)
    assert bellman_error(q, t) == pytest.approx(float(np.mean(bellman_targets(q, t) ** 2)))


def test_a_batch_pass_runs_end_to_end_and_changes_q(data):
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0)
    mean_abs_td = batch_pass(q, t, alpha=0.05, rule="semi_gradient")
    assert mean_abs_td > 0 and np.any(q.weights != 0) and np.all(np.isfinite(q.weights))


def test_sarsa_targets_use_the_next_action_taken(data):
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0)
    q.weights = np.ones(10)
    sarsa = bellman_targets(q, t, algorithm="sarsa")
    i = int(np.flatnonzero(~t.terminal)[0])
    expected = t.rewards[i] + 0.9 * q.values(t.next_states[i], t.next_actions[i][None])[0]
    assert sarsa[i] == pytest.approx(expected)
    j = int(np.flatnonzero(~t.terminal)[1])
    qlearn = bellman_targets(q, t, algorithm="q_learning")
    assert qlearn[j] == pytest.approx(t.rewards[j] + 0.9 * q.values(t.next_states[j]).max())
    with pytest.raises(ValueError, match="algorithm"):
        bellman_targets(q, t, algorithm="td_lambda")


def reference_pass(q, t, alpha, rule, algorithm):
    """The report's pass written plainly, one transition at a time, every kernel recomputed."""
    for i in range(len(t)):
        if t.terminal[i]:
            target = t.rewards[i]
        elif algorithm == "q_learning":
            target = t.rewards[i] + 0.9 * q.values(t.next_states[i]).max()
        else:
            target = t.rewards[i] + 0.9 * q.values(t.next_states[i], t.next_actions[i][None])[0]
        q.update(t.states[i], t.actions[i], float(target), alpha, rule)


@pytest.mark.parametrize(("kernel_norm", "rule", "algorithm"), [
    ("report", "kernel_weighted", "q_learning"), ("partition", "kernel_weighted", "sarsa"),
    ("none", "semi_gradient", "q_learning"), ("partition", "semi_gradient", "q_learning")])
def test_the_fast_pass_is_the_sequential_pass(data, kernel_norm, rule, algorithm):
    _, t = data
    fast = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0, kernel_norm=kernel_norm)
    slow = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0, kernel_norm=kernel_norm)
    alpha = 0.5 if kernel_norm == "partition" else 1e-3
    batch_pass(fast, t, alpha, rule=rule, algorithm=algorithm)
    reference_pass(slow, t, alpha, rule, algorithm)
    assert np.any(fast.weights != 0)
    assert fast.weights == pytest.approx(slow.weights, rel=1e-9, abs=1e-12)


def test_averaging_fitted_q_iteration_is_a_gamma_contraction(data):
    # With partition kernels the averaging fit is a gamma-contraction in the max norm: the largest change
    # of a Q_i shrinks by at least gamma per iteration, and Q stays within what the rewards allow.
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0, kernel_norm="partition", sigma2=1.0)
    changes = np.array(fitted_q_iteration(q, t, iterations=80, gamma=0.9))
    assert np.all(changes[1:] <= 0.9 * changes[:-1] + 1e-9)
    assert changes[-1] < 1e-3 * changes[0]  # at its fixed point: the projected Bellman error is ~0
    assert np.all(q.weights <= t.rewards.max() / (1 - 0.9)) and np.all(q.weights >= min(0.0, t.rewards.min()))
    again = fitted_q_iteration(q, t, iterations=1)
    assert again[0] < 1e-2


def test_ridge_fitted_q_iteration_runs_and_bad_fits_are_named(data):
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0, kernel_norm="none")
    assert np.all(q.weights == 0)
    kernels = q.pair_features(t.states, t.actions)
    gram = kernels.T @ kernels
    lam = 1e-3 * np.mean(np.diag(gram))  # the default ridge, relative to the mean diagonal of K^T K

    def solves_the_ridge_problem(weights: np.ndarray, targets: np.ndarray) -> bool:
        """argmin_w |K w - y|^2 + lam |w|^2: the gradient K^T (K w - y) + lam w vanishes there."""
        gradient = kernels.T @ (kernels @ weights - targets) + lam * weights
        return bool(np.abs(gradient).max() <= 1e-9 * np.abs(kernels.T @ targets).max())

    changes = fitted_q_iteration(q, t, iterations=1, fit="ridge")  # from Q = 0 the targets are the rewards
    assert solves_the_ridge_problem(q.weights, t.rewards) and changes == [np.abs(q.weights).max()]
    targets = bellman_targets(q, t)  # from the Q just fitted: the next iteration fits these
    before = q.weights.copy()
    changes = fitted_q_iteration(q, t, iterations=1, fit="ridge")
    assert solves_the_ridge_problem(q.weights, targets) and changes == [np.abs(q.weights - before).max()]
    with pytest.raises(ValueError, match="fit must be one of"):
        fitted_q_iteration(q, t, fit="lasso")


def test_the_reports_rule_with_partition_kernels_settles(data):
    # Exp. 1's schedule alpha = 0.8 exp(-i): each pass moves the Q_i less than the one before.
    _, t = data
    q = RBFQFunction.fit(t.states, t.actions, n_kernels=10, seed=0, kernel_norm="partition")
    moves = []
    for i in range(5):
        before = q.weights.copy()
        batch_pass(q, t, alpha=0.8 * np.exp(-i))
        moves.append(np.max(np.abs(q.weights - before)))
    assert np.all(np.diff(moves) < 0) and np.all(np.isfinite(q.weights))
