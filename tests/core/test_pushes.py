"""Pushes: a velocity change or an impulse of known size does exactly that to the robot, at the configured time,
deterministically; random pushes are drawn per episode from (seed, episode)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.pushes import Push, PushConfig, PushQueue, format_pushes, parse_pushes
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.types import SAFE_COMMAND
from hopper_core.task.episode import Episode, EpisodeConfig, run_episode

HIGH = InitialCondition(drop_height=0.6)  # upright, still, 0.35 s of flight before touchdown
START = InitialCondition(roll=0.1, pitch=-0.05, drop_height=0.2, vx=0.2, vy=0.1)


def test_a_velocity_push_changes_the_robot_velocity_by_its_size():
    with HopperSim() as sim:
        sim.reset(HIGH)
        before_base, before_com = sim.true_observation().world_velocity.copy(), sim.centre_of_mass_velocity()
        sim.push_velocity(0.7, -0.4)
        assert sim.true_observation().world_velocity - before_base == pytest.approx([0.7, -0.4, 0.0], abs=1e-12)
        assert sim.centre_of_mass_velocity() - before_com == pytest.approx([0.7, -0.4, 0.0], abs=1e-9)


def test_an_impulse_changes_the_centre_of_mass_velocity_by_impulse_over_mass():
    """Through an episode, in flight: 1.0 N s along x and 0.5 along y over 50 ms (ten control ticks)."""
    push = Push(0.05, 1.0, 0.5, kind="impulse", duration=0.05)
    with HopperSim() as sim:
        run = Episode(sim, HIGH, EpisodeConfig(pushes=(push,)))
        tick = run.next_tick()
        run.decide(FixedGainsPolicy().gains)
        before = None
        while tick.time_ns <= 0.12e9:  # still in flight at 0.12 s
            if tick.time_ns == push.time_ns:
                before = sim.centre_of_mass_velocity()
            run.apply(SAFE_COMMAND)
            tick = run.next_tick()
        after = sim.centre_of_mass_velocity()
    mass = sim.params.total_mass
    assert (after - before)[:2] == pytest.approx([1.0 / mass, 0.5 / mass], rel=1e-4)  # the solver
    assert run.pushes.applied == [(push.time_ns, push)]


def test_an_episode_is_the_same_until_the_push_and_different_after_it():
    config = replace(EpisodeConfig(), max_steps=300)
    pushed = replace(config, pushes=(Push(1.0, 0.8, -0.5),))
    with HopperSim() as sim:
        calm = run_episode(START, FixedGainsPolicy(), config, sim=sim, record=True)
        hit = run_episode(START, FixedGainsPolicy(), pushed, sim=sim, record=True)
        again = run_episode(START, FixedGainsPolicy(), config, sim=sim, record=True)  # nothing carries over
    t = calm.column("time")
    before = t <= 1.0 + 1e-9
    assert np.array_equal(calm.trajectory[before], hit.trajectory[before])
    jump = np.argmax(~before)
    assert hit.column("vx")[jump] - calm.column("vx")[jump] == pytest.approx(0.8, abs=0.05)
    assert hit.column("vy")[jump] - calm.column("vy")[jump] == pytest.approx(-0.5, abs=0.05)
    assert np.array_equal(again.trajectory, calm.trajectory)


def test_pushes_are_deterministic_and_an_impulse_held_force_ends_with_the_episode():
    config = replace(EpisodeConfig(), max_steps=200,
                     pushes=(Push(0.4, 0.5, 0.0), Push(1.9, 3.0, -2.0, kind="impulse", duration=0.1)))
    with HopperSim() as sim:
        first = run_episode(START, FixedGainsPolicy(), config, sim=sim, record=True)  # the impulse runs to the end
        second = run_episode(START, FixedGainsPolicy(), config, sim=sim, record=True)
    with HopperSim() as fresh:
        third = run_episode(START, FixedGainsPolicy(), config, sim=fresh, record=True)
    assert np.array_equal(first.trajectory, second.trajectory) and np.array_equal(first.trajectory, third.trajectory)


def test_random_pushes_are_drawn_per_episode_within_their_ranges():
    config = PushConfig(fixed=(Push(2.0, 0.1, 0.0),), random_count=3, random_size=(0.5, 1.5),
                        random_window=(1.0, 4.0), seed=7)
    pushes = config.for_episode(5)
    assert pushes == PushConfig(**{**config.__dict__}).for_episode(5)  # the same (seed, episode), the same pushes
    assert pushes != config.for_episode(6) and pushes != replace(config, seed=8).for_episode(5)
    random = [p for p in pushes if p != Push(2.0, 0.1, 0.0)]
    assert len(pushes) == 4 and [p.time for p in pushes] == sorted(p.time for p in pushes)
    assert all(1.0 <= p.time <= 4.0 and 0.5 <= p.size <= 1.5 for p in random)


def test_pushes_parse_from_text_and_bad_entries_are_named():
    pushes = parse_pushes("2.5,0,-0.8; 1.0,0.5,0", kind="impulse", duration=0.1)
    assert pushes == (Push(1.0, 0.5, 0.0, "impulse", 0.1), Push(2.5, 0.0, -0.8, "impulse", 0.1))
    assert parse_pushes(format_pushes(pushes), "impulse", 0.1) == pushes and parse_pushes("") == ()
    for text, problem in [("1.0,0.5", "expected TIME,X,Y"), ("1.0,a,0", "expected TIME,X,Y"),
                          ("-1,0,0", "time must be >= 0"), ("1,nan,0", "x must be finite")]:
        with pytest.raises(ValueError, match=problem):
            parse_pushes(text)
    with pytest.raises(ValueError, match="kind"):
        Push(1.0, 0.0, 0.0, kind="shove")
    with pytest.raises(ValueError, match="random_size"):
        PushConfig(random_count=1, random_size=(2.0, 1.0))


def test_an_impulse_is_spread_over_whole_ticks_and_adds_up_exactly():
    queue = PushQueue([Push(0.0, 1.0, 0.0, "impulse", 0.012), Push(0.005, 0.0, 2.0, "impulse", 0.005)], 0.005)
    forces = [queue.at_tick(i * 5_000_000)[1] for i in range(5)]
    assert sum(f[0] for f in forces) * 0.005 == pytest.approx(1.0) and sum(f[1] for f in forces) * 0.005 == 2.0
    assert math.isclose(forces[0][0], 1.0 / 0.01) and forces[2] == (0.0, 0.0)  # 12 ms -> two 5 ms ticks
