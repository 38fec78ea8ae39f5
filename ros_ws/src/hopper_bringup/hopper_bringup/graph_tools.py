"""``hopper topic|node|param|service``: the ros2cli verbs users need, on rclpy's graph API and parameter services.

Output follows ros2cli's formats closely (``ros2 topic echo`` YAML with ``---`` separators, ``ros2 param
get`` "Double value is: ...", ``ros2 service call``'s "requester: making request: ..."), so a ROS user feels
at home. Every problem is a :class:`GraphError` (or :class:`BadInputError`, for what the user typed) whose text is
the one line the command prints.
"""

from __future__ import annotations

import importlib
import itertools
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import InvalidServiceNameException, InvalidTopicNameException
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import get_parameter_value, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosidl_parser.definition import (
    BOOLEAN_TYPE,
    CHARACTER_TYPES,
    FLOATING_POINT_TYPES,
    INTEGER_TYPES,
    OCTET_TYPE,
    AbstractNestedType,
    BasicType,
    NamespacedType,
)

DISCOVERY_S = 2.0  # how long a verb waits for the graph to show what it asks about
SERVICE_WAIT_S = 5.0  # how long a parameter verb waits for the node's parameter services
ACK_WAIT_S = 5.0  # how long ``topic pub`` waits for its reliable messages to be acknowledged
QUIET_S = 0.5  # ``topic pub``: the matched subscriptions must stay as they are this long (discovery settles)


class GraphError(RuntimeError):
    """A verb could not do what was asked (no such topic, node or parameter); the text says which."""

    exit_code = 1


class BadInputError(GraphError):
    """What the user typed cannot be used (bad YAML, an unknown field or type, a value of the wrong type)."""

    exit_code = 2


def warn(text: str) -> None:
    """A warning that does not stop the verb (stderr, so stdout stays the data)."""
    print(text, file=sys.stderr, flush=True)


# --- types and messages ---
def message_class(type_name: str) -> type:
    """The Python class of a type name such as ``sensor_msgs/msg/JointState`` (ImportError etc. if unknown)."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def interface_class(type_name: str, kind: str = "msg") -> type:
    """A message (``kind`` msg) or service (srv) class from ``pkg/msg/Name`` or ``pkg/Name`` (else BadInputError)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts.insert(1, kind)
    example = "std_msgs/msg/String" if kind == "msg" else "std_srvs/srv/Trigger"
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise BadInputError(f"{type_name!r} is not a {'message' if kind == 'msg' else 'service'} type (e.g. {example})")
    try:
        cls = message_class("/".join(parts))
    except (ImportError, AttributeError, ValueError):
        raise BadInputError(f"unknown {'message' if kind == 'msg' else 'service'} type {type_name!r}") from None
    usable = hasattr(cls, "Request") if kind == "srv" else hasattr(cls, "get_fields_and_field_types")
    if not usable:
        raise BadInputError(f"{type_name!r} is not a {'message' if kind == 'msg' else 'service'} type (e.g. {example})")
    return cls


def type_name_of(msg: Any) -> str:
    """``pkg/msg/Name`` of a message instance (``pkg/srv/Name_Request`` for a service's request)."""
    package, kind = type(msg).__module__.split(".")[:2]
    return f"{package}/{kind}/{type(msg).__name__}"


def parse_fields(text: str) -> dict[str, Any]:
    """The YAML mapping a user typed for ``topic pub`` or ``service call``."""
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise BadInputError(f"not valid YAML: {problem}{where}: {text!r}") from None
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise BadInputError(f"the values must be a YAML mapping of field names, e.g. '{{data: 1.0}}', not {text!r}")
    return values


def fill_message(msg: Any, values: dict[str, Any], where: str = "") -> Any:
    """Set the fields of ``msg`` from a YAML mapping, recursively (nested messages, sequences, arrays).

    rosidl_runtime_py.set_message_fields is the public API for this, but rosidl_runtime_py is not among the
    wheels this project installs; hence this, which also names the field and the problem in one line.
    ``where`` is the path of ``msg`` in the message being filled ("" at the top).
    """
    label = f"{where} ({type_name_of(msg)})" if where else type_name_of(msg)
    if not isinstance(values, dict):
        raise BadInputError(f"{label}: expected a mapping of fields, got {values!r}")
    fields = list(msg.get_fields_and_field_types())
    for name, value in values.items():
        if name not in fields:
            raise BadInputError(f"{label} has no field {name!r}; "
                                + (f"its fields: {', '.join(fields)}" if fields else "it has no fields"))
        slot, path = msg.SLOT_TYPES[fields.index(name)], f"{where}.{name}" if where else name
        converted = _field_value(slot, value, path)
        try:
            setattr(msg, name, converted)
        except (AssertionError, TypeError, ValueError) as exc:  # the message's own checks: range, length
            raise BadInputError(f"{path}: {' '.join(str(exc).split()) or 'value refused'} (got {value!r})") from None
    return msg


def new_message(cls: type) -> Any:
    """An instance whose setters check types and ranges (Jazzy's messages check only when asked to)."""
    try:
        return cls(check_fields=True)
    except TypeError:  # a message class generated before check_fields existed
        return cls()


def _field_value(slot: Any, value: Any, path: str) -> Any:
    if isinstance(slot, NamespacedType):
        return fill_message(new_message(message_class("/".join([*slot.namespaces, slot.name]))), value, path)
    if isinstance(slot, AbstractNestedType):
        if not isinstance(value, list):
            raise BadInputError(f"{path}: expected a list, got {value!r}")
        return [_field_value(slot.value_type, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(slot, BasicType):
        return _basic_value(slot.typename, value, path)
    if not isinstance(value, str):  # the string types
        raise BadInputError(f"{path}: expected a string, got {value!r}")
    return value


def _basic_value(typename: str, value: Any, path: str) -> Any:
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if typename in FLOATING_POINT_TYPES and number:
        return float(value)
    if typename in (*INTEGER_TYPES, "char") and number and isinstance(value, int):
        return value
    if typename == BOOLEAN_TYPE and isinstance(value, bool):
        return value
    if typename == OCTET_TYPE and isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 256:
        return bytes([value])
    if typename in CHARACTER_TYPES and isinstance(value, str):
        return value
    kind = {**dict.fromkeys(FLOATING_POINT_TYPES, "a number"), **dict.fromkeys(INTEGER_TYPES, "an integer"),
            BOOLEAN_TYPE: "true or false", OCTET_TYPE: "a byte (0-255)"}.get(typename, "a character")
    raise BadInputError(f"{path}: expected {kind} ({typename}), got {value!r}")


def to_yaml(value: Any, indent: int = 0) -> str:
    """A message as YAML in the style of ``ros2 topic echo``."""
    pad = "  " * indent
    if hasattr(value, "get_fields_and_field_types"):
        lines = []
        for name in value.get_fields_and_field_types():
            field = getattr(value, name)
            if hasattr(field, "get_fields_and_field_types"):
                lines.append(f"{pad}{name}:\n{to_yaml(field, indent + 1)}")
            elif _is_sequence(field):
                items = list(field)
                if not items:
                    lines.append(f"{pad}{name}: []")
                elif hasattr(items[0], "get_fields_and_field_types"):
                    body = "\n".join(f"{pad}- " + to_yaml(i, indent + 1).lstrip() for i in items)
                    lines.append(f"{pad}{name}:\n{body}")
                else:
                    lines.append(f"{pad}{name}:\n" + "\n".join(f"{pad}- {_scalar(i)}" for i in items))
            else:
                lines.append(f"{pad}{name}: {_scalar(field)}")
        return "\n".join(lines)
    return f"{pad}{_scalar(value)}"


def _is_sequence(value: Any) -> bool:
    return isinstance(value, list | tuple) or type(value).__name__ in ("array", "ndarray")


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value.item() if hasattr(value, "item") else value)


def resolve_name(name: str, service: bool = False) -> str:
    """A topic or service name as the graph knows it (``hopper/bound`` -> ``/hopper/bound``), or BadInputError."""
    what = "service" if service else "topic"
    try:
        full = expand_topic_name(name, "hopper_cli", "/")
        validate_full_topic_name(full, is_service=service)
    except (InvalidTopicNameException, InvalidServiceNameException, ValueError) as exc:
        reason = str(exc).splitlines()[0].split(", at /")[0] if str(exc) else "invalid"
        raise BadInputError(f"{name!r} is not a valid {what} name: {reason}") from None
    return full


def qos_profile(reliability: str = "reliable", durability: str = "volatile", depth: int = 10) -> QoSProfile:
    """A publisher QoS from ros2cli's short keys (``--qos-reliability best_effort`` ...)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy[reliability.upper()],
                      durability=DurabilityPolicy[durability.upper()])


def _serves(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether a publisher offering ``offered`` matches a subscription requesting ``requested`` (DDS rules)."""
    reliable_ok = (requested.reliability != ReliabilityPolicy.RELIABLE
                   or offered.reliability == ReliabilityPolicy.RELIABLE)
    durable_ok = (requested.durability != DurabilityPolicy.TRANSIENT_LOCAL
                  or offered.durability == DurabilityPolicy.TRANSIENT_LOCAL)
    return reliable_ok and durable_ok


def _qos_hint(offered: QoSProfile, subscriptions: list[TopicEndpointInfo]) -> str:
    """What to add to the command line so that these subscriptions match."""
    hints = set()
    for info in subscriptions:
        if info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL != offered.durability:
            hints.add("--qos-durability transient_local")
        if info.qos_profile.reliability == ReliabilityPolicy.RELIABLE != offered.reliability:
            hints.add("--qos-reliability reliable")
    return " ".join(sorted(hints))


class RetriedCall:
    """A service call repeated every ``retry_s`` until one answer arrives: a response can be lost while the
    service's side of discovery completes (Fast DDS), so an idempotent call is simply sent again."""

    def __init__(self, node: Node, srv_type: Any, name: str, request: Callable[[], Any], retry_s: float = 1.0) -> None:
        self.node, self.name, self.request, self.retry_s = node, name, request, retry_s
        self.client = node.create_client(srv_type, name)
        self.future: Any = None
        self.called_at = 0.0

    def answered(self) -> bool:
        return self.future is not None and self.future.done()

    def step(self, now: float) -> None:
        """Call (again) if the service is there and no answer came within ``retry_s`` of the last call."""
        if not self.answered() and self.client.service_is_ready() and (
                self.future is None or now - self.called_at > self.retry_s):
            self.future = self.client.call_async(self.request())
            self.called_at = now

    def close(self) -> None:
        self.node.destroy_client(self.client)


def call_until_answered(node: Node, spin: Callable[[], None], srv_type: Any, name: str, request: Callable[[], Any],
                        timeout: float = 60.0, retry_s: float = 1.0, gone_is_done: bool = False) -> Any:
    """Block (spinning ``spin``) until an idempotent call is answered; returns the response.

    ``gone_is_done``: a service that went away after a call reached it counts as answered (None): a simulation
    that was unpaused, ran its few episodes and exited before its lost answer could be asked for again."""
    call = RetriedCall(node, srv_type, name, request, retry_s)
    deadline = time.monotonic() + timeout
    try:
        while not call.answered():
            if gone_is_done and call.future is not None and not call.client.service_is_ready():
                return None
            if time.monotonic() > deadline:
                raise GraphError(f"timed out after {timeout:g} s waiting for {name}")
            call.step(time.monotonic())
            spin()
        return call.future.result()
    finally:
        call.close()


def set_paused(node: Node, spin: Callable[[], None], paused: bool, timeout: float = 60.0,
               gone_is_done: bool = False) -> None:
    """Pause or resume the simulation between ticks (``/hopper_sim/pause``, repeated until answered)."""
    from std_srvs.srv import SetBool

    from hopper_ros import interfaces as hi

    call_until_answered(node, spin, SetBool, hi.PAUSE_SERVICE, lambda: SetBool.Request(data=paused), timeout,
                        gone_is_done=gone_is_done)


MATCH_SETTLE_S = 0.5
"""How long the matches a node sees must hold still before the simulation starts (see start_simulation)."""


def start_simulation(node: Node, spin: Callable[[], None], timeout: float = 60.0, gone_is_done: bool = True) -> None:
    """Unpause a simulation started with ``start_paused``, once every subscription of ``node`` is matched and the
    matches have held still for :data:`MATCH_SETTLE_S`, so nothing the node listens to is missed at the start.

    A node sees only its own side of a match: a publisher's side may match a moment later, and what it sends in
    between is lost to a volatile reader (seen in CI: the first /hopper/odom of an episode, the first gains).
    The settle time covers that moment, as ros2cli's publisher waits for its matches to settle. ``gone_is_done``
    as in :func:`call_until_answered`; False for a simulation that replaced a killed one, whose dead pause
    service can take the call and then vanish."""
    deadline = time.monotonic() + timeout
    subscriptions = list(node.subscriptions)
    last: tuple[int, ...] = ()
    steady_since = time.monotonic()
    while True:
        counts = tuple(s.get_publisher_count() for s in subscriptions)
        now = time.monotonic()
        if counts != last:
            last, steady_since = counts, now
        if all(counts) and now - steady_since >= MATCH_SETTLE_S:
            break
        if now > deadline:
            raise GraphError(f"timed out after {timeout:g} s waiting for the graph's publishers")
        spin()
    set_paused(node, spin, False, max(0.1, deadline - time.monotonic()), gone_is_done=gone_is_done)


class GraphClient:
    """A short-lived, hidden node (``_hopper_cli_<pid>``, as ros2cli's ``_ros2cli_<pid>``) that asks the graph.

    rclpy's signal handlers are off: a Ctrl-C or SIGTERM then arrives as KeyboardInterrupt (see cli.main)
    instead of shutting the context down under a running verb (ExternalShutdownException tracebacks).
    """

    def __init__(self) -> None:
        if not rclpy.ok():
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f"_hopper_cli_{os.getpid()}", start_parameter_services=False)
        self._warned: set[int] = set()

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def spin(self, seconds: float = 0.05) -> None:
        rclpy.spin_once(self.node, timeout_sec=seconds)

    def _settle(self, done: Callable[[], bool], timeout: float = DISCOVERY_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            self.spin()
        return done()

    def _result(self, future: Future, what: str, timeout: float = SERVICE_WAIT_S) -> Any:
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        if not future.done():
            raise GraphError(f"{what} did not answer within {timeout:g} s")
        return future.result()

    def _stable(self, snapshot: Callable[[], Any], minimum_s: float = 1.5, quiet_s: float = 1.0) -> Any:
        """Discovery has no end signal: wait at least ``minimum_s`` and until nothing new shows for ``quiet_s``."""
        start = changed = time.monotonic()
        last = snapshot()
        while time.monotonic() - start < DISCOVERY_S * 2:
            self.spin()
            now, current = time.monotonic(), snapshot()
            if current != last:
                last, changed = current, now
            elif current and now - start >= minimum_s and now - changed >= quiet_s:
                break
        return last

    # --- nodes, topics, services ---
    def node_names(self) -> list[str]:
        """Every node but the hidden ones (``_...``, such as this one), as ``ros2 node list`` shows them."""
        def names() -> list[str]:
            found = self.node.get_node_names_and_namespaces()
            return sorted({f"{ns.rstrip('/')}/{n}" for n, ns in found if not n.startswith("_")})

        return self._stable(names)

    def topics(self) -> dict[str, list[str]]:
        return self._stable(lambda: dict(sorted((n, t) for n, t in self.node.get_topic_names_and_types()
                                                if not topic_or_service_is_hidden(n))))

    def services(self) -> dict[str, list[str]]:
        return self._stable(lambda: dict(sorted((n, t) for n, t in self.node.get_service_names_and_types()
                                                if not topic_or_service_is_hidden(n))))

    def _others_types(self, name: str, service: bool) -> set[str]:
        """The types other nodes use ``name`` with (this node's own endpoints are in the graph too)."""
        if not service:
            infos = [*self.node.get_publishers_info_by_topic(name), *self.node.get_subscriptions_info_by_topic(name)]
            return {i.topic_type for i in infos if i.node_name != self.node.get_name()}
        types: set[str] = set()
        for node, namespace in self.node.get_node_names_and_namespaces():
            if node != self.node.get_name():
                found = dict(self.node.get_service_names_and_types_by_node(node, namespace))
                types.update(found.get(name, []))
        return types

    def _check_type(self, name: str, type_name: str, service: bool = False) -> None:
        """BadInputError if other nodes use ``name`` with other types only (DDS would never match them)."""
        kind = "srv" if service else "msg"
        wanted = type_name if type_name.count("/") == 2 else type_name.replace("/", f"/{kind}/")
        types = self._others_types(name, service)
        if types and wanted not in types:
            raise BadInputError(f"{'service' if service else 'topic'} {name} has type {', '.join(sorted(types))}, "
                                f"not {type_name}")

    def _published_type(self, topic: str, deadline: float) -> str | None:
        """The type of ``topic``'s publishers; says so once (ros2cli's words) and keeps waiting while there are none.
        None if ``deadline`` (monotonic) passes first."""
        warned = False
        start = time.monotonic()
        while True:
            types = {i.topic_type for i in self.node.get_publishers_info_by_topic(topic)}
            if len(types) > 1:
                raise GraphError(f"cannot subscribe to {topic}: it has more than one type ({', '.join(sorted(types))})")
            if types:
                return types.pop()
            now = time.monotonic()
            if now > deadline:
                return None
            if not warned and now - start > DISCOVERY_S:
                warn(f"WARNING: topic [{topic}] does not appear to be published yet")
                warned = True
            self.spin()

    def _qos_for(self, topic: str) -> QoSProfile:
        """A subscription QoS every current publisher of ``topic`` can serve (as ros2 topic echo picks it)."""
        from hopper_ros.interfaces import qos_serving

        return qos_serving([i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)])

    def echo(self, topic: str, count: int, timeout: float, type_name: str | None = None,
             out: Callable[[str], None] = print) -> int:
        """Print ``count`` messages (0 = until Ctrl-C or ``timeout``); returns how many were printed.

        Waits for a publisher (saying so) unless the type is given; then subscribes with a QoS its publishers
        serve, re-subscribing once if the first publisher appears only later (so a latched message is not missed).
        """
        topic = resolve_name(topic)
        deadline = time.monotonic() + timeout if timeout > 0 else float("inf")
        if type_name:
            cls = interface_class(type_name)
            self._settle(lambda: bool(self.node.get_publishers_info_by_topic(topic)))
            self._check_type(topic, type_name)
        else:
            found = self._published_type(topic, deadline)
            if found is None:
                return 0
            cls = message_class(found)
        received: list[Any] = []
        adapted = bool(self.node.get_publishers_info_by_topic(topic))
        if not adapted:
            warn(f"WARNING: topic [{topic}] does not appear to be published yet")
        subscription = self.node.create_subscription(cls, topic, received.append, self._qos_for(topic))
        printed = 0
        while (count == 0 or printed < count) and time.monotonic() < deadline:
            self.spin()
            if type_name and not received:  # discovery may show the topic's real type only now
                self._check_type(topic, type_name)
            if not adapted and not received and self.node.get_publishers_info_by_topic(topic):
                self.node.destroy_subscription(subscription)
                subscription = self.node.create_subscription(cls, topic, received.append, self._qos_for(topic))
                adapted = True
            while received and (count == 0 or printed < count):
                out(to_yaml(received.pop(0)) + "\n---")
                printed += 1
        return printed

    def hz(self, topic: str, window: int, duration: float) -> dict[str, float]:
        """Message rate over wall time, like ``ros2 topic hz``: average, min/max period, std dev."""
        topic = resolve_name(topic)
        type_name = self._published_type(topic, float("inf")) or ""  # no deadline: it returns a type
        stamps: list[float] = []
        sub = self.node.create_subscription(message_class(type_name), topic,
                                            lambda _m: stamps.append(time.monotonic()), self._qos_for(topic))
        if not self._settle(lambda: sub.get_publisher_count() > 0, 10.0):  # listen only once connected
            raise GraphError(f"could not connect to a publisher of {topic}")
        stamps.clear()
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.spin()
        periods = [b - a for a, b in itertools.pairwise(stamps)][-window:]
        if not periods:
            raise GraphError(f"fewer than two messages on {topic} in {duration:g} s")
        mean = statistics.fmean(periods)
        return {"rate": 1.0 / mean, "min": min(periods), "max": max(periods),
                "std": statistics.pstdev(periods), "window": len(periods)}

    def publish(self, topic: str, type_name: str, values: str, qos: QoSProfile, *, times: int = 0,
                rate: float = 1.0, wait_matching: int | None = None, max_wait: float = 10.0,
                out: Callable[[str], None] = print) -> None:
        """``ros2 topic pub``: ``times`` messages (0 = until Ctrl-C) at ``rate`` Hz.

        With ``times`` (``--once`` is 1) it first waits, at most ``max_wait`` s, for ``wait_matching``
        subscriptions (default 1) and for every compatible subscription the graph shows, and after the last
        message for the reliable ones to acknowledge it: what was published has reached the current subscribers.
        """
        topic = resolve_name(topic)
        msg = fill_message(new_message(interface_class(type_name)), parse_fields(values))
        required = (1 if times else 0) if wait_matching is None else wait_matching
        callbacks = PublisherEventCallbacks(incompatible_qos=lambda info: self._incompatible(topic, qos, info))
        publisher = self.node.create_publisher(type(msg), topic, qos, event_callbacks=callbacks)
        self._wait_for_subscriptions(publisher, topic, type_name, qos, required, max_wait, out)
        out("publisher: beginning loop")
        period, count, next_at = 1.0 / rate, 0, time.monotonic()
        while times == 0 or count < times:
            self.spin(max(0.0, min(0.05, next_at - time.monotonic())))
            if time.monotonic() >= next_at:
                publisher.publish(msg)
                count += 1
                out(f"publishing #{count}: {msg!r}\n")
                next_at += period
        if qos.reliability == ReliabilityPolicy.RELIABLE:
            self._wait_acked(publisher, topic)
        else:  # nothing to wait for: give the last message time to leave, as ros2cli does (0.1 s)
            self._settle(lambda: False, 0.1)

    def _incompatible(self, topic: str, qos: QoSProfile, info: Any) -> None:
        """A subscription this publisher cannot serve: say which policy and what to add, once per policy."""
        if info.last_policy_kind in self._warned:
            return
        self._warned.add(info.last_policy_kind)
        hint = _qos_hint(qos, self.node.get_subscriptions_info_by_topic(topic))
        warn(f"WARNING: a subscription of {topic} requests an incompatible {QoSPolicyKind(info.last_policy_kind).name}"
             f" QoS and gets nothing from this publisher" + (f": add {hint}" if hint else ""))

    def _wait_for_subscriptions(self, publisher: Any, topic: str, type_name: str, qos: QoSProfile, required: int,
                                max_wait: float, out: Callable[[str], None]) -> None:
        if required <= 0:
            return
        start = changed = time.monotonic()
        last: tuple[int, int] | None = None
        announced = False
        while True:
            self._check_type(topic, type_name)
            subscriptions = self.node.get_subscriptions_info_by_topic(topic)
            known = sum(_serves(qos, i.qos_profile) for i in subscriptions)
            now, state = time.monotonic(), (publisher.get_subscription_count(), known)
            if state != last:
                last, changed = state, now
            matched = state[0]
            if matched >= max(required, known) and now - changed >= QUIET_S:
                return
            if now - start > max_wait:
                if matched >= required:
                    return  # a subscription the graph lists did not match in time: the ones that did have it
                hint = _qos_hint(qos, subscriptions)
                raise GraphError(f"no subscription to {topic} matched within {max_wait:g} s (found {matched} of "
                                 f"{required})" + (f"; its subscriptions need {hint}" if hint else ""))
            if matched < required and not announced:
                out(f"Waiting for at least {required} matching subscription(s)...")
                announced = True
            self.spin()

    def _wait_acked(self, publisher: Any, topic: str) -> None:
        """Until every matched reliable subscription has acknowledged (in short slices, so Ctrl-C is prompt)."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + ACK_WAIT_S
        while not publisher.wait_for_all_acked(Duration(seconds=0.1)):
            if time.monotonic() > deadline:
                raise GraphError(f"the subscriptions of {topic} did not acknowledge within {ACK_WAIT_S:g} s")

    def call(self, service: str, type_name: str, values: str, timeout: float,
             out: Callable[[str], None] = print) -> Any:
        """``ros2 service call``: wait (at most ``timeout`` s) for the service, call it once, print the response."""
        service = resolve_name(service, service=True)
        cls = interface_class(type_name, "srv")
        request = fill_message(new_message(cls.Request), parse_fields(values))
        client = self.node.create_client(cls, service)
        deadline = time.monotonic() + timeout
        if not client.service_is_ready():
            out("waiting for service to become available...")
        while not client.service_is_ready():
            self._check_type(service, type_name, service=True)
            if time.monotonic() > deadline:
                raise GraphError(f"service {service} not available (waited {timeout:g} s; hopper service list)")
            self.spin()
        out(f"requester: making request: {request!r}\n")
        response = self._result(client.call_async(request), service, timeout)
        out(f"response:\n{response!r}\n")
        return response

    # --- parameters ---
    def _parameters(self, node: str) -> tuple[str, AsyncParameterClient]:
        """(full node name, rclpy's parameter client of it), once its parameter services are there."""
        name = "/" + node.lstrip("/")
        try:
            client = AsyncParameterClient(self.node, name)
        except (InvalidServiceNameException, ValueError):
            raise BadInputError(f"{node!r} is not a valid node name") from None
        if not client.wait_for_services(timeout_sec=SERVICE_WAIT_S):
            raise GraphError(f"node {node} not found (no service {name}/get_parameters)")
        return name, client

    def param_names(self, node: str) -> list[str]:
        name, client = self._parameters(node)
        return sorted(self._result(client.list_parameters(), f"{name}/list_parameters").result.names)

    def param_get(self, node: str, parameter: str) -> ParameterValue:
        name, client = self._parameters(node)
        values = self._result(client.get_parameters([parameter]), f"{name}/get_parameters").values
        if not values:  # rclpy answers an undeclared name with no values at all
            raise GraphError(f"{name} has no parameter {parameter!r} (hopper param list {name})")
        if values[0].type == ParameterType.PARAMETER_NOT_SET:
            raise GraphError(f"parameter {parameter!r} not set on {name}")
        return values[0]

    def param_set(self, node: str, parameter: str, text: str) -> tuple[bool, str]:
        """Set from text, typed as YAML the way ``ros2 param set`` types it; (successful, reason)."""
        name, client = self._parameters(node)
        try:
            value = get_parameter_value(text)
        except yaml.YAMLError:  # it falls back to a string only on some YAML errors; do so on all
            value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)
        future = client.set_parameters([ParameterMsg(name=parameter, value=value)])
        result = self._result(future, f"{name}/set_parameters").results[0]
        if not result.successful and "undeclared" in result.reason:  # rclpy's reason names no parameter
            return False, f"{name} has no parameter {parameter!r} (hopper param list {name})"
        return result.successful, result.reason

    def param_dump(self, node: str) -> str:
        """Every parameter of ``node`` as a ``--params-file`` (``/node:`` ``ros__parameters:`` ...), as
        ``ros2 param dump`` writes it: dotted names nested, keys sorted."""
        name, client = self._parameters(node)
        names = sorted(self._result(client.list_parameters(), f"{name}/list_parameters").result.names)
        values = self._result(client.get_parameters(names), f"{name}/get_parameters").values
        tree: dict[str, Any] = {}
        for parameter, value in zip(names, values, strict=True):
            *parents, leaf = parameter.split(".")
            branch = tree
            for part in parents:
                branch = branch.setdefault(part, {})
            branch[leaf] = parameter_value_to_python(value)
        return yaml.dump({name: {"ros__parameters": tree}}, default_flow_style=False)


TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "Boolean", ParameterType.PARAMETER_INTEGER: "Integer",
    ParameterType.PARAMETER_DOUBLE: "Double", ParameterType.PARAMETER_STRING: "String",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte array", ParameterType.PARAMETER_BOOL_ARRAY: "Boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer array", ParameterType.PARAMETER_DOUBLE_ARRAY: "Double array",
    ParameterType.PARAMETER_STRING_ARRAY: "String array",
}


def describe_value(value: ParameterValue) -> str:
    """``ros2 param get`` style: "Double value is: 0.08"."""
    return f"{TYPE_NAMES.get(value.type, 'Unknown')} value is: {parameter_value_to_python(value)}"
