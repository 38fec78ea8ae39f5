"""Which gains are in force when they arrive as messages, and the labelled message layouts."""

import math
import re

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.schedule import UNTAGGED, GainSchedule
from hopper_core.robot.types import JointCommand, Observation, rpy_to_quaternion
from hopper_ros import interfaces as hi

NEW = Gains(0.05, 20.0, 0.3)


def test_tagged_gains_apply_from_exactly_their_bound():
    s = GainSchedule(HAND_TUNED)
    s.advance(100)
    assert s.offer(NEW, 500) == "tagged"
    assert not s.has_gains_for(400) and s.has_gains_for(500)
    assert s.begin_bound(400) == HAND_TUNED  # another bound: the tag is not for it
    assert s.begin_bound(500) == NEW


def test_untagged_gains_apply_from_the_next_bound():
    s = GainSchedule(HAND_TUNED)
    assert s.offer(NEW, UNTAGGED) == "next bound"
    assert s.current == HAND_TUNED
    assert s.begin_bound(300) == NEW


def test_a_tag_in_the_past_means_in_force_since_then():
    s = GainSchedule(HAND_TUNED)
    s.advance(1_000)
    assert s.offer(NEW, 200) == "now" and s.current == NEW


def test_a_new_episode_keeps_only_the_gains_for_its_start():
    s = GainSchedule(HAND_TUNED)
    s.advance(4_000_000_000)
    s.offer(NEW, 0)  # the next episode's bound 0 answered before its first state arrived
    s.offer(HAND_TUNED, 4_500_000_000)  # an answer for a bound the old episode never reached
    s.restart(0)
    assert s.has_gains_for(0) and not s.has_gains_for(4_500_000_000)
    assert s.begin_bound(0) == NEW


def test_gains_message_round_trip_with_and_without_tag():
    assert hi.msg_to_gains(hi.gains_to_msg(NEW, 123_000)) == (NEW, 123_000)
    msg = hi.gains_to_msg(NEW)
    assert msg.layout.data_offset == 0 and [d.label for d in msg.layout.dim] == ["k_foot", "kp_att", "kd_att"]
    assert hi.msg_to_gains(msg) == (NEW, UNTAGGED)


def _gains_msg(values, labels=("k_foot", "kp_att", "kd_att"), offset=0):
    return hi.labelled_vector(labels, values) if offset == 0 else hi.labelled_vector(labels, values, offset)


@pytest.mark.parametrize(
    ("msg", "message"),
    [
        (_gains_msg([0.1, math.nan, 0.1]), "non-finite value.*kp_att"),
        (_gains_msg([0.1, 30.0, 0.1], labels=("k_foot", "kd_att", "kp_att")), "layout labels"),
        (_gains_msg([0.1, 300.0, 0.1]), r"kp_att=300.0 is outside its safe range"),
        (_gains_msg([0.1, 30.0]), "expected 3 values"),
        (Float64MultiArray(data=[0.1, 30.0, 0.1]), "layout labels"),
    ],
)
def test_bad_gains_messages_are_refused_naming_the_problem(msg, message):
    with pytest.raises(ValueError, match=message):
        hi.msg_to_gains(msg)


def test_wrong_length_is_named():
    msg = _gains_msg([0.1, 30.0, 0.1])
    msg.data = [0.1, 30.0]
    with pytest.raises(ValueError, match="expected 3 values"):
        hi.msg_to_gains(msg)


def test_command_message_follows_the_joints_order_and_carries_its_tick():
    command = JointCommand(1.0, -2.0, 30.0)
    joints = ["leg", "hip_roll", "hip_pitch"]
    msg = hi.command_to_msg(command, 5_000_000, joints)
    assert list(msg.data) == [5_000_000.0, 30.0, 1.0, -2.0] and msg.layout.data_offset == 1
    assert hi.msg_to_command(msg, joints) == (5_000_000, command)
    with pytest.raises(ValueError, match="layout labels"):
        hi.msg_to_command(msg)  # read with the default order: refused, not misread


def test_state_messages_carry_the_observation_exactly():
    obs = Observation(time=1.25, position=np.array([0.1, -0.2, 0.8]), orientation=rpy_to_quaternion(0.1, -0.2, 0.3),
                      linear_velocity=np.array([0.5, 0.1, -1.0]), angular_velocity=np.array([0.2, 0.3, 0.4]),
                      joint_positions=np.array([0.05, -0.1, 0.02]), joint_velocities=np.array([1.0, 2.0, -0.5]))
    joints, odom = hi.observation_to_msgs(obs, 1_250_000_000)
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    back = hi.msgs_to_observation(joints, odom)
    for field in ("position", "orientation", "linear_velocity", "angular_velocity", "joint_positions",
                  "joint_velocities"):
        assert np.array_equal(getattr(back, field), getattr(obs, field)), field
    assert back.time == 1.25


@pytest.mark.parametrize("spoil, problem", [
    (lambda j, o: setattr(o.pose.pose.position, "z", math.nan), "non-finite value(s) in position"),
    (lambda j, o: setattr(o.twist.twist.angular, "x", math.inf), "non-finite value(s) in angular_velocity"),
    (lambda j, o: setattr(j, "velocity", [0.0, math.nan, 0.0]), "non-finite value(s) in joint_velocities"),
    (lambda j, o: setattr(o.pose.pose.orientation, "w", 0.0), "not a unit quaternion"),
    (lambda j, o: setattr(j, "name", ["hip_pitch", "hip_roll", "leg"]), "differ from"),
])
def test_a_bad_state_is_refused_naming_the_problem(spoil, problem):
    obs = Observation(time=0.5, position=np.array([0.0, 0.0, 0.8]), orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                      linear_velocity=np.zeros(3), angular_velocity=np.zeros(3), joint_positions=np.zeros(3),
                      joint_velocities=np.zeros(3))
    joints, odom = hi.observation_to_msgs(obs, 500_000_000)
    spoil(joints, odom)
    with pytest.raises(hi.LayoutError, match=re.escape(problem)):
        hi.msgs_to_observation(joints, odom)


def test_bound_message_round_trip():
    bound = hi.BoundMessage(episode=2, bound=5, time_ns=2_340_000_000, state=np.arange(6) * 0.1, reward=55.5,
                            steps=56, gains=NEW, fallen=False, done=False)
    back = hi.BoundMessage.from_msg(bound.to_msg())
    assert back.episode == 2 and back.bound == 5 and back.time_ns == 2_340_000_000
    assert np.array_equal(back.state, bound.state) and back.gains == NEW and back.steps == 56
