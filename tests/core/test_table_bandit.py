"""The online mode-table bandit: it plays the row of its episode's table, learns which table returns most, and
refuses bad settings."""

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord
from hopper_core.learning.modes import PATCH_TESTS, ModeSchedule
from hopper_core.learning.table_bandit import ModeTableBandit, posterior
from hopper_core.task.lookahead import AHEAD_NAMES

BEST = np.array([0.1, 25.0, 0.3])


def patch_table(k_foot: float) -> ModeSchedule:
    table = np.tile(BEST, (4, 1))
    table[2:, 0] = k_foot
    return ModeSchedule(PATCH_TESTS, table)


def bound(reward: float) -> BoundRecord:
    return BoundRecord(0, 0, 0.0, 0.5, np.zeros(6), Gains.from_array(BEST), reward, 50, 0.75, 0.0, 0.0, 0.0, 0.0,
                       False, True)


def play(bandit: ModeTableBandit, episodes: int, mean_returns: np.ndarray, noise: float, seed: int = 1) -> list[int]:
    rng, played = np.random.default_rng(seed), []
    for episode in range(episodes):
        bandit.begin_episode(episode)
        played.append(bandit.current)
        for _ in range(4):  # an episode's return arrives bound by bound
            bandit.end_bound(bound((mean_returns[bandit.current] + noise * rng.standard_normal()) / 4))
    bandit.finish_episode()
    return played


def test_the_posterior_starts_at_the_prior_and_moves_to_the_mean_of_the_returns():
    mean, sd = posterior(np.zeros(2), np.zeros(2), 300.0, 2.0, 100.0)
    assert mean.tolist() == [300.0, 300.0] and sd == pytest.approx([100 / np.sqrt(2)] * 2)
    mean, sd = posterior(np.array([400.0 * 98, 0.0]), np.array([98.0, 0.0]), 300.0, 2.0, 100.0)
    assert mean[0] == pytest.approx(398.0) and sd[0] == pytest.approx(10.0) and mean[1] == 300.0


def test_it_plays_the_row_of_the_told_mode_from_its_episode_s_table():
    bandit = ModeTableBandit([patch_table(0.1), patch_table(0.0)], prior_mean=350.0)
    ahead = np.zeros(len(AHEAD_NAMES))
    ahead[AHEAD_NAMES.index("friction_ahead_0.3m")] = -0.9  # a patch ahead: row 2
    for episode in range(20):
        bandit.begin_episode(episode)
        k_foot = bandit.choose_ahead(np.zeros(6), 1, (0.8, 0.0), ahead).k_foot
        assert k_foot == (0.1 if bandit.current == 0 else 0.0)
        assert bandit.choose_ahead(np.zeros(6), 1, (0.8, 0.0), np.zeros(len(AHEAD_NAMES))).k_foot == 0.1
        bandit.end_bound(bound(100.0))
    assert bandit.counts.sum() == 19  # the 20th episode is still open


def test_it_learns_which_table_returns_most_and_explores_the_others_little():
    means = np.array([340.0, 355.0, 368.0, 367.0])  # ground-like: +15 to +28 per episode, falls as noise
    bandit = ModeTableBandit([patch_table(k) for k in (0.1, 0.04, 0.02, 0.0)], prior_mean=340.0, seed=3)
    played = play(bandit, 400, means, noise=150.0)
    assert bandit.counts.sum() == 400
    assert bandit.greedy() in (2, 3)
    assert np.mean(means[played[200:]]) > means[0] + 0.7 * (means.max() - means[0])
    same = ModeTableBandit([patch_table(k) for k in (0.1, 0.04, 0.02, 0.0)], prior_mean=340.0, seed=3)
    assert play(same, 400, means, noise=150.0) == played  # seeded by (seed, episode): the same run again


def test_bad_settings_and_returns_are_refused_by_name():
    with pytest.raises(ValueError, match="at least one table"):
        ModeTableBandit([], prior_mean=0.0)
    with pytest.raises(ValueError, match="prior_episodes and noise_sd"):
        ModeTableBandit([patch_table(0.1)], prior_mean=0.0, noise_sd=0.0)
    with pytest.raises(ValueError, match="finite return"):
        ModeTableBandit([patch_table(0.1)], prior_mean=0.0).observe(0, float("nan"))
