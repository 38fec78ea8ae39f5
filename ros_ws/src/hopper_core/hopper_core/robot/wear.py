"""Wear a user can model: scaled or shifted robot parameters (spring, hip actuators, joint range, mass, IMU bias).

A :class:`WearProfile` changes a :class:`~hopper_core.robot.params.HopperParams` the way a robot wears: factors of
the nominal values, or amounts added to them (:data:`WEAR_ITEMS` names them, with the values a user may give).
``hopper wear --profile`` reads one from text; the scenarios draw a wear level per episode. No PyBullet, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hopper_core.robot.params import HopperParams


@dataclass(frozen=True)
class WearItem:
    """One way a robot wears: which parameter it changes, how, and the values a user may give."""

    field: str  # the HopperParams field
    how: str  # "scale": the nominal value times the given factor; "add": plus the given amount (in ``unit``)
    low: float
    high: float
    text: str  # as a results table names it
    unit: str = ""  # of an added amount ("deg" is converted to rad)


WEAR_ITEMS: dict[str, WearItem] = {
    "spring": WearItem("spring_stiffness", "scale", 0.15, 3.0, "spring stiffness"),  # < 0.14: bottoms out
    "damping": WearItem("spring_damping", "scale", 0.0, 20.0, "spring damping"),
    "hip_torque": WearItem("hip_torque_limit", "scale", 0.02, 2.5, "hip torque limit"),
    "hip_velocity": WearItem("hip_velocity_limit", "scale", 0.05, 2.5, "hip velocity limit"),
    "hip_range": WearItem("hip_limit", "scale", 0.05, 1.9, "hip joint range"),
    "body_mass": WearItem("body_mass", "scale", 0.2, 5.0, "body mass"),
    "payload_kg": WearItem("body_mass", "add", 0.0, 50.0, "payload", "kg"),
    "roll_bias_deg": WearItem("imu_roll_bias", "add", -20.0, 20.0, "IMU roll bias", "deg"),
    "pitch_bias_deg": WearItem("imu_pitch_bias", "add", -20.0, 20.0, "IMU pitch bias", "deg"),
}
"""The wear a user can set (``hopper wear --profile NAME=VALUE,...``): factors of the nominal value, or amounts
added to it. A scaled item is 1 and an added one 0 when unworn."""


@dataclass(frozen=True)
class WearProfile:
    """How the robot changes at the wear point; every field is a :data:`WEAR_ITEMS` entry (unworn by default)."""

    spring: float = 1.0
    damping: float = 1.0
    hip_torque: float = 1.0
    hip_velocity: float = 1.0
    hip_range: float = 1.0
    body_mass: float = 1.0
    payload_kg: float = 0.0
    roll_bias_deg: float = 0.0
    pitch_bias_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, item in WEAR_ITEMS.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and item.low <= value <= item.high):
                raise ValueError(f"wear {name}={value!r} is out of range [{item.low:g}, {item.high:g}]")

    @classmethod
    def parse(cls, text: str) -> WearProfile:
        """From ``"spring=0.8,hip_torque=0.5,pitch_bias_deg=-4"``; raises ValueError naming a bad entry."""
        values: dict[str, float] = {}
        for entry in filter(None, (e.strip() for e in text.split(","))):
            name, equals, value = (part.strip() for part in entry.partition("="))
            if name not in WEAR_ITEMS:
                raise ValueError(f"unknown wear {name!r}; the names are {', '.join(WEAR_ITEMS)}")
            try:
                if not equals:
                    raise ValueError
                values[name] = float(value)
            except ValueError:
                raise ValueError(f"wear {entry!r}: expected NAME=NUMBER, e.g. spring=0.8") from None
        return cls(**values)

    def changes(self) -> dict[str, float]:
        """The worn items and their values (unworn ones left out), in :data:`WEAR_ITEMS` order."""
        unworn = WearProfile()
        return {name: getattr(self, name) for name in WEAR_ITEMS if getattr(self, name) != getattr(unworn, name)}

    def describe(self) -> str:
        """For a title or a table: "spring stiffness x0.8, IMU pitch bias -4 deg" ("no wear" if unworn)."""
        parts = []
        for name, value in self.changes().items():
            item = WEAR_ITEMS[name]
            parts.append(f"{item.text} x{value:g}" if item.how == "scale" else f"{item.text} {value:+g} {item.unit}")
        return ", ".join(parts) or "no wear"

    def scaled(self, level: float) -> WearProfile:
        """Part of the way from no wear (level 0) to this profile (level 1), every item linearly."""
        if not 0.0 <= level <= 1.0:
            raise ValueError(f"a wear level is in [0, 1], got {level!r}")
        unworn = WearProfile()
        return WearProfile(**{name: getattr(unworn, name) + level * (getattr(self, name) - getattr(unworn, name))
                              for name in WEAR_ITEMS})

    def apply(self, params: HopperParams) -> HopperParams:
        """``params`` worn by this profile (scaled items multiply, added items add; degrees become radians)."""
        changed: dict[str, float] = {}
        for name, value in self.changes().items():
            item = WEAR_ITEMS[name]
            current = changed.get(item.field, getattr(params, item.field))
            if item.how == "scale":
                changed[item.field] = current * value
            else:
                changed[item.field] = current + (math.radians(value) if item.unit == "deg" else value)
        return params.with_changes(**changed)


DEFAULT_WEAR = WearProfile(spring=0.7, hip_torque=0.6, roll_bias_deg=3.0)
"""The project's default wear: leg spring stiffness -30%, hip torque limit -40%, a 3 deg IMU roll bias."""
