"""tools/nudged_gains.py: the nudged gain vectors and the replay of a recorded schedule, checked by hand."""

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.control.policy import ReplayPolicy

from .tools_loader import tool

nudged_tool = tool("nudged_gains")

BEST = Gains(0.04, 10.0, 0.05)


def test_each_nudge_moves_one_gain_by_its_fraction_and_the_best_gains_come_first():
    variants = nudged_tool.nudged(BEST, (0.01, 0.02))
    assert next(iter(variants)) == "best" and variants["best"] == BEST
    assert len(variants) == 1 + 2 * 3 * 2
    assert variants["kp_att+1.0%"] == Gains(0.04, 10.1, 0.05)
    assert variants["k_foot-2.0%"].k_foot == pytest.approx(0.0392)
    for name, gains in list(variants.items())[1:]:
        moved = np.flatnonzero(~np.isclose(gains.as_array(), BEST.as_array(), rtol=1e-12))
        assert len(moved) == 1, name


def test_a_recorded_schedule_is_played_again_bound_by_bound_and_nudged_as_the_best_gains_are():
    played = ReplayPolicy([Gains(0.1, 20.0, 0.5), Gains(0.2, 30.0, 0.6)])
    state = np.zeros(6)
    assert [played.choose(state, b) for b in range(3)] == [Gains(0.1, 20.0, 0.5), Gains(0.2, 30.0, 0.6),
                                                          Gains(0.2, 30.0, 0.6)]  # past the record: the last
    nudge = nudged_tool.nudged(BEST)["kd_att+2.0%"]
    assert nudged_tool.scaled(Gains(0.1, 20.0, 0.5), BEST, nudge).as_array() == pytest.approx([0.1, 20.0, 0.51])
    assert nudged_tool.scaled(BEST, BEST, BEST) == BEST


def test_an_empty_record_is_refused_by_name():
    with pytest.raises(ValueError, match="ReplayPolicy needs at least one"):
        ReplayPolicy([])
