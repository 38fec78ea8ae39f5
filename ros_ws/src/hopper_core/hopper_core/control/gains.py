"""The three gains a scheduler sets, with their safe ranges.

Units follow from the velocity-servo hips (the report's choice):

* ``k_foot`` (s): foot placement per unit speed error, x_f = xdot T_st / 2 + k_foot (xdot - xdot_d), m.
* ``kp_att`` (1/s): stance hip speed per radian of body tilt.
* ``kd_att`` (dimensionless): stance hip speed per rad/s of body rotation rate.

With these units the report's hand-tuned gains (0.15, 30, 0.1) hop this robot as they stand; tuning on
the training conditions lowered K_foot to 0.08 (docs/robot.md says how and why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GAIN_NAMES = ("k_foot", "kp_att", "kd_att")

GAIN_RANGES: dict[str, tuple[float, float]] = {
    "k_foot": (0.0, 0.5),
    "kp_att": (0.0, 100.0),
    "kd_att": (0.0, 2.0),
}
"""Closed ranges a gain may take; a scheduler's actions are clipped to them."""


@dataclass(frozen=True)
class Gains:
    """A gain vector (k_foot s, kp_att 1/s, kd_att 1)."""

    k_foot: float
    kp_att: float
    kd_att: float

    def __post_init__(self) -> None:
        for name in GAIN_NAMES:
            value = getattr(self, name)
            low, high = GAIN_RANGES[name]
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"gain {name} must be a finite number, got {value!r}")
            if not low <= value <= high:
                raise ValueError(f"gain {name}={value!r} is outside its safe range [{low}, {high}]")

    def as_array(self) -> np.ndarray:
        return np.array([self.k_foot, self.kp_att, self.kd_att])

    def as_dict(self) -> dict[str, float]:
        """By name, e.g. for a JSON results file."""
        return {name: float(getattr(self, name)) for name in GAIN_NAMES}

    @classmethod
    def from_array(cls, values: np.ndarray) -> Gains:
        values = np.asarray(values, dtype=float)
        if values.shape != (len(GAIN_NAMES),):
            raise ValueError(f"a gain vector has {len(GAIN_NAMES)} values {GAIN_NAMES}, got shape {values.shape}")
        return cls(*(float(v) for v in values))

    @classmethod
    def clipped(cls, values: np.ndarray) -> Gains:
        """The nearest gains inside the safe ranges (non-finite values are rejected, not clipped)."""
        values = np.asarray(values, dtype=float)
        low, high = gain_bounds()
        if values.shape == low.shape and np.all(np.isfinite(values)):
            values = np.clip(values, low, high)
        return cls.from_array(values)


def gain_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the safe ranges, in :data:`GAIN_NAMES` order."""
    low = np.array([GAIN_RANGES[n][0] for n in GAIN_NAMES])
    high = np.array([GAIN_RANGES[n][1] for n in GAIN_NAMES])
    return low, high


HAND_TUNED = Gains(k_foot=0.08, kp_att=30.0, kd_att=0.1)
"""Hand-tuned gains for this robot (see docs/robot.md for how they were found)."""
