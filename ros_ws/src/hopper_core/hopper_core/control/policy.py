"""Gain policies: asked for gains once per bound, given the 6-D scheduler state.

The scheduler state (the report's choice) is, in this order:

    (xdot, ydot, theta_body, phi_body, theta_hip, phi_hip)

xdot, ydot: body velocity in the world frame (m/s); theta_body, phi_body: body pitch and roll (rad);
theta_hip, phi_hip: hip pitch and roll joint angles (rad). A decision is taken at release (bound 0) and
at every liftoff: the gains then hold for the whole flight (foot placement) and the stance that follows
(attitude servo), which is one bound.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.robot.types import Observation

STATE_NAMES = ("xdot", "ydot", "theta_body", "phi_body", "theta_hip", "phi_hip")


def scheduler_state(obs: Observation) -> np.ndarray:
    """The 6-D state a gain policy sees, from a (measured) observation."""
    roll, pitch, _ = obs.roll_pitch_yaw
    q = obs.joint_positions
    v = obs.world_velocity
    return np.array([v[0], v[1], pitch, roll, q[1], q[0]])


@dataclass(frozen=True)
class BoundRecord:
    """One bound: the decision at its start and what followed, up to the next decision."""

    episode_step: int  # reward step at which the bound started
    index: int  # bound index in the episode (0 = from release to the first liftoff)
    start_time: float  # s
    duration: float  # s
    state: np.ndarray  # 6-D scheduler state at the decision
    gains: Gains
    reward: float  # sum of the step rewards earned during the bound
    steps: int  # reward steps in the bound
    apex_height: float  # m, highest body height during the bound
    apex_vx: float  # m/s, forward (world x) velocity at that apex
    apex_vy: float  # m/s, sideways (world y) velocity at that apex
    apex_roll: float  # rad, body roll at that apex
    apex_pitch: float  # rad, body pitch at that apex
    fallen: bool  # the robot fell during this bound
    complete: bool  # the bound ended at a liftoff (not at a fall or the end of the episode)
    command: tuple[float, float] = (0.0, 0.0)  # the operating point at the decision: the speed command, m/s
    ahead: tuple[float, ...] = ()  # what lay ahead at the decision (hopper_core.task.lookahead.AHEAD_NAMES)


class GainsPolicy:
    """Base class: override :meth:`choose`; the hooks let a learner see what its choices earned."""

    def begin_episode(self, episode: int) -> None:
        """Called before the first decision of an episode."""

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        raise NotImplementedError

    def choose_at(self, state: np.ndarray, bound: int, command: tuple[float, float]) -> Gains:
        """The gains for a decision at this operating point (the speed command in force, m/s). The report's
        policies see only the 6-D state (this calls :meth:`choose`); a schedule over the operating point
        overrides this."""
        return self.choose(state, bound)

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float],
                     ahead: Sequence[float]) -> Gains:
        """The gains for a decision told what lies ahead of it (``hopper_core.task.lookahead``: the command's next
        change, the ground in front). Only a schedule learned with it overrides this; the rest ignore it."""
        return self.choose_at(state, bound, command)

    def end_bound(self, record: BoundRecord) -> None:
        """Called when a bound ends (at the next decision, a fall, or the end of the episode)."""


class FixedGainsPolicy(GainsPolicy):
    """The same gains at every bound."""

    def __init__(self, gains: Gains = HAND_TUNED) -> None:
        self.gains = gains

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.gains

    def __repr__(self) -> str:
        return f"FixedGainsPolicy({self.gains})"


class ReplayPolicy(GainsPolicy):
    """Recorded gains played again bound by bound (an oracle's choices, a logged schedule); past the end of the
    record, its last gains."""

    def __init__(self, gains: Sequence[Gains]) -> None:
        if not gains:
            raise ValueError("ReplayPolicy needs at least one recorded gain vector")
        self.gains = list(gains)

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.gains[min(bound, len(self.gains) - 1)]


class RandomGainsPolicy(GainsPolicy):
    """Fresh gains every bound: ``center + scale * N(0, 1)`` per gain, clipped to the safe ranges.

    The generator is re-seeded from ``(seed, episode)`` at every episode, so an episode's choices do not
    depend on which episodes ran before it (episodes may run in any order, in parallel).
    """

    def __init__(self, seed: int, center: Gains = HAND_TUNED, scale: np.ndarray | float = 0.2) -> None:
        self.seed = seed
        self.center = center.as_array()
        self.scale = np.broadcast_to(np.asarray(scale, dtype=float), self.center.shape)
        self._rng = np.random.default_rng(seed)

    def begin_episode(self, episode: int) -> None:
        self._rng = np.random.default_rng([self.seed, episode])

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        low, high = gain_bounds()
        return Gains.from_array(np.clip(self.center + self.scale * self._rng.standard_normal(3), low, high))
