"""``hopper launch --record`` and ``hopper bag info``: every topic of the graph into one MCAP file, as rosbag2 would.

rosbag2 cannot be installed from the PyPI wheels, so the recorder is an rclpy node of its own (in a thread of
``hopper launch``) that writes what ``ros2 bag record -a -s mcap`` writes, readable by ``ros2 bag`` on a full
install and by Foxglove:

* MCAP ``ros2`` profile; one channel per topic, message encoding ``cdr``; schemas ``pkg/msg/Type`` with encoding
  ``ros2msg`` (the ``.msg`` text with its dependencies appended, as rosbag2's local message definition source does);
  channel metadata ``offered_qos_profiles`` (the publishers' QoS, YAML in rosbag2's Jazzy layout) and
  ``topic_type_hash``;
* messages are the CDR bytes DDS delivered (raw subscriptions): nothing is deserialised or re-serialised;
* log time = reception time (wall clock, ns since the epoch); publish time = the message's simulated stamp where
  the graph defines one (header stamps, /clock, the stamp of a stamped labelled vector, ``time_ns`` of
  /hopper/bound), else the reception time; sequence = the DDS publication sequence number.

Lossless on the lockstep graph, and the writers never wait for it: the subscriptions are RELIABLE with a deep
KEEP_LAST history, so DDS's threads queue whatever the Python thread has not taken yet; the simulation starts
paused and is unpaused only once every publisher of the graph sends to the recorder (see ``_unpause_step``); the
recorder's participant has DDS settings of its own (see :func:`fastdds_profile`) so that the last messages of a
node that exits are not dropped. Limit: if this process gets no CPU for more than about 0.3 s of the lockstep
graph, messages are lost; the summary reports them as sequence gaps. Chunks (zstd, 256 KiB) go to disk as soon
as each is complete, so a file cut off by a crash is readable up to its last whole chunk; a normal stop (the end
of the episodes, Ctrl-C) writes the summary and footer.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
import socket
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events

from hopper_bringup.graph_tools import RetriedCall
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import take_message, wait_for_messages

DIAGNOSTICS_TOPIC = hi.DIAGNOSTICS_TOPIC
ROSOUT_TOPIC = "/rosout"
PARAMETER_EVENTS_TOPIC = "/parameter_events"
RECORD_DEPTH = 5000
"""History of each recording subscription: 5000 ticks are 5 s of wall time at 1,000 ticks/s, far more than the
recorder ever lags (it keeps up on average; the depth absorbs a chunk being compressed or a busy core)."""
CHUNK_SIZE = 256 * 1024
BATCH_S = 0.02
"""After taking messages, wait this long before the next take: DDS queues what arrives meanwhile (80 messages of
the lockstep graph at most), and one wake-up takes it all. The recorder's CPU for 2 episodes fell from 0.5-0.7 s
(a wake-up per message burst, about 75 us a message) to 0.15-0.2 s, leaving the cores to the lockstep pair."""
DISCOVERY_PERIOD_S = 0.5
DELIMITER = "=" * 80
PRIMITIVE_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
                   "uint32", "int64", "uint64", "string", "wstring"}


def fastdds_profile(domain_id: int) -> str:
    """Fast DDS settings of the recorder's participant only (the nodes keep the defaults; this process reads them
    once, when that participant is created). Measured reasons on this 2-core machine:

    * One UDP socket for everything sent to the recorder: user data and discovery share one port, so one receive
      thread handles them in the order they were sent. A node that exits right after publishing (the simulation
      after its last episode) announces that its writers are gone; on separate sockets the recorder could handle
      that first and drop the messages still queued behind it: the final /hopper/bound and /diagnostics, or the
      last 15-100 ticks, were missing in 3 of 13 launches over shared memory (the default), 2 of 13 over UDP with
      separate sockets, none of 60 with one socket. (A publisher of 50 messages exiting while its subscriber was
      stopped: all lost in 5 of 8 tries over shared memory, 2 of 6 over UDP, 0 of 20 with one socket.)
    * UDP, not shared memory, with an 8 MB receive buffer (4 MB asked, doubled by Linux): what was published is in
      the recorder's socket before ``publish()`` returns, even if the recorder's threads are off the CPU for a
      while (about 0.3 s of the lockstep graph fits; messages beyond that are lost, reported as sequence gaps).
    * Announcements every 0.1 s for the first 10 s, to 32 participants on this host (defaults: 5 times, then every
      3 s, to 4): the recorder starts before the nodes, which learn of it only from an announcement; the paused
      simulation waited about 3 s for it with the defaults, 20 ms with this.
    """
    base = 7400 + 250 * domain_id  # RTPS well-known ports: metatraffic unicast = base + 10 + 2 * participant id
    participant, port = next(((i, base + 10 + 2 * i) for i in range(120) if _udp_port_free(base + 10 + 2 * i)),
                             (None, None))
    unified = "" if participant is None else f"""
      <participantID>{participant}</participantID>
      <defaultUnicastLocatorList><locator><udpv4><port>{port}</port></udpv4></locator></defaultUnicastLocatorList>"""
    meta = "" if port is None else \
        f"<metatrafficUnicastLocatorList><locator><udpv4><port>{port}</port></udpv4></locator>" \
        "</metatrafficUnicastLocatorList>"
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>hopper_recorder_udp</transport_id>
      <type>UDPv4</type>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="hopper_recorder" is_default_profile="true">
    <rtps>{unified}
      <userTransports><transport_id>hopper_recorder_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>{meta}
        <discovery_config><initialAnnouncements>
          <count>100</count><period><sec>0</sec><nanosec>100000000</nanosec></period>
        </initialAnnouncements></discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def _udp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("", port))
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class TopicSpec:
    """A topic the graph is known to have: its type, the QoS its publishers offer, where its sim stamp is."""

    name: str
    type_name: str
    qos: QoSProfile
    stamp: str | None = None  # "front" (header stamp / Time first), "labelled" (Float64MultiArray), None


_ROSOUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

GRAPH_TOPICS = (
    TopicSpec(hi.CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", hi.CLOCK_QOS, "front"),
    TopicSpec(hi.JOINT_STATES_TOPIC, "sensor_msgs/msg/JointState", hi.STATE_QOS, "front"),
    TopicSpec(hi.ODOM_TOPIC, "nav_msgs/msg/Odometry", hi.STATE_QOS, "front"),
    TopicSpec(hi.JOINT_COMMANDS_TOPIC, "std_msgs/msg/Float64MultiArray", hi.STATE_QOS, "labelled"),
    TopicSpec(hi.GAINS_TOPIC, "std_msgs/msg/Float64MultiArray", hi.GAINS_QOS, "labelled"),
    TopicSpec(hi.BOUND_TOPIC, "std_msgs/msg/Float64MultiArray", hi.BOUND_QOS, "labelled"),
    TopicSpec(hi.SCHEDULER_STATS_TOPIC, "std_msgs/msg/Float64MultiArray", hi.SCHEDULER_STATS_QOS),
    TopicSpec(hi.Q_VALUES_TOPIC, "std_msgs/msg/Float64MultiArray", hi.Q_VALUES_QOS, "labelled"),
    TopicSpec(hi.CMD_VEL_TOPIC, "geometry_msgs/msg/TwistStamped", hi.CMD_VEL_QOS, "front"),
    TopicSpec(DIAGNOSTICS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray", hi.DIAGNOSTICS_QOS, "front"),
    TopicSpec(ROSOUT_TOPIC, "rcl_interfaces/msg/Log", _ROSOUT_QOS),
    TopicSpec(PARAMETER_EVENTS_TOPIC, "rcl_interfaces/msg/ParameterEvent", qos_profile_parameter_events),
)
"""Every topic of the graph (docs/interfaces.md), subscribed before the nodes start; others are found by discovery."""


def default_record_path(now: datetime.datetime | None = None) -> Path:
    """``runs/<UTC timestamp>/graph.mcap`` under the current directory: one run folder per launch."""
    now = now or datetime.datetime.now(datetime.UTC)
    return Path("runs") / now.strftime("%Y%m%dT%H%M%SZ") / "graph.mcap"


# --- message definitions (ros2msg, as rosbag2 stores them) ---
def _share_dirs(package: str) -> Iterator[Path]:
    prefixes = [*filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)), sys.prefix]
    for prefix in prefixes:
        yield Path(prefix) / "share" / package


def _msg_file(type_name: str) -> Path | None:
    parts = type_name.split("/")
    package, kind, name = (parts[0], "msg", parts[1]) if len(parts) == 2 else parts
    for share in _share_dirs(package):
        candidate = share / kind / f"{name}.msg"
        if candidate.is_file():
            return candidate
    return None


def _dependencies(text: str, package: str) -> set[str]:
    """The non-primitive field types of a .msg text, qualified with ``package`` where the text leaves it out."""
    found = set()
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        token = line.split()[0].split("[")[0].split("<")[0]
        if token in PRIMITIVE_TYPES:
            continue
        found.add(token if "/" in token else f"{package}/{token}")
    return found


def message_definition(type_name: str) -> str | None:
    """The complete ``ros2msg`` definition of a type (``pkg/msg/Type``), or None if its .msg is not installed.

    The root text first, then each dependency (depth first, sorted) behind 80 ``=`` and ``MSG: pkg/Type``: the
    layout rosbag2 writes, which Foxglove and mcap_ros2 parse.
    """
    seen: set[str] = set()

    def text_of(name: str, depth: int) -> str:
        path = _msg_file(name)
        if path is None or depth > 50:
            raise LookupError(name)
        text = path.read_text()
        for dep in sorted(_dependencies(text, name.split("/")[0])):
            if dep not in seen:
                seen.add(dep)
                text += f"\n{DELIMITER}\nMSG: {dep}\n" + text_of(dep, depth + 1)
        return text

    try:
        return text_of(type_name, 0)
    except LookupError:
        return None


# --- QoS metadata ---
def _duration(d: Any) -> dict[str, int]:
    sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def qos_dict(qos: QoSProfile) -> dict[str, Any]:
    """One QoS profile in rosbag2's YAML layout (policy names as rmw spells them, durations as sec/nsec)."""
    return {
        "history": qos.history.name.lower(), "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(), "durability": qos.durability.name.lower(),
        "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def offered_qos_yaml(offered: Sequence[QoSProfile], known: QoSProfile | None) -> str:
    """``offered_qos_profiles``: one entry per publisher. Discovery does not carry history and depth (they show as
    ``unknown``, 0); for the graph's own topics they are filled in from docs/interfaces.md."""
    entries = []
    for qos in offered or ([known] if known is not None else []):
        entry = qos_dict(qos)
        if known is not None and qos.history == HistoryPolicy.UNKNOWN:
            entry["history"], entry["depth"] = known.history.name.lower(), int(known.depth)
        entries.append(entry)
    return yaml.safe_dump(entries, sort_keys=False)


# --- simulated stamps, read from the CDR bytes without deserialising ---
def _front_stamp(data: bytes) -> int | None:
    """A ``builtin_interfaces/Time`` at the front of the message (a header's stamp, /clock)."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec if sec >= 0 else None


def _labelled_stamp(data: bytes) -> int | None:
    """The stamp of a labelled ``Float64MultiArray`` (``data[0]`` when ``data_offset = 1``, else a ``time_ns``
    value), parsed from plain CDR: dims (label, size, stride), data_offset, data."""
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order = "<" if data[1] else ">"
    pos = 4

    def read(fmt: str, size: int) -> Any:
        nonlocal pos
        pos += -(pos - 4) % size
        value = struct.unpack_from(order + fmt, data, pos)[0]
        pos += size
        return value

    try:
        labels = []
        for _ in range(read("I", 4)):
            length = read("I", 4)
            labels.append(data[pos:pos + length - 1].decode())
            pos += length
            read("I", 4)
            read("I", 4)
        offset = read("I", 4)
        count = read("I", 4)
        if offset == 1 and count >= 1:
            value = read("d", 8)
        elif "time_ns" in labels and count > labels.index("time_ns") and offset == 0:
            pos += -(pos - 4) % 8 + 8 * labels.index("time_ns")
            value = read("d", 8)
        else:
            return None
    except (struct.error, UnicodeDecodeError):
        return None
    return int(value) if math.isfinite(value) and value >= 0 and value == int(value) else None


STAMP_READERS: dict[str, Callable[[bytes], int | None]] = {"front": _front_stamp, "labelled": _labelled_stamp}


# --- the recorder ---
class _FlushingFile:
    """A file the MCAP writer writes through: each record group (a whole chunk) reaches the disk at once."""

    def __init__(self, path: Path) -> None:
        self._file: IO[bytes] = open(path, "wb")  # noqa: SIM115 (closed by close())

    def write(self, data: bytes) -> int:
        n = self._file.write(data)
        self._file.flush()
        return n

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        self._file.close()


@dataclass
class _Channel:
    spec: TopicSpec
    subscription: Any
    stamp: Callable[[bytes], int | None] | None
    channel_id: int | None = None
    count: int = 0
    first_seq: int | None = None
    last_seq: int | None = None
    ordered: bool = True


@dataclass
class RecordingSummary:
    """What was written: messages per topic, and sequence gaps on topics with one publisher (lost messages)."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    gaps: dict[str, int] = field(default_factory=dict)
    duration_s: float = 0.0
    cpu_s: float = 0.0

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


class Recorder:
    """Record every topic of the graph on ``domain_id`` to ``path`` from a thread of this process.

    ``start()`` returns once the subscriptions exist (start the nodes after it); ``stop()`` takes what is still
    queued, finalises the file and returns a :class:`RecordingSummary`. With ``unpause``, the recorder calls
    ``/hopper_sim/pause`` (``data: false``) once every publisher of the graph sends to it: the simulation must then
    be started with ``start_paused: true``. ``problem`` is set (and the thread ends) if that fails or the recorder
    breaks.
    """

    def __init__(self, path: Path, *, domain_id: int | None = None, unpause: bool = False,
                 topics: Sequence[TopicSpec] = GRAPH_TOPICS, discover: bool = True,
                 metadata: dict[str, str] | None = None, match_timeout_s: float = 60.0,
                 log: Callable[[str], None] = lambda line: print(f"[record] {line}", flush=True),
                 also_wait: Callable[[], bool] = lambda: True) -> None:
        self.path, self.domain_id, self.unpause, self.topics, self.discover = path, domain_id, unpause, topics, discover
        self.also_wait = also_wait  # with unpause: another listener of this process that must be ready too
        self.metadata, self.match_timeout_s, self.log = dict(metadata or {}), match_timeout_s, log
        self.problem: str | None = None
        self.unpaused = threading.Event()
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hopper-recorder", daemon=True)
        self._summary = RecordingSummary(path)

    def start(self, timeout_s: float = 30.0) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self.problem:
            self._stop.set()
            raise RuntimeError(f"recorder did not start: {self.problem or 'timed out'}")

    def stop(self, timeout_s: float = 30.0) -> RecordingSummary:
        self._stop.set()
        if self._thread.ident is not None:  # started
            self._thread.join(timeout_s)
        return self._summary

    # --- the thread ---
    def _run(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        context = Context()
        stream = None
        profile = None
        if "FASTRTPS_DEFAULT_PROFILES_FILE" not in os.environ:  # a user's own profile wins
            with tempfile.NamedTemporaryFile("w", suffix=".xml", prefix="hopper_recorder_", delete=False) as f:
                f.write(fastdds_profile(self.domain_id if self.domain_id is not None
                                        else int(os.environ.get("ROS_DOMAIN_ID") or 0)))
            profile = Path(f.name)
            os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        try:
            try:
                rclpy.init(context=context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
                node = Node("hopper_recorder", context=context, start_parameter_services=False, enable_rosout=False)
            finally:  # read once, when this process's participant was created
                if profile is not None:
                    os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
                    profile.unlink(missing_ok=True)
            control = Node("hopper_recorder_control", context=context, start_parameter_services=False,
                           enable_rosout=False)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(control)
            stream = _FlushingFile(self.path)
            session = _Session(self, node, control, executor, stream)
            self._ready.set()
            session.run()
        except Exception as exc:  # reported to the launch, which then stops the graph
            self.problem = f"{type(exc).__name__}: {exc}"
            self.log(f"recording failed: {self.problem}")
        finally:
            self._ready.set()
            if stream is not None:
                stream.close()
            with contextlib.suppress(Exception):
                rclpy.shutdown(context=context)


class _Session:
    """The recorder thread's state: subscriptions, the MCAP writer, discovery and the unpause call."""

    def __init__(self, recorder: Recorder, node: Any, control: Any, executor: Any, stream: _FlushingFile) -> None:
        from mcap.writer import CompressionType, Writer

        self.r, self.node, self.control, self.executor = recorder, node, control, executor
        self.writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        from mcap import __version__ as mcap_version

        self.writer.start(profile="ros2", library=f"hopper_bringup recorder (mcap-python {mcap_version})")
        self.writer.add_metadata("hopper", {"ROS_DISTRO": os.environ.get("ROS_DISTRO", "jazzy"),
                                            "recorded_by": "hopper launch --record", **self.r.metadata})
        self.channels: dict[str, _Channel] = {}
        self.schemas: dict[str, int] = {}
        self.skipped: set[str] = set()
        self.known = {spec.name: spec for spec in recorder.topics}
        for spec in recorder.topics:
            self._subscribe(spec, _subscription_qos(spec.qos))
        self._last_discovery = 0.0
        self._started = time.monotonic()
        self._cpu_start = time.thread_time()
        self._calls: list[RetriedCall] | None = None
        self._unpause: Any = None

    def _subscribe(self, spec: TopicSpec, qos: QoSProfile) -> None:
        from hopper_bringup.graph_tools import message_class

        sub = self.node.create_subscription(message_class(spec.type_name), spec.name, lambda _m: None, qos, raw=True)
        self.channels[spec.name] = _Channel(spec, sub, STAMP_READERS.get(spec.stamp or ""))

    # --- main loop ---
    def run(self) -> None:
        first_message: float | None = None
        last_message: float | None = None
        stop_at: float | None = None
        try:
            while True:
                now = time.monotonic()
                if self.r._stop.is_set() and stop_at is None:
                    stop_at = now
                if stop_at is not None and (now - max(stop_at, last_message or 0.0) > 0.3 or now - stop_at > 5.0):
                    break  # queues drained: nothing new for 0.3 s after the stop (or 5 s at most)
                taken = self._take_ready(0.05)
                if taken:
                    last_message = time.monotonic()
                    first_message = first_message or last_message
                    time.sleep(BATCH_S)
                if now - self._last_discovery >= DISCOVERY_PERIOD_S:
                    self._last_discovery = now
                    self._discover()
                if self.r.unpause and not self.r.unpaused.is_set() and self.r.problem is None:
                    self._unpause_step(now)
        finally:
            self._register_pending()
            self.writer.finish()
            s = self.r._summary
            s.duration_s = (last_message - first_message) if first_message and last_message else 0.0
            s.cpu_s = time.thread_time() - self._cpu_start
            for name, ch in self.channels.items():
                if ch.channel_id is not None:
                    s.counts[name] = ch.count
                    if ch.ordered and ch.first_seq is not None and ch.last_seq is not None:
                        lost = ch.last_seq - ch.first_seq + 1 - ch.count
                        if lost:
                            s.gaps[name] = lost

    def _take_ready(self, timeout_s: float) -> int:
        """Wait on the subscriptions alone (hopper_ros.node_tools.wait_for_messages), then take everything queued
        on each ready one, as serialised bytes."""
        channels = {id(ch.subscription): ch for ch in self.channels.values()}
        taken = 0
        for sub in wait_for_messages([ch.subscription for ch in channels.values()], self.node.context, timeout_s):
            while (message := take_message(sub, raw=True)) is not None:
                self._write(channels[id(sub)], *message)
                taken += 1
        return taken

    def _write(self, ch: _Channel, data: bytes, info: dict[str, Any]) -> None:
        if ch.channel_id is None:
            self._register(ch)
        assert ch.channel_id is not None
        log_time = info.get("received_timestamp") or time.time_ns()
        stamp = ch.stamp(data) if ch.stamp is not None else None
        seq = info.get("publication_sequence_number") or 0
        if seq:
            if ch.last_seq is not None and seq <= ch.last_seq:
                ch.ordered = False  # several publishers (or a restart): gaps mean nothing
            ch.first_seq = seq if ch.first_seq is None else ch.first_seq
            ch.last_seq = seq
        ch.count += 1
        self.writer.add_message(ch.channel_id, log_time=log_time, data=data,
                                publish_time=log_time if stamp is None else stamp, sequence=seq & 0xFFFFFFFF)

    # --- channels, schemas, discovery ---
    def _register(self, ch: _Channel) -> None:
        name, type_name = ch.spec.name, ch.spec.type_name
        if type_name not in self.schemas:
            definition = message_definition(type_name)
            if definition is None:
                self.r.log(f"no .msg definition of {type_name} installed: {name} is recorded without one")
            self.schemas[type_name] = self.writer.register_schema(
                type_name, "ros2msg" if definition is not None else "", (definition or "").encode())
        publishers = [p for p in self.node.get_publishers_info_by_topic(name) if p.topic_type == type_name]
        metadata = {"offered_qos_profiles": offered_qos_yaml([p.qos_profile for p in publishers],
                                                             self.known[name].qos if name in self.known else None)}
        hashes = {str(p.topic_type_hash) for p in publishers} - {"INVALID"}
        if len(hashes) == 1:
            metadata["topic_type_hash"] = hashes.pop()
        ch.channel_id = self.writer.register_channel(name, "cdr", self.schemas[type_name], metadata)

    def _register_pending(self) -> None:
        """Topics that have publishers but no message yet still get a channel (rosbag2 lists them with count 0)."""
        for ch in self.channels.values():
            if ch.channel_id is None and ch.subscription.get_publisher_count() > 0:
                self._register(ch)

    def _discover(self) -> None:
        from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

        self._register_pending()
        if not self.r.discover:
            return
        for name, types in self.node.get_topic_names_and_types():
            if name in self.channels or name in self.skipped or len(types) != 1 or topic_or_service_is_hidden(name):
                continue
            offered = [p.qos_profile for p in self.node.get_publishers_info_by_topic(name)]
            if not offered:
                continue
            qos = hi.qos_serving(offered, RECORD_DEPTH)
            try:
                self._subscribe(TopicSpec(name, types[0], qos), qos)
            except (ImportError, AttributeError, ValueError) as exc:  # a type this Python cannot import
                self.skipped.add(name)
                self.r.log(f"cannot record {name} ({types[0]}): {exc}")

    # --- starting the simulation ---
    def _unpause_step(self, now: float) -> None:
        """Start the paused simulation once every publisher of the graph sends to the recorder.

        The recorder's subscriptions seeing the publishers is not enough: a publisher sends only to the readers it
        has itself matched, which can take a discovery round trip more (61 commands were missed that way). So
        first every node answers a ``list_parameters`` call from a client made after the subscriptions: the node
        learnt of that client's reader after all of the recorder's readers (one reliable, ordered discovery
        stream), so by then its publishers have matched them all. Then ``/hopper_sim/pause`` (``data: false``).
        Calls are repeated every second until answered (a response can be lost while discovery completes).
        """
        from rcl_interfaces.srv import ListParameters
        from std_srvs.srv import SetBool

        if self._calls is None:
            unmatched = [ch.spec.name for ch in self.channels.values() if ch.spec.name in self.known
                         and ch.subscription.get_publisher_count() == 0]
            waited = now - self._started
            if unmatched and waited < self.r.match_timeout_s:
                return
            if unmatched:
                self.r.log(f"no publisher on {', '.join(unmatched)} after {waited:.0f} s; starting anyway")
            self._calls = [RetriedCall(self.control, ListParameters, f"/{name}/list_parameters",
                                 lambda: ListParameters.Request(depth=1)) for name in hi.NODE_NAMES]
            self._unpause = RetriedCall(self.control, SetBool, hi.PAUSE_SERVICE, lambda: SetBool.Request(data=False))
        self.executor.spin_once(timeout_sec=0)
        if now - self._started > 2 * self.r.match_timeout_s:
            waiting = [c.name for c in [*self._calls, self._unpause] if not c.answered()]
            self.r.problem = f"no answer from {', '.join(waiting)}: the simulation was not started"
            self.r._stop.set()
            return
        pending = [c for c in self._calls if not c.answered()]
        for call in pending:
            call.step(now)
        if not pending and self.r.also_wait():
            self._unpause.step(now)
            if self._unpause.answered():
                for call in [*self._calls, self._unpause]:
                    call.close()
                self.r.unpaused.set()


def _subscription_qos(offered: QoSProfile) -> QoSProfile:
    """The publishers' reliability and durability (so they match), with a history deep enough to lose nothing."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(RECORD_DEPTH, offered.depth),
                      reliability=offered.reliability, durability=offered.durability)


# --- hopper bag info ---
@dataclass
class TopicInfo:
    name: str
    type_name: str
    count: int
    encoding: str
    qos: str = ""


@dataclass
class BagInfo:
    """What ``ros2 bag info`` shows of one MCAP file (counts from the summary, or from a scan if it has none)."""

    path: Path
    size: int
    start_ns: int
    end_ns: int
    topics: list[TopicInfo]
    finalised: bool
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def messages(self) -> int:
        return sum(t.count for t in self.topics)


def read_bag_info(path: Path) -> BagInfo:
    """Topics, counts and time range of an MCAP file; one cut off before its summary is scanned chunk by chunk."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    size = path.stat().st_size
    with open(path, "rb") as f:
        summary = None
        with contextlib.suppress(McapError, EOFError, struct.error, ValueError):
            summary = make_reader(f).get_summary()
        if summary is not None and summary.statistics is not None:
            stats = summary.statistics
            topics = [TopicInfo(c.topic, summary.schemas[c.schema_id].name if c.schema_id in summary.schemas else "",
                                stats.channel_message_counts.get(c.id, 0), c.message_encoding,
                                c.metadata.get("offered_qos_profiles", ""))
                      for c in summary.channels.values()]
            f.seek(0)
            metadata = {}
            with contextlib.suppress(McapError, EOFError, struct.error, ValueError):
                metadata = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
            return BagInfo(path, size, stats.message_start_time, stats.message_end_time, topics, True, metadata)
        f.seek(0)
        schemas: dict[int, str] = {}
        channels: dict[int, Channel] = {}
        counts: dict[int, int] = {}
        metadata = {}
        start, end = 0, 0
        with contextlib.suppress(McapError, EOFError, struct.error, ValueError):
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    start = record.log_time if not start else min(start, record.log_time)
                    end = max(end, record.log_time)
    topics = [TopicInfo(c.topic, schemas.get(c.schema_id, ""), counts.get(c.id, 0), c.message_encoding,
                        c.metadata.get("offered_qos_profiles", "")) for c in channels.values()]
    return BagInfo(path, size, start, end, topics, False, metadata)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"


def _when(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    t = datetime.datetime.fromtimestamp(sec, datetime.UTC)
    return f"{t.strftime('%b %d %Y %H:%M:%S')}.{nsec:09d} ({sec}.{nsec:09d})"


def format_bag_info(info: BagInfo) -> str:
    """The layout of ``ros2 bag info`` (Jazzy): files, size, duration, start/end, messages, one line per topic."""
    pad = " " * 19
    distro = next((m["ROS_DISTRO"] for m in info.metadata.values() if "ROS_DISTRO" in m), "")
    lines = [
        f"Files:             {info.path.name}",
        f"Bag size:          {_size(info.size)}",
        "Storage id:        mcap",
        f"ROS Distro:        {distro or 'unknown'}",
        f"Duration:          {(info.end_ns - info.start_ns) / 1e9:.9f}s",
        f"Start:             {_when(info.start_ns)}",
        f"End:               {_when(info.end_ns)}",
        f"Messages:          {info.messages}",
    ]
    topics = sorted(info.topics, key=lambda t: t.name)
    for i, t in enumerate(topics):
        head = "Topic information: " if i == 0 else pad
        lines.append(f"{head}Topic: {t.name} | Type: {t.type_name} | Count: {t.count} | "
                     f"Serialization Format: {t.encoding}")
    if not topics:
        lines.append("Topic information: ")
    lines += ["Service:           0", "Service information: "]
    if not info.finalised:
        lines.append("Note:              no summary (the recording was cut off); counted from the complete chunks")
    return "\n".join(lines)
