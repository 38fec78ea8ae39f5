"""The Raibert law on hand-made observations: formulas, signs, limits, no NaN for any input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hopper_core.control.controller import (
    ControllerParams,
    RaibertController,
    attitude_servo,
    foot_placement,
    hip_angles_for_foot,
)
from hopper_core.control.gains import GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.robot.phase import Phase
from hopper_core.robot.types import Observation, rpy_to_quaternion


def observation(roll=0.0, pitch=0.0, yaw=0.0, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0),
                qd=(0.0, 0.0, 0.0), z=0.8, time=0.0) -> Observation:
    return Observation(time, np.array([0.0, 0.0, z]), rpy_to_quaternion(roll, pitch, yaw), np.array(v, float),
                       np.array(w, float), np.array(q, float), np.array(qd, float))


def test_foot_placement_is_neutral_point_plus_speed_correction():
    # x_f = xdot*T_st/2 + K_foot*(xdot - xdot_d): 0.4*0.2/2 + 0.15*(0.4 - 1.0) = 0.04 - 0.09
    foot = foot_placement(np.array([0.4, -0.2]), np.array([1.0, 0.0]), 0.2, 0.15, max_error=1.0)
    assert foot == pytest.approx([0.04 - 0.09, -0.02 - 0.03])


def test_foot_placement_speed_error_is_clipped():
    foot = foot_placement(np.array([0.0, 0.0]), np.array([3.0, 0.0]), 0.2, 0.1, max_error=0.5)
    assert foot == pytest.approx([-0.05, 0.0])


def test_hip_angles_put_the_foot_where_asked_for_a_level_body():
    roll, pitch = hip_angles_for_foot(np.array([0.1, 0.0]), 0.6, np.eye(3), reach=0.8)
    assert roll == pytest.approx(0.0, abs=1e-12)
    assert pitch == pytest.approx(-math.asin(0.1 / 0.6))  # negative pitch swings the foot forward (+x)
    roll, pitch = hip_angles_for_foot(np.array([0.0, 0.1]), 0.6, np.eye(3), reach=0.8)
    assert roll == pytest.approx(math.atan2(0.1, math.sqrt(0.6**2 - 0.1**2)))
    assert pitch == pytest.approx(0.0, abs=1e-12)


def test_hip_angles_cancel_body_tilt_for_a_vertical_leg():
    rot = observation(roll=0.3).rotation
    roll, pitch = hip_angles_for_foot(np.zeros(2), 0.6, rot, reach=0.8)
    assert roll == pytest.approx(-0.3) and pitch == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(
    x=st.floats(-1e6, 1e6), y=st.floats(-1e6, 1e6), length=st.floats(0.05, 2.0),
    roll=st.floats(-1.5, 1.5), pitch=st.floats(-1.5, 1.5), yaw=st.floats(-3.2, 3.2),
)
def test_hip_angles_are_finite_for_any_foot_target(x, y, length, roll, pitch, yaw):
    rot = observation(roll=roll, pitch=pitch, yaw=yaw).rotation
    angles = hip_angles_for_foot(np.array([x, y]), length, rot, reach=0.8)
    assert all(math.isfinite(a) for a in angles)


def test_stance_attitude_servo_turns_the_body_upright():
    # body rolled +0.1 rad in stance: planted leg is the lever, so the hip rolls positive to roll the body back
    speeds = attitude_servo(np.array([0.1, -0.05]), np.array([0.0, 0.2]), HAND_TUNED)
    assert speeds == pytest.approx([30 * 0.1, 30 * -0.05 + 0.1 * 0.2])


def _stance_controller(gains=HAND_TUNED) -> RaibertController:
    controller = RaibertController(ControllerParams(), gains)
    controller.step(observation(q=(0, 0, 0.0), time=0.0))
    controller.step(observation(q=(0, 0, 0.05), qd=(0, 0, 0.5), v=(0, 0, -1), time=0.05))
    assert controller.phase is Phase.STANCE
    return controller


def test_controller_commands_are_clipped_to_actuator_limits():
    controller = _stance_controller(Gains(0.15, 100.0, 0.1))
    command, _ = controller.step(observation(roll=0.7, q=(0, 0, 0.06), qd=(0, 0, 0.2), time=0.055))
    assert command.hip_roll_velocity == pytest.approx(controller.params.hip_velocity_limit)
    assert command.leg_thrust == 0.0  # still compressing: no thrust before the bottom


def test_thrust_starts_at_bottom_and_stays_within_limits():
    controller = _stance_controller()
    command, events = controller.step(observation(q=(0, 0, 0.1), qd=(0, 0, -0.1), time=0.06))
    assert "bottom" in events
    assert 0.0 < command.leg_thrust <= controller.params.thrust_limit


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(
    values=st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12),
    gains=st.tuples(*(st.floats(*GAIN_RANGES[n]) for n in ("k_foot", "kp_att", "kd_att"))),
)
def test_controller_output_is_finite_and_within_limits_for_any_state(values, gains):
    roll, pitch, yaw = (float(np.clip(v, -1.5, 1.5)) for v in values[:3])
    controller = RaibertController(ControllerParams(), Gains(*gains))
    for t, leg in ((0.0, 0.0), (0.05, 0.05), (0.06, 0.04)):
        obs = observation(roll=roll, pitch=pitch, yaw=yaw, v=values[3:6], w=values[6:9], q=(values[9], values[10], leg),
                          qd=(0.0, 0.0, values[11]), time=t)
        command, _ = controller.step(obs)
        out = command.as_array()
        assert np.all(np.isfinite(out))
        assert np.all(np.abs(out[:2]) <= controller.params.hip_velocity_limit)
        assert 0.0 <= out[2] <= controller.params.thrust_limit


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ((0.15, 30.0, math.nan), "kd_att must be a finite number"),
        ((0.15, 1000.0, 0.1), r"kp_att=1000.0 is outside its safe range \[0.0, 100.0\]"),
        ((-0.1, 30.0, 0.1), "k_foot=-0.1 is outside"),
    ],
)
def test_gains_outside_safe_ranges_are_rejected(values, message):
    with pytest.raises(ValueError, match=message):
        Gains(*values)


def test_clipped_gains_land_inside_the_safe_ranges():
    assert Gains.clipped(np.array([9.0, -5.0, 0.5])) == Gains(GAIN_RANGES["k_foot"][1], 0.0, 0.5)
    with pytest.raises(ValueError, match="finite"):
        Gains.clipped(np.array([np.inf, 1.0, 0.5]))
