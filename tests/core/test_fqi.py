"""Tree-based fitted Q iteration: features with the operating point, semi-MDP targets, a greedy choice that
learns which candidate keeps the robot up."""

import numpy as np
import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.learning.fqi import (
    ExplorePolicy,
    GreedyFQIPolicy,
    TreeFQI,
    decision_features,
    transitions,
)
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import Scenario

SHORT = Scenario("short", seed=4, duration_s=2.5, command_speed=(0.3, 0.6), tilt_sd_deg=4.0)
FALLS = Gains(0.5, 0.0, 0.0)  # no attitude servo: falls within a second or so


def test_features_are_the_speed_error_the_commanded_speed_and_the_attitude():
    state = np.array([0.5, -0.1, 0.02, -0.03, 0.1, -0.2])
    f = decision_features(state, np.array([0.3, 0.4]))[0]
    np.testing.assert_allclose(f, [0.2, -0.5, 0.5, 0.02, -0.03, 0.1, -0.2])


def test_transitions_discount_per_step_and_a_fall_ends_the_return():
    with HopperSim() as sim:
        results = [run_episode(*SHORT.episode("train", i)[:1], ExplorePolicy(np.array([HAND_TUNED.as_array(),
                   FALLS.as_array()]), HAND_TUNED, epsilon=0.5, seed=1), SHORT.episode("train", i)[1], sim=sim,
                   episode=i) for i in range(6)]
    data = transitions(results)
    assert len(data) == sum(len(r.bounds) - (0 if r.fallen else 1) for r in results)
    assert data.fell.sum() == sum(r.fallen for r in results) > 0
    assert np.all(data.next_features[data.fell] == 0)
    assert np.all(np.abs(data.features[:, 2] - np.hypot(*SHORT.episode("train", 0)[1].command.points[0][1:])) < 1)


def test_the_greedy_choice_learns_to_keep_the_robot_up():
    candidates = np.array([HAND_TUNED.as_array(), FALLS.as_array()])
    with HopperSim() as sim:
        data = transitions([run_episode(ic, ExplorePolicy(candidates, HAND_TUNED, epsilon=0.6, seed=2), config,
                                        sim=sim, episode=i)
                            for i, (ic, config) in enumerate(SHORT.episodes("train", 16))])
        q = TreeFQI(candidates, iterations=5, n_estimators=10, min_samples_leaf=3).fit(data)
        values = q.q_values(data.features[~data.fell][:20])
        assert (values[:, 0] > values[:, 1]).mean() >= 0.85  # the hand-tuned gains are worth more almost anywhere
        policy = GreedyFQIPolicy(q)
        ic, config = SHORT.episode("heldout", 0)
        assert not run_episode(ic, policy, config, sim=sim).fallen
    with pytest.raises(RuntimeError, match="fit"):
        TreeFQI(candidates).q_values(data.features[:1])


def test_the_flat_forest_predicts_what_scikit_learn_s_forest_predicts():
    from sklearn.ensemble import ExtraTreesRegressor

    from hopper_core.learning.fqi import FlatForest

    rng = np.random.default_rng(3)
    x = rng.normal(size=(400, 10))
    y = np.sin(x[:, 0]) + x[:, 3] * x[:, 7] + rng.normal(scale=0.1, size=400)
    forest = ExtraTreesRegressor(n_estimators=12, min_samples_leaf=4, random_state=0).fit(x, y)
    flat = FlatForest.from_sklearn(forest)
    probe = rng.normal(size=(50, 10)) * 2
    np.testing.assert_allclose(flat.predict(probe), forest.predict(probe), rtol=0, atol=1e-12)
    again = FlatForest.from_arrays(flat.arrays())
    np.testing.assert_array_equal(again.predict(probe), flat.predict(probe))


def test_a_schedule_file_gives_the_same_choices_and_a_bad_one_is_refused_by_name(tmp_path):
    from hopper_core.learning.fqi import FlatForest, load_schedule, save_schedule
    from hopper_core.learning.qfunction import QFileError

    rng = np.random.default_rng(5)
    candidates = np.array([HAND_TUNED.as_array(), [0.1, 25.0, 0.3], [0.04, 10.0, 0.05]])
    features = rng.normal(size=(300, 7))
    actions = candidates[rng.integers(3, size=300)]
    from sklearn.ensemble import ExtraTreesRegressor

    q = TreeFQI(candidates)
    inputs = q._inputs(features, actions)
    q._model = FlatForest.from_sklearn(ExtraTreesRegressor(n_estimators=5, random_state=0).fit(
        inputs, features[:, 0] * actions[:, 1] + features[:, 3]))
    policy = GreedyFQIPolicy(q, baseline=0, margin=0.5)
    path = save_schedule(policy, tmp_path / "schedule.npz", provenance="a test")
    again = load_schedule(path)
    states, commands = rng.normal(size=(40, 6)), rng.normal(size=(40, 2))
    assert [policy.choose_at(s, 1, tuple(c)) for s, c in zip(states, commands, strict=True)] == \
        [again.choose_at(s, 1, tuple(c)) for s, c in zip(states, commands, strict=True)]
    assert again.baseline == 0 and again.margin == 0.5
    data = dict(np.load(path))
    for name, change, message in [("left", lambda a: a + 10**6, "inconsistent"),
                                  ("value", lambda a: a * np.nan, "non-finite"),
                                  ("candidates", lambda a: a * 100, "safe ranges"),
                                  ("version", lambda a: np.array(7), "format")]:
        bad = dict(data, **{name: change(data[name])})
        np.savez(tmp_path / "bad.npz", **bad)
        with pytest.raises(QFileError, match=message):
            load_schedule(tmp_path / "bad.npz")
    with pytest.raises(QFileError, match="no such schedule"):
        load_schedule(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("not a schedule")
    with pytest.raises(QFileError, match="not a readable"):
        load_schedule(tmp_path / "text.npz")
