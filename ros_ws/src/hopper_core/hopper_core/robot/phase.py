"""Gait phase detection from leg compression, debounced, with gait events and a bound counter.

Contact is inferred the way a real hopper does it, from the leg sensor: the foot is on the ground when the
spring is compressed by more than ``contact_threshold``. Right after liftoff the rod can bounce off its stop
and at touchdown the foot can skip; a phase therefore has to last ``min_phase_time`` before the detector
accepts the opposite phase. Events, at most one of each per update:

* ``touchdown``: FLIGHT -> STANCE.
* ``bottom``: in stance, the leg stops compressing and starts extending (thrust starts here).
* ``liftoff``: STANCE -> FLIGHT; the bound counter counts these.
* ``apex``: in flight, the body's vertical velocity turns from up to down (after a drop: the first update).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class Phase(enum.IntEnum):
    FLIGHT = 0
    STANCE = 1


TOUCHDOWN = "touchdown"
BOTTOM = "bottom"
LIFTOFF = "liftoff"
APEX = "apex"


_TIME_TOLERANCE = 1e-9  # s; phase times are multiples of the control period, compared without rounding noise


@dataclass(frozen=True)
class PhaseConfig:
    contact_threshold: float = 0.003  # m of spring compression that means the foot bears load
    min_phase_time: float = 0.03  # s a phase must last before the opposite one is accepted


@dataclass
class PhaseDetector:
    """Tracks FLIGHT / STANCE and reports events; call :meth:`update` once per control tick."""

    config: PhaseConfig = field(default_factory=PhaseConfig)
    phase: Phase = Phase.FLIGHT
    bounds: int = 0  # liftoffs so far
    phase_start: float = 0.0  # s, when the current phase began
    last_stance_duration: float | None = None
    bottomed: bool = False  # the leg has started extending in this stance
    _apexed: bool = False

    def reset(self, time: float = 0.0) -> None:
        """Back to FLIGHT at ``time`` with no bounds counted (the robot is released in the air)."""
        self.phase = Phase.FLIGHT
        self.bounds = 0
        self.phase_start = time
        self.last_stance_duration = None
        self.bottomed = False
        self._apexed = False

    def update(self, time: float, leg_compression: float, leg_velocity: float, vertical_velocity: float) -> set[str]:
        """Advance with one sample; returns the events that happened since the last sample.

        ``leg_velocity`` is the compression rate (m/s, > 0 while compressing); ``vertical_velocity`` is the
        body's (m/s, > 0 going up).
        """
        events: set[str] = set()
        loaded = leg_compression > self.config.contact_threshold
        settled = time - self.phase_start >= self.config.min_phase_time - _TIME_TOLERANCE
        if self.phase is Phase.FLIGHT:
            if loaded and settled:
                self.phase, self.phase_start = Phase.STANCE, time
                self.bottomed = False
                events.add(TOUCHDOWN)
            elif not self._apexed and vertical_velocity <= 0.0:
                self._apexed = True
                events.add(APEX)
        else:
            if not loaded and settled:
                self.last_stance_duration = time - self.phase_start
                self.phase, self.phase_start = Phase.FLIGHT, time
                self._apexed = vertical_velocity <= 0.0  # a liftoff with no upward speed has no apex
                self.bounds += 1
                events.add(LIFTOFF)
            elif not self.bottomed and leg_velocity < 0.0:
                self.bottomed = True
                events.add(BOTTOM)
        return events
