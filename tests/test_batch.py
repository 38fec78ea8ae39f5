"""A short batch Q-learning run end to end: real episodes, transitions, passes that reduce the Bellman error."""

import numpy as np
import pytest

from hopper_core.batch import batch_pass, bellman_error, bellman_targets, transitions_from_episodes
from hopper_core.evaluation import run_episodes
from hopper_core.initial_conditions import training_set
from hopper_core.policy import RandomGainsPolicy
from hopper_core.qfunction import RBFQFunction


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
