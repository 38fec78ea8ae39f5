"""Physical parameters of the hopper: the one place where the robot is described.

Every quantity is SI (m, kg, s, N, N m, rad). The URDF shipped in ``urdf/hopper.urdf`` is rendered
from :data:`DEFAULT_PARAMS` by :func:`hopper_core.robot.model.render_urdf`; a test keeps the two in step, so
change numbers here and run ``make urdf``.

Why these numbers (see docs/robot.md for the longer story):

* Scale follows the public 3D Raibert hoppers that hop stably in rigid-contact engines (10 kg class body,
  0.5-0.6 m leg, 2500-3000 N/m spring, 1 kHz physics). A heavy, wide body and a light leg keep the leg's
  swing from tipping the body in flight, as on Raibert's machines.
* The hip sits at the body's centre of mass, so stance attitude torques do not also push the body sideways.
* Stance time is about pi * sqrt(m / k) = 0.19 s; the flight at the default 0.12 m foot clearance is about
  0.31 s, so a 5 s episode holds about ten bounds (ten gain decisions).
* Stroke 0.25 m: the worst drop in the initial-condition sets (0.25 m foot clearance) compresses the leg by
  about 0.19 m, so the stop is never hit in normal hopping.
* Friction 1.0: the stance attitude servo at the hand-tuned gains stays inside the friction cone.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace


@dataclass(frozen=True)
class HopperParams:
    """Robot and world parameters in SI units. Frozen: make variants with :meth:`with_changes`."""

    # --- body (a box; the hip joint is at its centre of mass) ---
    body_mass: float = 10.0  # kg
    body_size: tuple[float, float, float] = (0.6, 0.6, 0.1)  # m, x y z extents of the box

    # --- hip: two revolute joints, roll (about body x) then pitch (about the rolled y axis) ---
    hip_link_mass: float = 0.05  # kg, the small gimbal link between the roll and pitch joints
    hip_limit: float = math.pi / 4  # rad, +- range of both hip joints (as on the original robot)
    hip_torque_limit: float = 20.0  # N m, most torque the hip velocity servo may use
    hip_velocity_limit: float = 8.0  # rad/s, fastest hip joint speed the servo may command

    # --- leg: an upper housing on the hip and a lower rod sliding in it (prismatic) ---
    leg_length: float = 0.6  # m, hip centre to foot centre at full extension
    leg_stroke: float = 0.25  # m, compression travel of the prismatic joint
    thigh_mass: float = 0.5  # kg, housing, centre of mass thigh_length/2 below the hip
    thigh_length: float = 0.3  # m, housing length below the hip
    shin_mass: float = 0.15  # kg, lower rod plus foot
    shin_com_height: float = 0.1  # m, shin centre of mass above the foot centre
    foot_radius: float = 0.03  # m, sphere foot

    # --- leg spring, acting along the prismatic joint every physics step ---
    spring_stiffness: float = 3000.0  # N/m
    spring_damping: float = 10.0  # N s/m
    spring_preload: float = 5.0  # N, holds the leg on its stop in flight
    thrust_limit: float = 200.0  # N, most extension force the leg actuator may add in stance

    # --- contact and world ---
    foot_friction: float = 1.0  # lateral (Coulomb) friction coefficient, foot and ground
    gravity: float = 9.81  # m/s^2
    physics_rate_hz: float = 1000.0  # physics steps per second

    # --- fall detection ---
    fall_tilt: float = math.radians(60.0)  # rad, body tilt (angle of body z from vertical) that counts as a fall

    # --- sensing (runtime-changeable; an attitude bias models a worn IMU) ---
    imu_roll_bias: float = 0.0  # rad, added to the roll the controller is given
    imu_pitch_bias: float = 0.0  # rad, added to the pitch the controller is given

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot, kg."""
        return self.body_mass + self.hip_link_mass + self.thigh_mass + self.shin_mass

    @property
    def time_step(self) -> float:
        """Physics step, s."""
        return 1.0 / self.physics_rate_hz

    @property
    def step_ns(self) -> int:
        """Physics step, integer nanoseconds."""
        return round(1e9 / self.physics_rate_hz)

    @property
    def nominal_stance_time(self) -> float:
        """Half a period of the mass on the leg spring, s: the stance time of a lossless bounce."""
        return math.pi * math.sqrt(self.total_mass / self.spring_stiffness)

    def with_changes(self, **changes: float) -> HopperParams:
        """A copy with some fields changed, validated."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown hopper parameter(s): {', '.join(sorted(unknown))}")
        new = replace(self, **changes)
        new.validate()
        return new

    def validate(self) -> None:
        """Raise ValueError naming the first parameter that is not physical."""
        for name, value in asdict(self).items():
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if not math.isfinite(v):
                    raise ValueError(f"hopper parameter {name} must be finite, got {value!r}")
        positive = [
            "body_mass", "hip_link_mass", "hip_limit", "hip_torque_limit", "hip_velocity_limit",
            "leg_length", "leg_stroke", "thigh_mass", "thigh_length", "shin_mass", "foot_radius",
            "spring_stiffness", "gravity", "physics_rate_hz", "fall_tilt",
        ]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"hopper parameter {name} must be > 0, got {getattr(self, name)!r}")
        for name in ["spring_damping", "spring_preload", "thrust_limit", "foot_friction"]:
            if getattr(self, name) < 0:
                raise ValueError(f"hopper parameter {name} must be >= 0, got {getattr(self, name)!r}")
        if min(self.body_size) <= 0:
            raise ValueError(f"hopper parameter body_size must be positive, got {self.body_size!r}")
        if self.leg_stroke + self.foot_radius >= self.leg_length:
            raise ValueError("leg_stroke + foot_radius must be shorter than leg_length")
        if self.thigh_length >= self.leg_length - self.leg_stroke:
            raise ValueError("thigh_length must leave room for the stroke inside leg_length")


DEFAULT_PARAMS = HopperParams()
