"""What lies ahead of a decision: the command's next change and the ground in front, as the episode reports them."""

import math

import numpy as np
import pytest

from hopper_core.control.command import SpeedProfile
from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import GainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.terrain import FLAT, Block, Terrain, patch
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.lookahead import (
    AHEAD_NAMES,
    COMMAND_AHEAD_S,
    COMMAND_AND_HEIGHT_NAMES,
    FRICTION_AHEAD_M,
    GROUND_AHEAD_M,
    lookahead,
)


def named(values) -> dict[str, float]:
    return dict(zip(AHEAD_NAMES, values, strict=True))


def test_the_command_s_next_change_and_the_step_in_front_are_seen_before_they_come():
    profile = SpeedProfile(((0.0, 0.5, 0.0), (2.0, 1.0, 0.3)), ramp_s=0.0)
    step = Terrain((Block(1.2, 3.0, height=0.04),))
    assert named(lookahead(profile, step, 0.5, (0.5, 0.0), (0.5, 0.0))) == pytest.approx(dict.fromkeys(AHEAD_NAMES, 0))
    seen = named(lookahead(profile, step, 1.2, (1.0, 0.0), (0.5, 0.0)))
    assert seen["command_change_x_0.5s"] == pytest.approx(0.0) and seen["command_change_x_1s"] == pytest.approx(0.5)
    assert seen["command_change_y_1s"] == pytest.approx(0.3)
    assert (seen["ground_ahead_0.15m"], seen["ground_ahead_0.3m"], seen["ground_ahead_0.6m"]) == \
        pytest.approx((0.0, 0.04, 0.04))
    on_top = named(lookahead(None, step, 1.7, (2.8, 0.0), (0.5, 0.0)))  # no profile: the command stays
    assert on_top["command_change_x_1s"] == 0 and on_top["ground_ahead_0.6m"] == pytest.approx(-0.04)
    sideways = named(lookahead(None, Terrain((Block(-1, 1, 0.2, 1.0, height=0.03),)), 0.0, (0, 0), (0.0, 0.8)))
    assert sideways["ground_ahead_0.3m"] == pytest.approx(0.03)  # along the command's heading, not +x
    assert len(AHEAD_NAMES) == 2 * len(COMMAND_AHEAD_S) + len(GROUND_AHEAD_M) + len(FRICTION_AHEAD_M)
    assert AHEAD_NAMES[:len(COMMAND_AND_HEIGHT_NAMES)] == COMMAND_AND_HEIGHT_NAMES  # the first seven, as they were


def test_a_slippery_patch_is_seen_ahead_then_underfoot_relative_to_the_ground_s_friction():
    ice = Terrain((patch(1.0, 2.0, friction=0.1), Block(3.0, 4.0, height=0.05)))
    def friction(x, ground=1.0, command=(0.8, 0.0)):
        seen = named(lookahead(None, ice, 0.0, (x, 0.0), command, ground))
        return [seen[f"friction_ahead_{d:g}m"] for d in FRICTION_AHEAD_M]
    assert friction(0.0) == pytest.approx([0, 0, 0, 0])
    assert friction(0.5) == pytest.approx([0, 0, 0, -0.9])  # 0.6 m ahead: on the patch
    assert friction(0.8) == pytest.approx([0, 0, -0.9, -0.9])
    assert friction(1.5) == pytest.approx([-0.9, -0.9, -0.9, 0])  # on it, its end 0.5 m ahead
    assert friction(1.5, ground=0.6) == pytest.approx([-0.5, -0.5, -0.5, 0])
    assert friction(2.8) == pytest.approx([0, 0, 0, 0])  # a step that keeps the ground's friction
    assert friction(0.8, command=(-0.8, 0.0)) == pytest.approx([0, 0, 0, 0])  # behind the heading: not ahead
    assert named(lookahead(None, ice, 0.0, (0.8, 0.0), (0.8, 0.0)))["ground_ahead_0.3m"] == \
        pytest.approx(0.003)  # the patch's few millimetres


class Recorder(GainsPolicy):
    def __init__(self) -> None:
        self.seen: list[tuple[float, ...]] = []

    def choose(self, state, bound):
        return HAND_TUNED

    def choose_ahead(self, state, bound, command, ahead):
        self.seen.append(tuple(ahead))
        return HAND_TUNED


def test_an_episode_tells_each_decision_what_lies_ahead_and_keeps_it_with_the_bound():
    profile = SpeedProfile(((0.0, 0.5, 0.0), (1.5, 0.9, 0.0)), ramp_s=0.5)
    config = EpisodeConfig(max_steps=300, command=profile, terrain=Terrain((Block(0.6, 5.0, height=0.02),)))
    policy = Recorder()
    result = run_episode(InitialCondition(drop_height=0.1), policy, config)
    assert len(policy.seen) >= 4 and all(len(a) == len(AHEAD_NAMES) and all(map(math.isfinite, a))
                                         for a in policy.seen)
    assert [b.ahead for b in result.bounds] == policy.seen[:len(result.bounds)]
    changes = np.array([named(a)["command_change_x_1s"] for a in policy.seen])
    times = np.array([b.start_time for b in result.bounds])
    assert np.all(changes[:len(times)][(times > 0.5) & (times < 1.5)] > 0.1)  # the set point at 1.5 s, seen early
    steps = np.array([named(a)["ground_ahead_0.6m"] for a in policy.seen])
    assert np.any(steps > 0.015)  # the block at 0.6 m, seen before the foot meets it
    flat = Recorder()
    run_episode(InitialCondition(drop_height=0.1), flat, EpisodeConfig(max_steps=150, terrain=FLAT))
    assert all(a == (0.0,) * len(AHEAD_NAMES) for a in flat.seen)
