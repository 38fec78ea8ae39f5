"""The waiting helpers every node uses, on a real rclpy node in this process (its own reserved domain)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from hopper_ros import interfaces as hi
from hopper_ros.node_tools import SubscriptionPoller, serve_ready

from .graph_harness import reserved_domain, wait_for


@pytest.fixture
def node(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Node, SingleThreadedExecutor]]:
    with reserved_domain() as domain:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        node = Node("node_tools_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            yield node, executor
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)


def test_serve_ready_runs_what_is_ready_up_to_its_limit_and_stops_when_nothing_is(node):
    node, executor = node
    got: list[float] = []
    node.create_subscription(Float64MultiArray, "/probe", lambda m: got.append(m.data[0]), hi.STATE_QOS)
    pub = node.create_publisher(Float64MultiArray, "/probe", hi.STATE_QOS)
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the probe's own reader")
    assert serve_ready(executor) == 0  # nothing ready: one empty wait, no callback
    for i in range(5):
        pub.publish(Float64MultiArray(data=[float(i)]))
    # a limit of 2 runs two callbacks at most; the rest wait for the next call, and none is lost
    wait_for(lambda: serve_ready(executor, limit=2) > 0, 10, "the first messages")
    assert 1 <= len(got) <= 2

    def all_served() -> bool:
        serve_ready(executor)
        return len(got) == 5

    wait_for(all_served, 10, "the other messages")
    assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert serve_ready(executor) == 0


def test_subscription_poller_delivers_to_the_callback_and_returns_false_when_nothing_came(node):
    node, _executor = node
    got: list[float] = []
    sub = node.create_subscription(Float64MultiArray, "/probe", lambda m: got.append(m.data[0]), hi.STATE_QOS)
    pub = node.create_publisher(Float64MultiArray, "/probe", hi.STATE_QOS)
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the probe's own reader")
    poller = SubscriptionPoller(node, [sub])
    assert poller.poll(0.0) is False and got == []
    pub.publish(Float64MultiArray(data=[7.0]))
    wait_for(lambda: poller.poll(0.05) or bool(got), 10, "the message through the poller")
    assert got == [7.0]
    assert poller.poll(0.0) is False


def test_the_private_rclpy_api_the_helpers_use_is_the_locked_version():
    """wait_for_messages, take_message and prefer_sim_time use rclpy internals (there is no public API for them):
    they are written against the lock's rclpy, which must be the one installed."""
    import importlib.metadata
    from pathlib import Path

    from hopper_ros.node_tools import RCLPY_VERSION

    pinned = [line.split("==")[1].strip() for line in (Path(__file__).parents[2] / "requirements.in").read_text()
              .splitlines() if line.startswith("ros-jazzy-rclpy==")]
    assert pinned == [RCLPY_VERSION] and importlib.metadata.version("ros-rclpy") == RCLPY_VERSION


def test_wait_for_messages_and_take_message_see_only_what_arrived(node):
    from hopper_ros.node_tools import take_message, wait_for_messages

    node, _executor = node
    first = node.create_subscription(Float64MultiArray, "/probe_a", lambda m: None, hi.STATE_QOS)
    second = node.create_subscription(Float64MultiArray, "/probe_b", lambda m: None, hi.STATE_QOS)
    pub = node.create_publisher(Float64MultiArray, "/probe_b", hi.STATE_QOS)
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the probe's own reader")
    assert wait_for_messages([first, second], node.context, 0.0) == []
    pub.publish(Float64MultiArray(data=[3.0, 4.0]))
    wait_for(lambda: wait_for_messages([first, second], node.context, 0.05) == [second], 10,
             "the message on the second subscription alone")
    message, info = take_message(second)
    assert list(message.data) == [3.0, 4.0] and info["publication_sequence_number"] >= 1
    assert take_message(second) is None and take_message(first) is None
    pub.publish(Float64MultiArray(data=[5.0]))
    wait_for(lambda: wait_for_messages([second], node.context, 0.05) == [second], 10, "the next message")
    raw, _info = take_message(second, raw=True)
    assert isinstance(raw, bytes) and len(raw) > 8


def test_prefer_sim_time_leaves_an_explicit_choice_alone():
    from rclpy.context import Context

    from hopper_ros.node_tools import prefer_sim_time

    with reserved_domain() as domain:
        for args, expected in ((["--ros-args", "-p", "use_sim_time:=false"], False), ([], True)):
            context = Context()
            rclpy.init(args=["probe", *args], context=context, domain_id=domain)
            try:
                probe = Node("sim_time_probe", context=context)
                prefer_sim_time(probe)
                assert probe.get_parameter("use_sim_time").value is expected, args
                probe.destroy_node()
            finally:
                rclpy.shutdown(context=context)
