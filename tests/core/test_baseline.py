"""The start baseline: what the release state says of an episode's return, taken out of what the retuner learns."""

import json

import numpy as np
import pytest

from hopper_core.control.gains import HAND_TUNED
from hopper_core.learning.baseline import StartBaseline, release_features
from hopper_core.learning.qfunction import QFileError
from hopper_core.learning.retune import RETUNE_GRID, EpisodeRetuner, sweep_observations
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import Scenario


def made_up_starts(n: int, seed: int = 0) -> np.ndarray:
    """(vx, vy, pitch, roll) as the training starts draw them: speeds sd 0.5 m/s, angles sd 18 deg."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.normal(0, 0.5, (n, 2)), rng.normal(0, 0.31, (n, 2))])


def start_effect(states: np.ndarray) -> np.ndarray:
    """A made-up robot whose return falls with the tilt and the speed at the release, as the hopper's does."""
    tilt, speed = np.hypot(states[:, 2], states[:, 3]), np.hypot(states[:, 0], states[:, 1])
    return 480.0 - 900.0 * tilt**2 - 60.0 * speed


def test_a_fitted_baseline_takes_most_of_the_start_s_share_out_and_leaves_the_gains_differences():
    rng = np.random.default_rng(1)
    states = made_up_starts(1200)
    returns = start_effect(states) + rng.normal(0, 20, 1200)
    baseline = StartBaseline.fit(states, returns)
    assert baseline.intercept == pytest.approx(returns.mean())
    fresh = made_up_starts(400, seed=2)
    raw = start_effect(fresh) + rng.normal(0, 20, 400)
    adjusted = np.array([baseline.adjust(r, s) for r, s in zip(raw, fresh, strict=True)])
    assert adjusted.var() < 0.2 * raw.var()  # the start's share gone, most of it
    assert abs(adjusted.mean() - baseline.intercept) < 5  # about the mean return of the starts it was fitted on
    better = raw + 25.0  # other gains on the same starts, 25 better
    shifted = np.array([baseline.adjust(r, s) for r, s in zip(better, fresh, strict=True)])
    np.testing.assert_allclose(shifted - adjusted, 25.0, atol=1e-9)  # the difference is untouched


def test_a_baseline_file_round_trips_and_a_bad_one_is_refused_by_name(tmp_path):
    states = made_up_starts(50)
    baseline = StartBaseline.fit(states, start_effect(states))
    again = StartBaseline.load(baseline.save(tmp_path / "baseline.json"))
    np.testing.assert_allclose(again.predict(states), baseline.predict(states), rtol=0, atol=1e-9)
    (tmp_path / "short.json").write_text(json.dumps({**baseline.as_dict(), "weights": [1.0, 2.0]}))
    with pytest.raises(QFileError, match=r"short.json: not a start baseline.*12 features"):
        StartBaseline.load(tmp_path / "short.json")
    (tmp_path / "nan.json").write_text(json.dumps({**baseline.as_dict(), "intercept": float("nan")}))
    with pytest.raises(QFileError, match="finite"):
        StartBaseline.load(tmp_path / "nan.json")
    with pytest.raises(QFileError, match=r"missing\.json"):
        StartBaseline.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="as many finite returns as states"):
        StartBaseline.fit(states, start_effect(states)[:-1])
    assert release_features(states).shape == (50, 12)


def test_the_retuner_learns_each_episode_adjusted_for_its_release_in_process_and_from_messages(tmp_path):
    states = made_up_starts(200)
    baseline = StartBaseline.fit(states, start_effect(states))
    scenario = Scenario("short", seed=2, duration_s=1.5, tilt_sd_deg=10.0)
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)], candidates=RETUNE_GRID[:4], baseline=baseline)
    results = []
    for i in range(3):
        ic, config = scenario.episode("train", i)
        results.append(run_episode(ic, retuner, config, record=False, episode=i))
    retuner.finish_episode()
    learned = [r for _, r, t in retuner.observed if t >= 0]
    expected = [baseline.adjust(r.total_reward, r.bounds[0].state) for r in results]
    np.testing.assert_allclose(learned, expected, rtol=0, atol=1e-9)
    assert not np.allclose(learned, [r.total_reward for r in results], atol=1.0)  # it did adjust
    by_messages = EpisodeRetuner([(HAND_TUNED, 450.0)], candidates=RETUNE_GRID[:4], baseline=baseline)
    release = np.array([0.3, -0.2, 0.1, 0.05, 0.0, 0.0])
    by_messages.begin_episode(0)
    by_messages.take_bound(0, 0.0, done=False, time_ns=0, state=release)  # the release: its state
    by_messages.take_bound(1, 50.0, done=False, time_ns=400_000_000, state=release * 0)
    by_messages.take_bound(2, 60.0, done=True)
    assert by_messages.observed[-1][1] == pytest.approx(baseline.adjust(110.0, release))
    saved = EpisodeRetuner.load(by_messages.save(tmp_path / "retuner.npz"))  # the checkpoint keeps the baseline
    np.testing.assert_allclose(saved.baseline.predict(states), baseline.predict(states), rtol=0, atol=1e-9)


def test_a_prior_sweep_is_adjusted_for_its_starts_and_one_without_them_is_refused():
    states = made_up_starts(100)
    baseline = StartBaseline.fit(states, start_effect(states))
    starts = made_up_starts(2, seed=5)
    sweep = {"candidates": [g.as_dict() for g in RETUNE_GRID[:2]], "returns": [[400.0, 420.0], [410.0, 440.0]],
             "starts": starts.tolist()}
    observed = sweep_observations(sweep, baseline)
    assert [r for _, r in observed] == pytest.approx([baseline.adjust(r, s) for row in sweep["returns"]
                                                      for r, s in zip(row, starts, strict=True)])
    assert [r for _, r in sweep_observations(sweep)] == [400.0, 420.0, 410.0, 440.0]  # no baseline: as measured
    with pytest.raises(ValueError, match="needs the prior sweep's starts"):
        sweep_observations({k: v for k, v in sweep.items() if k != "starts"}, baseline)


def test_a_lost_release_learns_the_raw_return_and_an_episode_begun_by_another_policy_is_not_learned():
    states = made_up_starts(100)
    baseline = StartBaseline.fit(states, start_effect(states))
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)], candidates=RETUNE_GRID[:4], baseline=baseline)
    retuner.begin_episode(0)
    retuner.take_bound(0, 0.0, done=False, time_ns=0, state=np.array([0.5, 0.5, 0.3, 0.3, 0.0, 0.0]))
    retuner.take_bound(1, 300.0, done=True)
    retuner.begin_episode(1)  # its release message lost: the first bound seen is bound 1
    retuner.take_bound(1, 80.0, done=False)
    retuner.take_bound(2, 90.0, done=True)
    assert retuner.observed[-1][1] == 170.0  # as it is: no stale release of episode 0 applied
    assert retuner.observed[-2][1] != pytest.approx(300.0)
    retuner.begin_episode(2)
    retuner.take_bound(0, 0.0, done=False, time_ns=0, state=np.zeros(6))
    retuner.take_bound(1, 120.0, done=False)
    retuner.abandon_episode()  # the node switched away and back: another policy played part of it
    retuner.take_bound(2, 90.0, done=True)
    assert retuner.episodes == 2  # episode 2 not learned
    retuner.begin_episode(3)
    retuner.take_bound(0, 0.0, done=False, time_ns=0, state=np.zeros(6))
    retuner.take_bound(1, 40.0, done=True)
    assert retuner.episodes == 3 and retuner.observed[-1][1] == pytest.approx(baseline.adjust(40.0, np.zeros(4)))


def test_a_checkpoint_with_a_broken_baseline_is_refused_by_name(tmp_path):
    states = made_up_starts(50)
    retuner = EpisodeRetuner([(HAND_TUNED, 450.0)], baseline=StartBaseline.fit(states, start_effect(states)))
    data = dict(np.load(retuner.save(tmp_path / "good.npz")))
    broken = json.loads(str(data["baseline"])) | {"weights": [1.0]}
    np.savez(tmp_path / "bad.npz", **(data | {"baseline": np.array(json.dumps(broken))}))
    with pytest.raises(QFileError, match=r"bad\.npz: its start baseline: ValueError"):
        EpisodeRetuner.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "foreign.npz", **(data | {"baseline": np.array(json.dumps({**broken, "features": "x"}))}))
    with pytest.raises(QFileError, match="features 'x'"):
        EpisodeRetuner.load(tmp_path / "foreign.npz")
