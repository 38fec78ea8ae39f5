"""Seeded initial conditions and the fixed training and test sets.

An episode starts with the robot in the air, the leg fully extended and aligned with the body (hip angles
zero), then released. What varies is the body attitude, the drop height and, optionally, a horizontal
velocity. Roll and pitch are drawn from N(0, (2 pi / 20)^2) as in the original code (sd 18 deg) and clipped
to +- ``MAX_TILT`` each; beyond that the body starts close to the fall limit and the case says more about
the clip than about the controller.

The fixed training and test sets also throw the robot sideways at release (each horizontal velocity
component ~ N(0, 0.5^2) m/s). Without it the hand-tuned gains score 499.5 of 500 on the test starts with no fall,
which leaves a scheduler nothing to learn; the report's hand-tuned controller scored 413.73, so its task
was harder than a gentle drop too. docs/robot.md has the measurements behind this choice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

TILT_SD = 2 * math.pi / 20  # rad (18 deg), sd of the initial roll and of the initial pitch
MAX_TILT = math.radians(45.0)  # rad, clip of each of roll and pitch
DROP_RANGE = (0.15, 0.3)  # m, foot clearance above the ground at release, uniform
SET_SPEED_SD = 0.5  # m/s, sd of each horizontal velocity component in the training and test sets

TRAIN_SEED = 20_240_501
TEST_SEED = 20_240_502
N_TRAIN = 10  # the report: 10 initial conditions, each run with 10 random controllers
N_TEST = 30  # the report's test set size


@dataclass(frozen=True)
class InitialCondition:
    """Where and how the robot is released (angles rad, heights m, speeds m/s)."""

    roll: float = 0.0
    pitch: float = 0.0
    drop_height: float = 0.1  # foot clearance above the ground
    vx: float = 0.0
    vy: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("roll", "pitch", "drop_height", "vx", "vy", "yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"initial condition {name} must be finite, got {getattr(self, name)!r}")
        if self.drop_height < 0:
            raise ValueError(f"initial condition drop_height must be >= 0, got {self.drop_height!r}")
        if abs(self.roll) >= math.pi / 2 or abs(self.pitch) >= math.pi / 2:
            raise ValueError("initial roll and pitch must lie within +-90 deg")

    @property
    def tilt(self) -> float:
        """Angle of the body z axis from vertical, rad."""
        return math.acos(math.cos(self.roll) * math.cos(self.pitch))


def _draw(rng: np.random.Generator, tilt_sd: float, max_tilt: float, drop_range: tuple[float, float],
          speed_sd: float) -> InitialCondition:
    """The next condition from ``rng`` (always the same number of draws of each kind, in the same order)."""
    roll, pitch = np.clip(rng.normal(0.0, tilt_sd, size=2), -max_tilt, max_tilt)
    drop = rng.uniform(*drop_range)
    vx, vy = rng.normal(0.0, speed_sd, size=2) if speed_sd > 0 else (0.0, 0.0)
    return InitialCondition(roll=float(roll), pitch=float(pitch), drop_height=float(drop), vx=float(vx), vy=float(vy))


def sample_initial_conditions(
    n: int,
    seed: int | Sequence[int],
    tilt_sd: float = TILT_SD,
    max_tilt: float = MAX_TILT,
    drop_range: tuple[float, float] = DROP_RANGE,
    speed_sd: float = 0.0,
) -> list[InitialCondition]:
    """``n`` initial conditions drawn from a generator seeded with ``seed`` (same seed, same list).

    Conditions are drawn one after another, so the first ``k`` of ``n`` are the ``k`` of a shorter list.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    return [_draw(rng, tilt_sd, max_tilt, drop_range, speed_sd) for _ in range(n)]


class ConditionStream:
    """Condition ``i`` of ``sample_initial_conditions(i + 1, seed, ...)`` without drawing the ``i`` before it
    again: asked for increasing indices (one per episode), each costs one draw; only an index behind the
    last one asked starts the generator over."""

    def __init__(self, seed: int | Sequence[int], tilt_sd: float = TILT_SD, max_tilt: float = MAX_TILT,
                 drop_range: tuple[float, float] = DROP_RANGE, speed_sd: float = 0.0) -> None:
        self._seed = seed
        self._shape = (tilt_sd, max_tilt, drop_range, speed_sd)
        self.draws = 0  # conditions drawn so far (over restarts): what an episode costs
        self._restart()

    def _restart(self) -> None:
        self._rng = np.random.default_rng(self._seed)
        self._index, self._last = -1, None

    def __getitem__(self, index: int) -> InitialCondition:
        if index < 0:
            raise IndexError(f"condition index must be >= 0, got {index}")
        if index < self._index:
            self._restart()
        while self._index < index:
            self._last = _draw(self._rng, *self._shape)
            self._index += 1
            self.draws += 1
        assert self._last is not None
        return self._last


def training_set(n: int = N_TRAIN) -> list[InitialCondition]:
    """The fixed training conditions."""
    return sample_initial_conditions(n, TRAIN_SEED, speed_sd=SET_SPEED_SD)


def training_stream() -> ConditionStream:
    """The training conditions as an endless stream (condition i = ``training_set(i + 1)[i]``)."""
    return ConditionStream(TRAIN_SEED, speed_sd=SET_SPEED_SD)


def test_set() -> list[InitialCondition]:
    """The fixed 30 test conditions, disjoint from the training set."""
    return sample_initial_conditions(N_TEST, TEST_SEED, speed_sd=SET_SPEED_SD)


ConditionSet = Literal["test", "train", "random", "fixed"]
"""Where episodes start: the fixed test set (cycled), the training stream, seeded draws, or one fixed start."""
CONDITION_SETS: tuple[ConditionSet, ...] = get_args(ConditionSet)


class Starts:
    """The start of episode-index ``i`` for each of :data:`CONDITION_SETS` (a runner keeps one: its training
    stream then costs one draw per episode)."""

    def __init__(self) -> None:
        self._training = training_stream()
        self._test = test_set()

    def __call__(self, kind: ConditionSet, index: int, seed: int = 0, fixed: InitialCondition | None = None
                 ) -> InitialCondition:
        if kind == "test":
            return self._test[index % len(self._test)]
        if kind == "train":
            return self._training[index]
        if kind == "random":  # start i draws from (seed, i): independent of the others
            return sample_initial_conditions(1, [seed, index], speed_sd=SET_SPEED_SD)[0]
        if kind == "fixed":
            return fixed if fixed is not None else InitialCondition()
        raise ValueError(f"conditions must be one of {CONDITION_SETS}, got {kind!r}")


test_set.__test__ = False  # type: ignore[attr-defined]  # a data set, not a test, for pytest's collector
