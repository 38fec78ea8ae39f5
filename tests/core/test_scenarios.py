"""Scenarios draw their episodes deterministically, keep training and held-out apart, and round-trip as mappings."""

import math

import pytest
import yaml

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import HELDOUT_STARTS, SCENARIOS, Scenario, with_changes


def test_an_episode_is_drawn_from_its_split_and_index_alone():
    speed = SCENARIOS["speed"]
    assert speed.episode("heldout", 7) == speed.episode("heldout", 7)  # any order, any process
    assert speed.episodes("heldout", 3, first=5)[2] == speed.episode("heldout", 7)
    train = {repr(speed.episode("train", i)[0]) for i in range(50)}
    heldout = {repr(speed.episode("heldout", i)[0]) for i in range(50)}
    assert not train & heldout  # disjoint draws
    with pytest.raises(ValueError, match="split"):
        speed.episode("test", 0)
    assert HELDOUT_STARTS >= 300


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_scenario_draws_what_it_says_and_runs(name):
    scenario = SCENARIOS[name]
    ic, config = scenario.episode("train", 3)
    assert config.max_steps == round(scenario.duration_s / 0.01) and config.reward is not None
    if scenario.command_speed != (0.0, 0.0):
        assert config.command is not None and config.command.top_speed <= scenario.command_speed[1] + 1e-9
        assert len(config.command.points) == 1 + scenario.command_changes
    assert len(config.pushes) == scenario.pushes
    assert len(config.terrain.blocks) == scenario.blocks + scenario.patches
    assert len(config.payloads) == (scenario.payload_kg != (0.0, 0.0))
    robots = {scenario.episode("train", i)[1].robot for i in range(5)}
    assert (len(robots) > 1) == bool(scenario.wear)  # worn by a level drawn per episode, or never
    with HopperSim() as sim:
        short = type(config)(**{**config.__dict__, "max_steps": 150})
        result = run_episode(ic, FixedGainsPolicy(), short, sim=sim)
    assert result.steps > 0 and math.isfinite(result.score)


def test_a_scenario_round_trips_through_yaml_and_bad_values_are_named():
    for scenario in SCENARIOS.values():
        assert Scenario.from_dict(yaml.safe_load(yaml.safe_dump(scenario.to_dict()))) == scenario
    with pytest.raises(ValueError, match="unknown scenario key"):
        Scenario.from_dict({"name": "x", "pushs": 3})
    with pytest.raises(ValueError, match="push_size must be a range"):
        Scenario("x", push_size=(2.0, 1.0))
    with pytest.raises(ValueError, match="command_speed is at most"):
        Scenario("x", command_speed=(0.0, 3.0))
    with pytest.raises(ValueError, match="unknown wear"):
        Scenario("x", wear="sprng=0.5")


def test_a_scenario_loads_by_name_or_from_a_yaml_file_and_bad_ones_are_named(tmp_path):
    from hopper_core.task.scenarios import load_scenario

    assert load_scenario("push") is SCENARIOS["push"]
    variant = with_changes(SCENARIOS["speed"], name="faster", command_speed=(1.0, 2.0))
    path = tmp_path / "faster.yaml"
    path.write_text(yaml.safe_dump(variant.to_dict()))
    assert load_scenario(str(path)) == variant
    assert load_scenario(str(path)).episode("heldout", 3)[0] == variant.episode("heldout", 3)[0]
    unnamed = tmp_path / "mine.yaml"
    unnamed.write_text("pushes: 2\n")
    assert load_scenario(str(unnamed)).name == "mine" and not load_scenario(str(unnamed)).has_command
    for text, says in (("sped", "unknown scenario 'sped'"), (str(tmp_path / "no.yaml"), "unknown scenario")):
        with pytest.raises(ValueError, match=says):
            load_scenario(text)
    for content, says in (("- 1\n- 2\n", "expected a mapping"), ("pushes: [1\n", "scenario file"),
                          ("pushes: -1\n", "counts >= 0")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(content)
        with pytest.raises(ValueError, match=says):
            load_scenario(str(bad))


def test_soft_patches_are_drawn_only_when_asked_and_the_apex_error_is_reported():
    soft = Scenario("soft", seed=5, patches=2, patch_friction=(0.5, 0.5), patch_stiffness=(2e4, 5e4), duration_s=3.0)
    rigid = with_changes(soft, patch_stiffness=(0.0, 0.0))
    _ic, config = soft.episode("heldout", 0)
    assert all(2e4 <= b.stiffness <= 5e4 for b in config.terrain.blocks)
    assert all(b.stiffness is None for b in rigid.episode("heldout", 0)[1].terrain.blocks)
    with pytest.raises(ValueError, match="patch_stiffness"):
        with_changes(soft, patch_stiffness=(-1.0, 5.0))
    ic, config = SCENARIOS["speed"].episode("heldout", 0)
    result = run_episode(ic, FixedGainsPolicy(), config)
    apexes = [b.apex_height for b in result.bounds if b.index > 0 and b.complete]
    assert len(apexes) > 10 and 0.0 < result.apex_height_rms < 0.1  # near the 0.75 m the controller regulates
    assert result.apex_height_rms == pytest.approx(math.sqrt(sum((a - 0.75) ** 2 for a in apexes) / len(apexes)))
