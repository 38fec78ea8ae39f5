"""Terrain on the ground plane: steps up and down, slopes, and patches of other friction or softness.

A :class:`Block` is a solid prism from the ground (z = 0) up to a top surface over ``x0..x1`` by ``y0..y1`` (m,
odom): flat at ``height`` (a step), or rising linearly from ``height`` at x0 to ``height_end`` at x1 (a slope).
It may carry its own Coulomb friction and contact stiffness (a slippery or soft patch); a patch on flat ground is a
block a few millimetres high. The simulation builds every block as a real collision body at each reset (PyBullet
convex hull), so the foot meets it through contact; the controller is never told it is there.
Nothing here imports PyBullet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PATCH_HEIGHT = 0.003
"""m, the height of a patch on flat ground (low enough that the foot steps onto it without a stumble)."""


@dataclass(frozen=True)
class Block:
    """A solid block of terrain (m, odom frame); friction / stiffness None: the ground's."""

    x0: float
    x1: float
    y0: float = -50.0
    y1: float = 50.0
    height: float = 0.05
    height_end: float | None = None  # None: flat at ``height``; else a slope up (or down) to this at x1
    friction: float | None = None
    stiffness: float | None = None  # N/m of the contact (soft ground); None: PyBullet's rigid contact

    def __post_init__(self) -> None:
        values = [self.x0, self.x1, self.y0, self.y1, self.height, self.top_end]
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"a terrain block needs finite coordinates, got {self!r}")
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(f"a terrain block needs x0 < x1 and y0 < y1, got {self!r}")
        if self.height <= 0 or self.top_end <= 0:
            raise ValueError(f"a terrain block's top must be above the ground (> 0 m), got {self!r}")
        if self.friction is not None and not self.friction >= 0:
            raise ValueError(f"friction must be >= 0, got {self.friction!r}")
        if self.stiffness is not None and not self.stiffness > 0:
            raise ValueError(f"stiffness must be > 0 N/m, got {self.stiffness!r}")

    @property
    def top_end(self) -> float:
        return self.height if self.height_end is None else self.height_end

    def vertices(self) -> list[tuple[float, float, float]]:
        """The prism's eight corners, bottom (z = 0) and top."""
        corners = [(self.x0, self.y0), (self.x1, self.y0), (self.x0, self.y1), (self.x1, self.y1)]
        bottom = [(x, y, 0.0) for x, y in corners]
        top = [(x, y, self.height if x == self.x0 else self.top_end) for x, y in corners]
        return bottom + top

    def surface_height(self, x: float, y: float) -> float:
        """Height of this block's top at (x, y), 0 outside it."""
        if not (self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1):
            return 0.0
        share = (x - self.x0) / (self.x1 - self.x0)
        return self.height + share * (self.top_end - self.height)


@dataclass(frozen=True)
class Terrain:
    """The blocks on the ground plane (none: flat ground)."""

    blocks: tuple[Block, ...] = ()

    def height(self, x: float, y: float) -> float:
        """Ground height at (x, y), m."""
        return max((b.surface_height(x, y) for b in self.blocks), default=0.0)

    def friction(self, x: float, y: float, ground: float) -> float:
        """The Coulomb friction the foot meets at (x, y): the topmost block's there, else ``ground`` (the ground
        plane's, or a block that keeps the ground's)."""
        top = max((b for b in self.blocks if b.x0 <= x <= b.x1 and b.y0 <= y <= b.y1),
                  key=lambda b: b.surface_height(x, y), default=None)
        return ground if top is None or top.friction is None else top.friction


def patch(x0: float, x1: float, friction: float | None = None, stiffness: float | None = None,
          y0: float = -50.0, y1: float = 50.0) -> Block:
    """A patch of other ground on the flat: a block :data:`PATCH_HEIGHT` high."""
    return Block(x0, x1, y0, y1, PATCH_HEIGHT, None, friction, stiffness)


FLAT = Terrain()
