"""Plain data passed between the simulation, the controller and the episode runner (no PyBullet here)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What the robot's sensors report at one instant (world = REP-105 ``odom``, body = ``base_link``).

    Attributes:
        time: simulated time since reset, s.
        position: base position in the world, m (3,).
        orientation: base orientation as an (x, y, z, w) quaternion, body to world.
        linear_velocity: base velocity in the body frame, m/s (3,) (REP-105: odometry twist is in base_link).
        angular_velocity: base angular velocity in the body frame, rad/s (3,) (what a gyro measures).
        joint_positions: hip_roll (rad), hip_pitch (rad), leg compression (m).
        joint_velocities: their rates, rad/s and m/s.
    """

    time: float
    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray

    @cached_property
    def rotation(self) -> np.ndarray:
        """Body-to-world rotation matrix (3, 3)."""
        return quaternion_to_matrix(self.orientation)

    @cached_property
    def world_velocity(self) -> np.ndarray:
        """Base velocity in the world frame, m/s (3,)."""
        return self.rotation @ self.linear_velocity

    @property
    def roll_pitch_yaw(self) -> tuple[float, float, float]:
        """Body attitude as fixed-axis x-y-z (roll, pitch, yaw) angles, rad."""
        return quaternion_to_rpy(self.orientation)

    @property
    def tilt(self) -> float:
        """Angle between the body z axis and the world vertical, rad."""
        return math.acos(max(-1.0, min(1.0, float(self.rotation[2, 2]))))


@dataclass(frozen=True)
class JointCommand:
    """Actuator commands for one control tick.

    The hips are velocity servos (rad/s, as in the report); the leg actuator adds an extension force
    (N, >= 0) on top of the spring, which the simulation applies by itself.
    """

    hip_roll_velocity: float = 0.0
    hip_pitch_velocity: float = 0.0
    leg_thrust: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.hip_roll_velocity, self.hip_pitch_velocity, self.leg_thrust])

    @classmethod
    def from_array(cls, values: np.ndarray) -> JointCommand:
        values = np.asarray(values, dtype=float)
        if values.shape != (3,):
            raise ValueError(f"a joint command has 3 values (hip_roll, hip_pitch, leg), got shape {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"a joint command must be finite, got {values.tolist()}")
        return cls(float(values[0]), float(values[1]), float(values[2]))


def ns_to_seconds(ns: int) -> float:
    """The one conversion from integer nanoseconds to float seconds used everywhere (bit-identical results)."""
    return ns * 1e-9


SAFE_COMMAND = JointCommand()
"""Hips held still, no thrust: the spring alone carries the robot."""


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of an (x, y, z, w) unit quaternion."""
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_to_rpy(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of an (x, y, z, w) quaternion, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, w = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rpy_to_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(x, y, z, w) quaternion of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )
