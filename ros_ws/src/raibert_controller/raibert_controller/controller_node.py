"""raibert_controller_node: the Raibert law of hopper_core on ROS topics.

Subscribes /joint_states and /hopper/odom (paired by stamp), /hopper/gains and /cmd_vel (the speed command,
geometry_msgs/TwistStamped: applied from the next tick, or with ``cmd_vel_mode: stamped`` paired with the
state of its stamp, as the simulation sends a scenario's profile in lockstep); publishes one
/hopper/joint_commands message per state, stamped with the tick it answers. At the start of a bound (a
liftoff its phase detector sees, or t = 0 of an episode) it waits for the scheduler's gains tagged with that
time, up to ``gains_timeout_s`` of wall time, so the graph runs the same trajectory as the in-process runner.
The live gains are the parameters ``k_foot``, ``kp_att``, ``kd_att``: received gains are applied by
setting the three atomically, through the same validation as a ``param set``.
"""

from __future__ import annotations

import time
from typing import Any

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hopper_core.control.controller import RaibertController
from hopper_core.control.gains import GAIN_NAMES, Gains
from hopper_core.control.schedule import GainSchedule
from hopper_core.robot.phase import LIFTOFF
from hopper_core.robot.types import Observation
from hopper_core.task.lockstep import GainsWait, StatePairs
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import (
    RateLimitedLog,
    SubscriptionPoller,
    declare_parameters,
    prefer_sim_time,
    run_node,
    spin_with_poller,
)
from raibert_controller import parameters as p


class ControllerNode(Node):
    def __init__(self, **node_options: Any) -> None:
        super().__init__(hi.CONTROLLER_NODE, **node_options)  # options (e.g. a context) as for any rclpy Node
        prefer_sim_time(self)
        self.values = declare_parameters(self, p.PARAMS, p.check)
        self.add_post_set_parameters_callback(self._on_params_set)
        self.controller = RaibertController(p.controller_params(self.values), p.gains(self.values))
        self.schedule = GainSchedule(self.controller.gains)
        self.log = RateLimitedLog(self.get_logger())
        self.pairs: StatePairs[JointState, Odometry, TwistStamped] = StatePairs(
            needs_command=self.values["cmd_vel_mode"] == "stamped")
        self._yaw = 0.0  # of the last state: turns a base_link /cmd_vel into odom
        self.gains_wait: GainsWait[Observation] = GainsWait()  # a bound's first tick, held for its gains
        self._last_ns: int | None = None
        self._last_answer: Float64MultiArray | None = None
        self.commands = self.create_publisher(Float64MultiArray, hi.JOINT_COMMANDS_TOPIC, hi.STATE_QOS,
                                              event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        self.poller = SubscriptionPoller(self, [
            self.create_subscription(JointState, hi.JOINT_STATES_TOPIC, self._on_joints, hi.STATE_QOS),
            self.create_subscription(Odometry, hi.ODOM_TOPIC, self._on_odom, hi.STATE_QOS),
            self.create_subscription(Float64MultiArray, hi.GAINS_TOPIC, self._on_gains, hi.GAINS_SUBSCRIPTION_QOS),
            self.create_subscription(TwistStamped, hi.CMD_VEL_TOPIC, self._on_cmd_vel, hi.CMD_VEL_QOS),
        ])
        self.get_logger().info(f"ready; gains {self.controller.gains}; waiting for /joint_states")

    # --- parameters ---
    def _on_params_set(self, params: list[Parameter]) -> None:
        names = {q.name for q in params}
        if names & set(GAIN_NAMES):
            self.controller.set_gains(p.gains(self.values))
        if names - set(GAIN_NAMES) - p.WAITS:
            self.controller.params = p.controller_params(self.values)  # read afresh at every tick

    def _apply_gains(self, gains: Gains) -> None:
        """Make ``gains`` the live parameters, all three or none (validated like any parameter set): one
        callback, one ParameterEvent per vector, and a refused value leaves the whole vector as it was."""
        if gains == self.controller.gains:
            return
        result = self.set_parameters_atomically([Parameter(n, value=float(v))
                                                 for n, v in zip(GAIN_NAMES, gains.as_array(), strict=True)])
        if not result.successful:
            self.log.warn("gains", f"gains {gains} refused: {result.reason}; keeping {self.controller.gains}")

    # --- messages ---
    def _on_gains(self, msg: Float64MultiArray) -> None:
        try:
            gains, tag = hi.msg_to_gains(msg)
        except ValueError as exc:
            self.log.warn("bad gains", f"ignored a /hopper/gains message: {exc}; keeping {self.controller.gains}")
            return
        if self.schedule.offer(gains, tag) == "now":
            self._apply_gains(gains)
        self._check_wait()

    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        if self.pairs.needs_command:
            self.pairs.add_command(hi.ns_of(msg.header.stamp), msg)
            self._pair()
            return
        velocity = self._speed_command(msg, self._yaw)
        if velocity is not None and tuple(self.controller.desired_velocity) != velocity:
            self.controller.set_speed_command(velocity)
            self.get_logger().info(f"speed command ({velocity[0]:.3f}, {velocity[1]:.3f}) m/s along odom x, y")

    def _speed_command(self, msg: TwistStamped, yaw: float) -> tuple[float, float] | None:
        try:
            return hi.msg_to_speed_command(msg, yaw)[1]
        except ValueError as exc:
            self.log.warn("bad cmd_vel", f"ignored a {hi.CMD_VEL_TOPIC} message: {exc}; keeping "
                                         f"{tuple(self.controller.desired_velocity.tolist())}")
            return None

    def _on_joints(self, msg: JointState) -> None:
        self.pairs.add_joints(hi.ns_of(msg.header.stamp), msg)
        self._pair()

    def _on_odom(self, msg: Odometry) -> None:
        self.pairs.add_odom(hi.ns_of(msg.header.stamp), msg)
        self._pair()

    def _pair(self) -> None:
        """Answer every complete state in stamp order, until a tick is held for its bound's gains."""
        if self.gains_wait.held is not None:
            return
        for ns, joints, odom, cmd_vel in self.pairs.ready():
            try:
                obs = hi.msgs_to_observation(joints, odom)
            except ValueError as exc:
                self.log.warn("bad state", f"ignored a state at {ns} ns: {exc}")
                continue
            self._yaw = obs.roll_pitch_yaw[2]
            if cmd_vel is not None and (velocity := self._speed_command(cmd_vel, self._yaw)) is not None:
                self.controller.set_speed_command(velocity)  # the tick's own command, as in-process
            self._start_tick(ns, obs)
            if self.gains_wait.held is not None:
                break

    def _start_tick(self, ns: int, obs: Observation) -> None:
        if self._last_ns is None or ns < self._last_ns:  # first state, or a new episode (time went back)
            self.controller.reset(obs.time)
            self.schedule.restart(ns)
        self._last_ns = ns
        self.schedule.advance(ns)
        events = self.controller.observe(obs)
        bound_start = ns == 0 or LIFTOFF in events
        # wait_for_gains means "a scheduler answers every decision": wait even if its publisher is not
        # discovered yet (at the start it may not be), up to gains_timeout_s
        if bound_start and self.values["wait_for_gains"] and not self.schedule.has_gains_for(ns):
            self.gains_wait.hold(ns, obs, time.monotonic(), self.values["gains_timeout_s"])
            return
        self._finish_tick(ns, obs, bound_start)

    def _check_wait(self) -> None:
        """Answer the held tick once its gains are in or its wait has timed out, then the states behind it."""
        if (released := self.gains_wait.release(time.monotonic(), self.schedule.has_gains_for)) is None:
            return
        ns, obs, arrived = released
        if not arrived:
            self.log.warn("gains timeout", f"no gains for the bound at {ns * 1e-9:.3f} s; "
                                           f"keeping {self.controller.gains}")
        self._finish_tick(ns, obs, bound_start=True)
        self._pair()

    def _finish_tick(self, ns: int, obs: Observation, bound_start: bool) -> None:
        if bound_start:
            self._apply_gains(self.schedule.begin_bound(ns))
        command = self.controller.command(obs)
        self._last_answer = hi.command_to_msg(command, ns, self.values["joints"])
        self.commands.publish(self._last_answer)

    def _on_matched(self, status: object) -> None:
        """A reader of the commands matched: send the last answer again. Discovery is not symmetric in time:
        the simulation may see this node's reader (and send it a state) before this node's writer sees the
        simulation's reader, so that answer was sent to nobody and the tick would wait out its timeout. The
        simulation keeps only the command for the tick it waits for, so a repeat is harmless."""
        if getattr(status, "current_count_change", 0) > 0 and self._last_answer is not None:
            self.commands.publish(self._last_answer)

    def spin(self, executor: SingleThreadedExecutor) -> None:
        """Serve the state and gains topics on their own wait set (fast), the rest through the executor."""
        spin_with_poller(self, executor, self.poller, every_tick=self._check_wait)


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args, spin=lambda node, executor: node.spin(executor))


if __name__ == "__main__":
    raise SystemExit(main())
