"""Pushes: horizontal disturbances of the body at given simulated times, part of an episode's configuration.

A push is either a **velocity change** (m/s, world x and y, applied to the whole robot at once, as a sharp kick
would) or a **force impulse** (N s, world x and y, spread evenly over ``duration`` as a force on the body's
centre of mass). Either kind is exact and repeatable: it acts at the first control tick at or after its time,
so the same configuration gives the same trajectory in-process and through the graph in lockstep.

:class:`PushConfig` describes the pushes of every episode: fixed ones, plus ``random_count`` drawn per
episode from a seeded distribution (uniform time in a window, uniform magnitude, uniform heading); episode
``e`` draws from ``(seed, e)``, so an episode's pushes do not depend on which episodes ran before it.

Nothing here imports PyBullet or ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

PushKind = Literal["velocity", "impulse"]
PUSH_KINDS: tuple[PushKind, ...] = ("velocity", "impulse")
PUSH_UNITS = {"velocity": "m/s", "impulse": "N s"}


@dataclass(frozen=True)
class Push:
    """One horizontal push at ``time`` s after release: ``(x, y)`` in m/s (velocity) or N s (impulse)."""

    time: float
    x: float
    y: float
    kind: PushKind = "velocity"
    duration: float = 0.05  # s, over which an impulse is spread (unused for a velocity change)

    def __post_init__(self) -> None:
        for name in ("time", "x", "y", "duration"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"push {name} must be finite, got {getattr(self, name)!r}")
        if self.time < 0:
            raise ValueError(f"push time must be >= 0 s, got {self.time!r}")
        if self.kind not in PUSH_KINDS:
            raise ValueError(f"push kind must be one of {PUSH_KINDS}, got {self.kind!r}")
        if self.duration <= 0:
            raise ValueError(f"push duration must be > 0 s, got {self.duration!r}")

    @property
    def time_ns(self) -> int:
        return round(self.time * 1e9)

    @property
    def size(self) -> float:
        """|(x, y)|, in the push's unit."""
        return math.hypot(self.x, self.y)


def horizontal_push(time: float, vector: tuple[float, float, float], kind: PushKind = "velocity",
                    duration: float = 0.05) -> Push:
    """A push from a 3-vector as a person sends it (``geometry_msgs/Vector3``): horizontal only, so ``z`` must be
    0; raises ValueError saying what is wrong."""
    x, y, z = vector
    if not all(math.isfinite(v) for v in vector) or z != 0.0:
        raise ValueError(f"({x}, {y}, {z}) {PUSH_UNITS[kind]}: pushes are horizontal (z = 0) with finite x and y, "
                         "along odom x and y")
    return Push(time, x, y, kind, duration)


def parse_pushes(text: str, kind: PushKind = "velocity", duration: float = 0.05) -> tuple[Push, ...]:
    """Pushes from ``"T,X,Y; T,X,Y"`` (s, then m/s or N s), e.g. ``"1.0,0.5,0; 2.5,0,-0.8"``; "" is none.

    Raises ValueError naming the entry that cannot be read."""
    pushes = []
    for entry in filter(None, (e.strip() for e in text.split(";"))):
        parts = [p.strip() for p in entry.split(",")]
        try:
            t, x, y = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"push {entry!r}: expected TIME,X,Y (three numbers), e.g. 1.0,0.5,0") from None
        pushes.append(Push(t, x, y, kind, duration))
    return tuple(sorted(pushes, key=lambda p: p.time))


def format_pushes(pushes: Sequence[Push]) -> str:
    """The inverse of :func:`parse_pushes` (kind and duration aside)."""
    return "; ".join(f"{p.time!r},{p.x!r},{p.y!r}" for p in pushes)


@dataclass(frozen=True)
class PushConfig:
    """The pushes of every episode: ``fixed`` ones and ``random_count`` drawn per episode (see the module)."""

    fixed: tuple[Push, ...] = ()
    random_count: int = 0  # random pushes per episode
    random_size: tuple[float, float] = (0.5, 1.0)  # uniform magnitude range, m/s or N s (by ``kind``)
    random_window: tuple[float, float] = (0.5, 4.5)  # s after release, uniform
    kind: PushKind = "velocity"  # of the random pushes
    duration: float = 0.05  # s, of random impulses
    seed: int = 0

    def __post_init__(self) -> None:
        if self.random_count < 0:
            raise ValueError(f"random_count must be >= 0, got {self.random_count}")
        low, high = self.random_size
        if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high):
            raise ValueError(f"random_size must be 0 <= low <= high, got {self.random_size}")
        start, end = self.random_window
        if not (math.isfinite(start) and math.isfinite(end) and 0 <= start <= end):
            raise ValueError(f"random_window must be 0 <= start <= end s, got {self.random_window}")
        Push(0.0, 0.0, 0.0, self.kind, self.duration)  # checks kind and duration

    def for_episode(self, episode: int) -> tuple[Push, ...]:
        """Fixed and random pushes of episode ``episode``, in time order."""
        return tuple(sorted((*self.fixed, *self.random_pushes(episode)), key=lambda p: p.time))

    def random_pushes(self, episode: int) -> tuple[Push, ...]:
        if self.random_count == 0:
            return ()
        rng = np.random.default_rng([self.seed, episode])
        times = rng.uniform(*self.random_window, size=self.random_count)
        sizes = rng.uniform(*self.random_size, size=self.random_count)
        headings = rng.uniform(0.0, 2 * math.pi, size=self.random_count)
        return tuple(Push(float(t), float(s * math.cos(h)), float(s * math.sin(h)), self.kind, self.duration)
                     for t, s, h in zip(times, sizes, headings, strict=True))


@dataclass(frozen=True)
class PayloadChange:
    """From ``time`` s after release the body carries ``kg`` more than its nominal mass (0: back to nominal)."""

    time: float
    kg: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time) and self.time >= 0 and math.isfinite(self.kg)):
            raise ValueError(f"a payload change needs a time >= 0 s and a finite mass, got {self!r}")

    @property
    def time_ns(self) -> int:
        return round(self.time * 1e9)


class PushQueue:
    """The pushes of one running episode, turned into what the simulation must do at each control tick."""

    def __init__(self, pushes: Sequence[Push], tick_s: float) -> None:
        self.tick_s = tick_s
        self._due = sorted(pushes, key=lambda p: p.time)
        self._forces: list[tuple[float, float, int]] = []  # (force x N, force y N, ticks left)
        self.applied: list[tuple[int, Push]] = []  # (tick time ns, push) as they acted

    def add(self, push: Push) -> None:
        """A push from outside (e.g. a person in realtime mode): acts at the next tick at or after its time."""
        self._due.append(push)
        self._due.sort(key=lambda p: p.time)

    def at_tick(self, now_ns: int) -> tuple[tuple[float, float] | None, tuple[float, float]]:
        """The velocity change to apply now (m/s, x y; None if none) and the force to hold over this tick
        (N, x y). An impulse is spread over whole ticks, so it is exactly (x, y) N s."""
        kick = None
        while self._due and self._due[0].time_ns <= now_ns:
            push = self._due.pop(0)
            self.applied.append((now_ns, push))
            if push.kind == "velocity":
                kick = (push.x + (kick[0] if kick else 0.0), push.y + (kick[1] if kick else 0.0))
            else:
                ticks = max(1, round(push.duration / self.tick_s))
                self._forces.append((push.x / (ticks * self.tick_s), push.y / (ticks * self.tick_s), ticks))
        if not self._forces:
            return kick, (0.0, 0.0)
        force = (sum(f[0] for f in self._forces), sum(f[1] for f in self._forces))
        self._forces = [(fx, fy, n - 1) for fx, fy, n in self._forces if n > 1]
        return kick, force
