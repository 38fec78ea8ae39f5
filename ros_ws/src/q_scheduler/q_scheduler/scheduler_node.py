"""q_scheduler_node: answers every /hopper/bound decision with gains on /hopper/gains.

It asks a hopper_core gain policy for the gains of each bound and publishes them tagged with the bound's
start time (so they are in force from exactly that tick). Until the learning milestone the policy is
fixed (the hand-tuned gains, or the ``k_foot``/``kp_att``/``kd_att`` parameters) or random per bound.
"""

from __future__ import annotations

from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from hopper_core.gains import GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.policy import FixedGainsPolicy, GainsPolicy, RandomGainsPolicy
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import ParamSpec, RateLimitedLog, declare_parameters, prefer_sim_time, run_node

PARAMS = [
    ParamSpec("policy", "fixed", "gain policy: fixed gains or random gains per bound", choices=("fixed", "random")),
    ParamSpec("k_foot", HAND_TUNED.k_foot, "fixed policy: foot placement gain, s", *GAIN_RANGES["k_foot"]),
    ParamSpec("kp_att", HAND_TUNED.kp_att, "fixed policy: stance attitude gain, 1/s", *GAIN_RANGES["kp_att"]),
    ParamSpec("kd_att", HAND_TUNED.kd_att, "fixed policy: stance attitude rate gain", *GAIN_RANGES["kd_att"]),
    ParamSpec("seed", 0, "random policy: seed (episode e draws from (seed, e))", 0, 2**31 - 1),
]


class SchedulerNode(Node):
    def __init__(self) -> None:
        super().__init__(hi.SCHEDULER_NODE)
        prefer_sim_time(self)
        self.values = declare_parameters(self, PARAMS)
        self.add_post_set_parameters_callback(lambda _params: self._make_policy())
        self.log = RateLimitedLog(self.get_logger())
        self._make_policy()
        self._episode: int | None = None
        self.gains_pub = self.create_publisher(Float64MultiArray, hi.GAINS_TOPIC, hi.GAINS_QOS)
        self.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, self._on_bound, hi.BOUND_QOS)
        self.get_logger().info(f"ready; policy {self.policy}; waiting for /hopper/bound")

    def _make_policy(self) -> None:
        v = self.values
        if v["policy"] == "random":
            self.policy: GainsPolicy = RandomGainsPolicy(seed=v["seed"])
        else:
            self.policy = FixedGainsPolicy(Gains(v["k_foot"], v["kp_att"], v["kd_att"]))

    def _on_bound(self, msg: Float64MultiArray) -> None:
        try:
            bound = hi.BoundMessage.from_msg(msg)
        except ValueError as exc:
            self.log.warn("bad bound", f"ignored a /hopper/bound message: {exc}")
            return
        if bound.episode != self._episode:
            self._episode = bound.episode
            self.policy.begin_episode(bound.episode)
        if bound.done:
            return
        gains = self.policy.choose(bound.state, bound.bound)
        self.gains_pub.publish(hi.gains_to_msg(gains, bound.time_ns))


def main(args: list[str] | None = None) -> int:
    return run_node(SchedulerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
