"""Terrain blocks and patches are real contact; a payload changes the body's mass at its time; all reset cleanly."""

import numpy as np
import pytest

from hopper_core.control.command import SpeedProfile
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.pushes import PayloadChange
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.terrain import PATCH_HEIGHT, Block, Terrain, patch
from hopper_core.task.episode import EpisodeConfig, run_episode

DROP = InitialCondition(drop_height=0.15)


def foot_height_in_stance(config: EpisodeConfig) -> float:
    """Where the foot stands at the lowest point of the hops: body height minus the compressed leg (upright)."""
    result = run_episode(DROP, FixedGainsPolicy(), config, record=True)
    low = int(np.argmin(result.column("z")))
    p = config.robot
    return float(result.column("z")[low] - (p.leg_length - result.column("leg")[low]) - p.foot_radius)


def test_the_foot_stands_on_a_block_at_the_block_s_height():
    flat = foot_height_in_stance(EpisodeConfig(max_steps=200))
    raised = foot_height_in_stance(EpisodeConfig(max_steps=200, terrain=Terrain((Block(-1.0, 1.0, height=0.1),))))
    assert flat == pytest.approx(0.0, abs=0.01) and raised == pytest.approx(0.1, abs=0.01)


def test_a_block_knows_its_surface_and_refuses_a_shape_that_is_not_one():
    slope = Block(1.0, 3.0, height=0.05, height_end=0.15)
    assert slope.surface_height(2.0, 0.0) == pytest.approx(0.10) and slope.surface_height(0.5, 0.0) == 0.0
    assert Terrain((slope, patch(4.0, 5.0, friction=0.1))).height(4.5, 0.0) == PATCH_HEIGHT
    for bad in (dict(x0=1.0, x1=1.0), dict(x0=0.0, x1=1.0, height=0.0), dict(x0=0.0, x1=1.0, friction=-1.0)):
        with pytest.raises(ValueError):
            Block(**bad)


def test_a_slippery_patch_slips_where_the_same_run_on_ground_holds():
    """Hopping forward at 0.8 m/s, the stance needs friction: on ice (0.05) the foot slides and the robot falls."""
    command = SpeedProfile.constant(0.8)
    ground = run_episode(DROP, FixedGainsPolicy(), EpisodeConfig(max_steps=500, command=command))
    ice = run_episode(DROP, FixedGainsPolicy(), EpisodeConfig(
        max_steps=500, command=command, terrain=Terrain((patch(0.5, 20.0, friction=0.05),))))
    assert not ground.fallen and ice.fallen


def test_a_payload_lengthens_the_bounds_from_its_time_and_a_reset_takes_it_off():
    config = EpisodeConfig(max_steps=400, payloads=(PayloadChange(1.5, 6.0),))
    with HopperSim() as sim:
        loaded = run_episode(DROP, FixedGainsPolicy(), config, sim=sim)
        assert sim.payload == 6.0
        nominal = run_episode(DROP, FixedGainsPolicy(), EpisodeConfig(max_steps=400), sim=sim)
        assert sim.payload == 0.0
    before = [b.duration for b in loaded.bounds if b.complete and b.start_time < 1.4]
    after = [b.duration for b in loaded.bounds if b.complete and b.start_time > 2.0]
    same = [b.duration for b in nominal.bounds if b.complete and b.start_time > 2.0]
    assert np.mean(after) > np.mean(before) + 0.02 and np.mean(after) > np.mean(same) + 0.02


def test_a_reused_simulation_with_terrain_runs_what_a_fresh_one_runs():
    config = EpisodeConfig(max_steps=300, command=SpeedProfile.constant(0.5),
                           terrain=Terrain((Block(0.8, 2.0, height=0.04), patch(2.0, 3.0, friction=0.3))))
    with HopperSim() as fresh:
        expected = run_episode(DROP, FixedGainsPolicy(), config, sim=fresh, record=True).trajectory
    with HopperSim() as reused:
        run_episode(DROP, FixedGainsPolicy(), EpisodeConfig(max_steps=100), sim=reused)
        again = run_episode(DROP, FixedGainsPolicy(), config, sim=reused, record=True).trajectory
        flat = run_episode(DROP, FixedGainsPolicy(), EpisodeConfig(max_steps=100), sim=reused)
        assert not reused.terrain_bodies and not flat.fallen  # the terrain went with its episode
    assert np.array_equal(expected, again)
