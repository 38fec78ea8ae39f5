"""``hopper launch --record``: the MCAP file a real launch writes, read back as Foxglove and ros2 bag would read it.

One lockstep episode is recorded once per module and read by the project's reader (mcap + mcap_ros2) and by an
independent rosbag2 reader (rosbags, with the stock ROS 2 Jazzy type store).
"""

from __future__ import annotations

import array
import importlib
import itertools
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.typesys import Stores, get_typestore

from hopper_bringup.recording import GRAPH_TOPICS, format_bag_info, read_bag_info
from hopper_core.control.gains import GAIN_NAMES, HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_ros import interfaces as hi

from .graph_harness import HOPPER, hopper_launch

pytestmark = pytest.mark.integration

PER_TICK = (hi.CLOCK_TOPIC, hi.JOINT_STATES_TOPIC, hi.ODOM_TOPIC, hi.JOINT_COMMANDS_TOPIC)
TICK_NS = 5_000_000  # control_rate_hz = 200 (the default config)


@dataclass(frozen=True)
class Recording:
    bag: Path
    returncode: int
    output: str


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Recording:
    """`hopper launch --episodes 1 --record BAG` of the default (lockstep, fixed gains, test start 0) graph."""
    directory = tmp_path_factory.mktemp("recording")
    bag = directory / "run" / "graph.mcap"
    # generous timeouts: on a loaded machine a timeout (safe command) would be a legitimate difference from the
    # in-process reference; the protocol itself never makes one
    overrides = {"hopper_sim": {"command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0}}
    with hopper_launch(directory, overrides, "--episodes", "1", "--record", str(bag)) as (launch, _config, _domain):
        output, _ = launch.communicate(timeout=120)
    return Recording(bag, launch.returncode, output)


def read_back(path: Path) -> tuple[object, dict[str, list]]:
    """The summary and, per topic, (channel, message, decoded) in log-time order, decoded by mcap_ros2."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        messages: dict[str, list] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert schema is not None and schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            messages.setdefault(channel.topic, []).append((channel, message, decoded))
    return summary, messages


def test_record_one_lockstep_episode_and_read_it_back(tmp_path, recording):
    bag, output = recording.bag, recording.output
    assert recording.returncode == 0, output[-3000:]
    assert f"[record] {bag}:" in output and "sequence gaps" not in output, output[-3000:]

    summary, messages = read_back(bag)
    assert summary is not None and summary.statistics is not None  # finalised: summary and footer written
    channels = {c.topic: c for c in summary.channels.values()}
    for spec in GRAPH_TOPICS:  # every topic of the graph, with its type and the QoS its publishers offer
        assert spec.name in channels, spec.name
        channel = channels[spec.name]
        assert summary.schemas[channel.schema_id].name == spec.type_name
        offered = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert offered and all(q["reliability"] == "reliable" for q in offered), spec.name
        assert all(q["durability"] == spec.qos.durability.name.lower() for q in offered), spec.name
        if spec.name.startswith("/hopper") or spec.name in (hi.CLOCK_TOPIC, hi.JOINT_STATES_TOPIC):
            assert all(q["history"] == "keep_last" and q["depth"] == spec.qos.depth for q in offered), spec.name
        assert channel.metadata.get("topic_type_hash", "").startswith("RIHS01_"), spec.name
    counts = {topic: len(v) for topic, v in messages.items()}
    assert {channels[t].id: n for t, n in counts.items()} == dict(summary.statistics.channel_message_counts)

    # what the simulation says it did, from its last /diagnostics
    diagnostics = messages["/diagnostics"][-1][2].status[0]
    said = {kv.key: int(kv.value) for kv in diagnostics.values}
    assert said["episodes"] == 1 and said["command_timeouts"] == 0 and said["gains_timeouts"] == 0
    assert said["ticks"] == 1000  # 5 s at 200 Hz
    for topic in PER_TICK:
        assert counts[topic] == said["ticks"], (topic, counts)

    # content: joint states and odometry of every tick, in order, stamped with the tick; publish time = stamp
    joints = messages[hi.JOINT_STATES_TOPIC]
    stamps = [hi.ns_of(d.header.stamp) for _c, _m, d in joints]
    assert stamps == [i * 5_000_000 for i in range(said["ticks"])]
    assert all(list(d.name) == list(JOINT_NAMES) and len(d.position) == 3 for _c, _m, d in joints)
    assert [m.publish_time for _c, m, _d in joints] == stamps
    assert all(b[1].log_time >= a[1].log_time for a, b in itertools.pairwise(joints))
    odom = messages[hi.ODOM_TOPIC]
    assert [hi.ns_of(d.header.stamp) for _c, _m, d in odom] == stamps
    assert all(d.header.frame_id == hi.ODOM_FRAME and d.child_frame_id == hi.BASE_FRAME for _c, _m, d in odom)
    assert [m.publish_time for _c, m, _d in messages[hi.CLOCK_TOPIC]] == stamps
    assert [m.publish_time for _c, m, _d in messages[hi.JOINT_COMMANDS_TOPIC]] == stamps  # the tick each answers

    # the decisions, decoded through the project's own reader, match the same episode run in-process
    bounds = [hi.BoundMessage.from_msg(d) for _c, _m, d in messages[hi.BOUND_TOPIC]]
    reference = run_episode(test_set()[0], FixedGainsPolicy(HAND_TUNED), EpisodeConfig(), episode=0)
    assert [b.bound for b in bounds] == list(range(len(bounds)))  # the done message: the bounds that ended
    assert [b.done for b in bounds] == [False] * (len(bounds) - 1) + [True]
    assert len(bounds) == len(reference.bounds) + 1
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)
    assert bounds[-1].fallen == reference.fallen and all(b.gains == HAND_TUNED for b in bounds)
    assert [m.publish_time for _c, m, _d in messages[hi.BOUND_TOPIC]] == [b.time_ns for b in bounds]
    assert counts[hi.GAINS_TOPIC] == len(bounds) - 1  # one answer per decision

    # hopper bag info: the topics, their counts and the duration, in ros2 bag info's layout
    info = subprocess.run([HOPPER, "bag", "info", str(bag)], capture_output=True, text=True, timeout=30)
    assert info.returncode == 0, info.stderr
    for topic, channel in channels.items():  # topics that had publishers but no message are listed with 0
        type_name, n = summary.schemas[channel.schema_id].name, counts.get(topic, 0)
        assert f"Topic: {topic} | Type: {type_name} | Count: {n} | Serialization Format: cdr" in info.stdout, topic
    assert f"Messages:          {sum(counts.values())}" in info.stdout
    duration = (summary.statistics.message_end_time - summary.statistics.message_start_time) / 1e9
    assert f"Duration:          {duration:.9f}s" in info.stdout

    # a file cut off mid-way (a crash) is still readable up to its last complete chunk
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size * 2 // 3])
    partial = read_bag_info(cut)
    assert not partial.finalised
    assert 0 < partial.messages < sum(counts.values())
    assert {t.name for t in partial.topics} <= set(channels)
    assert "no summary" in format_bag_info(partial)


def _ros_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (ROS's own deserialiser is the reference)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _differences(ros: Any, other: Any, where: str = "") -> list[str]:
    """Where a message decoded by rosbags differs from the same bytes deserialised by rclpy (field by field)."""
    if hasattr(type(ros), "get_fields_and_field_types"):
        return [d for name in ros.get_fields_and_field_types()
                for d in _differences(getattr(ros, name), getattr(other, name), f"{where}.{name}")]
    if isinstance(ros, list | tuple | array.array | np.ndarray):
        if len(ros) != len(other):
            return [f"{where}: {len(ros)} elements, rosbags {len(other)}"]
        return [d for i, (a, b) in enumerate(zip(ros, other, strict=True)) for d in _differences(a, b, f"{where}[{i}]")]
    if isinstance(ros, bytes):  # byte fields: rclpy gives bytes of length 1, rosbags integers
        ros = int.from_bytes(ros, "little")
    same = ros == other or (isinstance(ros, float) and np.isnan(ros) and np.isnan(other))  # the same bytes
    return [] if same else [f"{where}: {ros!r} != {other!r}"]


def test_every_recorded_message_decodes_with_rosbags_and_the_jazzy_type_store(recording):
    """rosbags (an independent rosbag2 implementation) reads the file as a rosbag2 MCAP bag: every connection is a
    stock Jazzy type with its hash, QoS metadata rosbag2 can parse, every message decodes and equals what rclpy
    deserialises from the same bytes, the counts are what the project's reader says, and the values are the
    episode's."""
    bag = recording.bag
    assert recording.returncode == 0, recording.output[-3000:]
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    with open(bag, "rb") as f:  # the topic_type_hash rosbag2 writes per channel (rosbags does not expose it)
        channels = make_reader(f).get_summary().channels.values()
        type_hashes = {c.topic: c.metadata.get("topic_type_hash") for c in channels}

    decoded: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=jazzy) as reader:
        assert {c.topic for c in reader.connections} >= {spec.name for spec in GRAPH_TOPICS}
        specs = {spec.name: spec for spec in GRAPH_TOPICS}
        for connection in reader.connections:
            topic, msgtype = connection.topic, connection.msgtype
            assert msgtype in jazzy.fielddefs, f"{topic}: {msgtype} is not a ROS 2 Jazzy type"
            # the schema embedded in the bag (which rosbags decodes with) is exactly Jazzy's type, and so is the hash
            assert reader.typestore.hash_rihs01(msgtype) == jazzy.hash_rihs01(msgtype) == type_hashes[topic], topic
            assert connection.ext.serialization_format == "cdr", topic
            offered = connection.ext.offered_qos_profiles  # parsed by rosbags as rosbag2 parses them
            assert offered, f"{topic}: no offered_qos_profiles"
            assert all(q.reliability == QosReliability.RELIABLE and q.history == QosHistory.KEEP_LAST
                       for q in offered), (topic, offered)
            if topic in specs:
                durability = QosDurability[specs[topic].qos.durability.name]
                assert all(q.durability == durability for q in offered), (topic, offered)
            if topic.startswith("/hopper") or topic in (hi.CLOCK_TOPIC, hi.JOINT_STATES_TOPIC):
                assert all(q.depth == specs[topic].qos.depth for q in offered), (topic, offered)
            decoded.setdefault(topic, [])
        ros_classes = {c.msgtype: _ros_class(c.msgtype) for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            again = jazzy.deserialize_cdr(raw, connection.msgtype)  # the stock type store, not the bag's schema
            reference = deserialize_message(raw, ros_classes[connection.msgtype])
            for other in (message, again):
                assert not (wrong := _differences(reference, other)), (connection.topic, log_time, wrong[:5])
            decoded[connection.topic].append(message)
        rosbags_counts = {topic: info.msgcount for topic, info in reader.topics.items()}

    # counts: decoded = rosbags' summary = the project's reader (hopper bag info) = the recorder's closing line
    counts = {topic: len(messages) for topic, messages in decoded.items()}
    assert counts == rosbags_counts
    assert counts == {t.name: t.count for t in read_bag_info(bag).topics}
    line = next(x for x in recording.output.splitlines() if x.startswith(f"[record] {bag}:"))
    said = {topic: int(n) for topic, n in re.findall(r"(/[\w/]+) (\d+)", line.split("(", 1)[1])}
    assert counts == said, line
    assert sum(counts.values()) == int(re.search(r": (\d+) messages", line).group(1))

    # values, as rosbags decoded them
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for m in decoded[hi.CLOCK_TOPIC]]
    assert clock == [i * TICK_NS for i in range(1000)]  # 5 s at 200 Hz, in order, none missing
    joints = decoded[hi.JOINT_STATES_TOPIC]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints] == clock
    assert all(list(m.name) == list(JOINT_NAMES) and len(m.position) == len(m.velocity) == 3 for m in joints)
    odom = decoded[hi.ODOM_TOPIC]
    assert all(m.header.frame_id == hi.ODOM_FRAME and m.child_frame_id == hi.BASE_FRAME for m in odom)
    # the body positions are the in-process episode's: the state after reward step i is the one of tick 2 (i + 1)
    reference = run_episode(test_set()[0], FixedGainsPolicy(HAND_TUNED), EpisodeConfig(), record=True, episode=0)
    ref = reference.trajectory
    positions = np.array([[p.x, p.y, p.z] for p in (m.pose.pose.position for m in odom)])
    assert len(ref) == 500 and [round(s * 1e9) for s in ref[:-1, 0]] == clock[2:len(ref) * 2:2]
    assert np.abs(positions[2:len(ref) * 2:2] - ref[:-1, 1:4]).max() <= 1e-9
    commands = decoded[hi.JOINT_COMMANDS_TOPIC]
    assert all([d.label for d in m.layout.dim] == list(JOINT_NAMES) and m.layout.data_offset == 1 for m in commands)
    assert [int(m.data[0]) for m in commands] == clock  # each command answers its tick

    bounds = decoded[hi.BOUND_TOPIC]
    assert all([d.label for d in m.layout.dim] == list(hi.BOUND_FIELDS) and m.layout.data_offset == 0
               and len(m.data) == len(hi.BOUND_FIELDS) for m in bounds)
    rows = [dict(zip(hi.BOUND_FIELDS, m.data.tolist(), strict=True)) for m in bounds]
    assert [r["bound"] for r in rows] == list(range(len(rows)))
    assert [r["done"] for r in rows] == [0.0] * (len(rows) - 1) + [1.0]
    assert sum(r["reward"] for r in rows) == pytest.approx(reference.total_reward, abs=1e-9)
    assert sum(r["steps"] for r in rows) == reference.steps
    assert all((r["k_foot"], r["kp_att"], r["kd_att"]) == tuple(HAND_TUNED.as_array()) for r in rows)
    gains = decoded[hi.GAINS_TOPIC]
    assert all([d.label for d in m.layout.dim] == list(GAIN_NAMES) and m.layout.data_offset == 1 for m in gains)
    assert [int(m.data[0]) for m in gains] == [int(r["time_ns"]) for r in rows[:-1]]  # one answer per decision
    assert all(m.data[1:].tolist() == HAND_TUNED.as_array().tolist() for m in gains)

    diagnostics = {kv.key: kv.value for kv in decoded["/diagnostics"][-1].status[0].values}
    assert diagnostics["ticks"] == "1000" and diagnostics["command_timeouts"] == "0"
    assert {m.name for m in decoded["/rosout"]} <= set(hi.NODE_NAMES)
    assert any(m.name == hi.SIM_NODE and m.msg.startswith("done:") for m in decoded["/rosout"])
