"""The robot in PyBullet with the hand-tuned gains: what a user checks before trusting the simulation."""

import dataclasses
import math

import numpy as np
import pytest

from hopper_core.control.controller import ControllerParams, RaibertController
from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, RandomGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition, test_set
from hopper_core.robot.phase import LIFTOFF, TOUCHDOWN
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.types import SAFE_COMMAND
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.evaluation import evaluate
from hopper_core.task.reward import REWARD_PERIOD, step_reward

HAND = FixedGainsPolicy()


def seconds(t: float) -> int:
    """Reward steps in ``t`` seconds."""
    return round(t / 0.01)


@pytest.fixture(scope="module")
def long_in_place():
    return run_episode(InitialCondition(), HAND, EpisodeConfig(max_steps=seconds(60)), record=True)


def test_hops_in_place_for_60_s_without_falling(long_in_place):
    result = long_in_place
    assert not result.fallen
    assert result.steps == seconds(60)
    assert len(result.bounds) > 100  # about two bounds per second
    last = result.trajectory[-seconds(5):]
    assert np.hypot(last[:, 1], last[:, 2]).max() < 0.5  # stays near where it was dropped


def test_steady_apex_height_is_within_5_percent_of_target(long_in_place):
    target = ControllerParams().target_apex_height
    apexes = np.array([b.apex_height for b in long_in_place.bounds if b.complete and b.start_time > 50.0])
    assert len(apexes) >= 15
    assert np.all(np.abs(apexes - target) <= 0.05 * target), apexes


def test_tracks_a_forward_speed_of_1_m_per_s():
    config = EpisodeConfig(controller=ControllerParams(desired_velocity=(1.0, 0.0)), max_steps=seconds(15))
    result = run_episode(InitialCondition(), HAND, config, record=True)
    assert not result.fallen
    last = slice(-seconds(5), None)
    assert result.column("vx")[last].mean() == pytest.approx(1.0, abs=0.1)
    assert abs(result.column("vy")[last].mean()) < 0.1
    assert result.column("x")[-1] > 8.0  # it really travelled


@pytest.mark.parametrize("drop", [0.15, 0.3])
@pytest.mark.parametrize("azimuth_deg", range(0, 360, 45))
def test_recovers_from_30_deg_combined_initial_tilt(azimuth_deg, drop):
    tilt, azimuth = math.radians(30.0), math.radians(azimuth_deg)
    roll = math.atan(math.tan(tilt) * math.sin(azimuth))
    pitch = math.asin(math.sin(tilt) * math.cos(azimuth))
    ic = InitialCondition(roll=roll, pitch=pitch, drop_height=drop)
    assert ic.tilt == pytest.approx(tilt)
    result = run_episode(ic, HAND, record=True)
    assert not result.fallen
    last_second = slice(-seconds(1), None)
    assert np.abs(result.column("roll")[last_second]).max() < math.radians(5)
    assert np.abs(result.column("pitch")[last_second]).max() < math.radians(5)


def test_bad_gains_make_it_fall_and_the_fall_is_detected():
    bad = FixedGainsPolicy(Gains(k_foot=0.5, kp_att=100.0, kd_att=0.0))
    result = run_episode(InitialCondition(roll=0.2, pitch=0.1, drop_height=0.2), bad, record=True)
    assert result.fallen
    assert result.fall_time is not None and result.fall_time < 5.0
    assert result.steps < 500 and len(result.trajectory) == result.steps
    assert result.steps == round(result.fall_time / REWARD_PERIOD) - 1  # the step of the fall earns nothing
    recomputed = [step_reward(r, p, vx, vy) for r, p, vx, vy in zip(
        result.column("roll"), result.column("pitch"), result.column("vx"), result.column("vy"), strict=True)]
    assert result.column("reward").tolist() == pytest.approx(recomputed, abs=1e-12)
    assert result.total_reward == pytest.approx(sum(recomputed), abs=1e-9)
    assert sum(b.reward for b in result.bounds) == pytest.approx(result.total_reward, abs=1e-9)
    assert sum(b.steps for b in result.bounds) == result.steps
    assert result.bounds[-1].fallen and not result.bounds[-1].complete
    # the same start with the hand-tuned gains does not fall
    assert not run_episode(InitialCondition(roll=0.2, pitch=0.1, drop_height=0.2), HAND).fallen


def test_fall_detection_by_tilt_and_by_body_contact():
    with HopperSim() as sim:
        sim.reset(InitialCondition(roll=math.radians(70)))
        assert sim.fallen()  # beyond the 60 deg tilt limit
        sim.set_params(fall_tilt=math.radians(89))
        sim.reset(InitialCondition(roll=math.radians(70)))
        assert not sim.fallen()
        for _ in range(200):
            sim.step(5)
            if sim.body_touches_ground():
                break
        assert sim.body_touches_ground() and sim.fallen()


def test_a_non_finite_state_counts_as_a_fall():
    with HopperSim() as sim:
        sim.reset(InitialCondition())
        upright = sim.true_observation()
        assert not sim.fallen(upright)
        for field in ("position", "orientation", "linear_velocity", "angular_velocity", "joint_positions"):
            broken = dataclasses.replace(upright, **{field: np.full_like(getattr(upright, field), np.nan)})
            assert sim.fallen(broken), field


def test_the_leg_is_a_real_spring():
    # No thrust, hips still: only the simulated spring can throw the robot back up after landing.
    with HopperSim() as sim:
        sim.reset(InitialCondition(drop_height=0.2))
        sim.command(SAFE_COMMAND)
        contact, airborne_again, max_compression, z = [], False, 0.0, []
        for _ in range(800):
            sim.step(1)
            obs = sim.true_observation()
            contact.append(sim.foot_contact())
            max_compression = max(max_compression, obs.joint_positions[2])
            z.append(obs.position[2])
            airborne_again |= any(contact) and not contact[-1]
        assert airborne_again
        assert 0.05 < max_compression < sim.params.leg_stroke
        first_landing = contact.index(True)
        rebound_apex = max(z[first_landing + 50:])
        start_z = z[0]
        clearance = 0.2
        assert start_z - clearance * 0.6 < rebound_apex < start_z  # loses some energy to damping and impact


def test_spring_stiffness_changes_at_runtime():
    def stance_time(stiffness_scale: float) -> float:
        with HopperSim() as sim:
            sim.reset(InitialCondition())
            sim.set_params(spring_stiffness=sim.params.spring_stiffness * stiffness_scale)
            controller = RaibertController()
            durations = []
            for _ in range(400):
                obs = sim.observe()
                command, events = controller.step(obs)
                if LIFTOFF in events:
                    durations.append(controller.detector.last_stance_duration)
                sim.command(command)
                sim.step(5)
            return float(np.median(durations))

    ratio = stance_time(0.7) / stance_time(1.0)
    assert ratio == pytest.approx(1 / math.sqrt(0.7), rel=0.1)


def test_detected_touchdowns_match_ground_truth_contact():
    with HopperSim() as sim:
        sim.reset(InitialCondition(roll=0.3, drop_height=0.25))
        controller = RaibertController()
        touchdowns, true_contact = 0, []
        for _ in range(1000):
            obs = sim.observe()
            command, events = controller.step(obs)
            touchdowns += TOUCHDOWN in events
            sim.command(command)
            for _ in range(5):
                sim.step(1)
                true_contact.append(sim.foot_contact())
    contact = np.array(true_contact, dtype=int)
    starts = np.flatnonzero(np.diff(contact) == 1) + 1
    ends = np.flatnonzero(np.diff(contact) == -1) + 1
    lengths = ends - starts[: len(ends)]
    long_contacts = int(np.sum(lengths >= 30))  # stances; brief skips of the foot are not stances
    assert touchdowns == long_contacts
    assert touchdowns >= 8


def test_an_episode_is_deterministic_bit_for_bit():
    ic = test_set()[3]
    policy = RandomGainsPolicy(seed=5)
    a = run_episode(ic, policy, record=True, episode=2)
    with HopperSim() as sim:
        run_episode(test_set()[0], HAND, sim=sim)  # a different episode first, on the same world
        b = run_episode(ic, policy, sim=sim, record=True, episode=2)
    assert np.array_equal(a.trajectory, b.trajectory)
    assert a.total_reward == b.total_reward
    assert [bd.gains for bd in a.bounds] == [bd.gains for bd in b.bounds]
    assert len({bd.gains for bd in a.bounds}) > 1  # the random policy really changed gains per bound


def test_evaluation_does_not_depend_on_the_number_of_workers():
    conditions = test_set()[:6]
    one = evaluate(RandomGainsPolicy(seed=1), conditions, workers=1)
    two = evaluate(RandomGainsPolicy(seed=1), conditions, workers=2)
    assert np.array_equal(one.totals, two.totals)
    assert np.array_equal(one.fallen, two.fallen)
