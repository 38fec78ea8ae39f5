"""Pushes on the live graph: configured pushes give the in-process trajectory bit for bit in lockstep, and a
person's push on /hopper_sim/push changes the body velocity by its size in realtime mode."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Vector3
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.robot.pushes import PushConfig, parse_pushes
from hopper_core.robot.types import quaternion_to_matrix
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_ros import interfaces as hi

from .graph_harness import EVERY_MESSAGE_QOS, running_graph, ticks_seen

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("kind, fixed, size", [("velocity", "1.0,0.6,0; 2.5,0,-0.5", (0.3, 0.6)),
                                               ("impulse", "1.0,6.0,0; 2.5,0,-5.0", (3.0, 6.0))])
def test_lockstep_pushes_give_the_in_process_trajectory(kind, fixed, size):
    case = 3
    push_params = {"pushes": fixed, "push_kind": kind, "push_duration_s": 0.03, "random_pushes": 2,
                   "random_push_min": size[0], "random_push_max": size[1], "push_seed": 5,
                   "random_push_from_s": 0.5, "random_push_to_s": 4.0}
    overrides = {"hopper_sim": {"episodes": 1, "first_condition": case, "command_timeout_s": 30.0,
                                "gains_timeout_s": 30.0, **push_params},
                 "raibert_controller": {"gains_timeout_s": 30.0}}
    poses: dict[int, Odometry] = {}
    bounds: list[hi.BoundMessage] = []
    pushes = PushConfig(fixed=parse_pushes(fixed, kind, 0.03), random_count=2, random_size=size,
                        random_window=(0.5, 4.0), kind=kind, duration=0.03, seed=5).for_episode(case)
    reference = run_episode(test_set()[case], FixedGainsPolicy(), EpisodeConfig(pushes=pushes), record=True)
    last = round(reference.trajectory[-2, 0] * 1e9)  # its odometry can arrive after the done bound
    with running_graph(overrides) as (graph, observer, _):
        observer.node.create_subscription(Odometry, hi.ODOM_TOPIC,
                                          lambda m: poses.update({hi.ns_of(m.header.stamp): m}), EVERY_MESSAGE_QOS)
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: any(b.done for b in bounds) and last in poses, 120, "the episode to finish")
    assert len(pushes) == 4 and any(f"pushes {pushes[0].time!r}," in line for line in graph.output)
    calm = run_episode(test_set()[case], FixedGainsPolicy(), EpisodeConfig(), record=True)
    ref = reference.trajectory
    assert not np.array_equal(ref[:, 1:4], calm.trajectory[:len(ref), 1:4])  # the pushes changed the run
    rows = {round(row[0] * 1e9): row for row in ref[:-1]}
    for ns in ticks_seen(poses, ref[:-1, 0]):
        p, row = poses[ns].pose.pose.position, rows[ns]
        assert np.abs(np.array([p.x, p.y, p.z]) - row[1:4]).max() <= 1e-9, f"differs at t={row[0]:.2f} s"
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)


def world_velocity(odom: Odometry) -> np.ndarray:
    q, v = odom.pose.pose.orientation, odom.twist.twist.linear  # the twist is in base_link (REP-105)
    return quaternion_to_matrix(np.array([q.x, q.y, q.z, q.w])) @ np.array([v.x, v.y, v.z])


def test_a_person_pushes_the_running_robot_in_realtime_and_a_bad_push_is_refused():
    overrides = {"hopper_sim": {"mode": "realtime", "episodes": 0, "conditions": "fixed"},
                 "raibert_controller": {"wait_for_gains": False}}
    odom: list[Odometry] = []
    with running_graph(overrides) as (graph, observer, _):
        node = observer.node
        node.create_subscription(Odometry, hi.ODOM_TOPIC, odom.append, EVERY_MESSAGE_QOS)
        push = node.create_publisher(Vector3, hi.PUSH_TOPIC, hi.PUSH_QOS)
        observer.start_sim()
        observer.wait_for(lambda: push.get_subscription_count() > 0 and len(odom) > 200, 60, "a second of hopping")
        push.publish(Vector3(x=0.0, y=0.0, z=1.0))  # not horizontal: refused
        observer.wait_for(lambda: any("ignored a push" in line for line in graph.output), 30, "the refusal")
        sent = len(odom)
        push.publish(Vector3(x=0.8, y=-0.3, z=0.0))
        observer.wait_for(lambda: any("push (0.8, -0.3) m/s at" in line for line in graph.output), 30, "the push")
        observer.wait_for(lambda: len(odom) > sent + 400, 60, "two more seconds")
    velocity = np.array([world_velocity(m) for m in odom[sent - 50:]])
    step = np.diff(velocity[:, :2], axis=0)
    jump = int(np.argmax(np.abs(step[:, 0])))
    assert step[jump] == pytest.approx([0.8, -0.3], abs=0.05)  # one tick: the push and 5 ms of hopping
    others = np.delete(np.abs(step).max(axis=1), jump)
    assert others.max() < 0.2  # no other tick changes the speed like that
    assert not any("Traceback" in line for line in graph.output)
