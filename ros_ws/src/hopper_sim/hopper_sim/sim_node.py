"""hopper_sim_node: the PyBullet hopper of hopper_core, publishing its state with simulated time.

Each control tick it publishes /clock, /joint_states and /hopper/odom (the measured state), then applies
the controller's /hopper/joint_commands for that tick and steps the physics. At every decision (release,
then every liftoff) it publishes /hopper/bound and takes the scheduler's answer on /hopper/gains.

* lockstep (default): the sim waits for the command that answers each tick (``command_timeout_s`` of wall
  time at most; then it applies the safe command, counts a timeout and goes on) and, at each decision, for
  the scheduler's gains (``gains_timeout_s``). The graph is then deterministic: the same trajectory as
  ``hopper_core.task.episode.run_episode`` for the same seed and gains.
* realtime: ticks are paced by the wall clock; a command that has not arrived within the tick is late, the
  previous command is reused and the late tick counted.

Episodes run one after another from the configured initial conditions; simulated time restarts at 0 with
each episode (like a simulator reset). The counters are published on /diagnostics.

Pushes: the ``pushes`` / ``random_pushes`` parameters give every episode its pushes (deterministic in lockstep:
the same as ``hopper_core.task.episode.run_episode`` with the same ``EpisodeConfig.pushes``); a person pushes the
running robot by publishing a ``geometry_msgs/Vector3`` on /hopper_sim/push (velocity change, m/s) or
/hopper_sim/impulse (N s over ``push_duration_s``), along odom x and y; it acts at the next tick.

Wear: the robot's runtime parameters in :data:`WEAR_PARAMS` (leg spring, hip actuator limits, foot friction,
IMU attitude biases) are ROS parameters that can change on the running node (``hopper param set``); a change
acts from the next physics step and stays for every later episode, as wear would.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
import socket
import time
from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import scheduler_state
from hopper_core.control.schedule import GainSchedule
from hopper_core.robot import initial_conditions as sets
from hopper_core.robot.initial_conditions import InitialCondition, sample_initial_conditions
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.pushes import PUSH_KINDS, PUSH_UNITS, Push, PushConfig, PushKind, format_pushes, parse_pushes
from hopper_core.robot.sim import RUNTIME_PARAMS, URDF_FIELDS, HopperSim
from hopper_core.robot.types import SAFE_COMMAND, JointCommand
from hopper_core.task.episode import Episode, EpisodeConfig, Tick
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import (
    ParamSpec,
    RateLimitedLog,
    SubscriptionPoller,
    check_stop,
    declare_parameters,
    prefer_sim_time,
    run_node,
    serve_ready,
)

PARAMS = [
    ParamSpec("mode", "lockstep", "lockstep: wait for each command; realtime: paced by the wall clock",
              choices=("lockstep", "realtime")),
    ParamSpec("control_rate_hz", 200.0, "control ticks per simulated second (physics stays at 1 kHz); "
              "must divide 1000 and be a multiple of 100", 200.0, 1000.0, read_only=True),
    ParamSpec("command_timeout_s", 1.0, "wall time without a command before the safe command is applied "
              "(lockstep: waited per tick; realtime: since the last command, late ticks before that reuse it)",
              0.001, 60.0),
    ParamSpec("gains_timeout_s", 0.5, "lockstep: wall time to wait for the scheduler's gains at a decision",
              0.0, 60.0),
    ParamSpec("wait_for_scheduler", True, "lockstep: wait for the scheduler's gains at each decision"),
    ParamSpec("episodes", 0, "episodes to run, then exit (0 = run until stopped)", 0, 1_000_000_000),
    ParamSpec("max_steps", 500, "reward steps (10 ms) per episode", 1, 100_000_000),
    ParamSpec("conditions", "test", "initial conditions: the fixed test or training set, seeded random "
              "draws, or the fixed ic_* parameters", choices=("test", "train", "random", "fixed")),
    ParamSpec("first_condition", 0, "index of the condition for the first episode (episode e uses "
              "first_condition + e)", 0, 1_000_000_000),
    ParamSpec("seed", 0, "conditions=random: episode e draws from the seed sequence (seed, e)", 0, 2**31 - 1),
    ParamSpec("ic_roll", 0.0, "conditions=fixed: initial body roll, rad", -1.5, 1.5),
    ParamSpec("ic_pitch", 0.0, "conditions=fixed: initial body pitch, rad", -1.5, 1.5),
    ParamSpec("ic_drop_height", 0.2, "conditions=fixed: foot clearance at release, m", 0.0, 2.0),
    ParamSpec("ic_vx", 0.0, "conditions=fixed: initial velocity along x, m/s", -3.0, 3.0),
    ParamSpec("ic_vy", 0.0, "conditions=fixed: initial velocity along y, m/s", -3.0, 3.0),
    ParamSpec("peer_timeout_s", 0.0, "wall time to wait for a controller before giving up (0 = forever)",
              0.0, 3600.0),
    ParamSpec("start_paused", False, "wait for a call of ~/pause (data: false) before the first episode, "
              "so recorders and test observers can connect first"),
    ParamSpec("pushes", "", "pushes of every episode: 'T,X,Y; T,X,Y' (s after release; X Y along odom x y, "
              "m/s of velocity change or N s of impulse, by push_kind), e.g. '1.0,0.5,0; 3.0,0,-0.8'; from the "
              "next episode"),
    ParamSpec("push_kind", "velocity", "what the pushes (fixed and random) are: velocity changes or force impulses",
              choices=PUSH_KINDS),
    ParamSpec("push_duration_s", 0.05, "an impulse is spread over this long (whole control ticks), s", 0.005, 1.0),
    ParamSpec("random_pushes", 0, "random pushes per episode (uniform time, size and heading), drawn from "
              "(push_seed, condition index)", 0, 1000),
    ParamSpec("random_push_min", 0.5, "smallest random push, m/s or N s (by push_kind)", 0.0, 100.0),
    ParamSpec("random_push_max", 1.0, "largest random push, m/s or N s (by push_kind)", 0.0, 100.0),
    ParamSpec("random_push_from_s", 0.5, "random pushes fall between this time after release ...", 0.0, 1e6),
    ParamSpec("random_push_to_s", 4.5, "... and this one, s", 0.0, 1e6),
    ParamSpec("push_seed", 0, "random pushes: seed (condition index e draws from (push_seed, e))", 0, 2**31 - 1),
    ParamSpec("gui", False, "open the PyBullet GUI (needs a display)", read_only=True),
    ParamSpec("joints", list(JOINT_NAMES), "order of the values in /hopper/joint_commands", read_only=True),
]

_D = DEFAULT_PARAMS
WEAR_PARAMS = [
    # below about m g / stroke = 420 N/m the robot's own weight would put the leg on its stop
    ParamSpec("spring_stiffness", _D.spring_stiffness, "wear: leg spring stiffness, N/m (from the next physics "
              "step, kept across episodes)", 500.0, 10000.0),
    ParamSpec("spring_damping", _D.spring_damping, "wear: leg spring damping, N s/m (critical is about 350)",
              0.0, 200.0),
    ParamSpec("hip_torque_limit", _D.hip_torque_limit, "wear: most torque a hip velocity servo may use, N m",
              0.5, 50.0),
    ParamSpec("hip_velocity_limit", _D.hip_velocity_limit, "wear: fastest hip speed the servos follow, rad/s",
              0.5, 20.0),
    ParamSpec("foot_friction", _D.foot_friction, "wear: friction coefficient of foot and ground", 0.05, 2.0),
    ParamSpec("imu_roll_bias", _D.imu_roll_bias, "wear: bias added to the measured body roll, rad "
              "(in /hopper/odom and what the controller sees; the reward and falls use the true attitude)",
              -0.35, 0.35),
    ParamSpec("imu_pitch_bias", _D.imu_pitch_bias, "wear: bias added to the measured body pitch, rad", -0.35, 0.35),
]
"""Runtime robot parameters (a subset of :data:`hopper_core.robot.sim.RUNTIME_PARAMS`), defaults from DEFAULT_PARAMS."""
BODY_PARAMS = [
    ParamSpec("hip_limit", _D.hip_limit, "wear: +- range of both hip joints, rad (a new body: from the next "
              "episode)", 0.05, 1.5),
    ParamSpec("body_mass", _D.body_mass, "wear or payload: body mass, kg (a new body: from the next episode)",
              1.0, 100.0),
]
"""Robot parameters baked into the body (:data:`hopper_core.robot.sim.URDF_FIELDS`): they act from the next episode."""
WEAR_UNITS = {"spring_stiffness": "N/m", "spring_damping": "N s/m", "hip_torque_limit": "N m",
              "hip_velocity_limit": "rad/s", "foot_friction": "", "imu_roll_bias": "rad", "imu_pitch_bias": "rad",
              "hip_limit": "rad", "body_mass": "kg"}
if not ({s.name for s in WEAR_PARAMS} <= RUNTIME_PARAMS and {s.name for s in BODY_PARAMS} <= URDF_FIELDS
        and set(WEAR_UNITS) == {s.name for s in WEAR_PARAMS + BODY_PARAMS}):
    raise ImportError("WEAR_PARAMS must be runtime and BODY_PARAMS body parameters of HopperSim, each with a unit")
PARAMS += WEAR_PARAMS + BODY_PARAMS


def _display_problem(display: str | None) -> str | None:
    """Why the X display cannot be reached, or None if it can (or cannot be checked).

    PyBullet's GUI ends the whole process, with no message a user can act on, when DISPLAY names a server
    that is not there; connecting to the server's socket first turns that into one clear line.
    """
    if not display:
        return "the PyBullet GUI needs a display, and DISPLAY is not set (run without --gui)"
    match = re.fullmatch(r"(?P<host>[^:]*):(?P<number>\d+)(\.\d+)?", display)
    if match is None:
        return None  # a form this check does not know (e.g. a launchd path): let PyBullet try
    host, number = match["host"], int(match["number"])
    try:
        if host in ("", "unix"):
            path = f"/tmp/.X11-unix/X{number}"
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
                sock.settimeout(2.0)
                try:
                    sock.connect(path)
                except OSError:
                    sock.connect("\0" + path)  # Linux X servers also listen on an abstract socket
        else:
            socket.create_connection((host, 6000 + number), timeout=2.0).close()
    except OSError as exc:
        return f"cannot reach the X display DISPLAY={display} ({exc.strerror or exc}); run without --gui"
    return None


def _robot(values: dict) -> HopperParams:
    """The robot with the wear parameters' values (validated: raises ValueError)."""
    return DEFAULT_PARAMS.with_changes(**{spec.name: float(values[spec.name]) for spec in WEAR_PARAMS + BODY_PARAMS})


def push_config(values: dict) -> PushConfig:
    """The pushes of every episode from the node's parameters (raises ValueError naming the problem)."""
    kind, duration = values["push_kind"], values["push_duration_s"]
    return PushConfig(fixed=parse_pushes(values["pushes"], kind, duration), random_count=values["random_pushes"],
                      random_size=(values["random_push_min"], values["random_push_max"]),
                      random_window=(values["random_push_from_s"], values["random_push_to_s"]), kind=kind,
                      duration=duration, seed=values["push_seed"])


def _check(values: dict) -> str | None:
    try:
        EpisodeConfig(robot=_robot(values), control_rate_hz=values["control_rate_hz"], max_steps=values["max_steps"])
        push_config(values)
    except ValueError as exc:
        return str(exc)
    return hi.joints_problem(values["joints"])


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(hi.SIM_NODE)
        prefer_sim_time(self)
        self.values = declare_parameters(self, PARAMS, _check)
        v = self.values
        # the config carries the worn robot: Episode() puts config.robot into the sim at every episode start
        self.config = EpisodeConfig(robot=_robot(v), control_rate_hz=v["control_rate_hz"], max_steps=v["max_steps"])
        if v["gui"] and (problem := _display_problem(os.environ.get("DISPLAY"))):
            raise ValueError(f"{hi.SIM_NODE}: gui:=true: {problem}")  # one line and exit code 2 (see run_node)
        try:
            self.sim = HopperSim(self.config.robot, gui=v["gui"])
        except RuntimeError as exc:
            raise ValueError(f"{hi.SIM_NODE}: gui:=true: {exc}") from None
        worn = {s.name: v[s.name] for s in WEAR_PARAMS + BODY_PARAMS if v[s.name] != s.default}
        if worn:
            self.get_logger().info(f"robot wear from the start: {worn}")
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.schedule = GainSchedule(HAND_TUNED)
        self.log = RateLimitedLog(self.get_logger())
        self.counts = {"ticks": 0, "command_timeouts": 0, "late_ticks": 0, "bad_commands": 0,
                       "gains_timeouts": 0, "episodes": 0, "falls": 0, "pushes": 0}
        self._commands: dict[int, JointCommand] = {}
        self._last_command = SAFE_COMMAND
        self._last_command_at = time.monotonic()
        self._reset_requested = False
        self._paused = bool(self.values["start_paused"])
        self._now_ns = 0
        self._training = sets.training_stream()
        self.clock_pub = self.create_publisher(Clock, hi.CLOCK_TOPIC, hi.CLOCK_QOS)
        self.joints_pub = self.create_publisher(JointState, hi.JOINT_STATES_TOPIC, hi.STATE_QOS)
        self.odom_pub = self.create_publisher(Odometry, hi.ODOM_TOPIC, hi.STATE_QOS)
        self.bound_pub = self.create_publisher(Float64MultiArray, hi.BOUND_TOPIC, hi.BOUND_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, hi.DIAGNOSTICS_TOPIC, hi.DIAGNOSTICS_QOS)
        self._run: Episode | None = None
        for topic, kind in ((hi.PUSH_TOPIC, "velocity"), (hi.IMPULSE_TOPIC, "impulse")):
            self.create_subscription(Vector3, topic, lambda msg, kind=kind: self._on_push(msg, kind), hi.PUSH_QOS)
        self.commands_sub = self.create_subscription(Float64MultiArray, hi.JOINT_COMMANDS_TOPIC, self._on_command,
                                                     hi.STATE_QOS)
        self._command_poller = SubscriptionPoller(self, [self.commands_sub])
        self._serviced_at = time.monotonic()
        self.gains_sub = self.create_subscription(Float64MultiArray, hi.GAINS_TOPIC, self._on_gains,
                                                  hi.GAINS_SUBSCRIPTION_QOS)
        self.create_service(Trigger, hi.RESET_SERVICE, self._on_reset)
        self.create_service(SetBool, hi.PAUSE_SERVICE, self._on_pause)

    def close(self) -> None:
        self.sim.close()

    # --- callbacks ---
    def _on_parameters_set(self, params: list[Parameter]) -> None:
        """Apply accepted wear parameters to the live robot (between ticks: callbacks run between them) and to
        the config, so the next episodes keep them; log each change."""
        old = self.config.robot
        changes = {p.name: float(p.value) for p in params if p.name in WEAR_UNITS}
        changes = {name: value for name, value in changes.items() if getattr(old, name) != value}
        if not changes:
            return
        runtime = {name: value for name, value in changes.items() if name in RUNTIME_PARAMS}
        if runtime:
            self.sim.set_params(**runtime)
        self.config = dataclasses.replace(self.config, robot=old.with_changes(**changes))
        for name, value in changes.items():
            unit = f" {WEAR_UNITS[name]}" if WEAR_UNITS[name] else ""
            when = "from the next physics step" if name in runtime else "a new body from the next episode"
            self.get_logger().info(f"wear: {name} {getattr(old, name)!r} -> {value!r}{unit} "
                                   f"({when}, kept across episodes)")

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            stamp, command = hi.msg_to_command(msg, self.values["joints"])
        except ValueError as exc:
            self.counts["bad_commands"] += 1
            self.log.warn("bad command", f"rejected a /hopper/joint_commands message ({exc}); the safe command "
                                         "(hips still, no thrust) applies instead")
            stamp = _stamp_or_none(msg)
            if stamp is None:
                return
            command = SAFE_COMMAND
        if stamp == self._now_ns:  # only the tick being waited for: anything else is late or from another episode
            self._commands[stamp] = command

    def _on_gains(self, msg: Float64MultiArray) -> None:
        try:
            gains, tag = hi.msg_to_gains(msg)
        except ValueError as exc:
            self.log.warn("bad gains", f"ignored a /hopper/gains message: {exc}")
            return
        self.schedule.offer(gains, tag)

    def _on_push(self, msg: Vector3, kind: PushKind) -> None:
        """A person's push (realtime or lockstep): acts at the next tick of the running episode."""
        unit = PUSH_UNITS[kind]
        values = (msg.x, msg.y, msg.z)
        if not all(math.isfinite(v) for v in values) or msg.z != 0.0:
            self.log.warn("bad push", f"ignored a push ({msg.x}, {msg.y}, {msg.z}) {unit}: pushes are horizontal "
                                      "(z = 0) with finite x and y, along odom x and y")
            return
        if self._run is None or self._run.done:
            self.log.warn("push between episodes", "ignored a push: no episode is running")
            return
        self._run.pushes.add(Push(self._now_ns * 1e-9, msg.x, msg.y, kind, self.values["push_duration_s"]))
        self.get_logger().info(f"push ({msg.x}, {msg.y}) {unit} at {self._now_ns * 1e-9:.3f} s")

    def _on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._reset_requested = True
        response.success, response.message = True, "the current episode ends now; the next one starts"
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self._paused = request.data
        response.success, response.message = True, "paused" if request.data else "running"
        return response

    # --- the loop ---
    def run(self, executor: SingleThreadedExecutor) -> None:
        """Wait for the peers, then run the configured episodes."""
        self._wait_for_peers(executor)
        if self._paused:
            self.get_logger().info(f"paused: call {hi.PAUSE_SERVICE} with data: false to start")
            self._spin_until(executor, lambda: not self._paused, math.inf)
        self._last_command_at = time.monotonic()  # waiting for peers or paused is not a silent controller
        episode = 0
        while self.values["episodes"] == 0 or episode < self.values["episodes"]:
            self._run_episode(executor, episode)
            episode += 1
        self._publish_diagnostics()
        self.get_logger().info(f"done: {self.counts}")
        self._flush_publishers()

    def _flush_publishers(self, timeout_s: float = 2.0) -> None:
        """Before the process ends, wait until every reliable subscriber has acknowledged what was sent: an
        exit right after the last publish can otherwise lose the tail (the last /hopper/bound, the episode's
        end) for a reader that handles the writer's disappearance first."""
        deadline = time.monotonic() + timeout_s
        for publisher in self.publishers:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            with contextlib.suppress(Exception):  # best effort: a reader that went away acknowledges nothing
                publisher.wait_for_all_acked(Duration(seconds=remaining))

    def _wait_for_peers(self, executor: SingleThreadedExecutor) -> None:
        """Wait until a controller (and, with wait_for_scheduler, a scheduler) is matched on every topic.

        Matched endpoints, not the graph's lists: a peer appears in the graph (``count_subscribers``) before
        DDS has matched its reader to this writer, and a state published in between is lost, so the first
        tick would time out."""
        peers = "a controller" + (" and a scheduler" if self.values["wait_for_scheduler"] else "")

        def ready() -> bool:
            controller = (self.joints_pub.get_subscription_count() > 0
                          and self.odom_pub.get_subscription_count() > 0
                          and self.commands_sub.get_publisher_count() > 0)
            scheduler = self.bound_pub.get_subscription_count() > 0 and self.gains_sub.get_publisher_count() > 0
            return controller and (scheduler or not self.values["wait_for_scheduler"])

        timeout = self.values["peer_timeout_s"] or math.inf
        self.get_logger().info(f"waiting for {peers} (wait_for_scheduler:=false runs without a scheduler)")
        if not self._spin_until(executor, ready, timeout):
            raise ValueError(f"{peers} did not appear within peer_timeout_s = {timeout} s")
        self.get_logger().info("peers found; starting")

    def _condition(self, episode: int) -> InitialCondition:
        v = self.values
        index = v["first_condition"] + episode
        if v["conditions"] == "test":
            test = sets.test_set()
            return test[index % len(test)]
        if v["conditions"] == "train":
            return self._training[index]  # one draw per episode, not index + 1
        if v["conditions"] == "random":
            return sample_initial_conditions(1, [v["seed"], index], speed_sd=sets.SET_SPEED_SD)[0]
        return InitialCondition(roll=v["ic_roll"], pitch=v["ic_pitch"], drop_height=v["ic_drop_height"],
                                vx=v["ic_vx"], vy=v["ic_vy"])

    def _run_episode(self, executor: SingleThreadedExecutor, episode: int) -> None:
        ic = self._condition(episode)
        pushes = push_config(self.values).for_episode(self.values["first_condition"] + episode)
        run = self._run = Episode(self.sim, ic, dataclasses.replace(self.config, pushes=pushes))
        self.schedule.restart(0)
        self._commands.clear()
        self._last_command = SAFE_COMMAND  # a new episode never reuses the last command of the previous one
        self._reset_requested = False
        lockstep = self.values["mode"] == "lockstep"
        period = 1.0 / self.config.control_rate_hz
        next_deadline = time.monotonic()
        self.get_logger().info(f"episode {episode}: {ic}" + (f"; pushes {format_pushes(pushes)} ({pushes[0].kind})"
                                                             if pushes else ""))
        while (tick := run.next_tick()) is not None:
            check_stop()  # also when realtime falls behind and no wait below blocks
            self._now_ns = tick.time_ns
            self.schedule.advance(tick.time_ns)
            if tick.decision is not None:
                self._decide(executor, run, tick, episode, lockstep)
            self._publish_state(tick)
            if lockstep:
                command = self._await_command(executor, tick.time_ns)
            else:
                command = self._await_command_realtime(executor, tick.time_ns, next_deadline + 0.8 * period)
            run.apply(command)
            self.counts["ticks"] += 1
            if not lockstep:
                next_deadline += period
                self._spin_until(executor, lambda: False, next_deadline - time.monotonic())
            while self._paused:
                check_stop()
                executor.spin_once(timeout_sec=0.1)
                next_deadline = self._last_command_at = time.monotonic()
            if self._reset_requested:
                run.stop()
        final = run.final
        last = run.sim.observe()
        self.bound_pub.publish(hi.BoundMessage(
            episode=episode, bound=len(run.tracker.records), time_ns=run.sim.time_ns, state=scheduler_state(last),
            reward=final.reward, steps=final.steps, gains=final.gains, fallen=run.fallen, done=True,
        ).to_msg())
        self.counts["episodes"] += 1
        self.counts["falls"] += int(run.fallen)
        self.counts["pushes"] += len(run.pushes.applied)
        self.get_logger().info(f"episode {episode}: total reward {run.total:.2f} in {run.step} steps"
                               + (" (fell)" if run.fallen else ""))
        self._publish_diagnostics()

    def _decide(self, executor: SingleThreadedExecutor, run: Episode, tick: Tick, episode: int,
                lockstep: bool) -> None:
        decision, closed = tick.decision, tick.closed
        assert decision is not None
        self.bound_pub.publish(hi.BoundMessage(
            episode=episode, bound=decision.bound, time_ns=decision.time_ns, state=decision.state,
            reward=closed.reward if closed else 0.0, steps=closed.steps if closed else 0,
            gains=closed.gains if closed else self.schedule.current, fallen=False, done=False,
        ).to_msg())
        waiting = lockstep and self.values["wait_for_scheduler"] and self.gains_sub.get_publisher_count() > 0
        if waiting and not self._spin_until(executor, lambda: self.schedule.has_gains_for(decision.time_ns),
                                            self.values["gains_timeout_s"]):
            self.counts["gains_timeouts"] += 1
            self.log.warn("gains timeout", f"no gains from a scheduler for bound {decision.bound} within "
                                           f"{self.values['gains_timeout_s']} s; keeping {self.schedule.current}")
        run.decide(self.schedule.begin_bound(decision.time_ns))

    def _publish_state(self, tick: Tick) -> None:
        joints, odom = hi.observation_to_msgs(tick.observation, tick.time_ns)
        self.joints_pub.publish(joints)
        self.odom_pub.publish(odom)
        self.clock_pub.publish(hi.clock_msg(tick.time_ns))  # last: the controller needs the state, not the clock

    def _await_command(self, executor: SingleThreadedExecutor, ns: int) -> JointCommand:
        if self._poll_commands(executor, ns, time.monotonic() + self.values["command_timeout_s"]):
            return self._take_command(ns)
        self.counts["command_timeouts"] += 1
        self.log.warn("command timeout", f"no command for the tick at {ns * 1e-9:.3f} s within "
                                         f"{self.values['command_timeout_s']} s: applied the safe command")
        return SAFE_COMMAND

    def _await_command_realtime(self, executor: SingleThreadedExecutor, ns: int, deadline: float) -> JointCommand:
        """A late tick reuses the previous command; once no command has come for ``command_timeout_s`` of wall
        time (the controller is gone), every late tick gets the safe command instead, as in lockstep."""
        if self._poll_commands(executor, ns, deadline):
            return self._take_command(ns)
        silent_s = time.monotonic() - self._last_command_at
        if silent_s >= self.values["command_timeout_s"]:  # counted once: as a timeout, not also as late
            self.counts["command_timeouts"] += 1
            self.log.warn("command timeout", f"no command for {silent_s:.2f} s (command_timeout_s = "
                                             f"{self.values['command_timeout_s']} s): applied the safe command")
            return SAFE_COMMAND
        self.counts["late_ticks"] += 1
        self.log.warn("late tick", f"the command for the tick at {ns * 1e-9:.3f} s was late: reused the previous")
        return self._last_command

    def _take_command(self, ns: int) -> JointCommand:
        command = self._commands.pop(ns)
        for stale in [t for t in self._commands if t <= ns]:
            del self._commands[stale]
        self._last_command = command
        self._last_command_at = time.monotonic()
        return command

    def _poll_commands(self, executor: SingleThreadedExecutor, ns: int, deadline: float) -> bool:
        """Wait for the command answering tick ``ns`` on the command subscription alone (see
        :class:`SubscriptionPoller`); every 20 ms the executor serves the rest (services, parameters, gains)."""
        while ns not in self._commands:
            now = time.monotonic()
            if now - self._serviced_at > 0.02:
                self._serviced_at = now
                serve_ready(executor)
                continue
            if now >= deadline:  # a last look without waiting: behind the clock, a command may already be here
                self._command_poller.poll(0.0)
                return ns in self._commands
            self._command_poller.poll(min(deadline - now, 0.02))
        return True

    def _spin_until(self, executor: SingleThreadedExecutor, done: Callable[[], bool], timeout: float) -> bool:
        """Process callbacks until ``done()`` or ``timeout`` seconds of wall time pass; True if done."""
        deadline = time.monotonic() + max(0.0, timeout)
        while not done():
            check_stop()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            executor.spin_once(timeout_sec=min(remaining, 0.1))
        return True

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=f"{hi.SIM_NODE}: lockstep and timing", hardware_id="hopper_sim",
                                  level=DiagnosticStatus.OK)
        problems = self.counts["command_timeouts"] + self.counts["late_ticks"] + self.counts["bad_commands"]
        if problems:
            status.level = DiagnosticStatus.WARN
        status.message = "ok" if not problems else f"{problems} ticks without a valid command in time"
        status.values = [KeyValue(key=k, value=str(v)) for k, v in self.counts.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = hi.stamp_of(self._now_ns)
        self.diag_pub.publish(array)


def _stamp_or_none(msg: Float64MultiArray) -> int | None:
    """The stamp of a command whose values are bad, if the stamp itself is readable."""
    if msg.layout.data_offset != 1 or not msg.data:
        return None
    stamp = float(msg.data[0])
    return int(stamp) if np.isfinite(stamp) and stamp >= 0 and stamp == math.floor(stamp) else None


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, args, spin=lambda node, executor: node.run(executor))


if __name__ == "__main__":
    raise SystemExit(main())
