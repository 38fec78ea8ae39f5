"""The tick protocol between the simulation and the controller, as small state machines (no ROS, no clock).

The nodes only move messages and wait; what a message, a deadline or a timeout means is decided here, so the
cases the graph must handle (a late command, a command for another tick, a silent controller, gains that do not
come, halves of a state that arrive apart) are unit-tested without DDS. Times are wall-clock seconds the caller
passes in (``time.monotonic()``); ticks are integer nanoseconds of simulated time.

Simulation side, one :class:`CommandWait` per node:

* **lockstep**: each tick waits up to ``command_timeout_s`` for the command stamped with that tick; then the
  safe command applies and a timeout is counted.
* **realtime**: each tick waits until its wall deadline (80% of the tick); a command not there by then is
  late and the previous one is reused, until no command has come for ``command_timeout_s`` (the controller is
  gone): then every late tick gets the safe command and counts as a timeout instead.

Controller side: :class:`StatePairs` joins ``/joint_states``, ``/hopper/odom`` (and in lockstep with a scenario
the ``/cmd_vel`` the simulation stamps for the tick) of the same stamp, and
:class:`GainsWait` holds a tick that starts a bound until that bound's gains are in, or its wait times out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Generic, Literal, TypeVar

from hopper_core.robot.types import SAFE_COMMAND, JointCommand

Mode = Literal["lockstep", "realtime"]
MODES: tuple[Mode, ...] = ("lockstep", "realtime")
Outcome = Literal["answered", "timeout", "late"]
"""What became of a tick's command: it came in time; it did not (safe command); late in realtime (reused)."""
REALTIME_SHARE = 0.8
"""In realtime, a tick's command must arrive within this share of the tick period."""


class CommandWait:
    """The simulation's wait for the controller's command of each tick (see the module docstring)."""

    def __init__(self, mode: Mode, command_timeout_s: float) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.mode, self.command_timeout_s = mode, command_timeout_s
        self.tick_ns: int | None = None
        self._answer: JointCommand | None = None
        self.last_command = SAFE_COMMAND  # what a late realtime tick reuses
        self.last_command_at = -math.inf  # wall time of the last command in time

    def new_episode(self) -> None:
        """A new episode never reuses the previous one's last command (a silent controller stays silent)."""
        self.last_command = SAFE_COMMAND
        self.tick_ns, self._answer = None, None

    def not_silent_until(self, now: float) -> None:
        """Time the simulation itself spent (waiting for peers, paused) does not count as a silent controller."""
        self.last_command_at = now

    def expect(self, tick_ns: int) -> None:
        """From now on only a command stamped ``tick_ns`` answers (call it before the tick's state goes out)."""
        self.tick_ns, self._answer = tick_ns, None

    def offer(self, stamp_ns: int, command: JointCommand) -> bool:
        """A command arrived (a bad one as the safe command, if its stamp was readable); True if it answers the
        tick waited for. Any other stamp (late, early, another episode's) is dropped."""
        if stamp_ns != self.tick_ns:
            return False
        self._answer = command
        return True

    @property
    def answered(self) -> bool:
        return self._answer is not None

    def deadline(self, now: float, tick_start: float, period_s: float) -> float:
        """Until when to wait for the answer, asked when the wait begins (after the state is published)."""
        return now + self.command_timeout_s if self.mode == "lockstep" else tick_start + REALTIME_SHARE * period_s

    def finish(self, now: float) -> tuple[JointCommand, Outcome]:
        """The command to apply for the tick, once it is answered or its deadline has passed."""
        if self._answer is not None:
            self.last_command, self.last_command_at = self._answer, now
            return self._answer, "answered"
        if self.mode == "lockstep" or now - self.last_command_at >= self.command_timeout_s:
            return SAFE_COMMAND, "timeout"
        return self.last_command, "late"


def gains_wait_needed(mode: Mode, wait_for_scheduler: bool, scheduler_present: bool) -> bool:
    """Whether the simulation waits for the scheduler's gains at a decision: in lockstep, when asked to, and only
    if a scheduler is there to answer (without one, the bound keeps the gains in force)."""
    return mode == "lockstep" and wait_for_scheduler and scheduler_present


H = TypeVar("H")
O = TypeVar("O")  # noqa: E741  # the odometry half
C = TypeVar("C")  # the speed command of the tick


@dataclass
class StatePairs(Generic[H, O, C]):
    """The parts of a tick by stamp: the state's halves (joints, odometry) and, with ``needs_command``, the speed
    command stamped for the same tick (a scenario's profile in lockstep, so that the trajectory is the
    in-process one); a tick is ready when all its parts are in.

    At most ``limit`` unmatched parts are kept per kind (the oldest go first), so a part whose twin never comes
    cannot grow the store."""

    limit: int = 50
    needs_command: bool = False
    _joints: dict[int, H] = field(default_factory=dict)
    _odom: dict[int, O] = field(default_factory=dict)
    _command: dict[int, C] = field(default_factory=dict)

    def add_joints(self, stamp_ns: int, half: H) -> None:
        self._joints[stamp_ns] = half
        self._bound(self._joints)

    def add_odom(self, stamp_ns: int, half: O) -> None:
        self._odom[stamp_ns] = half
        self._bound(self._odom)

    def add_command(self, stamp_ns: int, command: C) -> None:
        self._command[stamp_ns] = command
        self._bound(self._command)

    def ready(self) -> Iterator[tuple[int, H, O, C | None]]:
        """Complete ticks in stamp order, (stamp, joints, odom, command or None), each taken out of the store as
        it is yielded."""
        stamps = set(self._joints) & set(self._odom)
        if self.needs_command:
            stamps &= set(self._command)
        for stamp in sorted(stamps):
            yield stamp, self._joints.pop(stamp), self._odom.pop(stamp), self._command.pop(stamp, None)

    def _bound(self, store: dict) -> None:
        while len(store) > self.limit:
            del store[next(iter(store))]


class GainsWait(Generic[H]):
    """The controller's hold on a tick that starts a bound, until that bound's gains arrive or time runs out."""

    def __init__(self) -> None:
        self.held: tuple[int, H, float] | None = None  # (tick ns, what the tick needs, wall deadline)

    def hold(self, tick_ns: int, payload: H, now: float, timeout_s: float) -> None:
        self.held = (tick_ns, payload, now + timeout_s)

    def release(self, now: float, has_gains: Callable[[int], bool]) -> tuple[int, H, bool] | None:
        """The held tick once ``has_gains(tick ns)`` (or its deadline passed): (tick ns, payload, gains arrived)."""
        if self.held is None:
            return None
        tick_ns, payload, deadline = self.held
        arrived = has_gains(tick_ns)
        if not arrived and now < deadline:
            return None
        self.held = None
        return tick_ns, payload, arrived
