"""tools/schedule_headroom.py's summary of a (gains x starts) table, on a table small enough to check by hand."""

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains

from .tools_loader import tool

headroom_tool = tool("schedule_headroom")


def test_headroom_separates_better_fixed_gains_from_choosing_by_start():
    gains = [HAND_TUNED, Gains(0.1, 10.0, 0.6), Gains(0.05, 20.0, 0.1)]
    totals = np.array([[500.0, 100.0, 400.0],    # hand-tuned: falls on start 1
                       [490.0, 480.0, 405.0],    # best fixed: avoids that fall
                       [499.0, 90.0, 300.0]])
    fallen = np.array([[False, True, False], [False, False, False], [False, True, True]])
    s = headroom_tool.headroom(totals, fallen, gains)
    assert s["atr_hand_tuned"] == 1000.0 / 3 and s["falls_hand_tuned"] == 1
    assert s["best_fixed_on_grid"] == {"k_foot": 0.1, "kp_att": 10.0, "kd_att": 0.6}
    assert s["atr_best_fixed_on_grid"] == 1375.0 / 3
    assert s["atr_per_start_oracle"] == (500.0 + 480.0 + 405.0) / 3
    assert s["falls_per_start_oracle"] == 0 and s["hand_tuned_falls_avoidable"] == 1
    assert s["starts_where_every_gain_vector_falls"] == 0
    assert s["oracle_minus_hand_tuned_on_fall_starts"] == 380.0 / 3
    assert s["oracle_minus_hand_tuned_elsewhere"] == 5.0 / 3


def test_the_oracle_may_choose_a_falling_vector_that_scores_best():
    gains = [HAND_TUNED, Gains(0.1, 10.0, 0.6)]
    totals = np.array([[300.0], [200.0]])
    fallen = np.array([[True], [False]])  # the hand-tuned gains fall late but score more
    s = headroom_tool.headroom(totals, fallen, gains)
    assert s["falls_per_start_oracle"] == 1 and s["starts_where_every_gain_vector_falls"] == 0


def test_the_grid_holds_the_hand_tuned_gains():
    assert HAND_TUNED in headroom_tool.grid() and len(headroom_tool.grid()) == 168
