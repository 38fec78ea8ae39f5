"""Reward and ATR against hand-computed values."""

import math

import numpy as np
import pytest

from hopper_core.task.evaluation import Evaluation
from hopper_core.task.reward import EPISODE_STEPS, REWARD_LAMBDA, step_reward


def test_upright_still_robot_earns_one_per_step():
    assert step_reward(0.0, 0.0, 0.0, 0.0) == 1.0


def test_reward_penalises_squared_attitude_and_speed():
    # 1 - 0.05 * (0.1^2 + 0.2^2 + 0.5^2 + (-1)^2) = 1 - 0.05 * 1.30 = 0.935
    assert step_reward(0.1, 0.2, 0.5, -1.0) == pytest.approx(0.935)
    assert REWARD_LAMBDA == 0.05


def test_speed_penalty_is_relative_to_the_desired_velocity():
    # at the desired speed only attitude costs: 1 - 0.05 * (0.3^2) = 0.9955
    assert step_reward(0.3, 0.0, 1.0, 0.0, desired_velocity=(1.0, 0.0)) == pytest.approx(0.9955)
    assert step_reward(0.0, 0.0, 0.0, 0.0, desired_velocity=(1.0, 0.0)) == pytest.approx(0.95)


def test_reward_is_not_clipped():
    # 1 - 0.05 * (5^2) = -0.25: a robot racing away is worse than a fallen one
    assert step_reward(0.0, 0.0, 5.0, 0.0) == pytest.approx(-0.25)
    assert step_reward(math.pi / 2, 0.0, 0.0, 0.0, lam=0.1) == pytest.approx(1 - 0.1 * math.pi**2 / 4)


def test_atr_and_fall_rate_of_known_totals():
    ev = Evaluation(totals=np.array([500.0, 250.0, 90.0, 400.0]), fallen=np.array([False, True, True, False]),
                    steps=np.array([500, 260, 100, 500]))
    assert ev.atr == pytest.approx((500 + 250 + 90 + 400) / 4)
    assert ev.fall_rate == 0.5
    assert ev.summary() == {"atr": 310.0, "fall_rate": 0.5, "episodes": 4}
    assert EPISODE_STEPS == 500
