"""The wear experiment: the wear reaches the robot, recovery is measured as defined, the pipeline runs."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from hopper_core.online import LearnerConfig
from hopper_core.params import DEFAULT_PARAMS
from hopper_core.wear import WearConfig, WearProfile, recovery_episodes, run, run_method


def test_the_profile_changes_spring_torque_and_imu_bias():
    worn = WearProfile().apply(DEFAULT_PARAMS)
    assert worn.spring_stiffness == pytest.approx(0.7 * DEFAULT_PARAMS.spring_stiffness)
    assert worn.hip_torque_limit == pytest.approx(0.6 * DEFAULT_PARAMS.hip_torque_limit)
    assert worn.imu_roll_bias == pytest.approx(math.radians(3.0))


def test_wear_applied_mid_run_changes_what_the_robot_does():
    config = WearConfig(seeds=(0,), episodes_before=2, episodes_after=2, block=1,
                        profile=WearProfile(spring_scale=0.5, hip_torque_scale=0.1, roll_bias_deg=10.0))
    same = replace(config, profile=WearProfile(spring_scale=1.0, hip_torque_scale=1.0, roll_bias_deg=0.0))
    worn, healthy = run_method(config, 0, "hand_tuned", None), run_method(same, 0, "hand_tuned", None)
    assert worn["returns"][:2] == healthy["returns"][:2]  # identical until the wear point
    assert np.mean(worn["returns"][2:]) < np.mean(healthy["returns"][2:]) - 50


def test_recovery_is_the_first_trailing_block_back_near_the_pre_wear_level():
    config = WearConfig(episodes_before=4, episodes_after=6, block=2, recovery_tolerance=0.02)
    returns = np.array([500, 500, 500, 500, 300, 300, 400, 495, 499, 500], dtype=float)
    # trailing 2-episode means after the wear: k=2: 300, k=3: 350, k=4: 447.5, k=5: 497 >= 490 -> 5
    assert recovery_episodes(returns, config) == 5.0
    assert math.isnan(recovery_episodes(np.r_[returns[:4], np.full(6, 300.0)], config))


def test_a_tiny_run_writes_summary_table_returns_and_plot(tmp_path):
    config = WearConfig(seeds=(0,), episodes_before=3, episodes_after=3, block=3, methods=("hand_tuned", "sarsa"),
                        learner=LearnerConfig(n_kernels=8, warmup_bounds=12))
    summary = run(config, tmp_path / "out", None, workers=2)
    out = tmp_path / "out"
    assert json.loads((out / "summary.json").read_text()) == summary
    for m in ("hand_tuned", "sarsa"):
        low, high = summary[f"{m}_return_after_ci_low"], summary[f"{m}_return_after_ci_high"]
        assert low <= summary[f"{m}_return_after"] <= high
    assert "| online SARSA |" in (out / "results.md").read_text()
    assert len((out / "returns.csv").read_text().splitlines()) == 1 + 2
    assert (out / "wear_returns.png").read_bytes()[:4] == b"\x89PNG"
