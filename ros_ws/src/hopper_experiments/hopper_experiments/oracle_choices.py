"""Which gains the per-bound oracle picks where: the context of every decision and the vector chosen there.

The oracle's episode is exactly the replay of the gains it chose (tested), so the context is read from a recorded
replay: the command in force and the speed error at the decision, the time since the last push, whether the
payload is on, whether the body is over (or 0.3 m before) a slippery patch or a terrain block, and the robot's
spring (the wear level). :func:`explain` splits a scenario's decisions by its main context and reports the mean
gains chosen on each side, which is what a schedule would have to learn.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.control.policy import ReplayPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.simulator import Simulator
from hopper_core.task.episode import EpisodeConfig, run_episode

CHOICE_FIELDS = ("time", "command_speed", "speed_error", "since_push", "payload_on", "over_patch", "over_block",
                 "spring_stiffness", "k_foot", "kp_att", "kd_att")
"""One row per decision: s, m/s, m/s, s (inf: no push yet), 0/1, 0/1, 0/1, N/m, then the gains chosen."""
LOOK_AHEAD_M = 0.3
"""A decision counts as over a patch or block from this far before it (the next stance lands there)."""


def choice_rows(sim: Simulator, ic: InitialCondition, config: EpisodeConfig, chosen: Sequence[Gains]
                ) -> list[list[float]]:
    """The context of each of the oracle's decisions and its choice (rows of :data:`CHOICE_FIELDS`)."""
    result = run_episode(ic, ReplayPolicy(chosen), config, sim=sim, record=True)
    times, xs = result.column("time"), result.column("x")
    rows = []
    for bound, gains in zip(result.bounds, chosen, strict=False):
        t = bound.start_time
        command = config.command.at(t) if config.command is not None else config.controller.desired_velocity
        error = math.hypot(bound.state[0] - command[0], bound.state[1] - command[1])
        pushes = [p.time for p in config.pushes if p.time <= t]
        x = float(np.interp(t, times, xs)) if len(times) else 0.0
        over = {kind: any(b.x0 - LOOK_AHEAD_M <= x <= b.x1 for b in config.terrain.blocks
                          if (b.friction is not None) == (kind == "patch")) for kind in ("patch", "block")}
        rows.append([t, math.hypot(*command), error, t - max(pushes) if pushes else math.inf,
                     float(any(c.time <= t and c.kg > 0 for c in config.payloads)), float(over["patch"]),
                     float(over["block"]), config.robot.spring_stiffness, *gains.as_array()])
    return rows


Split = tuple[str, Callable[[dict[str, float]], bool]]
KEY_CONTEXTS: dict[str, Split] = {
    "speed": ("speed error above 0.3 m/s (catching up after a command change)", lambda r: r["speed_error"] > 0.3),
    "push": ("within 1 s after a push", lambda r: r["since_push"] < 1.0),
    "terrain": ("over or just before a block", lambda r: bool(r["over_block"])),
    "payload": ("payload on", lambda r: bool(r["payload_on"])),
    "ground": ("over or just before a slippery patch", lambda r: bool(r["over_patch"])),
    "wear": ("spring below 2400 N/m (worn past half way)", lambda r: r["spring_stiffness"] < 2400.0),
}
"""Per scenario of the suite: the context its decisions are split by, and the test."""


def explain(name: str, episodes: Sequence[Sequence[Sequence[float]]]) -> dict[str, Any]:
    """Mean gains the oracle chose with and without the scenario's main context (and how many decisions)."""
    rows = [dict(zip(CHOICE_FIELDS, row, strict=True)) for episode in episodes for row in episode]
    label, test = KEY_CONTEXTS.get(name, ("all decisions", lambda r: True))
    out: dict[str, Any] = {"context": label, "decisions": len(rows)}
    for side, keep in (("in_context", True), ("otherwise", False)):
        picked = np.array([[r["k_foot"], r["kp_att"], r["kd_att"]] for r in rows if test(r) == keep])
        out[side] = {"decisions": len(picked), **({g: float(picked[:, i].mean()) for i, g in
                                                   enumerate(("k_foot", "kp_att", "kd_att"))} if len(picked) else {})}
    speeds = np.array([[r["command_speed"], r["k_foot"]] for r in rows])
    if len(speeds) > 2 and np.ptp(speeds[:, 0]) > 0 and np.ptp(speeds[:, 1]) > 0:
        out["k_foot_vs_command_speed_correlation"] = float(np.corrcoef(speeds.T)[0, 1])
    return out
