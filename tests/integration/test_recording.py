"""``hopper launch --record``: the MCAP file a real launch writes, read back as Foxglove and ros2 bag would read it."""

from __future__ import annotations

import itertools
import subprocess
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from hopper_bringup.recording import GRAPH_TOPICS, format_bag_info, read_bag_info
from hopper_core.episode import EpisodeConfig, run_episode
from hopper_core.gains import HAND_TUNED
from hopper_core.initial_conditions import test_set
from hopper_core.model import JOINT_NAMES
from hopper_core.policy import FixedGainsPolicy
from hopper_ros import interfaces as hi

from .graph_harness import HOPPER, hopper_launch

pytestmark = pytest.mark.integration

PER_TICK = (hi.CLOCK_TOPIC, hi.JOINT_STATES_TOPIC, hi.ODOM_TOPIC, hi.JOINT_COMMANDS_TOPIC)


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


def test_record_one_lockstep_episode_and_read_it_back(tmp_path):
    bag = tmp_path / "run" / "graph.mcap"
    # generous timeouts: on a loaded machine a timeout (safe command) would be a legitimate difference from the
    # in-process reference; the protocol itself never makes one
    overrides = {"hopper_sim": {"command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0}}
    with hopper_launch(tmp_path, overrides, "--episodes", "1", "--record", str(bag)) as (launch, _config, _domain):
        output, _ = launch.communicate(timeout=120)
    assert launch.returncode == 0, output[-3000:]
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
