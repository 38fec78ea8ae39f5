"""Retuning over episodes: the GP posterior, ageing observations, a retuner that follows a robot that changes."""

import numpy as np
import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.learning.fqi import unit_gains
from hopper_core.learning.retune import RETUNE_GRID, EpisodeRetuner, RetuneConfig, gp_posterior, pooled
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import Scenario


def test_the_posterior_interpolates_the_data_and_is_unsure_far_from_them():
    x = np.array([[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]])
    y = np.array([1.0, -1.0])
    query = np.array([[0.2, 0.2, 0.2], [0.8, 0.8, 0.8], [0.5, 0.5, 0.5], [0.0, 1.0, 0.0]])
    mean, sd = gp_posterior(x, y, np.full(2, 1e-6), query, length_scale=0.3, amplitude=2.0)
    np.testing.assert_allclose(mean[:2], y, atol=1e-4)
    assert sd[0] < 0.01 and sd[1] < 0.01
    assert abs(mean[2]) < 0.1  # halfway: the two pull alike
    assert 1.9 < sd[3] <= 2.0  # far from both: the prior's sd


def test_a_length_scale_per_gain_makes_the_model_smooth_along_one_gain_and_not_another():
    x = np.array([[0.2, 0.2, 0.2]])
    along_k, along_kd = np.array([[0.5, 0.2, 0.2]]), np.array([[0.2, 0.2, 0.5]])
    one = gp_posterior(x, np.array([1.0]), np.full(1, 1e-6), np.vstack([along_k, along_kd]), 0.3, 1.0)
    same = gp_posterior(x, np.array([1.0]), np.full(1, 1e-6), np.vstack([along_k, along_kd]), (0.3, 0.3, 0.3), 1.0)
    np.testing.assert_allclose(same, one, atol=1e-12)  # three equal scales are the one
    mean, _ = gp_posterior(x, np.array([1.0]), np.full(1, 1e-6), np.vstack([along_k, along_kd]), (3.0, 0.3, 0.05),
                           1.0)
    assert mean[0] > 0.95 and mean[1] < 0.01  # what is seen at one k_foot holds at another; not so for kd_att
    assert RetuneConfig(length_scale=[3.0, 0.3, 0.3]).length_scale == (3.0, 0.3, 0.3)  # as a saved config reads
    with pytest.raises(ValueError, match="one per gain"):
        RetuneConfig(length_scale=(0.3, 0.3))
    with pytest.raises(ValueError, match="length_scale must be > 0"):
        RetuneConfig(length_scale=(0.3, 0.0, 0.3))


def test_pooling_observations_of_the_same_candidate_leaves_the_posterior_as_it_was():
    rng = np.random.default_rng(3)
    x = rng.uniform(size=(4, 3))
    index = rng.integers(0, 4, 40)  # 40 observations of 4 candidates, some from a prior sweep
    from_prior = rng.uniform(size=40) < 0.5
    y, noise_var = rng.normal(size=40), rng.uniform(0.5, 3.0, 40)
    settings = dict(length_scale=0.3, amplitude=1.0, level_sd=0.5, prior_offset_sd=0.7)
    whole = gp_posterior(x[index], y, noise_var, x, **settings, from_prior=from_prior.astype(float))
    group, mean, var, prior = pooled(index, from_prior, y, noise_var)
    assert len(group) == len({(i, f) for i, f in zip(index, from_prior, strict=True)})  # one per candidate and source
    np.testing.assert_allclose(gp_posterior(x[group], mean, var, x, **settings, from_prior=prior.astype(float)),
                               whole, rtol=0, atol=1e-9)


def landscape(gains: Gains, worn: bool) -> float:
    """A made-up robot: before the wear kp_att 30 is best; after it, kp_att 10 (as a weak hip needs), and the old
    best loses 160 (a weak hip falls with a stiff attitude servo)."""
    best, curvature = (10.0, 0.4) if worn else (30.0, 0.15)
    return 450.0 - curvature * (gains.kp_att - best) ** 2 - 200.0 * (gains.k_foot - 0.08) ** 2


def play(retuner: EpisodeRetuner, episodes: int, worn_from: int, seed: int = 0) -> list[Gains]:
    rng = np.random.default_rng(seed)
    played = []
    for episode in range(episodes):
        gains = retuner.gains
        played.append(gains)
        retuner.observe(gains, landscape(gains, episode >= worn_from) + rng.normal(0.0, 30.0))
    return played


def healthy_prior() -> list[tuple[Gains, float]]:
    return [(g, landscape(g, worn=False)) for g in RETUNE_GRID for _ in range(2)]


def test_before_the_wear_it_plays_the_best_of_its_prior_and_after_it_finds_the_new_best():
    retuner = EpisodeRetuner(healthy_prior())
    played = play(retuner, 150, worn_from=50)
    before = [g.kp_att for g in played[:50]]
    after = [g.kp_att for g in played[-25:]]
    assert np.mean(np.array(before) == 30.0) >= 0.8  # little exploration while nothing changes
    assert np.mean([abs(k - 10.0) <= 5.0 for k in after]) >= 0.8  # the retune: a softer attitude servo
    loss_before = np.mean([450.0 - landscape(g, False) for g in played[:50]])
    assert loss_before < 0.02 * 450.0


def test_a_learned_offset_of_the_prior_finds_the_retune_through_the_worn_prior_at_a_flag_and_needs_that_flag():
    """make adapt's setting (prior_offset_sd 0.6): at a flagged change the worn robot's sweep leads it to the
    retune; with no flag, a drop of the gains in use passes for the prior's level being off (why the default is 0)."""
    config, worn = RetuneConfig(prior_offset_sd=0.6), [(g, landscape(g, worn=True)) for g in RETUNE_GRID]
    flagged, unflagged = (EpisodeRetuner(healthy_prior(), config, worn_prior=worn) for _ in range(2))
    for retuner in (flagged, unflagged):
        assert {g.kp_att for g in play(retuner, 50, worn_from=50)} == {30.0}  # the prior's best before the wear
    flagged.changed_at(50)
    after = [g.kp_att for g in play(flagged, 100, worn_from=0, seed=1)[-25:]]
    assert np.mean([abs(k - 10.0) <= 5.0 for k in after]) >= 0.8
    stuck = [g.kp_att for g in play(unflagged, 100, worn_from=0, seed=1)[-25:]]
    assert np.mean(np.array(stuck) == 30.0) >= 0.8


def test_an_old_observation_counts_less_than_a_new_one():
    retuner = EpisodeRetuner([(HAND_TUNED, 300.0)], RetuneConfig(memory=10.0), candidates=RETUNE_GRID[:3])
    for _ in range(40):  # time passes on other gains
        retuner.observe(RETUNE_GRID[0], 450.0)
    retuner.observe(HAND_TUNED, 500.0)
    mean, _ = retuner.posterior()
    assert mean[retuner.candidates.index(HAND_TUNED)] > 400.0  # the new 500 outweighs the old 300
    stubborn = EpisodeRetuner([(HAND_TUNED, 300.0)], RetuneConfig(memory=1e9), candidates=RETUNE_GRID[:3])
    for _ in range(40):
        stubborn.observe(RETUNE_GRID[0], 450.0)
    stubborn.observe(HAND_TUNED, 500.0)
    assert stubborn.posterior()[0][stubborn.candidates.index(HAND_TUNED)] < 420.0  # without ageing: half way


def test_as_a_policy_it_keeps_one_vector_for_an_episode_and_learns_its_return():
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)], candidates=RETUNE_GRID[:4])
    scenario = Scenario("short", seed=2, duration_s=1.5, tilt_sd_deg=3.0)
    results = []
    for i in range(3):
        ic, config = scenario.episode("train", i)
        results.append(run_episode(ic, retuner, config, record=False, episode=i))
        assert len({b.gains for b in results[-1].bounds}) == 1
    retuner.finish_episode()
    learned = [r for _, r, t in retuner.observed if t >= 0]
    np.testing.assert_allclose(learned, [r.total_reward for r in results], atol=1e-9)
    assert retuner.episodes == 3


def test_bound_messages_feed_the_episode_return_and_its_end_learns_it():
    """What the node passes on from /hopper/bound: a decision at bound 0 closes nothing (its reward field is 0 by
    the message's layout and must not count), each later message closes a bound, the done message ends it."""
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)], candidates=RETUNE_GRID[:4])
    played = retuner.gains
    retuner.begin_episode(0)
    assert not retuner.take_bound(0, 99.0, done=False)  # bound 0's decision: nothing closed, nothing counted
    assert not retuner.take_bound(1, 50.0, done=False)
    assert not retuner.take_bound(2, 51.5, done=False)
    assert retuner.episodes == 0  # nothing learned mid-episode
    assert retuner.take_bound(3, 20.0, done=True)  # the end: learned now, not at the next episode's start
    assert retuner.episodes == 1 and retuner.observed[-1][:2] == (retuner._index[played], 121.5)
    retuner.begin_episode(1)  # the next episode's start does not learn the same episode twice
    assert retuner.episodes == 1


def test_bad_input_is_refused_by_name():
    with pytest.raises(ValueError, match="prior"):
        EpisodeRetuner([])
    with pytest.raises(ValueError, match="memory"):
        RetuneConfig(memory=0.0)
    with pytest.raises(ValueError, match="beta"):
        RetuneConfig(beta=-1.0)
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)])
    with pytest.raises(ValueError, match="finite"):
        retuner.observe(HAND_TUNED, float("nan"))
    assert retuner.episodes == 0 and np.all(np.isfinite(retuner.posterior()[0]))


def test_the_candidates_cover_the_hopping_region_in_unit_gains():
    unit = unit_gains(np.array([g.as_array() for g in RETUNE_GRID]))
    assert len(RETUNE_GRID) == 60 and np.all((unit >= 0) & (unit <= 1))


def test_a_checkpoint_resumes_the_same_retuner_and_a_bad_file_is_refused(tmp_path):
    from hopper_core.learning.qfunction import QFileError

    retuner = EpisodeRetuner(healthy_prior())
    play(retuner, 30, worn_from=10)
    path = retuner.save(tmp_path / "retuner.npz")
    again = EpisodeRetuner.load(path)
    assert again.episodes == retuner.episodes and again.gains == retuner.gains
    np.testing.assert_allclose(again.posterior()[0], retuner.posterior()[0], rtol=0, atol=1e-9)
    assert play(again, 10, worn_from=0, seed=3) == play(retuner, 10, worn_from=0, seed=3)
    data = dict(np.load(path))
    np.savez(tmp_path / "bad.npz", **dict(data, returns=data["returns"][:-1]))
    with pytest.raises(QFileError, match="inconsistent"):
        EpisodeRetuner.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "nan.npz", **dict(data, returns=data["returns"] * np.nan))
    with pytest.raises(QFileError, match="non-finite"):
        EpisodeRetuner.load(tmp_path / "nan.npz")
    with pytest.raises(QFileError, match="no such retuner"):
        EpisodeRetuner.load(tmp_path / "missing.npz")


def test_a_learned_level_moves_every_candidate_with_the_data():
    x = np.array([[0.5, 0.5, 0.5]] * 3)
    y = np.full(3, 3.0)  # far above the prior mean of 0
    far = np.array([[0.0, 0.0, 0.0]])
    without, _ = gp_posterior(x, y, np.full(3, 0.1), far, 0.1, 1.0)
    with_level, _ = gp_posterior(x, y, np.full(3, 0.1), far, 0.1, 1.0, level_sd=5.0)
    assert abs(without[0]) < 0.1 and with_level[0] > 2.5  # a far candidate: the prior's 0, or the data's level
    prior = np.array([1.0, 1.0, 0.0])  # two of the three from a prior sweep, whose level is not trusted
    trusted, _ = gp_posterior(x, np.array([0.0, 0.0, 3.0]), np.full(3, 0.1), x[:1], 0.1, 1.0)
    offset, _ = gp_posterior(x, np.array([0.0, 0.0, 3.0]), np.full(3, 0.1), x[:1], 0.1, 1.0, prior_offset_sd=5.0,
                             from_prior=prior)
    assert trusted[0] < 1.5 < 2.5 < offset[0]  # with an offset the one robot episode sets the value


def worn_prior() -> list[tuple[Gains, float]]:
    """A sweep of a worn robot in simulation, as made up: it knows that a weak robot wants a softer attitude
    servo, but not this robot's level (it earns 30 more than the robot will)."""
    return [(g, landscape(g, worn=True) + 30.0) for g in RETUNE_GRID for _ in range(3)]


def test_a_flagged_change_observes_the_worn_prior_and_the_next_choice_follows_it(tmp_path):
    plain, primed = EpisodeRetuner(healthy_prior()), EpisodeRetuner(healthy_prior(), worn_prior=worn_prior())
    assert plain.candidates == primed.candidates  # the worn prior adds no candidate of its own here
    play(plain, 10, worn_from=10)
    play(primed, 10, worn_from=10)
    assert plain.gains == primed.gains and plain.gains.kp_att == 30.0  # before a change the worn prior is unseen
    for retuner in (plain, primed):
        retuner.changed_at(10)
    assert primed.gains.kp_att == 10.0  # at once the worn robot's best, without an episode of it
    assert plain.gains.kp_att != 10.0
    assert len(primed.observed) == len(plain.observed) + len(worn_prior())
    primed_after = play(primed, 30, worn_from=0, seed=1)
    plain_after = play(plain, 30, worn_from=0, seed=1)
    regret = [sum(landscape(Gains(0.08, 10.0, 0.1), True) - landscape(g, True) for g in run)
              for run in (primed_after, plain_after)]
    assert regret[0] < 0.5 * regret[1]  # the worn prior saves most of the search
    again = EpisodeRetuner.load(primed.save(tmp_path / "primed.npz"))
    assert again.worn_prior == primed.worn_prior and again.gains == primed.gains
    again.changed_at(40)  # a checkpoint keeps the worn prior for the next change
    assert len(again.observed) == len(primed.observed) + len(worn_prior())
    assert primed.played[-30:] == [primed._index[g] for g in primed_after] and len(primed.played) == 40  # not
    # the worn prior's observations


def test_a_checkpoint_of_the_format_before_worn_priors_still_resumes(tmp_path):
    retuner = EpisodeRetuner(healthy_prior())
    play(retuner, 5, worn_from=10)
    data = dict(np.load(retuner.save(tmp_path / "v4.npz")))
    old = {k: v for k, v in data.items() if not k.startswith("worn_") and k != "baseline"} | {"version": np.array(2)}
    np.savez(tmp_path / "v2.npz", **old)
    again = EpisodeRetuner.load(tmp_path / "v2.npz")
    assert again.worn_prior == [] and again.gains == retuner.gains and again.episodes == 5
    from hopper_core.learning.qfunction import QFileError

    np.savez(tmp_path / "v1.npz", **(old | {"version": np.array(1)}))
    with pytest.raises(QFileError, match="retuner format 1, this code reads 2 to 4"):
        EpisodeRetuner.load(tmp_path / "v1.npz")
    v3 = {k: v for k, v in data.items() if k != "baseline"} | {"version": np.array(3)}
    np.savez(tmp_path / "v3.npz", **v3)  # before start baselines: none
    again = EpisodeRetuner.load(tmp_path / "v3.npz")
    assert again.baseline is None and again.gains == retuner.gains
