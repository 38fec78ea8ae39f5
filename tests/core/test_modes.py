"""A schedule over told context modes: which row it plays, its file, and the coordinate search that fills it."""

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.learning.fqi import load_schedule
from hopper_core.learning.modes import (
    PATCH_SPEED_TESTS,
    PATCH_TESTS,
    ModeSchedule,
    ModeTest,
    coordinate_search,
    mode_index,
    save_modes,
    told_values,
)
from hopper_core.learning.qfunction import QFileError
from hopper_core.task.lookahead import AHEAD_NAMES

LEVELS = [(0.0, 0.04, 0.1, 0.18), (10.0, 25.0, 45.0), (0.05, 0.3, 0.7)]


def told(**values: float) -> np.ndarray:
    ahead = np.zeros(len(AHEAD_NAMES))
    for name, value in values.items():  # friction_ahead_0_6m: friction_ahead_0.6m
        kind, distance = name.split("_ahead_")
        ahead[AHEAD_NAMES.index(f"{kind}_ahead_{distance.replace('_', '.')}")] = value
    return ahead


def table_of(*rows: tuple[float, float, float]) -> np.ndarray:
    return np.array(rows, dtype=float)


def test_the_patch_tests_tell_clear_ground_a_patch_ahead_on_it_and_leaving_it_apart():
    ahead = np.vstack([told(), told(friction_ahead_0_6m=-0.9), told(friction_ahead_0m=-0.9, friction_ahead_0_3m=-0.9),
                       told(friction_ahead_0m=-0.9), told(friction_ahead_0_15m=-0.1)])
    states = np.zeros((5, 6))
    slow, fast = (told_values(states, np.tile(command, (5, 1)), ahead) for command in ([0.7, 0.0], [0.0, 1.1]))
    assert mode_index(PATCH_TESTS, slow).tolist() == [0, 2, 3, 1, 0]  # a small drop is not a patch
    assert mode_index(PATCH_SPEED_TESTS, slow).tolist() == [0, 2, 3, 1, 0]
    assert mode_index(PATCH_SPEED_TESTS, fast).tolist() == [4, 6, 7, 5, 4]  # 1.1 m/s along y is fast
    schedule = ModeSchedule(PATCH_TESTS, table_of((0.1, 25, 0.3), (0.18, 25, 0.3), (0.0, 25, 0.3), (0.04, 10, 0.7)))
    state = np.zeros(6)
    assert schedule.choose_ahead(state, 3, (0.8, 0.0), ahead[1]) == Gains(0.0, 25.0, 0.3)
    assert schedule.choose_ahead(state, 3, (0.8, 0.0), ahead[2]) == Gains(0.04, 10.0, 0.7)
    assert schedule.choose_at(state, 3, (0.8, 0.0)) == Gains(0.1, 25.0, 0.3)  # told nothing: clear ground
    with pytest.raises(ValueError, match="lookahead values expected"):
        schedule.choose_ahead(state, 3, (0.8, 0.0), (0.0,) * 7)


def test_tests_may_ask_about_the_state_and_the_steps_ahead():
    from hopper_core.learning.modes import STEP_TESTS

    ahead = np.vstack([told(), told(ground_ahead_0_3m=0.04), told(ground_ahead_0_6m=-0.03),
                       told(ground_ahead_0_15m=0.03, ground_ahead_0_6m=-0.03), told(ground_ahead_0_15m=0.003)])
    states = np.zeros((5, 6))
    assert mode_index(STEP_TESTS, told_values(states, np.zeros((5, 2)), ahead)).tolist() == [0, 1, 2, 3, 0]
    slowing = ModeTest(("speed_error_x",), -0.07)
    states[:, 0] = [0.0, -0.1, 0.5, -0.2, 0.6]  # forward speed against a command of 0.5 m/s
    answers = mode_index((slowing,), told_values(states, np.tile([0.5, 0.0], (5, 1)), ahead))
    assert answers.tolist() == [1, 1, 0, 1, 0]
    schedule = ModeSchedule((slowing,), table_of((0.1, 25, 0.3), (0.0, 10, 0.3)))
    assert schedule.choose_at(states[1], 2, (0.5, 0.0)) == Gains(0.0, 10.0, 0.3)
    assert schedule.choose(states[2], 2) == Gains(0.1, 25.0, 0.3)  # told no command, 0.5 m/s is no slowing


def test_bad_tests_and_tables_are_refused_naming_the_problem():
    with pytest.raises(ValueError, match="value names from"):
        ModeTest(("friction_ahead_9m",), -0.3)
    with pytest.raises(ValueError, match="finite threshold"):
        ModeTest(("friction_ahead_0m",), float("nan"))
    with pytest.raises(ValueError, match=r"\(4, 3\) table"):
        ModeSchedule(PATCH_TESTS, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="safe ranges"):
        ModeSchedule(PATCH_TESTS, np.tile([0.1, 500.0, 0.3], (4, 1)))


def test_a_mode_schedule_file_plays_the_same_gains_and_bad_files_are_refused(tmp_path):
    schedule = ModeSchedule(PATCH_SPEED_TESTS, np.vstack([
        table_of((0.1, 25, 0.3), (0.18, 25, 0.3), (0.0, 25, 0.3), (0.04, 10, 0.7))] * 2))
    again = load_schedule(save_modes(schedule, tmp_path / "modes.npz", provenance="a test"))
    assert isinstance(again, ModeSchedule) and again.tests == schedule.tests
    np.testing.assert_array_equal(again.table, schedule.table)
    assert again.choose_at(np.zeros(6), 1, (1.2, 0.0)) == Gains(0.1, 25.0, 0.3)
    data = dict(np.load(tmp_path / "modes.npz"))
    for change, message in (({"table": np.full((8, 3), np.nan)}, "finite"), ({"version": np.array(99)}, "format"),
                            ({"test_names": np.array(["friction_ahead_0m|nope", "x", "y"])}, "value names from"),
                            ({"test_above": np.array([True])}, "one threshold and direction per test")):
        np.savez(tmp_path / "bad.npz", **{**data, **change})
        with pytest.raises(QFileError, match=message):
            load_schedule(tmp_path / "bad.npz")
    np.savez(tmp_path / "bare.npz", kind=np.array("modes"), table=schedule.table)
    with pytest.raises(QFileError, match="missing test_above, test_names, test_threshold, version"):
        load_schedule(tmp_path / "bare.npz")


def test_coordinate_search_finds_each_mode_s_best_levels_and_keeps_no_change_worth_less_than_the_margin():
    """A score whose best table is known: each mode's row is scored by its distance from that mode's target, per
    episode with paired noise; mode 1's target differs from the start by a hair (below the margin)."""
    target = table_of((0.1, 25, 0.3), (0.1, 10, 0.3), (0.0, 10, 0.7), (0.18, 45, 0.05))
    weights = np.array([10_000.0, 1.0, 100.0])
    noise = np.random.default_rng(0).normal(0.0, 5.0, 200)
    calls = []

    def score(schedule: ModeSchedule) -> np.ndarray:
        calls.append(schedule.table.copy())
        cost = (((schedule.table - target) ** 2 * weights).sum(axis=1) * [1.0, 0.001, 1.0, 1.0]).sum()
        return 400.0 - cost + noise

    start = ModeSchedule(PATCH_TESTS, np.tile([0.1, 25.0, 0.3], (4, 1)))
    found, steps = coordinate_search(score, start, LEVELS, margin=2.0)
    expected = target.copy()
    expected[1] = start.table[1]  # kp_att 10 is worth 0.225 in mode 1: less than the margin
    np.testing.assert_array_equal(found.table, expected)
    kept = [s for s in steps if s.kept]
    assert {s.mode for s in kept} == {2, 3} and all(s.diff > 2.0 for s in kept)
    assert len(calls) == 1 + len(steps)  # the start, then each row tried once
    assert all(not s.kept for s in steps if s.mode in (0, 1))
    with pytest.raises(ValueError, match="levels for 3 gains"):
        coordinate_search(score, start, LEVELS[:2])



def test_the_shipped_ground_schedule_loads_as_a_mode_schedule_over_the_patches():
    from pathlib import Path

    import hopper_bringup

    shipped = load_schedule(Path(hopper_bringup.__file__).parent / "schedules" / "ground-modes.npz")
    assert isinstance(shipped, ModeSchedule) and shipped.tests == PATCH_TESTS and shipped.table.shape == (4, 3)
