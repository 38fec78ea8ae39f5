"""Parameter declaration with descriptors and validation, and a clean ``main()`` for every node."""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter


class FatalNodeError(RuntimeError):
    """The node cannot go on (e.g. its learner diverged): :func:`run_node` prints the message as one line and
    exits with code 2, after the node's ``close()``."""


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, meaning (with unit), and the values it accepts."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=self.read_only)
        if self.low is not None and self.high is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low), to_value=float(self.high),
                                                             step=0.0)]
        if self.choices:
            d.additional_constraints = f"one of: {', '.join(self.choices)}"
        return d

    def check(self, value: Any) -> str | None:
        """Why ``value`` is refused, or None (types and numeric ranges are also enforced by rclpy)."""
        if self.choices and value not in self.choices:
            return f"{self.name} must be one of {list(self.choices)}, got {value!r}"
        if isinstance(value, float) and value != value:  # NaN passes range checks in some clients
            return f"{self.name} must not be NaN"
        numeric = isinstance(value, int | float) and not isinstance(value, bool)
        if numeric and self.low is not None and self.high is not None and not self.low <= value <= self.high:
            return f"{self.name}={value!r} is out of range [{self.low}, {self.high}]"
        return None


def declare_parameters(node: Node, specs: Sequence[ParamSpec],
                       extra_check: Callable[[dict[str, Any]], str | None] | None = None) -> dict[str, Any]:
    """Declare every spec with its descriptor, validate later sets, and return the initial values.

    Initial values (from a params file or ``-p``) are checked like later sets; a bad one raises ValueError.
    ``extra_check`` sees the whole would-be parameter set and returns a reason to refuse it, or None.
    """
    by_name = {s.name: s for s in specs}
    for spec in specs:
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except ParameterException as exc:  # an override (params file or -p) of the wrong type or range
            raise ValueError(f"{node.get_name()}: parameter {spec.name}: {exc}") from None
    values = {s.name: node.get_parameter(s.name).value for s in specs}
    for name, value in values.items():
        reason = by_name[name].check(value)
        if reason:
            raise ValueError(f"{node.get_name()}: {reason}")
    if extra_check and (reason := extra_check(values)):
        raise ValueError(reason)

    def on_set(params: list[Parameter]) -> SetParametersResult:
        proposed = dict(values)
        for p in params:
            if p.name in by_name:
                reason = by_name[p.name].check(p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
                proposed[p.name] = p.value
        if extra_check and (reason := extra_check(proposed)):
            return SetParametersResult(successful=False, reason=reason)
        values.update(proposed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


class StopRequest:
    """SIGINT and SIGTERM as a request to stop at the next safe point, with the context still up.

    rclpy's own handler shuts the context down the moment the signal arrives, under a node still using it:
    destroying DDS entities afterwards can crash in the middleware (an occasional SIGSEGV in
    ``destroy_publisher`` here), and a process that skips the destruction leaves its Fast DDS shared-memory
    segments in /dev/shm. This handler only sets a flag; every wait in the nodes is bounded (0.1 s at most)
    and checks it via :func:`check_stop`, so the node stops within a wait, then closes and destroys
    everything in order. A second signal interrupts at once (KeyboardInterrupt), as Python's default would.
    """

    def __init__(self) -> None:
        self.signal: int | None = None

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.signal is not None:  # asked twice: interrupt whatever runs now (a callback stuck for long)
            raise KeyboardInterrupt
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None


STOP = StopRequest()

LAUNCHER_PID_ENV = "HOPPER_LAUNCHER_PID"
"""Set by ``hopper launch`` for its nodes: the launcher's process id (see :func:`follow_launcher`)."""


def follow_launcher() -> bool:
    """A node started by ``hopper launch`` asks the kernel for SIGTERM when the launcher dies, even by
    SIGKILL (Linux ``PR_SET_PDEATHSIG``), so no node outlives it. Done here, after exec, because the launcher
    is threaded and a ``preexec_fn`` is unsafe there. Returns False if the launcher is already gone (this
    process was re-parented before the request took hold): the node should not start."""
    launcher = os.environ.get(LAUNCHER_PID_ENV)
    if not launcher or not sys.platform.startswith("linux"):
        return True
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)
    return str(os.getppid()) == launcher


def check_stop() -> None:
    """Raise ExternalShutdownException if Ctrl-C/SIGTERM came (call in every wait; a flag test, so cheap enough
    for every tick). A context shut down some other way is noticed by the waits themselves."""
    if STOP.requested:
        raise ExternalShutdownException()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None,
             spin: Callable[[Node, SingleThreadedExecutor], None] | None = None) -> int:
    """Init, build the node, spin until Ctrl-C/SIGTERM or shutdown, and clean up quietly; returns an exit code.

    A node that cannot start (bad parameters) or cannot go on (:class:`FatalNodeError`) prints one line naming
    the problem and returns 2. The node's
    own ``close()`` (if it has one) always runs first, so whatever must be saved is saved; then the node,
    the executor and the context are destroyed in order (see :class:`StopRequest`). If the context was shut
    down by someone else first, destroying entities is unsafe, so the process ends at once instead.
    """
    from rclpy.signals import SignalHandlerOptions

    STOP.install()
    if not follow_launcher():
        print(f"the launcher (pid {os.environ[LAUNCHER_PID_ENV]}) that started this node is gone: not starting",
              file=sys.stderr, flush=True)
        return 1
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = SingleThreadedExecutor()
    code = 0
    try:
        node = make_node()
        executor.add_node(node)
        # everything built so far (modules, rclpy, the node) lives as long as the process: out of the cyclic
        # collector's way, its full passes no longer walk it, so they stop delaying ticks (late ticks in
        # realtime mode halved: 14-19 against 24-55 per 12,000 in alternating runs)
        gc.freeze()
        if spin is not None:
            spin(node, executor)
        else:
            while True:
                check_stop()
                executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FatalNodeError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        interrupted = not rclpy.ok()
        close = getattr(node, "close", None) if node is not None else None
        try:
            if close is not None:
                close()
        except Exception as exc:  # report it, but still release the DDS entities below
            print(f"error: {type(node).__name__}.close() failed: {exc}", file=sys.stderr)
            code = code or 1
        except KeyboardInterrupt:  # a second Ctrl-C while saving: stop saving, still release the entities
            pass
        if interrupted:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return code


def prefer_sim_time(node: Node) -> None:
    """Use simulated time (/clock) unless the user set ``use_sim_time`` (params file or ``-p``).

    rclpy has no public way to ask whether a parameter was given on the command line (its value alone cannot
    tell an explicit false from the default), so this reads the node's overrides: private, pinned by the test
    of :data:`RCLPY_VERSION`."""
    overrides = getattr(node, "_parameter_overrides", {})
    if "use_sim_time" not in overrides:
        node.set_parameters([Parameter("use_sim_time", value=True)])


class RateLimitedLog:
    """Warn at most once per ``period_s`` (wall time) per kind of problem, saying how many were suppressed."""

    def __init__(self, logger: Any, period_s: float = 5.0) -> None:
        self.logger, self.period_s = logger, period_s
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self.counts: dict[str, int] = {}

    def warn(self, kind: str, text: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = time.monotonic()
        if now - self._last.get(kind, -1e9) < self.period_s:
            self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
            return
        extra = self._suppressed.pop(kind, 0)
        self._last[kind] = now
        self.logger.warning(text + (f" ({extra} more like this suppressed)" if extra else ""))


# --- waiting on a few subscriptions alone: the one place that uses rclpy's private wait set ---
RCLPY_VERSION = "7.1.6"
"""The rclpy these two helpers were written against (the lock's): rclpy has no public wait set or take, so
tests/integration/test_node_tools.py checks the installed version is this one and that they still work."""


def wait_for_messages(subscriptions: Sequence[Any], context: Any, timeout_s: float) -> list[Any]:
    """Wait up to ``timeout_s`` until one of ``subscriptions`` has a message; returns those that have.

    Spinning an executor for that rebuilds a wait set of every entity of the node (parameter services, timers,
    QoS event handlers) each time, which costs more than the DDS round trip itself; a wait set of just these
    subscriptions does not. As in rclpy's executor, every handle is held for the wait, so a shutdown (Ctrl-C)
    cannot free one under it."""
    from rclpy.impl.implementation_singleton import rclpy_implementation

    with ExitStack() as held:
        for sub in subscriptions:
            held.enter_context(sub.handle)
        held.enter_context(context.handle)
        ws = rclpy_implementation.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, context.handle)
        ws.clear_entities()
        for sub in subscriptions:
            ws.add_subscription(sub.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))
        ready = set(ws.get_ready_entities("subscription"))
        return [sub for sub in subscriptions if sub.handle.pointer in ready]


def take_message(sub: Any, raw: bool = False) -> tuple[Any, dict[str, Any]] | None:
    """The next queued message of ``sub`` (serialised bytes if ``raw``) and its info, or None if none is."""
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, raw)


class SubscriptionPoller:
    """Wait on a few subscriptions alone and hand their messages to the subscriptions' own callbacks (see
    :func:`wait_for_messages`). The executor still serves everything else whenever the node spins it."""

    def __init__(self, node: Node, subscriptions: Sequence[Any]) -> None:
        self._subs = list(subscriptions)
        self._context = node.context

    def poll(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (0.1 s at most, for Ctrl-C) for a message; deliver one from each subscription
        that has one. True if any was delivered. Only ready subscriptions are asked, so no take comes back empty
        (an empty take costs as much as a full one)."""
        check_stop()
        ready = wait_for_messages(self._subs, self._context, min(timeout_s, 0.1))
        if not self._context.ok():
            raise ExternalShutdownException()
        delivered = False
        for sub in ready:
            if (taken := take_message(sub)) is not None:
                sub.callback(taken[0])
                delivered = True
        return delivered


def serve_ready(executor: SingleThreadedExecutor, limit: int = 10) -> int:
    """Run the executor's callbacks that are ready now, at most ``limit``; return how many ran.

    Unlike ``spin_once(timeout_sec=0)`` in a loop, it stops at the first empty wait: each empty wait rebuilds
    the node's whole wait set (about 0.15 ms here), and the lockstep loops serve the executor every 20 ms."""
    for done in range(limit):
        try:
            handler, _entity, _node = executor.wait_for_ready_callbacks(timeout_sec=0)
        except (TimeoutException, ShutdownException):
            return done
        handler()
        if handler.exception() is not None:
            raise handler.exception()
    return limit


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float) -> bool:
    """Serve callbacks until ``done()`` or ``timeout_s`` of wall time pass (Ctrl-C checked); True if done."""
    deadline = time.monotonic() + max(0.0, timeout_s)
    while not done():
        check_stop()
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        executor.spin_once(timeout_sec=min(remaining, 0.1))
    return True


def flush_publishers(node: Node, timeout_s: float = 2.0) -> None:
    """Before the process ends, wait until every reliable subscriber has acknowledged what was sent: an exit right
    after the last publish can otherwise lose the tail (the last /hopper/bound, the episode's end) for a reader
    that handles the writer's disappearance first."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for publisher in node.publishers:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        with contextlib.suppress(Exception):  # best effort: a reader that went away acknowledges nothing
            publisher.wait_for_all_acked(Duration(seconds=remaining))


def spin_with_poller(node: Node, executor: SingleThreadedExecutor, poller: SubscriptionPoller,
                     every_tick: Callable[[], None] = lambda: None, service_period_s: float = 0.02) -> None:
    """Run a node on its hot subscriptions, letting the executor serve the rest every ``service_period_s``."""
    serviced = time.monotonic()
    while True:
        poller.poll(service_period_s)
        every_tick()
        now = time.monotonic()
        if now - serviced >= service_period_s:
            serviced = now
            serve_ready(executor)
