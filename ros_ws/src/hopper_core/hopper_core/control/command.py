"""Speed commands that change over an episode: steps and ramps of the desired horizontal velocity.

A :class:`SpeedProfile` is a list of set points ``(time s, vx m/s, vy m/s)`` along odom x and y: the command holds
each set point from its time on, reaching it by a linear ramp of ``ramp_s`` from the value before (0 s: a step).
Before the first set point the command is (0, 0). Nothing here imports PyBullet or ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

MAX_SPEED = 2.0
"""m/s, the largest speed command a profile may hold (the controller's foot placement is tuned up to it)."""


@dataclass(frozen=True)
class SpeedProfile:
    """Set points of the speed command, in time order, and the ramp time into each."""

    points: tuple[tuple[float, float, float], ...] = ()
    ramp_s: float = 0.0

    def __post_init__(self) -> None:
        times = [t for t, _, _ in self.points]
        if any(not all(math.isfinite(v) for v in p) for p in self.points) or times != sorted(times) \
                or any(t < 0 for t in times):
            raise ValueError(f"speed set points must be finite, at times >= 0 in order, got {self.points!r}")
        if any(math.hypot(vx, vy) > MAX_SPEED + 1e-9 for _, vx, vy in self.points):
            raise ValueError(f"a speed command is at most {MAX_SPEED} m/s, got {self.points!r}")
        if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise ValueError(f"ramp_s must be >= 0, got {self.ramp_s!r}")

    @classmethod
    def constant(cls, vx: float, vy: float = 0.0) -> SpeedProfile:
        return cls(((0.0, vx, vy),))

    def at(self, time: float) -> tuple[float, float]:
        """The commanded (vx, vy) at ``time`` s."""
        before = (0.0, 0.0)
        for t, vx, vy in self.points:
            if time < t:
                break
            if self.ramp_s > 0 and time < t + self.ramp_s:
                share = (time - t) / self.ramp_s
                return (before[0] + share * (vx - before[0]), before[1] + share * (vy - before[1]))
            before = (vx, vy)
        return before

    @property
    def top_speed(self) -> float:
        return max((math.hypot(vx, vy) for _, vx, vy in self.points), default=0.0)


def profile_from_list(points: Sequence[Sequence[float]], ramp_s: float = 0.0) -> SpeedProfile:
    """A profile from plain lists (a YAML file's ``[[t, vx, vy], ...]``)."""
    return SpeedProfile(tuple((float(t), float(vx), float(vy)) for t, vx, vy in points), float(ramp_s))
