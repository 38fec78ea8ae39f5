"""Speed commands over an episode, the tracking reward and its parts, and simulation snapshots for lookahead."""

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from hopper_core.control.command import SpeedProfile, profile_from_list
from hopper_core.control.controller import ControllerParams, RaibertController
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition, test_set
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import Episode, EpisodeConfig, run_episode
from hopper_core.task.reward import TrackingReward

GENTLE = InitialCondition(roll=0.05, pitch=-0.05, drop_height=0.15)


def test_a_profile_steps_and_ramps_between_its_set_points():
    steps = SpeedProfile(((1.0, 0.5, 0.0), (3.0, 1.0, -0.5)))
    assert steps.at(0.5) == (0.0, 0.0) and steps.at(1.0) == (0.5, 0.0) and steps.at(2.99) == (0.5, 0.0)
    assert steps.at(3.0) == (1.0, -0.5) and steps.at(100.0) == (1.0, -0.5)
    ramps = replace(steps, ramp_s=1.0)
    assert ramps.at(1.5) == pytest.approx((0.25, 0.0)) and ramps.at(3.5) == pytest.approx((0.75, -0.25))
    assert profile_from_list([[0, 1, 0]]) == SpeedProfile.constant(1.0)
    for bad in [((2.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((0.0, 2.5, 0.0),), ((-1.0, 0.0, 0.0),), ((0.0, math.nan, 0),)]:
        with pytest.raises(ValueError):
            SpeedProfile(bad)


def test_a_constant_command_is_the_same_episode_as_the_controller_s_own_desired_velocity():
    """The profile path and the fixed-parameter path give the same trajectory bit for bit."""
    by_params = EpisodeConfig(controller=ControllerParams(desired_velocity=(0.6, -0.2)), max_steps=300)
    by_profile = EpisodeConfig(command=SpeedProfile.constant(0.6, -0.2), max_steps=300)
    a = run_episode(GENTLE, FixedGainsPolicy(), by_params, record=True)
    b = run_episode(GENTLE, FixedGainsPolicy(), by_profile, record=True)
    assert np.array_equal(a.trajectory, b.trajectory) and a.total_reward == b.total_reward


def test_the_hopper_follows_a_speed_step_and_the_tracking_reward_reports_its_parts():
    profile = SpeedProfile(((0.0, 0.0, 0.0), (2.0, 0.8, 0.0)), ramp_s=0.5)
    config = EpisodeConfig(command=profile, reward=TrackingReward(), max_steps=600)
    result = run_episode(GENTLE, FixedGainsPolicy(Gains(0.12, 30.0, 0.1)), config, record=True)
    assert not result.fallen
    vx, t = result.column("vx"), result.column("time")
    assert abs(np.mean(vx[t < 2.0])) < 0.1 and np.mean(vx[t > 5.0]) == pytest.approx(0.8, abs=0.15)
    # the parts add up to the reward: r = 1 - |v - v_cmd|^2 - (roll^2 + pitch^2) per step
    assert result.total_reward == pytest.approx(result.steps - result.speed_error_sq - result.attitude_sq, abs=1e-6)
    assert result.score == pytest.approx(result.total_reward / 600 * 500)
    assert 0.0 < result.speed_rms < 0.5 and 0.0 < result.attitude_rms < 0.1


def test_a_fall_loses_the_remaining_steps_of_the_score():
    config = EpisodeConfig(reward=TrackingReward(), max_steps=500)
    result = run_episode(InitialCondition(roll=0.2, pitch=0.1, drop_height=0.2),
                         FixedGainsPolicy(Gains(0.5, 100.0, 0.0)), config)
    assert result.fallen and result.steps < 500
    assert result.score <= result.steps  # nothing is earned after the fall, and each step earns at most 1


def test_a_snapshot_restored_replays_the_same_future_bit_for_bit():
    """The lookahead oracle's premise: try gains from a saved state, come back, and the real run is unchanged."""
    with HopperSim() as sim:
        run = Episode(sim, test_set()[3], EpisodeConfig())
        controller = RaibertController()

        def advance(gains: Gains, ticks: int) -> np.ndarray:
            for _ in range(ticks):
                tick = run.next_tick()
                if tick.decision is not None:
                    controller.set_gains(gains)
                    run.decide(gains)
                run.apply(controller.step(tick.observation)[0])
            return sim.true_observation().position.copy()

        advance(HAND_TUNED, 150)
        saved, python_state = sim.snapshot(), copy.deepcopy((run, controller), {id(sim): sim})
        first = advance(HAND_TUNED, 200)
        sim.restore(saved)
        run, controller = copy.deepcopy(python_state, {id(sim): sim})
        other = advance(Gains(0.2, 60.0, 0.5), 200)  # a different choice leads elsewhere
        sim.restore(saved)
        run, controller = copy.deepcopy(python_state, {id(sim): sim})
        again = advance(HAND_TUNED, 200)
        sim.forget(saved)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
