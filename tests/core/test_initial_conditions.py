"""Seeded initial conditions: reproducible bit for bit, clipped as documented, training and test disjoint."""

import math

import numpy as np
import pytest

from hopper_core.robot import initial_conditions as sets
from hopper_core.robot.initial_conditions import (
    DROP_RANGE,
    MAX_TILT,
    TILT_SD,
    InitialCondition,
    sample_initial_conditions,
)


def test_sets_regenerate_bit_for_bit():
    assert sets.test_set() == sets.test_set()
    assert sets.training_set() == sets.training_set()
    assert len(sets.test_set()) == 30
    # and the same as when the committed results were made (a change of seed, order or generator shows here;
    # the first test start is the one of the README's demo table)
    assert sets.test_set()[0] == InitialCondition(roll=0.14401863292401365, pitch=0.09321859940987402,
                                                  drop_height=0.1722636245064278, vx=-0.3391800585646621,
                                                  vy=0.3713983750595835)
    assert sets.test_set()[-1] == InitialCondition(roll=0.2126514626406306, pitch=MAX_TILT,
                                                   drop_height=0.17041375584495208, vx=-1.254769736942297,
                                                   vy=-0.4024289711693083)
    assert sets.training_set(1)[0] == InitialCondition(roll=-0.102719808466603, pitch=-0.3060901202915406,
                                                       drop_height=0.15300744010133305, vx=0.21249497016850272,
                                                       vy=-0.22060951010449178)


def test_training_and_test_sets_are_disjoint():
    assert not set(sets.training_set(100)) & set(sets.test_set())


def test_attitudes_follow_the_documented_distribution_and_clip():
    ics = sample_initial_conditions(4000, seed=7)
    angles = np.array([[ic.roll, ic.pitch] for ic in ics])
    drops = np.array([ic.drop_height for ic in ics])
    assert math.degrees(TILT_SD) == pytest.approx(18.0)
    assert np.abs(angles).max() <= MAX_TILT
    assert np.std(angles) == pytest.approx(TILT_SD, rel=0.08)  # clipping trims the sd a little
    assert DROP_RANGE[0] <= drops.min() and drops.max() <= DROP_RANGE[1]
    assert all(ic.vx == 0.0 and ic.vy == 0.0 for ic in ics)


def test_optional_initial_velocity():
    ics = sample_initial_conditions(200, seed=3, speed_sd=0.3)
    assert np.std([ic.vx for ic in ics]) == pytest.approx(0.3, rel=0.2)


@pytest.mark.parametrize(("field", "value"), [("roll", math.nan), ("drop_height", -0.1), ("pitch", 2.0)])
def test_impossible_initial_conditions_are_rejected(field, value):
    with pytest.raises(ValueError, match="initial"):
        InitialCondition(**{field: value})


def test_a_longer_list_extends_a_shorter_one():
    assert sample_initial_conditions(25, seed=9)[:10] == sample_initial_conditions(10, seed=9)
