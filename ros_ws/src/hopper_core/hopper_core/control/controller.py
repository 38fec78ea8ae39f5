"""Raibert's three-part hopping controller: foot placement, stance attitude servo, thrust for height.

Pure Python and numpy; it sees only sensor data (:class:`~hopper_core.robot.types.Observation`) and never the
spring force. The scheduled gains (:class:`~hopper_core.control.gains.Gains`) can be swapped at any tick.

Sign conventions (REP-103): roll about x, pitch about y, both positive by the right-hand rule. With the hip
at zero the leg points along -z of the body. The leg's direction in the world is the body's attitude
composed with the hip angles, so while the foot is planted a hip rotation turns the body the other way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.phase import APEX, LIFTOFF, Phase, PhaseConfig, PhaseDetector
from hopper_core.robot.types import JointCommand, Observation


@dataclass(frozen=True)
class ControllerParams:
    """Everything the controller uses besides the scheduled gains (SI units)."""

    desired_velocity: tuple[float, float] = (0.0, 0.0)  # m/s, world x and y
    target_apex_height: float = 0.75  # m, body height at the top of flight (foot clearance ~0.12 m)
    kp_flight: float = 20.0  # 1/s, flight hip servo: hip speed per rad of hip angle error
    kd_flight: float = 0.0  # 1, flight hip servo: hip speed per rad/s of hip speed
    nominal_thrust: float = 40.0  # N, stance thrust before any height feedback
    height_kp: float = 200.0  # N per m of apex height error (last apex)
    height_ki: float = 100.0  # N per m of apex height error, summed over apexes
    max_speed_error: float = 0.5  # m/s, speed error the foot placement acts on at most (per axis)
    speed_ki: float = 0.02  # m per m/s of stride-average speed error, added to a foot offset at each liftoff
    max_foot_bias: float = 0.1  # m, most the integrated foot offset may reach (per axis)
    foot_reach: float = 0.8  # most horizontal foot offset, as a fraction of the leg length
    hip_margin: float = 0.05  # rad kept clear of the hip joint limits
    # robot constants the controller needs (read from HopperParams by from_robot)
    leg_length: float = DEFAULT_PARAMS.leg_length  # m, hip to foot centre at full extension
    hip_limit: float = DEFAULT_PARAMS.hip_limit  # rad
    hip_velocity_limit: float = DEFAULT_PARAMS.hip_velocity_limit  # rad/s
    thrust_limit: float = DEFAULT_PARAMS.thrust_limit  # N
    stance_time_guess: float = DEFAULT_PARAMS.nominal_stance_time  # s, until the first stance is measured
    phase: PhaseConfig = field(default_factory=PhaseConfig)

    @classmethod
    def from_robot(cls, robot: HopperParams, **overrides: object) -> ControllerParams:
        """Controller parameters whose robot constants match ``robot``."""
        return cls(
            leg_length=robot.leg_length,
            hip_limit=robot.hip_limit,
            hip_velocity_limit=robot.hip_velocity_limit,
            thrust_limit=robot.thrust_limit,
            stance_time_guess=robot.nominal_stance_time,
            **overrides,  # type: ignore[arg-type]
        )


def foot_placement(
    velocity: np.ndarray, desired_velocity: np.ndarray, stance_time: float, k_foot: float, max_error: float
) -> np.ndarray:
    """Raibert's foot target relative to the hip, world x and y (m): the neutral point plus a speed correction.

    The speed error is clipped to +-``max_error`` so a large step in the speed command accelerates the robot
    over several bounds instead of tipping it in one.
    """
    error = np.clip(velocity - desired_velocity, -max_error, max_error)
    return velocity * stance_time / 2 + k_foot * error


def hip_angles_for_foot(
    foot_xy: np.ndarray, leg_length: float, body_rotation: np.ndarray, reach: float
) -> tuple[float, float]:
    """Hip (roll, pitch) that put the foot at ``foot_xy`` (world, relative to the hip) for a leg this long.

    The offset is clipped to ``reach * leg_length`` so the arcsine's argument stays in [-1, 1].
    """
    limit = reach * leg_length
    norm = float(np.hypot(foot_xy[0], foot_xy[1]))
    if norm > limit:
        foot_xy = foot_xy * (limit / norm)
    x, y = float(foot_xy[0]), float(foot_xy[1])
    down = math.sqrt(max(leg_length**2 - x * x - y * y, 0.0))
    direction_world = np.array([x, y, -down]) / leg_length
    d = body_rotation.T @ direction_world  # leg direction in the body frame
    # body-frame leg direction for hip angles (a, b): (-sin b, cos b sin a, -cos b cos a)
    pitch = math.asin(max(-1.0, min(1.0, -float(d[0]))))
    roll = math.atan2(float(d[1]), -float(d[2]))
    return roll, pitch


def attitude_servo(attitude: np.ndarray, rate: np.ndarray, gains: Gains) -> np.ndarray:
    """Stance hip speeds (roll, pitch) that turn the body upright: the planted leg is the lever."""
    return gains.kp_att * attitude + gains.kd_att * rate


class RaibertController:
    """State + gains in, joint commands out, at one control tick per :meth:`step`."""

    def __init__(self, params: ControllerParams | None = None, gains: Gains = HAND_TUNED) -> None:
        self.params = params if params is not None else ControllerParams()
        self.gains = gains
        self.speed_command: np.ndarray | None = None
        self.detector = PhaseDetector(self.params.phase)
        self.reset()

    def reset(self, time: float = 0.0) -> None:
        """Forget the gait history (call at every episode start)."""
        self.detector.reset(time)
        self.stance_time = self.params.stance_time_guess
        self.height_error_sum = 0.0
        self.thrust = self.params.nominal_thrust
        self.last_apex_height: float | None = None
        self.foot_bias = np.zeros(2)
        self._last_liftoff: tuple[float, np.ndarray] | None = None

    def set_gains(self, gains: Gains) -> None:
        self.gains = gains

    def set_speed_command(self, velocity: tuple[float, float] | None) -> None:
        """Track this (vx, vy) from now on instead of ``params.desired_velocity`` (None: back to that)."""
        self.speed_command = None if velocity is None else np.array(velocity, dtype=float)

    @property
    def desired_velocity(self) -> np.ndarray:
        """The speed the controller tracks now, m/s along world x and y."""
        return self.speed_command if self.speed_command is not None else np.asarray(self.params.desired_velocity)

    @property
    def phase(self) -> Phase:
        return self.detector.phase

    def step(self, obs: Observation) -> tuple[JointCommand, set[str]]:
        """The command for this tick and the gait events this observation revealed."""
        events = self.observe(obs)
        return self.command(obs), events

    def observe(self, obs: Observation) -> set[str]:
        """Update phase, stance time, height and speed estimates from a new observation; returns the events.

        Does not depend on the gains, so a scheduler may still change them before :meth:`command`.
        """
        q, qd = obs.joint_positions, obs.joint_velocities
        events = self.detector.update(obs.time, float(q[2]), float(qd[2]), float(obs.world_velocity[2]))
        if APEX in events:
            self._regulate_height(float(obs.position[2]))
        if LIFTOFF in events:
            self._integrate_stride_speed(obs)
        if self.detector.last_stance_duration is not None:
            self.stance_time = self.detector.last_stance_duration
        return events

    def command(self, obs: Observation) -> JointCommand:
        """The joint command for the observation last passed to :meth:`observe`, with the gains now in force."""
        p = self.params
        q, qd = obs.joint_positions, obs.joint_velocities
        if self.detector.phase is Phase.FLIGHT:
            foot = foot_placement(
                obs.world_velocity[:2], self.desired_velocity, self.stance_time, self.gains.k_foot, p.max_speed_error,
            ) + self.foot_bias
            lim = p.hip_limit - p.hip_margin
            target = np.clip(
                hip_angles_for_foot(foot, p.leg_length - float(q[2]), obs.rotation, p.foot_reach), -lim, lim
            )
            hip_velocity = p.kp_flight * (target - q[:2]) - p.kd_flight * qd[:2]
            thrust = 0.0
        else:
            roll, pitch, _ = obs.roll_pitch_yaw
            hip_velocity = attitude_servo(np.array([roll, pitch]), obs.angular_velocity[:2], self.gains)
            thrust = self.thrust if self.detector.bottomed else 0.0
        v = p.hip_velocity_limit
        hip_velocity = np.clip(hip_velocity, -v, v)
        return JointCommand(float(hip_velocity[0]), float(hip_velocity[1]), thrust)

    def _integrate_stride_speed(self, obs: Observation) -> None:
        """Integrate the stride-average speed error into a foot offset (removes the steady tracking error)."""
        p = self.params
        position = obs.position[:2].copy()
        if self._last_liftoff is not None:
            t0, x0 = self._last_liftoff
            if obs.time > t0:
                stride_velocity = (position - x0) / (obs.time - t0)
                error = np.clip(stride_velocity - self.desired_velocity, -p.max_speed_error, p.max_speed_error)
                self.foot_bias = np.clip(self.foot_bias + p.speed_ki * error, -p.max_foot_bias, p.max_foot_bias)
        self._last_liftoff = (obs.time, position)

    def _regulate_height(self, apex_height: float) -> None:
        p = self.params
        error = p.target_apex_height - apex_height
        self.last_apex_height = apex_height
        thrust = p.nominal_thrust + p.height_kp * error + p.height_ki * (self.height_error_sum + error)
        if 0.0 <= thrust <= p.thrust_limit:  # anti-windup: integrate only while the thrust is not saturated
            self.height_error_sum += error
        self.thrust = min(p.thrust_limit, max(0.0, thrust))
