"""Every robot parameter takes effect on a reused simulation exactly as on a fresh one (URDF fields included)."""

import math
from dataclasses import fields, replace

import numpy as np
import pytest

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.sim import URDF_FIELDS, HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode

START = InitialCondition(roll=0.2, pitch=-0.15, drop_height=0.2, vx=0.4, vy=-0.3)
CHANGES = {  # one valid change per field that shows within the episode (scaling would break a few constraints,
    # e.g. whole control ticks, or change nothing in 1.5 s: x0.8 of the thrust limit is never reached here)
    "physics_rate_hz": 2000.0,
    "imu_roll_bias": 0.05,
    "imu_pitch_bias": -0.05,
    "body_size": (0.5, 0.55, 0.12),
    "hip_limit": math.radians(8.0),  # the hip range, measured to be ignored on a reused sim (x0.5: 141.8 vs 498.5)
    "leg_length": 0.66,
    "leg_stroke": 0.12,  # short enough for the stop to be hit on landing
    "hip_torque_limit": 4.0,
    "hip_velocity_limit": 3.0,
    "foot_friction": 0.3,
    "thrust_limit": 20.0,  # N: 60 is not reached in these 1.5 s either
    "fall_tilt": math.radians(10.0),  # below the start's tilt: a fall at once (20 deg never fell here)
}


def changed(name: str) -> HopperParams:
    value = CHANGES[name] if name in CHANGES else getattr(DEFAULT_PARAMS, name) * 0.8
    return DEFAULT_PARAMS.with_changes(**{name: value})


def trajectory(robot: HopperParams, sim: HopperSim | None = None) -> np.ndarray:
    config = replace(EpisodeConfig(robot=robot), max_steps=150)
    result = run_episode(START, FixedGainsPolicy(), config, sim=sim, record=True)
    return np.vstack([result.trajectory, [[result.total_reward] * result.trajectory.shape[1]]])


def test_the_urdf_fields_are_the_body_and_not_what_changes_while_running():
    assert {"hip_limit", "body_mass", "body_size", "leg_length", "foot_radius"} <= URDF_FIELDS
    assert not URDF_FIELDS & {"spring_stiffness", "hip_torque_limit", "foot_friction", "gravity", "imu_roll_bias"}


@pytest.mark.parametrize("name", [f.name for f in fields(HopperParams)])
def test_a_changed_parameter_acts_the_same_on_a_reused_simulation_as_on_a_fresh_one(name):
    robot = changed(name)
    with HopperSim(robot) as fresh:
        expected = trajectory(robot, fresh)
    with HopperSim() as reused:
        nominal = trajectory(DEFAULT_PARAMS, reused)  # the healthy robot first, on the same simulation
        assert np.array_equal(trajectory(robot, reused), expected)
        assert np.array_equal(trajectory(DEFAULT_PARAMS, reused), nominal)  # and back
    assert not np.array_equal(expected, nominal)  # the change is visible, so the equalities above say something

