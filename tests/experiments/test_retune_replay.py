"""tools/retune_replay.py: the retuner replayed on a landscape small enough to know its answer."""

import numpy as np
import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.learning.retune import RetuneConfig

from .tools_loader import tool

replay_tool = tool("retune_replay")

CANDIDATES = (HAND_TUNED, Gains(0.08, 15.0, 0.7), Gains(0.14, 45.0, 0.7))


def test_shares_score_the_candidates_played_on_the_starts_the_prior_did_not_see():
    healthy = np.array([[480.0] * 4, [470.0] * 4, [300.0] * 4])
    worn = np.array([[400.0, 400.0, 0.0, 0.0], [480.0, 480.0, 0.0, 0.0], [200.0] * 4])  # starts 2, 3: the prior's
    best_from_76 = [0] * 175 + [1] * 25 + [1]  # the hand-tuned gains until episode 175, then the worn best
    s = replay_tool.shares([(best_from_76, [2, 3])] * 2, healthy, worn)
    assert s["late"] == 1.0 and s["after"] == 0.25 and s["before"] == 0.0 and s["late_se"] == 0.0
    assert s["reached"] == 1.0 and s["reached_se"] == 0.0
    left = replay_tool.shares([([0] * 200 + [2], [2, 3])] * 2, healthy, worn)  # reached the worst: 200 - 400
    assert left["after"] == 0.0 and left["reached"] == -2.5


def test_a_replayed_retuner_leaves_the_hand_tuned_gains_when_the_wear_makes_them_fall():
    starts = np.arange(20)
    healthy = np.array([480.0 + 0 * starts, 470.0 + 0 * starts, 300.0 + 0 * starts])
    worn = np.array([np.where(starts % 2 == 0, 60.0, 480.0), 470.0 + 0 * starts, 200.0 + 0 * starts])
    played, prior_starts = replay_tool.replay((RetuneConfig(), CANDIDATES, healthy, worn, 0, True, None))
    assert len(played) == 201 and len(prior_starts) == replay_tool.PRIOR_STARTS  # and the one it would play next
    assert set(played[:100]) == {0}  # the best of the prior, no exploring
    assert played[-25:].count(1) >= 20  # after the wear: the candidate that does not fall
    never, _ = replay_tool.replay((RetuneConfig(), CANDIDATES, healthy, worn, 0, False, None))
    assert never[-25:].count(1) >= 20  # from returns alone too, within 100 episodes
    primed, _ = replay_tool.replay((RetuneConfig(), CANDIDATES, healthy, worn, 0, False, worn))
    assert primed == never  # a worn prior is only seen at a flag, and its draws leave the episodes alone


def test_repeated_candidates_are_refused_or_dropped_with_their_rows():
    repeated = (*CANDIDATES, HAND_TUNED)
    land = np.arange(8.0).reshape(4, 2)
    with pytest.raises(ValueError, match="distinct"):
        replay_tool.replay((RetuneConfig(), repeated, land, land, 0, True, None))
    candidates, rows = replay_tool.distinct(repeated, {"healthy": land})
    assert candidates == CANDIDATES and rows["healthy"].tolist() == land[:3].tolist()


def test_with_a_baseline_the_retuner_learns_a_landscape_less_each_start_s_predicted_share():
    from hopper_core.learning.baseline import StartBaseline
    from hopper_experiments.adapt import PROFILES

    healthy = replay_tool.release_states(12)
    for name, bias in (("default", [0.0, 3.0]), ("weak_hip", [-4.0, 0.0])):  # (pitch, roll) deg, as its IMU reads
        worn = replay_tool.release_states(12, PROFILES[name])
        np.testing.assert_allclose(worn - healthy, [[0.0, 0.0, *np.radians(bias)]] * 12, atol=1e-12)
    baseline = StartBaseline.fit(healthy, 480.0 - 900.0 * healthy[:, 2] ** 2)
    land = np.array([np.full(12, 450.0), np.full(12, 470.0)])
    assert replay_tool.adjusted(land, None, healthy) is land
    learned = replay_tool.adjusted(land, baseline, healthy)
    share = baseline.predict(healthy) - baseline.intercept
    np.testing.assert_allclose(learned, land - share, rtol=0, atol=1e-9)
    np.testing.assert_allclose(learned[1] - learned[0], 20.0)  # the candidates' difference stays
