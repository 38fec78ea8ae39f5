"""What lies ahead of a decision: the speed command's next change, the ground's height and friction in front.

Why: the per-bound oracle wins in ``speed`` and ``terrain`` partly by seeing these coming through its lookahead
(docs/learning.md). A robot can know them without a simulator: the planner that sets the speed command knows its
next set points, and a robot that perceives the terrain (a depth camera or a map) knows the height in front of it
and can class the ground it sees (ice, wet tiles) by its friction. In ``ground`` the friction ahead is what a
schedule needs (docs/learning.md: k_foot 0 while a slippery patch lies 0.15-0.6 m ahead gains +38.8 over the
best fixed gains on training episodes).
A schedule that is told them can imitate the oracle where a schedule of the present state cannot (measured in
``speed``: 0.40 of the oracle's gap with them against 0.32 without, one training set of 100 oracle episodes).

The values (:data:`AHEAD_NAMES`), at a decision at ``time`` s with the body at ``position`` (odom x, y) under the
speed command ``command`` in force:

* the command's change from ``command`` to what it will be :data:`COMMAND_AHEAD_S` later (x and y, m/s; 0 without a
  profile: the command does not change);
* the ground's height :data:`GROUND_AHEAD_M` ahead along the command's heading (+x when it is 0), minus the height
  under the body (m; 0 on flat ground);
* the friction coefficient under the body and :data:`FRICTION_AHEAD_M` ahead along the same heading, minus the
  ground's (0 on uniform ground, below 0 on a slippery patch).

:data:`COMMAND_AND_HEIGHT_NAMES` are the first seven, all there was before the friction joined (the schedules
learned with them read them by name).

Nothing here imports PyBullet or ROS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hopper_core.control.command import SpeedProfile
from hopper_core.control.gains import Gains
from hopper_core.control.policy import GainsPolicy
from hopper_core.robot.terrain import Terrain

COMMAND_AHEAD_S = (0.5, 1.0)
"""s: one and two bounds ahead (a bound lasts about 0.5 s), within the oracle's look of about 2 s."""
GROUND_AHEAD_M = (0.15, 0.3, 0.6)
"""m: about half a hop, one hop and two at 0.6 m/s."""
FRICTION_AHEAD_M = (0.0, 0.15, 0.3, 0.6)
"""m: under the body, then as the ground's height."""
COMMAND_AND_HEIGHT_NAMES = (*(f"command_change_{axis}_{t:g}s" for t in COMMAND_AHEAD_S for axis in "xy"),
                            *(f"ground_ahead_{d:g}m" for d in GROUND_AHEAD_M))
FRICTION_NAMES = tuple(f"friction_ahead_{d:g}m" for d in FRICTION_AHEAD_M)
AHEAD_NAMES = (*COMMAND_AND_HEIGHT_NAMES, *FRICTION_NAMES)


def lookahead(profile: SpeedProfile | None, terrain: Terrain, time: float, position: Sequence[float],
              command: Sequence[float], ground_friction: float = 1.0) -> tuple[float, ...]:
    """The :data:`AHEAD_NAMES` values of one decision; ``ground_friction`` is the ground plane's coefficient (the
    robot's ``foot_friction``)."""
    vx, vy = float(command[0]), float(command[1])
    changes = []
    for ahead in COMMAND_AHEAD_S:
        later = profile.at(time + ahead) if profile is not None else (vx, vy)
        changes += [later[0] - vx, later[1] - vy]
    speed = math.hypot(vx, vy)
    ux, uy = (vx / speed, vy / speed) if speed > 1e-6 else (1.0, 0.0)
    x, y = float(position[0]), float(position[1])
    here = terrain.height(x, y)
    heights = [terrain.height(x + d * ux, y + d * uy) - here for d in GROUND_AHEAD_M]
    frictions = [terrain.friction(x + d * ux, y + d * uy, ground_friction) - ground_friction for d in FRICTION_AHEAD_M]
    return tuple(float(v) for v in (*changes, *heights, *frictions))


class LookaheadPolicy(GainsPolicy):
    """Base class of a schedule learned with what lies ahead: override :meth:`choose_ahead`; asked without it, it
    is told that nothing changes ahead (no command change, uniform flat ground) and, without a command, 0 m/s."""

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.choose_at(state, bound, (0.0, 0.0))

    def choose_at(self, state: np.ndarray, bound: int, command: tuple[float, float]) -> Gains:
        return self.choose_ahead(state, bound, command, np.zeros(len(AHEAD_NAMES)))
