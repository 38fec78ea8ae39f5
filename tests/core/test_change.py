"""Telling that the robot changed from its hop signatures, and a retuner that looks again when it has."""

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.learning.change import ChangeConfig, ChangeDetector, Hop, hop_signature
from hopper_core.learning.retune import RETUNE_GRID, EpisodeRetuner, RetuneConfig
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import Scenario

HEALTHY = np.array([0.54, 0.0, 0.0, 0.0, 0.0])  # hop period s; pitch, roll, q1, q0 rad at liftoff
SPREAD = np.array([0.015, 0.002, 0.002, 0.012, 0.009])  # per episode, as measured on the healthy robot
WORN = HEALTHY + np.array([0.05, 0.0, -0.005, 0.0, 0.04])  # the default wear's signature, as measured


def test_a_signature_is_the_mean_of_the_steady_hops_and_an_early_fall_has_none():
    hops = [Hop.of(i, 0.5 + 0.01 * i, [9.0, 9.0, 0.1 * i, 0.2, 0.3, 0.4]) for i in range(8)]
    np.testing.assert_allclose(hop_signature(hops), [0.55, 0.5, 0.2, 0.3, 0.4])  # bounds 3-7: the start skipped
    assert hop_signature(hops[:6]) is None  # three steady hops are not enough
    assert Hop.of(0, 0.5390000004, [0] * 6).duration == Hop.of(0, 0.539, [0] * 6).duration  # ns and s agree


def flags(detector: ChangeDetector, signatures: np.ndarray, first: int = 0) -> list[int]:
    return [f for e, s in enumerate(signatures, first) if (f := detector.update(e, 0, s)) is not None]


def test_steady_hopping_raises_no_alarm_and_a_shift_is_flagged_at_once_from_its_first_episode():
    rng = np.random.default_rng(3)
    steady = HEALTHY + rng.normal(size=(300, 5)) * SPREAD
    assert flags(ChangeDetector(ChangeConfig(threshold=5.0)), steady) == []
    worn = WORN + rng.normal(size=(40, 5)) * SPREAD
    detector = ChangeDetector(ChangeConfig(threshold=5.0))
    assert flags(detector, np.vstack([steady[:100], worn])) == [100]  # flagged at 102 as starting at 100
    assert len(detector.reference[0]) == 20  # the worn robot is the new normal: no second alarm


def test_episodes_without_a_signature_are_skipped_and_a_zero_threshold_never_flags():
    rng = np.random.default_rng(4)
    signatures = [*(HEALTHY + rng.normal(size=(30, 5)) * SPREAD), None, *(WORN + rng.normal(size=(5, 5)) * SPREAD)]
    assert flags(ChangeDetector(ChangeConfig(threshold=5.0)), signatures) == [31]
    assert flags(ChangeDetector(ChangeConfig(threshold=0.0)), signatures) == []
    with pytest.raises(ValueError, match="window >= 1"):
        ChangeConfig(threshold=5.0, window=0)
    with pytest.raises(ValueError, match="forget must be >= 1"):
        RetuneConfig(forget=0.5)


def test_each_gain_vector_has_its_own_reference_so_switching_gains_is_no_alarm():
    rng = np.random.default_rng(6)
    detector = ChangeDetector(ChangeConfig(threshold=5.0))
    lean = np.array([0.0, 0.01, 0.0, 0.03, 0.0])  # other gains hop otherwise on the same robot
    for e in range(40):
        assert detector.update(e, e % 2, HEALTHY + (e % 2) * lean + rng.normal(size=5) * SPREAD) is None
    assert detector.update(40, 0, WORN) is None and detector.update(41, 0, WORN) is None
    assert detector.update(42, 0, WORN) == 40  # the same gains hop differently: a change
    assert set(detector.reference) == {0}  # every other reference is stale


def landscape(gains: Gains, worn: bool) -> float:
    """Before the wear kp_att 30 is best; after it kp_att 10, and the old best loses only 60 (too little for its
    many old observations to be outweighed soon)."""
    best, curvature = (10.0, 0.4 * 60 / 160) if worn else (30.0, 0.15)
    return 450.0 - curvature * (gains.kp_att - best) ** 2 - 200.0 * (gains.k_foot - 0.08) ** 2


def play_messages(retuner: EpisodeRetuner, episode: int, worn: bool, rng: np.random.Generator) -> Gains:
    """One episode as the node sees it: decisions with their times and liftoff states, then the end."""
    gains, signature = retuner.gains, (WORN if worn else HEALTHY) + rng.normal(size=5) * SPREAD
    retuner.begin_episode(episode)
    time_ns = 0
    for bound in range(9):
        retuner.take_bound(bound, 0.0, False, time_ns, np.array([0.0, 0.0, *signature[1:]]))
        time_ns += round(signature[0] * 1e9)
    retuner.take_bound(9, landscape(gains, worn) + rng.normal(0.0, 30.0), True)
    return gains


def retune_after_wear(config: RetuneConfig, seed: int) -> list[Gains]:
    prior = [(g, landscape(g, worn=False)) for g in RETUNE_GRID for _ in range(2)]
    retuner, rng = EpisodeRetuner(prior, config), np.random.default_rng(seed)
    return [play_messages(retuner, e, e >= 50, rng) for e in range(80)]


def test_a_flagged_change_makes_the_retuner_leave_the_old_best_within_a_few_episodes():
    sensing = RetuneConfig(change_threshold=5.0, forget=10.0)
    blind = RetuneConfig(change_threshold=0.0)
    for seed in range(3):
        sensed, unsensed = retune_after_wear(sensing, seed), retune_after_wear(blind, seed)
        assert sensed[:50] == unsensed[:50]  # no alarm before the wear: the same choices
        assert sum(g.kp_att == 30.0 for g in sensed[60:]) <= 4  # left the old best
        assert sum(g.kp_att == 30.0 for g in unsensed[60:]) >= 15  # without the signature: still on it


def test_the_node_s_messages_and_the_episode_s_records_give_the_same_hops():
    scenario = Scenario("short", seed=2, duration_s=4.0, tilt_sd_deg=3.0)
    ic, config = scenario.episode("train", 0)
    in_process = EpisodeRetuner([(RETUNE_GRID[0], 450.0)], candidates=RETUNE_GRID[:2])
    in_process.begin_episode(0)
    result = run_episode(ic, in_process, config, record=False, episode=0)
    from_messages = EpisodeRetuner([(RETUNE_GRID[0], 450.0)], candidates=RETUNE_GRID[:2])
    from_messages.begin_episode(0)
    for b in result.bounds:  # what the sim node publishes at each decision: its bound, time and state
        from_messages.take_bound(b.index, 0.0, False, round(b.start_time * 1e9), b.state)
    assert len(in_process._hops) >= 4
    assert [(h.index, h.duration, h.state.tolist()) for h in in_process._hops] == \
           [(h.index, h.duration, h.state.tolist()) for h in from_messages._hops]


def test_the_detector_s_state_survives_a_checkpoint(tmp_path):
    config = RetuneConfig(change_threshold=5.0, forget=10.0)
    retuner = EpisodeRetuner([(g, landscape(g, False)) for g in RETUNE_GRID], config)
    rng = np.random.default_rng(5)
    for e in range(55):
        play_messages(retuner, e, e >= 50, rng)
    assert retuner.changes == [50]
    again = EpisodeRetuner.load(retuner.save(tmp_path / "r.npz"))
    assert again.changes == [50] and again.gains == retuner.gains
    np.testing.assert_array_equal(again.upper_bounds(), retuner.upper_bounds())
    for e in range(55, 60):
        assert play_messages(again, e, True, np.random.default_rng(e)) == \
               play_messages(retuner, e, True, np.random.default_rng(e))
