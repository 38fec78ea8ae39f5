"""Collect the graph's messages into :class:`hopper_experiments.plots.RunData`: one place for both the recorded
bag (``hopper plot RUN_DIR``) and the live window (``hopper launch --plot``).

Simulated time restarts at 0 with every episode; the pictures use run time instead: each episode is laid
after the previous one, from the end time in its ``done`` bound message. Q-values and states are placed in
the episode of the last bound message seen (the simulation publishes an episode's first decision before its
first state, and its end after its last state; a recording is read in that order).
"""

from __future__ import annotations

import numpy as np

from hopper_core.robot.types import ns_to_seconds
from hopper_experiments.plots import RunData
from hopper_ros import interfaces as hi


class RunCollector:
    """Feed decoded messages in arrival order; :meth:`data` gives the arrays to plot."""

    def __init__(self) -> None:
        self._bounds: list[tuple[float, int, np.ndarray]] = []  # (run time, episode, gains of the bound)
        self._returns: list[float] = []
        self._fallen: list[bool] = []
        self._episode_return = 0.0
        self._decisions: list[tuple[float, np.ndarray, int]] = []
        self._states: list[tuple[float, float, float, float]] = []
        self._bound_offset = 0.0  # run time at which the current episode of the bound stream started
        self._episode: int | None = None

    def add_bound(self, bound: hi.BoundMessage) -> None:
        """A decision (or an episode's end): its message carries the gains and reward of the bound just closed."""
        t = ns_to_seconds(bound.time_ns)
        if self._bounds and self._bounds[-1][1] == bound.episode and (bound.bound > 0 or bound.done):
            run_t, episode, _ = self._bounds[-1]
            self._bounds[-1] = (run_t, episode, bound.gains.as_array())
        if bound.episode != self._episode:
            self._episode, self._episode_return = bound.episode, 0.0
        self._episode_return += bound.reward
        if bound.done:
            self._returns.append(self._episode_return)
            self._fallen.append(bound.fallen)
            self._bound_offset += t
            self._episode = None
            return
        self._bounds.append((self._bound_offset + t, bound.episode, np.full(3, np.nan)))

    def add_q_values(self, stamp_ns: int, table: np.ndarray) -> None:
        chosen = int(np.argmax(table[:, 4])) if table[:, 4].any() else int(np.argmax(table[:, 3]))
        self._decisions.append((self._bound_offset + ns_to_seconds(stamp_ns), table[:, 3].copy(), chosen))

    def add_state(self, stamp_ns: int, roll: float, pitch: float, height: float) -> None:
        self._states.append((self._bound_offset + ns_to_seconds(stamp_ns), roll, pitch, height))

    def data(self) -> RunData:
        d = RunData()
        if self._bounds:
            d.bound_time = np.array([b[0] for b in self._bounds])
            d.bound_episode = np.array([b[1] for b in self._bounds])
            d.bound_gains = np.array([b[2] for b in self._bounds])  # NaN: the bound has not closed yet
        d.episode_returns = np.array(self._returns)
        d.episode_fallen = np.array(self._fallen, dtype=bool)
        if self._decisions:
            d.decision_time = np.array([x[0] for x in self._decisions])
            d.decision_values = [x[1] for x in self._decisions]
            d.decision_chosen = np.array([x[2] for x in self._decisions])
        if self._states:
            s = np.array(self._states)
            d.state_time, d.roll, d.pitch, d.height = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
        return d
