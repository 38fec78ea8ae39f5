"""tools/retune_replay.py: the retuner replayed on a landscape small enough to know its answer."""

import importlib.util
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.learning.retune import RetuneConfig

_spec = importlib.util.spec_from_file_location(
    "retune_replay", Path(__file__).resolve().parents[2] / "tools" / "retune_replay.py")
replay_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(replay_tool)

CANDIDATES = (HAND_TUNED, Gains(0.08, 15.0, 0.7), Gains(0.14, 45.0, 0.7))


def test_shares_score_the_candidates_played_by_the_landscape_means():
    healthy = np.array([[480.0, 480.0], [470.0, 470.0], [300.0, 300.0]])
    worn = np.array([[400.0, 400.0], [480.0, 480.0], [200.0, 200.0]])
    always_best = np.array([[0] * 100 + [1] * 100] * 2)  # the hand-tuned gains before the wear, the worn best after
    s = replay_tool.shares(always_best, healthy, worn)
    assert s["late"] == s["after"] == 1.0 and s["before"] == 0.0 and s["late_se"] == 0.0
    never_moved = np.zeros((2, 200), dtype=int)
    assert replay_tool.shares(never_moved, healthy, worn)["after"] == 0.0


def test_a_replayed_retuner_leaves_the_hand_tuned_gains_when_the_wear_makes_them_fall():
    starts = np.arange(20)
    healthy = np.array([480.0 + 0 * starts, 470.0 + 0 * starts, 300.0 + 0 * starts])
    worn = np.array([np.where(starts % 2 == 0, 60.0, 480.0), 470.0 + 0 * starts, 200.0 + 0 * starts])
    played = replay_tool.replay((RetuneConfig(), CANDIDATES, healthy, worn, 0, True, None))
    assert len(played) == 200 and set(played[:100]) == {0}  # the best of the prior, no exploring
    assert played[-25:].count(1) >= 20  # after the wear: the candidate that does not fall
    flagged_never = replay_tool.replay((RetuneConfig(), CANDIDATES, healthy, worn, 0, False, None))
    assert flagged_never[-25:].count(1) >= 20  # from returns alone too, within 100 episodes
