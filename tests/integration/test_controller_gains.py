"""The controller node applies a gain vector atomically: all three parameters in one set, or none."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rcl_interfaces.msg import ParameterEvent
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from hopper_core.control.gains import GAIN_NAMES, HAND_TUNED, Gains
from hopper_ros import interfaces as hi
from raibert_controller.controller_node import ControllerNode

from .graph_harness import reserved_domain, wait_for

pytestmark = pytest.mark.integration


@pytest.fixture
def controller(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[ControllerNode, list[ParameterEvent], Node]]:
    """The real controller node in this process (its own context and domain), and the ParameterEvents it sends."""
    with reserved_domain() as domain:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        node = ControllerNode(context=context)
        probe = Node("parameter_events_probe", context=context)
        events: list[ParameterEvent] = []
        sub = probe.create_subscription(ParameterEvent, "/parameter_events",
                                        lambda e: events.append(e) if e.node == f"/{hi.CONTROLLER_NODE}" else None, 100)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        try:
            wait_for(lambda: sub.get_publisher_count() > 0, 20, "the controller's /parameter_events",
                     spin=lambda: executor.spin_once(timeout_sec=0.02))
            yield node, events, executor
        finally:
            executor.shutdown()
            probe.destroy_node()
            node.destroy_node()
            rclpy.shutdown(context=context)


def unchecked_gains(*values: float) -> Gains:
    """A Gains object that skips its own range check, standing in for a value only the node's parameters refuse."""
    gains = object.__new__(Gains)
    for name, value in zip(GAIN_NAMES, values, strict=True):
        object.__setattr__(gains, name, value)
    return gains


def gain_parameters(node: ControllerNode) -> tuple[float, ...]:
    return tuple(node.get_parameter(name).value for name in GAIN_NAMES)


def test_a_gain_vector_is_one_parameter_set_with_one_event(controller):
    node, events, executor = controller
    new = Gains(0.12, 20.0, 0.3)
    node._apply_gains(new)
    assert node.controller.gains == new and gain_parameters(node) == (0.12, 20.0, 0.3)
    wait_for(lambda: any(e.changed_parameters for e in events), 20, "the event of the change",
             spin=lambda: executor.spin_once(timeout_sec=0.02))
    executor.spin_once(timeout_sec=0.2)  # a second event, if one were sent, would arrive with the first
    changes = [e for e in events if e.changed_parameters]
    assert len(changes) == 1 and {p.name for p in changes[0].changed_parameters} == set(GAIN_NAMES)


def test_a_gain_vector_with_one_refused_value_changes_nothing(controller):
    node, _events, _executor = controller
    node._apply_gains(unchecked_gains(0.12, 20.0, 5.0))  # kd_att 5 is outside its range [0, 2]
    assert node.controller.gains == HAND_TUNED
    assert gain_parameters(node) == (HAND_TUNED.k_foot, HAND_TUNED.kp_att, HAND_TUNED.kd_att)
