"""The oracle's imitation as a schedule: what it plays, its file, and the bad files it refuses."""

from pathlib import Path

import numpy as np
import pytest

import hopper_bringup
from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.learning.fqi import FEATURE_NAMES, FlatForest, decision_features, load_schedule, unit_gains
from hopper_core.learning.imitation import (
    LOOKAHEAD_FEATURES,
    ImitationSchedule,
    fit_imitation,
    imitation_features,
    save_imitation,
)
from hopper_core.learning.qfunction import QFileError
from hopper_core.task.lookahead import AHEAD_NAMES, COMMAND_AND_HEIGHT_NAMES

STEP = AHEAD_NAMES.index("ground_ahead_0.3m")
SCHEDULES = Path(hopper_bringup.__file__).parent / "schedules"


def decisions(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States, commands, and gains that depend on the speed error the way a teacher's might."""
    rng = np.random.default_rng(seed)
    states, commands = rng.normal(scale=0.3, size=(n, 6)), rng.uniform(0, 1, size=(n, 2))
    low, high = gain_bounds()
    unit = np.clip(0.5 + 0.4 * np.tanh(3 * (states[:, :3] - np.pad(commands, ((0, 0), (0, 1))))), 0, 1)
    return states, commands, low + unit * (high - low)


def test_a_multi_output_flat_forest_predicts_what_scikit_learn_s_forest_predicts():
    from sklearn.ensemble import ExtraTreesRegressor

    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(300, 7)), rng.normal(size=(300, 3))
    forest = ExtraTreesRegressor(n_estimators=8, min_samples_leaf=3, random_state=0).fit(x, y)
    flat = FlatForest.from_sklearn(forest)
    probe = rng.normal(size=(40, 7)) * 2
    assert flat.predict(probe).shape == (40, 3)
    np.testing.assert_allclose(flat.predict(probe), forest.predict(probe), rtol=0, atol=1e-12)


def test_the_schedule_follows_its_teacher_within_the_safe_ranges_and_shrinks_to_the_best_fixed_gains():
    states, commands, gains = decisions(2000)
    forest = fit_imitation(decision_features(states, commands), gains, n_estimators=20, min_samples_leaf=5)
    test_states, test_commands, test_gains = decisions(200, seed=1)
    learned = ImitationSchedule(forest, HAND_TUNED, 1.0).gains_for(decision_features(test_states, test_commands))
    low, high = gain_bounds()
    assert np.all(learned >= low) and np.all(learned <= high)
    error = np.abs(unit_gains(learned) - unit_gains(test_gains)).mean()
    spread = np.abs(unit_gains(test_gains) - unit_gains(test_gains).mean(axis=0)).mean()
    assert error < 0.5 * spread  # it learned the teacher's dependence on the state, not only its mean
    none = ImitationSchedule(forest, HAND_TUNED, 0.0)
    assert none.choose_at(test_states[0], 3, tuple(test_commands[0])) == HAND_TUNED
    half = ImitationSchedule(forest, HAND_TUNED, 0.5).gains_for(decision_features(test_states, test_commands))
    np.testing.assert_allclose(half, (learned + HAND_TUNED.as_array()) / 2, atol=1e-12)
    with pytest.raises(ValueError, match="shrink"):
        ImitationSchedule(forest, HAND_TUNED, 1.5)
    with pytest.raises(ValueError, match="feature rows"):
        fit_imitation(np.zeros((3, 7)), np.zeros((2, 3)))


def test_an_imitation_file_loads_as_the_same_schedule_and_a_bad_one_is_refused_by_name(tmp_path):
    states, commands, gains = decisions(500)
    best = Gains(0.08, 15.0, 0.5)
    policy = ImitationSchedule(fit_imitation(decision_features(states, commands), gains, n_estimators=5), best, 0.5)
    path = save_imitation(policy, tmp_path / "speed-imitation.npz", provenance="a test")
    again = load_schedule(path)  # what the scheduler node loads for policy:=schedule
    assert isinstance(again, ImitationSchedule) and again.best == best and again.shrink == 0.5
    assert [policy.choose_at(s, 1, tuple(c)) for s, c in zip(states[:30], commands[:30], strict=True)] == \
        [again.choose_at(s, 1, tuple(c)) for s, c in zip(states[:30], commands[:30], strict=True)]
    data = dict(np.load(path))
    for name, change, message in [("left", lambda a: a + 10**6, "inconsistent"),
                                  ("value", lambda a: a[:, :2], "inconsistent"),
                                  ("roots", lambda a: a[:0], "inconsistent"),
                                  ("feature", lambda a: a.astype(float), "inconsistent"),
                                  ("threshold", lambda a: a * np.nan, "non-finite"),
                                  ("best", lambda a: a * 100, "safe ranges"),
                                  ("shrink", lambda a: np.array(np.inf), "non-finite"),
                                  ("version", lambda a: np.array(7), "format")]:
        np.savez(tmp_path / "bad.npz", **dict(data, **{name: change(data[name])}))
        with pytest.raises(QFileError, match=message):
            load_schedule(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad.npz", **{k: v for k, v in data.items() if k != "best"})
    with pytest.raises(QFileError, match="missing best"):
        load_schedule(tmp_path / "bad.npz")


def test_a_schedule_told_the_friction_ahead_reads_it_by_name_and_the_shipped_ones_still_load(tmp_path):
    """The lookahead grew by the friction ahead: a schedule reads the values it names, wherever they sit, and the
    shipped schedules (learned with the first seven) load and read those seven."""
    states, commands, gains = decisions(1500)
    rng = np.random.default_rng(4)
    ahead = np.zeros((1500, len(AHEAD_NAMES)))
    ice = AHEAD_NAMES.index("friction_ahead_0.3m")
    ahead[:, ice] = rng.choice([0.0, -0.9], 1500)
    gains[:, 0] = np.where(ahead[:, ice] < 0, 0.0, 0.3)
    names = ("friction_ahead_0.3m", "ground_ahead_0.15m")
    forest = fit_imitation(imitation_features(states, commands, ahead, names), gains, n_estimators=10,
                           min_samples_leaf=5)
    policy = load_schedule(save_imitation(ImitationSchedule(forest, HAND_TUNED, 1.0, ahead=names), tmp_path / "f.npz"))
    assert policy.feature_names == (*FEATURE_NAMES, *names)
    slippery = np.zeros(len(AHEAD_NAMES))
    slippery[ice] = -0.9
    assert policy.choose_ahead(states[0], 1, tuple(commands[0]), slippery).k_foot < 0.05 < 0.25 < \
        policy.choose_ahead(states[0], 1, tuple(commands[0]), np.zeros(len(AHEAD_NAMES))).k_foot
    with pytest.raises(ValueError, match="unknown lookahead"):
        ImitationSchedule(forest, HAND_TUNED, 1.0, ahead=("friction_ahead_9m",))
    shipped = load_schedule(SCHEDULES / "terrain-imitation.npz")
    assert isinstance(shipped, ImitationSchedule) and shipped.feature_names == LOOKAHEAD_FEATURES
    assert shipped.ahead == COMMAND_AND_HEIGHT_NAMES
    assert shipped.choose_ahead(states[0], 1, tuple(commands[0]), slippery) == \
        shipped.choose_ahead(states[0], 1, tuple(commands[0]), np.zeros(len(AHEAD_NAMES)))  # it reads no friction


def test_a_schedule_learned_with_the_lookahead_plays_what_lies_ahead_and_its_file_says_so(tmp_path):
    """A teacher that lowers kp_att before a step up: the same state gets other gains when a step is ahead, the file
    keeps the lookahead, and a schedule without it refuses nothing but ignores what lies ahead."""
    states, commands, gains = decisions(2000)
    rng = np.random.default_rng(3)
    ahead = np.zeros((2000, len(AHEAD_NAMES)))
    ahead[:, STEP] = rng.choice([0.0, 0.05], 2000)  # the ground 0.3 m ahead: flat, or a 5 cm step
    gains[:, 1] = np.where(ahead[:, STEP] > 0, 5.0, 40.0)
    forest = fit_imitation(imitation_features(states, commands, ahead), gains, n_estimators=10, min_samples_leaf=5)
    policy = ImitationSchedule(forest, HAND_TUNED, 1.0, ahead=COMMAND_AND_HEIGHT_NAMES)
    step = np.zeros(len(AHEAD_NAMES))
    step[STEP] = 0.05
    flat = policy.choose_ahead(states[0], 1, tuple(commands[0]), np.zeros(len(AHEAD_NAMES)))
    before_step = policy.choose_ahead(states[0], 1, tuple(commands[0]), step)
    assert before_step.kp_att < 10 < 35 < flat.kp_att
    assert policy.choose_at(states[0], 1, tuple(commands[0])) == flat  # told nothing: nothing changes ahead
    with pytest.raises(ValueError, match="lookahead values"):
        policy.choose_ahead(states[0], 1, tuple(commands[0]), (0.0, 0.0))
    again = load_schedule(save_imitation(policy, tmp_path / "lookahead.npz"))
    assert isinstance(again, ImitationSchedule) and again.lookahead and again.feature_names == LOOKAHEAD_FEATURES
    assert again.choose_ahead(states[0], 1, tuple(commands[0]), step) == before_step
    data = dict(np.load(tmp_path / "lookahead.npz"))
    for bad in ((*LOOKAHEAD_FEATURES[:-1], "ground_ahead_9m"), (*LOOKAHEAD_FEATURES, "ground_ahead_0.3m")):
        np.savez(tmp_path / "bad.npz", **dict(data, feature_names=np.array(bad)))  # unknown, or named twice
        with pytest.raises(QFileError, match="made for features"):
            load_schedule(tmp_path / "bad.npz")
    np.savez(tmp_path / "short.npz", **dict(data, feature_names=np.array(LOOKAHEAD_FEATURES[:STEP + 6])))
    with pytest.raises(QFileError, match="inconsistent forest"):  # the forest reads a value the file does not name
        load_schedule(tmp_path / "short.npz")
    present = ImitationSchedule(fit_imitation(decision_features(states, commands), gains, n_estimators=5), HAND_TUNED)
    assert not present.lookahead
    assert present.choose_ahead(states[0], 1, tuple(commands[0]), step) == \
        present.choose_at(states[0], 1, tuple(commands[0]))
