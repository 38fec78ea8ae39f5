"""hopper_sim_node: the PyBullet hopper of hopper_core, publishing its state with simulated time.

Each control tick it publishes /clock, /joint_states and /hopper/odom (the measured state), then applies the
controller's /hopper/joint_commands for that tick and steps the physics; at every decision (release, then every
liftoff) it publishes /hopper/bound and takes the scheduler's answer on /hopper/gains. In lockstep it waits for
each answer (deterministic: the in-process trajectory); in realtime the wall clock paces the ticks. What a command,
a deadline or a timeout means is decided in :mod:`hopper_core.task.lockstep`; this node moves messages and waits.
Pushes (configured per episode, or a person's on /hopper_sim/push and /hopper_sim/impulse) and wear (parameters
set on the running node) are described in docs/interfaces.md; the parameters are in :mod:`hopper_sim.parameters`.
"""

from __future__ import annotations

import dataclasses
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, Vector3
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.schedule import GainSchedule
from hopper_core.robot.initial_conditions import Starts
from hopper_core.robot.pushes import PUSH_UNITS, PushKind, format_pushes, horizontal_push
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.types import SAFE_COMMAND
from hopper_core.task.episode import Episode, Tick
from hopper_core.task.lockstep import CommandWait, gains_wait_needed
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import (
    RateLimitedLog,
    SubscriptionPoller,
    check_stop,
    declare_parameters,
    flush_publishers,
    prefer_sim_time,
    run_node,
    serve_ready,
    spin_until,
)
from hopper_sim import parameters as p

COUNTERS = ("ticks", "command_timeouts", "late_ticks", "bad_commands", "gains_timeouts", "episodes", "falls", "pushes")


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(hi.SIM_NODE)
        prefer_sim_time(self)
        self.values = v = declare_parameters(self, p.PARAMS, p.check)
        self.config = p.episode_config(v)  # the worn robot: each Episode puts config.robot into the sim
        self.scenario = p.scenario(v)
        try:
            self.sim = HopperSim(self.config.robot, gui=v["gui"])
        except RuntimeError as exc:  # no display for the GUI: one line and exit code 2 (see run_node)
            raise ValueError(f"{hi.SIM_NODE}: gui:=true: {exc}") from None
        if worn := {s.name: v[s.name] for s in p.WEAR_PARAMS + p.BODY_PARAMS if v[s.name] != s.default}:
            self.get_logger().info(f"robot wear from the start: {worn}")
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.schedule = GainSchedule(HAND_TUNED)
        self.wait = CommandWait(v["mode"], v["command_timeout_s"])
        self.starts = Starts()
        self.log = RateLimitedLog(self.get_logger())
        self.counts = dict.fromkeys(COUNTERS, 0)
        self._reset_requested, self._paused, self._now_ns = False, bool(v["start_paused"]), 0
        self._run: Episode | None = None
        self.clock_pub = self.create_publisher(Clock, hi.CLOCK_TOPIC, hi.CLOCK_QOS)
        self.joints_pub = self.create_publisher(JointState, hi.JOINT_STATES_TOPIC, hi.STATE_QOS)
        self.odom_pub = self.create_publisher(Odometry, hi.ODOM_TOPIC, hi.STATE_QOS)
        self.bound_pub = self.create_publisher(Float64MultiArray, hi.BOUND_TOPIC, hi.BOUND_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, hi.DIAGNOSTICS_TOPIC, hi.DIAGNOSTICS_QOS)
        self.cmd_vel_pub = self.create_publisher(TwistStamped, hi.CMD_VEL_TOPIC, hi.CMD_VEL_QOS)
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
        """Wear reaches the robot (runtime parameters at once, between ticks; a new body from the next episode)
        and the config, so the next episodes keep it; the command timeout takes effect at once."""
        self.wait.command_timeout_s = self.values["command_timeout_s"]
        robot, runtime, lines = p.wear(self.config.robot, {q.name: q.value for q in params})
        if runtime:
            self.sim.set_params(**runtime)
        self.config = dataclasses.replace(self.config, robot=robot)
        for line in lines:
            self.get_logger().info(line)

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            stamp, command = hi.msg_to_command(msg, self.values["joints"])
        except ValueError as exc:
            self.counts["bad_commands"] += 1
            self.log.warn("bad command", f"rejected a /hopper/joint_commands message ({exc}); the safe command "
                                         "(hips still, no thrust) applies instead")
            if (stamp := hi.command_stamp(msg)) is None:
                return
            command = SAFE_COMMAND
        self.wait.offer(stamp, command)

    def _on_gains(self, msg: Float64MultiArray) -> None:
        try:
            gains, tag = hi.msg_to_gains(msg)
        except ValueError as exc:
            self.log.warn("bad gains", f"ignored a /hopper/gains message: {exc}")
            return
        self.schedule.offer(gains, tag)

    def _on_push(self, msg: Vector3, kind: PushKind) -> None:
        """A person's push (realtime or lockstep): acts at the next tick of the running episode."""
        try:
            push = horizontal_push(self._now_ns * 1e-9, (msg.x, msg.y, msg.z), kind, self.values["push_duration_s"])
        except ValueError as exc:
            self.log.warn("bad push", f"ignored a push: {exc}")
            return
        if self._run is None or self._run.done:
            self.log.warn("push between episodes", "ignored a push: no episode is running")
            return
        self._run.pushes.add(push)
        self.get_logger().info(f"push ({msg.x}, {msg.y}) {PUSH_UNITS[kind]} at {push.time:.3f} s")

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
        """Wait for the peers (and an unpause), then run the configured episodes."""
        self._wait_for_peers(executor)
        if self._paused:
            self.get_logger().info(f"paused: call {hi.PAUSE_SERVICE} with data: false to start")
            spin_until(executor, lambda: not self._paused, math.inf)
        self.wait.not_silent_until(time.monotonic())  # waiting for peers or paused is not a silent controller
        episode = 0
        while self.values["episodes"] == 0 or episode < self.values["episodes"]:
            self._run_episode(executor, episode)
            episode += 1
        self.diag_pub.publish(hi.diagnostics_msg(self.counts, self._now_ns))
        self.get_logger().info(f"done: {self.counts}")
        flush_publishers(self)

    def _wait_for_peers(self, executor: SingleThreadedExecutor) -> None:
        """Until a controller (and, with wait_for_scheduler, a scheduler) is *matched* on every topic: a peer
        shows in the graph before DDS has matched its reader, and a state sent in between would be lost."""
        peers = "a controller" + (" and a scheduler" if self.values["wait_for_scheduler"] else "")

        def ready() -> bool:
            controller = (self.joints_pub.get_subscription_count() > 0 and self.odom_pub.get_subscription_count() > 0
                          and self.commands_sub.get_publisher_count() > 0)
            scheduler = self.bound_pub.get_subscription_count() > 0 and self.gains_sub.get_publisher_count() > 0
            return controller and (scheduler or not self.values["wait_for_scheduler"])

        timeout = self.values["peer_timeout_s"] or math.inf
        self.get_logger().info(f"waiting for {peers} (wait_for_scheduler:=false runs without a scheduler)")
        if not spin_until(executor, ready, timeout):
            raise ValueError(f"{peers} did not appear within peer_timeout_s = {timeout} s")
        self.get_logger().info("peers found; starting")

    def _run_episode(self, executor: SingleThreadedExecutor, episode: int) -> None:
        v = self.values
        index = v["first_condition"] + episode
        if self.scenario is not None:  # all of the episode from the scenario, at this node's control rate
            ic, config = self.scenario.episode(v["scenario_split"], index)
            config = dataclasses.replace(config, control_rate_hz=self.config.control_rate_hz)
        else:
            ic = self.starts(v["conditions"], index, v["seed"], p.fixed_start(v))
            config = dataclasses.replace(self.config, pushes=p.push_config(v).for_episode(index))
        pushes = config.pushes
        run = self._run = Episode(self.sim, ic, config)
        self.schedule.restart(0)
        self.wait.mode = v["mode"]  # a mode set on the running node acts from the next episode
        self.wait.new_episode()
        self._reset_requested = False
        period = 1.0 / self.config.control_rate_hz
        tick_start = time.monotonic()
        self.get_logger().info(f"episode {episode}: "
                               + (f"{self.scenario.name} {v['scenario_split']} {index}, " if self.scenario else "")
                               + f"{ic}"
                               + (f"; pushes {format_pushes(pushes)} ({pushes[0].kind})" if pushes else ""))
        while (tick := run.next_tick()) is not None:
            check_stop()  # also when realtime falls behind and no wait below blocks
            self._now_ns = tick.time_ns
            self.wait.expect(tick.time_ns)
            self.schedule.advance(tick.time_ns)
            if tick.decision is not None:
                self._decide(executor, run, tick, episode)
            if tick.command is not None:  # the scenario's speed command, stamped for the tick it is for
                self.cmd_vel_pub.publish(hi.speed_command_to_msg(tick.command, tick.time_ns))
            joints, odom = hi.observation_to_msgs(tick.observation, tick.time_ns)
            self.joints_pub.publish(joints)
            self.odom_pub.publish(odom)
            self.clock_pub.publish(hi.clock_msg(tick.time_ns))  # last: the controller needs the state, not the clock
            run.apply(self._await_command(executor, tick, tick_start, period))
            self.counts["ticks"] += 1
            if self.wait.mode == "realtime":
                tick_start += period
                spin_until(executor, lambda: False, tick_start - time.monotonic())
            while self._paused:
                check_stop()
                executor.spin_once(timeout_sec=0.1)
                tick_start = time.monotonic()
                self.wait.not_silent_until(tick_start)
            if self._reset_requested:
                run.stop()
        self.bound_pub.publish(hi.BoundMessage.at_end(episode, run).to_msg())
        self.counts["episodes"] += 1
        self.counts["falls"] += int(run.fallen)
        self.counts["pushes"] += len(run.pushes.applied)
        self.get_logger().info(f"episode {episode}: total reward {run.total:.2f} in {run.step} steps"
                               + (" (fell)" if run.fallen else ""))
        self.diag_pub.publish(hi.diagnostics_msg(self.counts, self._now_ns))

    def _decide(self, executor: SingleThreadedExecutor, run: Episode, tick: Tick, episode: int) -> None:
        decision, closed = tick.decision, tick.closed
        assert decision is not None
        self.bound_pub.publish(hi.BoundMessage.at_decision(episode, decision, closed, self.schedule.current).to_msg())
        timeout, scheduler = self.values["gains_timeout_s"], self.gains_sub.get_publisher_count() > 0
        if gains_wait_needed(self.wait.mode, self.values["wait_for_scheduler"], scheduler) \
                and not spin_until(executor, lambda: self.schedule.has_gains_for(decision.time_ns), timeout):
            self.counts["gains_timeouts"] += 1
            self.log.warn("gains timeout", f"no gains from a scheduler for bound {decision.bound} within "
                                           f"{timeout} s; keeping {self.schedule.current}")
        run.decide(self.schedule.begin_bound(decision.time_ns))

    def _await_command(self, executor: SingleThreadedExecutor, tick: Tick, tick_start: float, period: float):
        """The tick's command, once it is in or its deadline has passed (see CommandWait); counted and warned."""
        self._poll_commands(executor, self.wait.deadline(time.monotonic(), tick_start, period))
        command, outcome = self.wait.finish(time.monotonic())
        at, timeout = f"{tick.time_ns * 1e-9:.3f} s", self.wait.command_timeout_s
        if outcome == "timeout":
            self.counts["command_timeouts"] += 1
            self.log.warn("command timeout", f"no command for the tick at {at} within {timeout} s (command_timeout_s)"
                                             ": applied the safe command")
        elif outcome == "late":
            self.counts["late_ticks"] += 1
            self.log.warn("late tick", f"the command for the tick at {at} was late: reused the previous")
        return command

    def _poll_commands(self, executor: SingleThreadedExecutor, deadline: float) -> None:
        """Wait for the tick's command on the command subscription alone (see :class:`SubscriptionPoller`);
        every 20 ms the executor serves the rest (services, parameters, gains, pushes)."""
        while not self.wait.answered:
            now = time.monotonic()
            if now - self._serviced_at > 0.02:
                self._serviced_at = now
                serve_ready(executor)
                continue
            if now >= deadline:  # a last look without waiting: behind the clock, a command may already be here
                self._command_poller.poll(0.0)
                return
            self._command_poller.poll(min(deadline - now, 0.02))


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, args, spin=lambda node, executor: node.run(executor))


if __name__ == "__main__":
    raise SystemExit(main())
