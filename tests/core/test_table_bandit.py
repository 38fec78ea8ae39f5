"""The online mode-table bandit: it plays the row of its episode's table, learns which table returns most, saves and
resumes what it has learned, and refuses bad settings and bad files."""

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord
from hopper_core.learning.modes import PATCH_TESTS, STEP_TESTS, ModeSchedule
from hopper_core.learning.qfunction import QFileError
from hopper_core.learning.table_bandit import ModeTableBandit, level_tables, posterior
from hopper_core.task.lookahead import AHEAD_NAMES

BEST = np.array([0.1, 25.0, 0.3])


def patch_table(k_foot: float) -> ModeSchedule:
    table = np.tile(BEST, (4, 1))
    table[2:, 0] = k_foot
    return ModeSchedule(PATCH_TESTS, table)


def bound(reward: float) -> BoundRecord:
    return BoundRecord(0, 0, 0.0, 0.5, np.zeros(6), Gains.from_array(BEST), reward, 50, 0.75, 0.0, 0.0, 0.0, 0.0,
                       False, True)


def play(bandit: ModeTableBandit, episodes: int, mean_returns: np.ndarray, noise: float, seed: int = 1,
         first: int = 0) -> list[int]:
    rng, played = np.random.default_rng(seed), []
    for episode in range(first, first + episodes):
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
    with pytest.raises(ValueError, match="same tests"):
        ModeTableBandit([patch_table(0.1), ModeSchedule(STEP_TESTS, np.tile(BEST, (4, 1)))], prior_mean=0.0)


def test_level_tables_are_the_base_gains_and_one_table_per_k_foot_level_in_the_given_rows():
    tables = level_tables(PATCH_TESTS, Gains.from_array(BEST), (2, 3), (0.04, 0.0))
    assert [t.table.tolist() for t in tables] == [patch_table(k).table.tolist() for k in (0.1, 0.04, 0.0)]


def test_messages_feed_it_as_records_do_and_a_saved_bandit_resumes_the_same_choices(tmp_path):
    means = np.array([340.0, 355.0, 368.0, 367.0])
    tables = [patch_table(k) for k in (0.1, 0.04, 0.02, 0.0)]
    by_records = ModeTableBandit(tables, prior_mean=340.0, seed=5)
    play(by_records, 30, means, noise=150.0)
    by_messages, rng = ModeTableBandit(tables, prior_mean=340.0, seed=5), np.random.default_rng(1)
    for episode in range(30):  # a decision at bound 0 closes nothing; the end message closes the last bound
        by_messages.begin_episode(episode)
        assert not by_messages.take_bound(0, 999.0, False)
        rewards = [(means[by_messages.current] + 150.0 * rng.standard_normal()) / 4 for _ in range(4)]
        assert not any(by_messages.take_bound(b, r, False) for b, r in enumerate(rewards[:3], start=1))
        assert by_messages.take_bound(4, rewards[3], True)
    np.testing.assert_allclose(by_messages.sums, by_records.sums, rtol=1e-12)
    assert by_messages.counts.tolist() == by_records.counts.tolist() and by_messages.episodes == 30
    resumed = ModeTableBandit.load(by_messages.save(tmp_path / "bandit.npz"))
    assert resumed.counts.tolist() == by_messages.counts.tolist() and resumed.episodes == 30
    np.testing.assert_array_equal(resumed.sums, by_messages.sums)
    assert [t.table.tolist() for t in resumed.tables] == [t.table.tolist() for t in tables]
    # its draws follow the episodes it has learned, not the caller's numbers (a resumed node's simulation counts
    # from 0 again): resumed, it goes on as if it had not stopped
    assert play(resumed, 50, means, noise=150.0) == play(by_messages, 50, means, noise=150.0, first=30)
    assert ModeTableBandit.load(tmp_path / "bandit.npz", seed=6).seed == 6


def test_non_finite_state_is_never_saved_and_bad_files_are_refused_by_name(tmp_path):
    bandit = ModeTableBandit([patch_table(0.1), patch_table(0.0)], prior_mean=340.0)
    bandit.sums[1] = np.inf
    with pytest.raises(QFileError, match="non-finite"):
        bandit.save(tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()
    with pytest.raises(QFileError, match="no such table bandit file"):
        ModeTableBandit.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", table=np.zeros((4, 3)))
    with pytest.raises(QFileError, match="not a table bandit file"):
        ModeTableBandit.load(tmp_path / "other.npz")
    good = dict(np.load(ModeTableBandit([patch_table(0.1)], prior_mean=340.0).save(tmp_path / "good.npz")))
    for change, problem in (({"counts": np.array([-1.0])}, "negative counts"),
                            ({"prior": np.array([340.0, np.nan, 240.0])}, "non-finite"),
                            ({"sums": np.zeros(2)}, "inconsistent arrays"),
                            ({"tables": np.full((1, 4, 3), 99.0)}, "outside the safe ranges"),
                            ({"version": np.array(7)}, "format 7")):
        np.savez(tmp_path / "changed.npz", **{**good, **change})
        with pytest.raises(QFileError, match=problem):
            ModeTableBandit.load(tmp_path / "changed.npz")
