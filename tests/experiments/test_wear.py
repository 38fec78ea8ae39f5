"""The wear experiment: the wear reaches the robot, recovery is measured as defined, the pipeline runs."""

import argparse
import json
import math
import subprocess
import sys
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from hopper_core.learning.online import LearnerConfig
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.wear import DEFAULT_WEAR, WEAR_ITEMS, WearProfile
from hopper_experiments.wear import (
    WearConfig,
    recovery_episodes,
    run,
    run_method,
    wear_figure,
    wear_options,
)

from .test_results_files import strict

HOPPER = str(Path(sys.prefix) / "bin" / "hopper")


def test_the_default_profile_changes_spring_torque_and_imu_bias():
    worn = DEFAULT_WEAR.apply(DEFAULT_PARAMS)
    assert worn.spring_stiffness == pytest.approx(0.7 * DEFAULT_PARAMS.spring_stiffness)
    assert worn.hip_torque_limit == pytest.approx(0.6 * DEFAULT_PARAMS.hip_torque_limit)
    assert worn.imu_roll_bias == pytest.approx(math.radians(3.0))
    assert WearConfig().profile == DEFAULT_WEAR and WearProfile().apply(DEFAULT_PARAMS) == DEFAULT_PARAMS


def test_every_wear_item_changes_its_parameter_as_documented():
    worn = WearProfile.parse("spring=0.8,damping=2,hip_torque=0.5,hip_velocity=0.4,hip_range=0.6,body_mass=1.5,"
                             "payload_kg=3,roll_bias_deg=2,pitch_bias_deg=-4").apply(DEFAULT_PARAMS)
    d = DEFAULT_PARAMS
    assert worn.spring_stiffness == pytest.approx(0.8 * d.spring_stiffness)
    assert worn.spring_damping == pytest.approx(2 * d.spring_damping)
    assert worn.hip_torque_limit == pytest.approx(0.5 * d.hip_torque_limit)
    assert worn.hip_velocity_limit == pytest.approx(0.4 * d.hip_velocity_limit)
    assert worn.hip_limit == pytest.approx(0.6 * d.hip_limit)
    assert worn.body_mass == pytest.approx(1.5 * d.body_mass + 3.0)  # scaled, then the payload on top
    assert worn.imu_roll_bias == pytest.approx(math.radians(2.0))
    assert worn.imu_pitch_bias == pytest.approx(math.radians(-4.0))
    assert set(WEAR_ITEMS) == {f.name for f in fields(WearProfile)}


def test_a_profile_describes_itself_and_bad_profiles_are_refused_naming_the_problem():
    profile = WearProfile.parse("spring=0.8, hip_torque=0.5, pitch_bias_deg=-4")
    assert profile.describe() == "spring stiffness x0.8, hip torque limit x0.5, IMU pitch bias -4 deg"
    assert profile.changes() == {"spring": 0.8, "hip_torque": 0.5, "pitch_bias_deg": -4.0}
    assert WearProfile().describe() == "no wear"
    for text, problem in [("sprng=0.8", "unknown wear 'sprng'; the names are spring, damping"),
                          ("spring=9", r"wear spring=9.0 is out of range \[0.15, 3\]"),
                          ("spring", "expected NAME=NUMBER"), ("spring=soft", "expected NAME=NUMBER"),
                          ("payload_kg=-1", "out of range")]:
        with pytest.raises(ValueError, match=problem):
            WearProfile.parse(text)
    for args in (["--profile", "sprng=0.8"], ["--profile", "hip_torque=0"], ["--at", "100", "--episodes", "50"],
                 ["--at", "0"], ["--at", "10", "--episodes", "20", "--block", "25"]):
        run = subprocess.run([HOPPER, "wear", *args], capture_output=True, text=True, timeout=60)
        assert run.returncode == 2 and run.stderr.count("\n") == 1 and run.stderr.startswith("hopper wear: "), args


def test_wear_options_set_the_profile_and_the_episode_counts():
    args = argparse.Namespace(profile="spring=0.8,pitch_bias_deg=-4", at=40, episodes=100, block=None)
    config = wear_options(args, WearConfig())
    assert config.profile == WearProfile(spring=0.8, pitch_bias_deg=-4.0)
    assert (config.episodes_before, config.episodes_after, config.block) == (40, 60, 25)


def test_wear_applied_mid_run_changes_what_the_robot_does():
    config = WearConfig(seeds=(0,), episodes_before=2, episodes_after=2, block=1,
                        profile=WearProfile(spring=0.5, hip_torque=0.1, roll_bias_deg=10.0))
    same = replace(config, profile=WearProfile())
    worn, healthy = run_method(config, 0, "hand_tuned", None), run_method(same, 0, "hand_tuned", None)
    assert worn["returns"][:2] == healthy["returns"][:2]  # identical until the wear point
    assert np.mean(worn["returns"][2:]) < np.mean(healthy["returns"][2:]) - 50


def test_wear_of_the_body_itself_reaches_a_reused_simulation():
    """A narrower hip range and a heavier body are URDF changes: they must act on the run's one simulation."""
    config = WearConfig(seeds=(0,), episodes_before=1, episodes_after=2, block=1,
                        profile=WearProfile(hip_range=0.15, payload_kg=8.0))
    worn, healthy = run_method(config, 0, "hand_tuned", None), run_method(replace(config, profile=WearProfile()), 0,
                                                                           "hand_tuned", None)
    assert worn["returns"][0] == healthy["returns"][0]
    assert worn["returns"][1:] != healthy["returns"][1:]


def test_recovery_is_the_first_trailing_block_back_near_the_pre_wear_level():
    config = WearConfig(episodes_before=4, episodes_after=6, block=2, recovery_tolerance=0.02)
    returns = np.array([500, 500, 500, 500, 300, 300, 400, 495, 499, 500], dtype=float)
    # trailing 2-episode means after the wear: k=2: 300, k=3: 350, k=4: 447.5, k=5: 497 >= 490 -> 5
    assert recovery_episodes(returns, config) == 5.0
    assert math.isnan(recovery_episodes(np.r_[returns[:4], np.full(6, 300.0)], config))


def test_a_tiny_run_writes_summary_table_returns_and_plot_describing_the_profile_used(tmp_path):
    profile = WearProfile(spring=0.8, hip_torque=0.5, pitch_bias_deg=-4.0)
    config = WearConfig(seeds=(0,), episodes_before=3, episodes_after=3, block=3, methods=("hand_tuned", "sarsa"),
                        learner=LearnerConfig(n_kernels=8, warmup_bounds=12), profile=profile)
    summary = run(config, tmp_path / "out", None, workers=2)
    out = tmp_path / "out"
    assert json.loads((out / "summary.json").read_text(), parse_constant=strict) == summary  # no NaN
    assert summary["wear_profile"] == {"spring": 0.8, "hip_torque": 0.5, "pitch_bias_deg": -4.0}
    runs = json.loads((out / "runs.json").read_text())
    for m in ("hand_tuned", "sarsa"):
        returns = next(r["returns"] for r in runs if r["method"] == m)
        assert summary[f"{m}_return_after"] == pytest.approx(np.mean(returns[3:]), abs=1e-4)
        assert summary[f"{m}_return_before"] == pytest.approx(np.mean(returns[:3]), abs=1e-4)
        low, high = summary[f"{m}_return_after_ci_low"], summary[f"{m}_return_after_ci_high"]
        assert low <= summary[f"{m}_return_after"] <= high
    table = (out / "results.md").read_text()
    assert "| online SARSA |" in table
    assert "Wear after episode 3: spring stiffness x0.8, hip torque limit x0.5, IMU pitch bias -4 deg." in table
    assert len((out / "returns.csv").read_text().splitlines()) == 1 + 2
    assert (out / "wear_returns.png").read_bytes()[:4] == b"\x89PNG"
    upper, _lower = wear_figure(config, runs).axes
    assert upper.get_title() == f"Adaptation under wear: {profile.describe()}"


def test_the_figure_colours_of_every_method_agree_between_the_panels():
    config = WearConfig(seeds=(0,), episodes_before=2, episodes_after=2, block=2)
    runs = [{"seed": 0, "method": m, "returns": [400.0 + i, 410.0, 300.0 + i, 350.0], "falls": [False] * 4}
            for i, m in enumerate(config.methods)]
    upper, lower = wear_figure(config, runs).axes
    legend = {line.get_label(): line.get_color() for line in upper.get_lines() if not line.get_label().startswith("_")}
    below = {line.get_label(): line.get_color() for line in lower.get_lines() if not line.get_label().startswith("_")}
    assert len(legend) == 4 and len(below) == 3 and all(legend[label] == colour for label, colour in below.items())


def test_a_profile_scaled_part_of_the_way_interpolates_every_item():
    half = WearProfile(spring=0.6, payload_kg=4.0, pitch_bias_deg=-4.0).scaled(0.5)
    assert half == WearProfile(spring=0.8, payload_kg=2.0, pitch_bias_deg=-2.0)
    assert DEFAULT_WEAR.scaled(0.0) == WearProfile() and DEFAULT_WEAR.scaled(1.0) == DEFAULT_WEAR
    with pytest.raises(ValueError, match="wear level"):
        DEFAULT_WEAR.scaled(1.5)
