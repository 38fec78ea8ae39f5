"""Parameter sets on a running scheduler change only what they name."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray

from hopper_core.control.policy import RandomGainsPolicy
from hopper_ros import interfaces as hi

from .graph_harness import running_graph
from .test_learning_graph import set_paused

pytestmark = pytest.mark.integration


def test_the_random_policy_keeps_its_per_episode_draws_when_another_parameter_is_set():
    """Episode e's gains are the draws of (seed, e) whatever is set meanwhile: here a learning setting and a
    fixed-policy gain, set mid-episode while the simulation is paused."""
    bounds: list[hi.BoundMessage] = []
    overrides = {"hopper_sim": {"episodes": 6}, "q_scheduler": {"policy": "random", "seed": 3}}
    with running_graph(overrides) as (_graph, observer, _config):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        client = AsyncParameterClient(observer.node, hi.SCHEDULER_NODE)
        observer.wait_for(lambda: client.services_are_ready(), 30, "the scheduler's parameter services")
        observer.start_sim()
        observer.wait_for(lambda: len(bounds) >= 3, 60, "three bounds")
        set_paused(observer, True)
        for parameter in (Parameter("epsilon", value=0.05), Parameter("k_foot", value=0.2)):
            future = client.set_parameters([parameter])
            observer.wait_for(future.done, 30, f"setting {parameter.name}")
            assert future.result().results[0].successful
        set_paused(observer, False)
        observer.wait_for(lambda: sum(b.done for b in bounds) == 6, 180, "six episodes")
    checked = 0
    for episode in range(6):  # random gains fall often: six short episodes
        policy = RandomGainsPolicy(seed=3)
        policy.begin_episode(episode)
        run = [b.gains for b in bounds if b.episode == episode and (b.bound > 0 or b.done)]
        assert run == [policy.choose(None, i) for i in range(len(run))]
        checked += len(run)
    assert checked >= 10
