"""Topic and service names, QoS profiles and message layouts: the one module every node imports.

Only standard message types are used, so a stock ROS 2 install can echo and record every topic without
building this workspace. docs/interfaces.md documents each topic with units and frames.

Labelled vectors: ``/hopper/gains``, ``/hopper/joint_commands`` and ``/hopper/bound`` are
``std_msgs/Float64MultiArray`` whose ``layout.dim[i]`` (size 1, stride 1) names ``data[data_offset + i]``.
A message may carry a stamp in front of the named values (``layout.data_offset = 1``, ``data[0]`` =
integer nanoseconds of simulated time, exact in a float64): the tick a command answers, or the bound
start from which gains apply. A reader that honours ``data_offset`` sees just the named values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from hopper_core.control.command import MAX_SPEED
from hopper_core.control.gains import GAIN_NAMES, Gains
from hopper_core.control.policy import BoundRecord, scheduler_state
from hopper_core.control.schedule import UNTAGGED
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.robot.types import JointCommand, Observation, ns_to_seconds
from hopper_core.task.episode import Decision, Episode
from hopper_core.task.lookahead import AHEAD_NAMES

# --- names ---
SIM_NODE = "hopper_sim"
CONTROLLER_NODE = "raibert_controller"
SCHEDULER_NODE = "q_scheduler"
NODE_NAMES = (SIM_NODE, CONTROLLER_NODE, SCHEDULER_NODE)

CLOCK_TOPIC = "/clock"
JOINT_STATES_TOPIC = "/joint_states"
ODOM_TOPIC = "/hopper/odom"
JOINT_COMMANDS_TOPIC = "/hopper/joint_commands"
GAINS_TOPIC = "/hopper/gains"
BOUND_TOPIC = "/hopper/bound"
SCHEDULER_STATS_TOPIC = "/hopper/scheduler/stats"
Q_VALUES_TOPIC = "/hopper/scheduler/q_values"
DIAGNOSTICS_TOPIC = "/diagnostics"
CMD_VEL_TOPIC = "/cmd_vel"
PUSH_TOPIC = f"/{SIM_NODE}/push"
IMPULSE_TOPIC = f"/{SIM_NODE}/impulse"
RESET_SERVICE = f"/{SIM_NODE}/reset"
PAUSE_SERVICE = f"/{SIM_NODE}/pause"

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"

# --- QoS: every topic whose loss would change a result is RELIABLE ---
PER_TICK_DEPTH = 1000
"""History of a per-tick topic: 5 s of simulated time. A RELIABLE KEEP_LAST writer drops its oldest sample, acked
or not, once this many newer ones are written, so it bounds how long a reader (a recorder, a plot) may be starved
of the CPU without losing a message: ~1.2 s of wall time in lockstep at 4x real time (100 was 0.1 s: seen lost)."""
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PER_TICK_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""/joint_states, /hopper/odom, /hopper/joint_commands: one message per control tick, none may be lost."""
GAINS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""/hopper/gains: latched, so a controller that starts late gets the gains in force."""
GAINS_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""/hopper/gains as the sim and controller read it: the same, with room for more than one message.

A reader's history is shared by every writer of the (keyless) topic: with depth 1, a message from another
publisher (a person, or garbage) arriving together with the scheduler's gains can displace them, and the
bound then runs with the previous gains (a gains timeout). Depth is not part of QoS matching, and a late
reader still gets only each writer's latched last message.
"""
BOUND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""/hopper/bound: one per bound; a learner must see every transition."""
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""/clock: RELIABLE publisher, which also serves the best-effort subscriptions of rclpy's time source."""
SCHEDULER_STATS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""/hopper/scheduler/stats: one per episode; kept for late subscribers (a plot started mid-run sees the last 100)."""
DIAGNOSTICS_QOS = QoSProfile(depth=10)
"""/diagnostics: the counters of the simulation (after every episode), as ros2 diagnostics tools expect."""
PUSH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
"""/hopper_sim/push and /hopper_sim/impulse (geometry_msgs/Vector3): a person's push, acting at the next tick."""
CMD_VEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PER_TICK_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
"""/cmd_vel (geometry_msgs/TwistStamped): the speed command; in lockstep with a scenario, one per tick."""
Q_VALUES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
"""/hopper/scheduler/q_values: one per decision of a learning scheduler."""

def qos_serving(offered: Sequence[QoSProfile], depth: int = 100) -> QoSProfile:
    """A subscription QoS that every one of these publishers can serve, as ros2 topic echo and rosbag2 pick it:
    RELIABLE / TRANSIENT_LOCAL only if every publisher offers it (a stricter request would not match them)."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# --- layouts ---
BOUND_FIELDS = (
    "episode", "bound", "time_ns",
    "xdot", "ydot", "theta_body", "phi_body", "theta_hip", "phi_hip",
    "reward", "steps", "k_foot", "kp_att", "kd_att", "fallen", "done", "cmd_vx", "cmd_vy", *AHEAD_NAMES,
)
"""/hopper/bound, one message at each decision and at the end of each episode.

``bound`` is the index of the bound starting now, ``time_ns`` its start (ns of simulated time), the six state
values are the decision state. ``reward`` (sum of step rewards), ``steps`` (reward steps), the gains and
``fallen`` describe the bound that just ended (bound - 1; zeros and the gains in force for bound 0).
``done`` = 1 marks the end of the episode: no bound starts, the state is the final one. ``cmd_vx``, ``cmd_vy``
are the operating point: the speed command in force at the decision (m/s along odom x and y), which a schedule
may key on; the report's 6-D state stays as it was. The last eleven (``command_change_x_0.5s`` ..
``friction_ahead_0.6m``, :data:`hopper_core.task.lookahead.AHEAD_NAMES`) say what lies ahead of the decision: the
command's change over the next 0.5 and 1 s (m/s), the ground's height 0.15, 0.3 and 0.6 m ahead along the
command's heading minus the height under the body (m), and the friction coefficient under the body and 0.15, 0.3
and 0.6 m ahead minus the ground's, as a planner and a terrain map would tell them; zeros at the end of an
episode.
"""


class LayoutError(ValueError):
    """A message does not have the layout its topic requires (the text says what is wrong)."""


def labelled_vector(labels: Sequence[str], values: Sequence[float], stamp_ns: int | None = None) -> Float64MultiArray:
    """A Float64MultiArray whose dims name the values, optionally stamped in front."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1) for label in labels]
    header = [] if stamp_ns is None else [float(stamp_ns)]
    msg.layout.data_offset = len(header)
    msg.data = header + [float(v) for v in values]
    return msg


def read_labelled_vector(
    msg: Float64MultiArray, labels: Sequence[str], stamped: bool | None
) -> tuple[int | None, np.ndarray]:
    """The stamp (or None) and the values of a labelled vector, after checking its layout.

    ``stamped``: True requires a stamp, False forbids one, None accepts either.
    """
    got = tuple(d.label for d in msg.layout.dim)
    if got != tuple(labels):
        raise LayoutError(f"layout labels {list(got)} differ from the expected {list(labels)}")
    offset = msg.layout.data_offset
    if offset not in (0, 1) or (stamped is True and offset != 1) or (stamped is False and offset != 0):
        raise LayoutError(f"layout.data_offset must be {'1' if stamped else '0 or 1' if stamped is None else '0'}"
                          f", got {offset}")
    data = np.asarray(msg.data, dtype=float)
    if len(data) != offset + len(labels):
        raise LayoutError(f"expected {offset + len(labels)} values ({offset} stamp + {len(labels)} named), "
                          f"got {len(data)}")
    if not np.all(np.isfinite(data)):
        bad = [labels[i - offset] if i >= offset else "stamp" for i in np.flatnonzero(~np.isfinite(data))]
        raise LayoutError(f"non-finite value(s) in {', '.join(bad)}")
    stamp = None
    if offset == 1:
        if data[0] < 0 or data[0] != math.floor(data[0]):
            raise LayoutError(f"stamp must be whole non-negative nanoseconds, got {float(data[0])!r}")
        stamp = int(data[0])
    return stamp, data[offset:]


# --- gains ---
def gains_to_msg(gains: Gains, tag_ns: int = UNTAGGED) -> Float64MultiArray:
    """Gains, tagged with the bound start they answer (or untagged: from the next bound)."""
    return labelled_vector(GAIN_NAMES, gains.as_array(), None if tag_ns == UNTAGGED else tag_ns)


def msg_to_gains(msg: Float64MultiArray) -> tuple[Gains, int]:
    """Gains and their tag; raises :class:`LayoutError` or ValueError (out of range) naming the problem."""
    stamp, values = read_labelled_vector(msg, GAIN_NAMES, stamped=None)
    return Gains.from_array(values), UNTAGGED if stamp is None else stamp


# --- commands ---
def joints_problem(joints: Sequence[str]) -> str | None:
    """Why a ``joints`` parameter (the order of /hopper/joint_commands) is unusable, or None."""
    if sorted(joints) != sorted(JOINT_NAMES):
        return f"joints must be a permutation of {list(JOINT_NAMES)}, got {list(joints)}"
    return None



def command_to_msg(command: JointCommand, answers_ns: int, joints: Sequence[str] = JOINT_NAMES) -> Float64MultiArray:
    """Joint commands in ``joints`` order, stamped with the tick they answer."""
    by_joint = dict(zip(JOINT_NAMES, command.as_array(), strict=True))
    return labelled_vector(joints, [by_joint[j] for j in joints], answers_ns)


def msg_to_command(msg: Float64MultiArray, joints: Sequence[str] = JOINT_NAMES) -> tuple[int, JointCommand]:
    """The tick a command answers and the command; raises :class:`LayoutError` naming the problem."""
    stamp, values = read_labelled_vector(msg, joints, stamped=True)
    by_joint = dict(zip(joints, values, strict=True))
    assert stamp is not None
    return stamp, JointCommand.from_array(np.array([by_joint[j] for j in JOINT_NAMES]))


def command_stamp(msg: Float64MultiArray) -> int | None:
    """The stamp of a command whose values are unusable, if the stamp itself is readable (so the simulation can
    answer that tick with the safe command instead of waiting out its timeout)."""
    if msg.layout.data_offset != 1 or not msg.data:
        return None
    stamp = float(msg.data[0])
    return int(stamp) if math.isfinite(stamp) and stamp >= 0 and stamp == math.floor(stamp) else None


# --- speed commands ---
CMD_VEL_FRAMES = (ODOM_FRAME, BASE_FRAME, "")
"""Frames a /cmd_vel may be given in: odom (world x, y) or base_link (the body's heading; empty means base_link,
as for a mobile base's cmd_vel)."""


def speed_command_to_msg(velocity: tuple[float, float], ns: int) -> TwistStamped:
    """A speed command along odom x and y, stamped with the tick it is for (what the simulation sends in
    lockstep)."""
    msg = TwistStamped()
    msg.header.stamp = stamp_of(ns)
    msg.header.frame_id = ODOM_FRAME
    msg.twist.linear.x, msg.twist.linear.y = float(velocity[0]), float(velocity[1])
    return msg


def msg_to_speed_command(msg: TwistStamped, yaw: float) -> tuple[int, tuple[float, float]]:
    """The stamp and the commanded (vx, vy) along odom x and y of a /cmd_vel (a base_link one turned by the
    body's ``yaw``, rad). Only linear x and y count: the hopper has no yaw actuator and hops at its own height.
    Raises :class:`LayoutError` naming the problem."""
    frame = msg.header.frame_id
    if frame not in CMD_VEL_FRAMES:
        raise LayoutError(f"frame_id must be {ODOM_FRAME!r} or {BASE_FRAME!r} (or empty: {BASE_FRAME}), "
                          f"got {frame!r}")
    vx, vy = float(msg.twist.linear.x), float(msg.twist.linear.y)
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise LayoutError(f"non-finite speed command ({vx}, {vy})")
    if math.hypot(vx, vy) > MAX_SPEED:
        raise LayoutError(f"a speed command is at most {MAX_SPEED} m/s, got {math.hypot(vx, vy):.3g} m/s")
    if frame != ODOM_FRAME:
        c, s = math.cos(yaw), math.sin(yaw)
        vx, vy = c * vx - s * vy, s * vx + c * vy
    return ns_of(msg.header.stamp), (vx, vy)


# --- diagnostics ---
DIAGNOSTICS_NAME = f"{SIM_NODE}: lockstep and timing"
PROBLEM_COUNTS = ("command_timeouts", "late_ticks", "bad_commands")
"""Counters of ticks without a valid command in time: any of them makes the status WARN."""


def diagnostics_msg(counts: dict[str, int], stamp_ns: int) -> DiagnosticArray:
    """The simulation's counters as one DiagnosticStatus (OK, or WARN with how many ticks had no valid command)."""
    problems = sum(counts.get(name, 0) for name in PROBLEM_COUNTS)
    status = DiagnosticStatus(name=DIAGNOSTICS_NAME, hardware_id=SIM_NODE,
                              level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
                              message=f"{problems} ticks without a valid command in time" if problems else "ok",
                              values=[KeyValue(key=k, value=str(v)) for k, v in counts.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp_of(stamp_ns)
    return array


# --- state ---
def stamp_of(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(stamp: Time) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def clock_msg(ns: int) -> Clock:
    return Clock(clock=stamp_of(ns))


def observation_to_msgs(obs: Observation, ns: int) -> tuple[JointState, Odometry]:
    """/joint_states and /hopper/odom for one observation (odom pose in ``odom``, twist in ``base_link``)."""
    joints = JointState()
    joints.header.stamp = stamp_of(ns)
    joints.name = list(JOINT_NAMES)
    joints.position = [float(v) for v in obs.joint_positions]
    joints.velocity = [float(v) for v in obs.joint_velocities]
    odom = Odometry()
    odom.header.stamp = stamp_of(ns)
    odom.header.frame_id = ODOM_FRAME
    odom.child_frame_id = BASE_FRAME
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    p.x, p.y, p.z = (float(v) for v in obs.position)
    q.x, q.y, q.z, q.w = (float(v) for v in obs.orientation)
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in obs.linear_velocity)
    ang.x, ang.y, ang.z = (float(v) for v in obs.angular_velocity)
    return joints, odom


def msgs_to_observation(joints: JointState, odom: Odometry) -> Observation:
    """The observation carried by a /joint_states and /hopper/odom pair (same stamp)."""
    if list(joints.name) != list(JOINT_NAMES):
        raise LayoutError(f"joint_states names {list(joints.name)} differ from {list(JOINT_NAMES)}")
    if len(joints.position) != 3 or len(joints.velocity) != 3:
        raise LayoutError("joint_states needs 3 positions and 3 velocities")
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    fields = {
        "position": np.array([p.x, p.y, p.z]),
        "orientation": np.array([q.x, q.y, q.z, q.w]),
        "linear_velocity": np.array([lin.x, lin.y, lin.z]),
        "angular_velocity": np.array([ang.x, ang.y, ang.z]),
        "joint_positions": np.array(joints.position, dtype=float),
        "joint_velocities": np.array(joints.velocity, dtype=float),
    }
    if not np.isfinite(np.concatenate(list(fields.values()))).all():  # never compute a command from NaN or inf
        bad = [name for name, value in fields.items() if not np.isfinite(value).all()]
        raise LayoutError(f"non-finite value(s) in {', '.join(bad)}")
    norm = math.hypot(*fields["orientation"])
    if abs(norm - 1.0) > 1e-3:
        raise LayoutError(f"odom orientation is not a unit quaternion (norm {norm:.6g})")
    return Observation(time=ns_to_seconds(ns_of(joints.header.stamp)), **fields)


# --- bound ---
@dataclass(frozen=True)
class BoundMessage:
    """The content of one /hopper/bound message (see :data:`BOUND_FIELDS`)."""

    episode: int
    bound: int
    time_ns: int
    state: np.ndarray
    reward: float
    steps: int
    gains: Gains
    fallen: bool
    done: bool
    command: tuple[float, float] = (0.0, 0.0)  # the operating point at the decision (see BOUND_FIELDS)
    ahead: tuple[float, ...] = (0.0,) * len(AHEAD_NAMES)  # what lies ahead of the decision (see BOUND_FIELDS)

    @classmethod
    def at_decision(cls, episode: int, decision: Decision, closed: BoundRecord | None, in_force: Gains
                    ) -> BoundMessage:
        """The message of a decision: the bound starting now and what the bound before it (if any) earned."""
        return cls(episode=episode, bound=decision.bound, time_ns=decision.time_ns, state=decision.state,
                   reward=closed.reward if closed else 0.0, steps=closed.steps if closed else 0,
                   gains=closed.gains if closed else in_force, fallen=False, done=False, command=decision.command,
                   ahead=decision.ahead or (0.0,) * len(AHEAD_NAMES))

    @classmethod
    def at_end(cls, episode: int, run: Episode) -> BoundMessage:
        """The message of an episode's end: its last bound, cut off or fallen, and the final state."""
        final = run.final
        return cls(episode=episode, bound=len(run.tracker.records), time_ns=run.sim.time_ns,
                   state=scheduler_state(run.sim.observe()), reward=final.reward, steps=final.steps,
                   gains=final.gains, fallen=run.fallen, done=True, command=run.operating_point)

    def to_msg(self) -> Float64MultiArray:
        values = [self.episode, self.bound, self.time_ns, *self.state, self.reward, self.steps,
                  *self.gains.as_array(), float(self.fallen), float(self.done), *self.command, *self.ahead]
        return labelled_vector(BOUND_FIELDS, values)

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> BoundMessage:
        _, v = read_labelled_vector(msg, BOUND_FIELDS, stamped=False)
        return cls(episode=int(v[0]), bound=int(v[1]), time_ns=int(v[2]), state=v[3:9].copy(), reward=float(v[9]),
                   steps=int(v[10]), gains=Gains.from_array(v[11:14]), fallen=bool(v[14]), done=bool(v[15]),
                   command=(float(v[16]), float(v[17])), ahead=tuple(float(x) for x in v[18:]))


# --- learning statistics ---
SCHEDULER_STATS_FIELDS = (
    "episode", "episodes_seen", "return", "fallen", "bounds", "epsilon", "mean_abs_td_error", "bounds_learned",
    "total_bounds_learned", "warming_up",
)
"""/hopper/scheduler/stats, unstamped, one message per episode of a learning scheduler.

``episode`` is the simulation's episode index (from /hopper/bound); ``episodes_seen`` the learner's own count,
which continues across a restart from a checkpoint. ``return`` is the episode's total reward, ``fallen`` 1 if it
ended in a fall, ``bounds`` the bounds that ended in it, ``epsilon`` the exploration rate in force (1 while
warming up), ``mean_abs_td_error`` the mean |target - Q(s, a)| of its ``bounds_learned`` updates (0 when there
were none), ``total_bounds_learned`` all updates so far (the warm-up replay included), ``warming_up`` 1 while
the gains are still the random warm-up ones.
"""


@dataclass(frozen=True)
class SchedulerStatsMessage:
    """The content of one /hopper/scheduler/stats message (see :data:`SCHEDULER_STATS_FIELDS`)."""

    episode: int
    episodes_seen: int
    total_reward: float
    fallen: bool
    bounds: int
    epsilon: float
    mean_abs_td_error: float
    bounds_learned: int
    total_bounds_learned: int
    warming_up: bool

    def to_msg(self) -> Float64MultiArray:
        values = [self.episode, self.episodes_seen, self.total_reward, float(self.fallen), self.bounds, self.epsilon,
                  self.mean_abs_td_error if math.isfinite(self.mean_abs_td_error) else 0.0, self.bounds_learned,
                  self.total_bounds_learned, float(self.warming_up)]
        return labelled_vector(SCHEDULER_STATS_FIELDS, values)

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> SchedulerStatsMessage:
        _, v = read_labelled_vector(msg, SCHEDULER_STATS_FIELDS, stamped=False)
        return cls(episode=int(v[0]), episodes_seen=int(v[1]), total_reward=float(v[2]), fallen=bool(v[3]),
                   bounds=int(v[4]), epsilon=float(v[5]), mean_abs_td_error=float(v[6]), bounds_learned=int(v[7]),
                   total_bounds_learned=int(v[8]), warming_up=bool(v[9]))


Q_VALUES_COLUMNS = ("k_foot", "kp_att", "kd_att", "q", "chosen")
"""/hopper/scheduler/q_values: a stamped (C, 5) table, one row per candidate gain vector.

``layout.dim[0]`` = ``candidate`` (size C, stride 5 C), ``layout.dim[1]`` = the column names joined by spaces
(size 5, stride 5); ``data_offset = 1`` and ``data[0]`` = the decision's ``time_ns`` (as on /hopper/bound).
Columns: the candidate's gains, Q(s, a) in the decision state (before this decision's update), and 1 for the
candidate chosen (greedy or exploring), else 0.
"""


def q_values_to_msg(candidates: np.ndarray, values: np.ndarray, chosen: int, stamp_ns: int) -> Float64MultiArray:
    """The Q-values of every candidate at one decision (see :data:`Q_VALUES_COLUMNS`)."""
    c = len(candidates)
    table = np.column_stack([candidates, values, np.arange(c) == chosen]).astype(float)
    msg = Float64MultiArray()
    width = len(Q_VALUES_COLUMNS)
    msg.layout.dim = [MultiArrayDimension(label="candidate", size=c, stride=c * width),
                      MultiArrayDimension(label=" ".join(Q_VALUES_COLUMNS), size=width, stride=width)]
    msg.layout.data_offset = 1
    msg.data = [float(stamp_ns), *table.ravel().tolist()]
    return msg


def msg_to_q_values(msg: Float64MultiArray) -> tuple[int, np.ndarray]:
    """The stamp and the (C, 5) table of a /hopper/scheduler/q_values message; raises :class:`LayoutError`."""
    dims = msg.layout.dim
    width = len(Q_VALUES_COLUMNS)
    if len(dims) != 2 or dims[0].label != "candidate" or dims[1].label != " ".join(Q_VALUES_COLUMNS):
        raise LayoutError(f"expected dims [candidate, {' '.join(Q_VALUES_COLUMNS)}], got {[d.label for d in dims]}")
    data = np.asarray(msg.data, dtype=float)
    if msg.layout.data_offset != 1 or len(data) != 1 + dims[0].size * width or not np.all(np.isfinite(data)):
        raise LayoutError(f"expected a stamp and {dims[0].size} x {width} finite values, got {len(data)} values")
    return int(data[0]), data[1:].reshape(dims[0].size, width)
