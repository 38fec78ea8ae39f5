"""``hopper topic|node|param``: the ros2cli verbs users need, on rclpy's graph API and parameter services.

Output follows ros2cli's formats closely (``ros2 topic echo`` YAML with ``---`` separators, ``ros2 param
get`` "Double value is: ..."), so a ROS user feels at home.
"""

from __future__ import annotations

import importlib
import itertools
import statistics
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

DISCOVERY_S = 2.0  # how long a verb waits for the graph to show what it asks about


class GraphError(RuntimeError):
    """A verb could not do what was asked (no such topic, node or parameter); the text says which."""


def message_class(type_name: str) -> type:
    """The Python class of a type name such as ``sensor_msgs/msg/JointState``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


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


def start_simulation(node: Node, spin: Callable[[], None], timeout: float = 60.0) -> None:
    """Unpause a simulation started with ``start_paused``, once every subscription of ``node`` is matched.

    So nothing the node listens to is missed at the start. A service response can be lost while the
    service's side of discovery completes (Fast DDS); the call is idempotent, so it is repeated until one
    answer arrives.
    """
    from std_srvs.srv import SetBool

    from hopper_ros import interfaces as hi

    def wait(condition: Callable[[], bool], seconds: float, what: str) -> None:
        deadline = time.monotonic() + seconds
        while not condition():
            if time.monotonic() > deadline:
                raise GraphError(f"timed out after {seconds:g} s waiting for {what}")
            spin()

    deadline = time.monotonic() + timeout
    subscriptions = list(node.subscriptions)
    wait(lambda: all(s.get_publisher_count() > 0 for s in subscriptions), timeout, "the graph's publishers")
    client = node.create_client(SetBool, hi.PAUSE_SERVICE)
    try:
        wait(client.service_is_ready, max(0.1, deadline - time.monotonic()), f"{hi.PAUSE_SERVICE}")
        while True:
            future = client.call_async(SetBool.Request(data=False))
            try:
                wait(future.done, min(3.0, max(0.1, deadline - time.monotonic())), f"{hi.PAUSE_SERVICE}")
                return
            except GraphError:
                if time.monotonic() > deadline:
                    raise
    finally:
        node.destroy_client(client)


class GraphClient:
    """A short-lived node that asks the graph questions."""

    def __init__(self) -> None:
        if not rclpy.ok():
            rclpy.init()
        self.node = Node("hopper_cli", start_parameter_services=False)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _settle(self, done: Callable[[], bool], timeout: float = DISCOVERY_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if done():
                return True
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return done()

    def _stable(self, snapshot: Callable[[], Any], minimum_s: float = 1.5, quiet_s: float = 1.0) -> Any:
        """Discovery has no end signal: wait at least ``minimum_s`` and until nothing new shows for ``quiet_s``."""
        start = changed = time.monotonic()
        last = snapshot()
        while time.monotonic() - start < DISCOVERY_S * 2:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            now, current = time.monotonic(), snapshot()
            if current != last:
                last, changed = current, now
            elif current and now - start >= minimum_s and now - changed >= quiet_s:
                break
        return last

    # --- nodes and topics ---
    def node_names(self) -> list[str]:
        def names() -> list[str]:
            found = self.node.get_node_names_and_namespaces()
            return sorted({f"{ns.rstrip('/')}/{n}" for n, ns in found if n != "hopper_cli"})

        return self._stable(names)

    def topics(self) -> dict[str, list[str]]:
        return self._stable(lambda: dict(sorted(self.node.get_topic_names_and_types())))

    def _topic_type(self, topic: str, timeout: float = 10.0) -> str:
        found: dict[str, list[str]] = {}

        def known() -> bool:
            found.update(dict(self.node.get_topic_names_and_types()))
            return topic in found

        if not self._settle(known, timeout):
            raise GraphError(f"topic {topic} does not appear to be published (waited {timeout:g} s)")
        return found[topic][0]

    def _qos_for(self, topic: str) -> QoSProfile:
        """A subscription QoS every current publisher of ``topic`` can serve (as ros2 topic echo picks it)."""
        infos = self.node.get_publishers_info_by_topic(topic)
        reliable = bool(infos) and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        return QoSProfile(depth=100,
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def echo(self, topic: str, count: int, timeout: float, out: Callable[[str], None] = print) -> int:
        """Print ``count`` messages (0 = until Ctrl-C or ``timeout``); returns how many were printed."""
        cls = message_class(self._topic_type(topic, timeout if timeout > 0 else 10.0))
        received: list[Any] = []
        self.node.create_subscription(cls, topic, received.append, self._qos_for(topic))
        printed, deadline = 0, time.monotonic() + timeout if timeout > 0 else float("inf")
        while (count == 0 or printed < count) and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            while received and (count == 0 or printed < count):
                out(to_yaml(received.pop(0)) + "\n---")
                printed += 1
        return printed

    def hz(self, topic: str, window: int, duration: float) -> dict[str, float]:
        """Message rate over wall time, like ``ros2 topic hz``: average, min/max period, std dev."""
        cls = message_class(self._topic_type(topic))
        stamps: list[float] = []
        sub = self.node.create_subscription(cls, topic, lambda _m: stamps.append(time.monotonic()),
                                            self._qos_for(topic))
        if not self._settle(lambda: sub.get_publisher_count() > 0, 10.0):  # listen only once connected
            raise GraphError(f"could not connect to a publisher of {topic}")
        stamps.clear()
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        periods = [b - a for a, b in itertools.pairwise(stamps)][-window:]
        if not periods:
            raise GraphError(f"fewer than two messages on {topic} in {duration} s")
        mean = statistics.fmean(periods)
        return {"rate": 1.0 / mean, "min": min(periods), "max": max(periods),
                "std": statistics.pstdev(periods), "window": len(periods)}

    # --- parameters ---
    def _call(self, node: str, srv_type: type, suffix: str, request: Any, timeout: float = 5.0) -> Any:
        name = f"{node.rstrip('/')}/{suffix}" if node.startswith("/") else f"/{node}/{suffix}"
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise GraphError(f"node {node} not found (no service {name})")
            future = client.call_async(request)
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
            if not future.done():
                raise GraphError(f"{name} did not answer within {timeout} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def param_names(self, node: str) -> list[str]:
        return sorted(self._call(node, ListParameters, "list_parameters", ListParameters.Request()).result.names)

    def param_get(self, node: str, name: str) -> ParameterValue:
        value = self._call(node, GetParameters, "get_parameters", GetParameters.Request(names=[name])).values[0]
        if value.type == ParameterType.PARAMETER_NOT_SET:
            raise GraphError(f"parameter {name} not set on {node}")
        return value

    def param_set(self, node: str, name: str, text: str) -> tuple[bool, str]:
        """Set from text (parsed as YAML, as ros2 param set does); (successful, reason)."""
        import yaml

        value = parameter_value(yaml.safe_load(text))
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        result = self._call(node, SetParameters, "set_parameters", request).results[0]
        return result.successful, result.reason


TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "Boolean", ParameterType.PARAMETER_INTEGER: "Integer",
    ParameterType.PARAMETER_DOUBLE: "Double", ParameterType.PARAMETER_STRING: "String",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte array", ParameterType.PARAMETER_BOOL_ARRAY: "Boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer array", ParameterType.PARAMETER_DOUBLE_ARRAY: "Double array",
    ParameterType.PARAMETER_STRING_ARRAY: "String array",
}
_FIELDS = {
    ParameterType.PARAMETER_BOOL: "bool_value", ParameterType.PARAMETER_INTEGER: "integer_value",
    ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte_array_value", ParameterType.PARAMETER_BOOL_ARRAY: "bool_array_value",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer_array_value",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double_array_value",
    ParameterType.PARAMETER_STRING_ARRAY: "string_array_value",
}


def value_of(value: ParameterValue) -> Any:
    field = _FIELDS.get(value.type)
    v = getattr(value, field) if field else None
    return list(v) if field and field.endswith("array_value") else v


def describe_value(value: ParameterValue) -> str:
    """``ros2 param get`` style: "Double value is: 0.08"."""
    return f"{TYPE_NAMES.get(value.type, 'Unknown')} value is: {value_of(value)}"


def parameter_value(python: Any) -> ParameterValue:
    """A ParameterValue from a YAML-parsed value."""
    v = ParameterValue()
    if isinstance(python, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, python
    elif isinstance(python, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, python
    elif isinstance(python, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, python
    elif isinstance(python, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, python
    elif isinstance(python, list) and all(isinstance(i, str) for i in python):
        v.type, v.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, python
    elif isinstance(python, list) and all(isinstance(i, float | int) and not isinstance(i, bool) for i in python):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(i) for i in python]
    else:
        raise GraphError(f"cannot set a parameter to {python!r}")
    return v
