"""Online SARSA / Q-learning: hand-computed updates on a two-kernel Q, episode ends, exploration, checkpoints,
and a short run through real episodes."""

import math
import os

import numpy as np
import pytest

from hopper_core.learning.online import (
    LearnerConfig,
    LearnerDivergedError,
    OnlineLearner,
    Transition,
    argmax_random_ties,
    capped_alpha,
    epsilon_at,
    epsilon_greedy,
    learning_paths_problem,
    td_target,
    td_update,
)
from hopper_core.learning.qfunction import QFileError, RBFQFunction
from hopper_core.robot.initial_conditions import training_set
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode

E = math.exp(-0.5)
S0 = np.zeros(6)
S1 = np.array([1.0, 0, 0, 0, 0, 0])
C0, C1 = np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


def tiny_q() -> RBFQFunction:
    """Two unnormalised kernels (sigma^2 = 1) on raw units: mu_0 = 0, mu_1 = (0,...,0, kp_att = 1, 0).

    k(s0, c0) = [1, E], k(s0, c1) = [E, 1] with E = exp(-1/2); s1 is 1 away from both centres in the state
    part, which multiplies every kernel by E. With Q_i = [2, 4]: Q(s0, c0) = 2 + 4E, Q(s0, c1) = 2E + 4.
    """
    centres = np.zeros((2, 9))
    centres[1, 7] = 1.0
    return RBFQFunction(np.zeros(9), np.ones(9), centres, np.array([2.0, 4.0]), np.vstack([C0, C1]), sigma2=1.0,
                        kernel_norm="none")


def config(**kw) -> LearnerConfig:
    base = {"alpha": 0.5, "gamma": 0.9, "epsilon": 0.0, "epsilon_min": 0.0, "n_kernels": 2, "warmup_bounds": 2}
    return LearnerConfig(**{**base, **kw})


def test_td_targets_by_hand():
    q = tiny_q()
    t = Transition(S0, C1, 10.0, 50, S1, C0, terminal=False)
    q_s1 = {"c0": E * (2 + 4 * E), "c1": E * (2 * E + 4)}
    assert td_target(q, t, "sarsa") == pytest.approx(10 + 0.9 * q_s1["c0"])  # the action taken next
    assert td_target(q, t, "q_learning") == pytest.approx(10 + 0.9 * max(q_s1.values()))
    assert td_target(q, t, "sarsa", per_step_discount=True) == pytest.approx(10 + 0.9**50 * q_s1["c0"])
    fell = Transition(S0, C1, 10.0, 50, S1, C0, terminal=True)
    assert td_target(q, fell, "sarsa") == td_target(q, fell, "q_learning") == 10.0
    with pytest.raises(ValueError, match="algorithm"):
        td_target(q, t, "td_lambda")


def test_td_update_by_hand_both_rules():
    t = Transition(S0, C1, 10.0, 50, S1, C0, terminal=False)
    target = 10 + 0.9 * E * (2 + 4 * E)
    q = tiny_q()
    error, capped = td_update(q, t, alpha=0.5, rule="kernel_weighted", algorithm="sarsa")
    assert error == pytest.approx(target - (2 * E + 4)) and not capped
    assert q.weights == pytest.approx([2 + 0.5 * E * (target - 2), 4 + 0.5 * 1 * (target - 4)])
    q = tiny_q()
    td_update(q, t, alpha=0.1, rule="semi_gradient", algorithm="sarsa")
    delta = target - (2 * E + 4)
    assert q.weights == pytest.approx([2 + 0.1 * E * delta, 4 + 0.1 * delta])


def test_step_cap_keeps_every_step_at_most_one():
    k = np.array([0.25, 0.5])
    assert capped_alpha(1.0, k) == 1.0  # 1 * 0.5 <= 1
    assert capped_alpha(10.0, k) == pytest.approx(2.0)  # 1 / max k
    assert capped_alpha(10.0, k, "semi_gradient") == pytest.approx(1 / 0.3125)  # 1 / |k|^2
    assert capped_alpha(10.0, k, step_cap=0.0) == 10.0  # no cap
    q = tiny_q()
    _, capped = td_update(q, Transition(S0, C1, 10.0, 50, S1, C0, True), alpha=3.0)
    assert capped and q.weights[1] == pytest.approx(10.0)  # k = 1 there: moved exactly onto the target


def test_learner_sarsa_step_by_hand():
    learner = OnlineLearner(config(algorithm="sarsa"), tiny_q())
    learner.begin_episode(0)
    assert learner.decide(S0).kp_att == 1.0  # greedy: Q(s0, c1) = 2E + 4 > 2 + 4E
    learner.observe_bound(10.0, 50)
    assert np.array_equal(learner.q.weights, [2.0, 4.0])  # nothing to bootstrap yet
    assert learner.decide(S1).kp_att == 1.0  # a' = c1, chosen before the update
    target = 10 + 0.9 * E * (2 * E + 4)
    assert learner.q.weights == pytest.approx([2 + 0.5 * E * (target - 2), 4 + 0.5 * (target - 4)])
    assert learner.total_updates == 1 and learner.decisions == 2


@pytest.mark.parametrize(("algorithm", "next_kp_att"), [("sarsa", 1.0), ("q_learning", 0.0)])
def test_sarsa_chooses_before_the_update_q_learning_after(algorithm, next_kp_att):
    # a reward of -100 after c1 in s0 makes c0 the greedy action in s0 once Q has been updated
    learner = OnlineLearner(config(algorithm=algorithm), tiny_q())
    learner.begin_episode(0)
    learner.decide(S0)
    learner.observe_bound(-100.0, 50)
    assert learner.decide(S0).kp_att == next_kp_att
    target = -100 + 0.9 * (2 * E + 4)  # a' = c1 = argmax before the update: the same target for both
    assert learner.q.weights == pytest.approx([2 + 0.5 * E * (target - 2), 4 + 0.5 * (target - 4)])


def test_a_fall_is_terminal_and_ends_the_episode():
    learner = OnlineLearner(config(), tiny_q())
    learner.begin_episode(0)
    learner.decide(S0)
    learner.observe_bound(7.0, 20, fallen=True, complete=False)
    assert learner.q.weights == pytest.approx([2 + 0.5 * E * (7 - 2), 4 + 0.5 * (7 - 4)])  # target = r
    (stats,) = learner.history
    assert stats.fallen and stats.updates == 1 and stats.total_reward == 7.0 and stats.bounds == 1
    assert stats.mean_abs_td_error == pytest.approx(abs(7 - (2 * E + 4)))


def test_a_bound_cut_off_by_the_episode_end_is_not_learned_from():
    learner = OnlineLearner(config(), tiny_q())
    learner.begin_episode(0)
    learner.decide(S0)
    learner.observe_bound(30.0, 20, fallen=False, complete=False)  # the 5 s limit, mid-bound
    learner.begin_episode(1)
    learner.decide(S1)  # a new episode: nothing pending to complete
    assert np.array_equal(learner.q.weights, [2.0, 4.0]) and learner.total_updates == 0
    stats = learner.history[0]
    assert not stats.fallen and stats.updates == 0 and math.isnan(stats.mean_abs_td_error)


def test_gains_really_in_force_replace_the_chosen_ones():
    learner = OnlineLearner(config(), tiny_q())
    learner.begin_episode(0)
    learner.decide(S0)  # chose c1, but (say) a timeout kept c0 in force
    learner.observe_bound(7.0, 20, gains=C0, fallen=True, complete=False)
    assert learner.q.weights == pytest.approx([2 + 0.5 * 1 * (7 - 2), 4 + 0.5 * E * (7 - 4)])  # k(s0, c0)


def test_epsilon_decays_per_episode_to_its_floor():
    assert epsilon_at(0, 0.2, 0.5, 0.03) == 0.2
    assert epsilon_at(2, 0.2, 0.5, 0.03) == pytest.approx(0.05)
    assert epsilon_at(3, 0.2, 0.5, 0.03) == 0.03
    learner = OnlineLearner(config(epsilon=0.2, epsilon_decay=0.5, epsilon_min=0.03), tiny_q())
    seen = []
    for episode in range(4):
        learner.begin_episode(episode)
        seen.append(learner.epsilon)
        learner.decide(S0)
        learner.observe_bound(1.0, 10, complete=False)
    assert seen == pytest.approx([0.2, 0.1, 0.05, 0.03])
    assert [s.epsilon for s in learner.history] == pytest.approx(seen)  # the rate in force in each episode


def test_epsilon_greedy_explores_uniformly_and_breaks_ties_at_random():
    rng = np.random.default_rng(0)
    values = np.array([0.0, 5.0, 1.0, 2.0])
    picks = np.bincount([epsilon_greedy(values, 1.0, rng) for _ in range(4000)], minlength=4)
    assert np.all(np.abs(picks - 1000) < 150)
    assert {epsilon_greedy(values, 0.0, rng) for _ in range(50)} == {1}
    assert {argmax_random_ties(np.zeros(3), rng) for _ in range(100)} == {0, 1, 2}


def scripted_run(learner: OnlineLearner, episodes: int = 6, seed: int = 5) -> list[tuple[float, ...]]:
    """Fake episodes (random states, a reward that prefers low kp_att), as run_episode would call the hooks."""
    env = np.random.default_rng(seed)
    chosen = []
    for episode in range(episodes):
        learner.begin_episode(episode)
        for bound in range(5):
            gains = learner.choose(env.normal(size=6), bound)
            chosen.append(tuple(gains.as_array()))
            last = bound == 4
            learner.observe_bound(50.0 - 0.5 * gains.kp_att + env.normal(), 50, fallen=last and episode % 2 == 0,
                                  complete=not last)
    return chosen


def test_same_seed_same_run_other_seed_other_run():
    cfg = LearnerConfig(n_kernels=5, warmup_bounds=8, seed=3)
    a, b = OnlineLearner(cfg), OnlineLearner(cfg)
    run_a, run_b = scripted_run(a), scripted_run(b)
    assert not a.warming_up and a.total_updates > 8
    assert run_a == run_b and np.array_equal(a.q.weights, b.q.weights)
    other = OnlineLearner(LearnerConfig(n_kernels=5, warmup_bounds=8, seed=4))
    assert scripted_run(other) != run_a


def test_checkpoint_round_trip_continues_the_same_learner(tmp_path):
    cfg = LearnerConfig(n_kernels=5, warmup_bounds=8, seed=3, alpha=2.0, algorithm="q_learning")
    learner = OnlineLearner(cfg)
    assert learner.save_checkpoint(tmp_path / "early.npz") is None  # warming up: nothing to save yet
    scripted_run(learner)
    path = learner.save_checkpoint(tmp_path / "ck.npz")
    resumed = OnlineLearner.resume(path)
    assert resumed.config == cfg
    assert np.array_equal(resumed.q.weights, learner.q.weights)
    assert np.array_equal(resumed.q.candidates, learner.q.candidates)
    for name in ("episodes_seen", "learning_episodes", "decisions", "total_updates", "capped_updates"):
        assert getattr(resumed, name) == getattr(learner, name), name
    assert resumed.epsilon == learner.epsilon
    # the generator's state came along: both take the same next steps
    assert scripted_run(resumed, 3, seed=9) == scripted_run(learner, 3, seed=9)
    assert np.array_equal(resumed.q.weights, learner.q.weights)
    # a config given to resume wins over the saved one; the counters still come from the file
    tuned = OnlineLearner.resume(path, LearnerConfig(n_kernels=5, warmup_bounds=8, alpha=0.1))
    assert tuned.config.alpha == 0.1 and tuned.total_updates == int(float(tuned.q.settings["online_total_updates"]))
    # where a resumed run's training starts continue
    assert OnlineLearner.episodes_in(path) == learner.episodes_seen - 3 > 0
    assert OnlineLearner.episodes_in(tmp_path / "missing.npz") is None
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert OnlineLearner.episodes_in(tmp_path / "junk.npz") is None
    assert OnlineLearner.episodes_in(tiny_q().save(tmp_path / "batch.npz")) is None  # a Q-function, no learner


def test_a_corrupt_checkpoint_is_refused_with_a_clear_error(tmp_path):
    bad = tmp_path / "ck.npz"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(QFileError, match=r"ck\.npz: not a readable"):
        OnlineLearner.resume(bad)


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="algorithm"):
        LearnerConfig(algorithm="td")
    with pytest.raises(ValueError, match="warmup_bounds"):
        LearnerConfig(n_kernels=200, warmup_bounds=100)
    with pytest.raises(ValueError, match="gamma"):
        LearnerConfig(gamma=1.5)
    cfg = LearnerConfig(per_step_discount=True, warmup_scale=(0.1, 2.0, 0.3), rule="semi_gradient")
    assert LearnerConfig.from_settings({k: str(v) for k, v in cfg.to_settings().items()}) == cfg


def test_a_short_run_through_real_episodes_learns_without_nan():
    learner = OnlineLearner(LearnerConfig(n_kernels=20, warmup_bounds=40, seed=1))
    results = []
    with HopperSim() as sim:
        for episode, ic in enumerate(training_set(8)):
            results.append(run_episode(ic, learner, EpisodeConfig(), sim=sim, episode=episode))
    assert len(learner.history) == 8
    fitted_before = False
    for stats, result in zip(learner.history, results, strict=True):  # the learner saw what the episode earned
        assert stats.total_reward == pytest.approx(result.total_reward, abs=1e-9)
        assert stats.fallen == result.fallen and stats.bounds == len(result.bounds)
        # learned from: every bound closed at a liftoff, and a fall; not the last one, cut off by the episode's end
        learnable = sum(b.complete for b in result.bounds) + int(result.fallen)
        if fitted_before:
            assert stats.updates == learnable
        else:  # warming up (nothing learned online), or the episode in which the warm-up ended (some bounds)
            assert stats.updates == 0 if stats.warming_up else stats.updates < learnable
        fitted_before = not stats.warming_up
    assert fitted_before
    assert not learner.warming_up and learner.q.n_kernels == 20
    assert learner.total_updates > 40 and math.isfinite(learner.replay_mean_abs_td_error)
    learned = [s for s in learner.history if not s.warming_up]
    assert learned and all(math.isfinite(s.mean_abs_td_error) for s in learned if s.updates)
    assert np.all(np.isfinite(learner.q.weights)) and np.any(learner.q.weights != 0)
    assert [s.episode for s in learner.history] == list(range(8))


def test_learning_paths_are_checked_before_anything_is_learned(tmp_path):
    q_file = tmp_path / "batch_q.npz"
    q_file.write_bytes(b"x")
    (tmp_path / "a_dir.npz").mkdir()
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        cases = {
            ("", ""): None,
            (str(tmp_path / "new" / "deeper" / "q.npz"), str(q_file)): None,  # parents are made when saving
            ("", str(tmp_path / "missing.npz")): "is not an existing file",
            ("", str(tmp_path)): "is not an existing file",
            (str(tmp_path / "q.pkl"), ""): "must end in .npz",
            (str(tmp_path / "a_dir.npz"), ""): "is not a regular file",
            (str(q_file), str(q_file)): "are the same file",
            (str(q_file / "q.npz"), ""): "cannot write in",  # a file where a directory should be (even as root)
        }
        if os.geteuid() != 0:  # root may write anywhere
            cases[(str(locked / "q.npz"), "")] = "cannot write in"
        for (checkpoint, initial), problem in cases.items():
            found = learning_paths_problem(checkpoint, initial)
            assert (found is None) if problem is None else (found is not None and problem in found), (
                checkpoint, initial, found)
    finally:
        locked.chmod(0o700)


# --- failing safe: a divergence changes nothing, and nothing non-finite reaches a file ---
def huge_q() -> RBFQFunction:
    """tiny_q with Q_i near the largest float: one more overshooting step overflows."""
    q = tiny_q()
    q.weights = np.array([1e307, -1e307])
    return q


def test_an_update_that_would_diverge_raises_and_leaves_the_weights_untouched():
    q = huge_q()
    before = q.weights.copy()
    t = Transition(S0, C1, 10.0, 50, S1, C0, terminal=False)
    with pytest.raises(LearnerDivergedError, match=r"diverged.*lower alpha"):
        td_update(q, t, alpha=1000.0, rule="semi_gradient", step_cap=0.0)
    assert np.array_equal(q.weights, before)
    # the same update with the step cap on is an averager: it stays finite and is applied
    td_update(q, t, alpha=1000.0, rule="semi_gradient", step_cap=1.0)
    assert np.all(np.isfinite(q.weights)) and not np.array_equal(q.weights, before)


def test_a_diverging_learner_keeps_its_q_and_counters_and_its_checkpoint_still_saves(tmp_path):
    learner = OnlineLearner(config(alpha=1000.0, rule="semi_gradient", step_cap=0.0), huge_q())
    learner.begin_episode(0)
    learner.decide(S0, 0)
    learner.observe_bound(50.0, 50, C1)
    weights, updates = learner.q.weights.copy(), learner.total_updates
    with pytest.raises(LearnerDivergedError):
        learner.decide(S1, 1)
    assert np.array_equal(learner.q.weights, weights) and learner.total_updates == updates
    assert RBFQFunction.load(learner.save_checkpoint(tmp_path / "q.npz")).weights.tolist() == weights.tolist()


@pytest.mark.parametrize("field", ["weights", "centres", "mean", "scale", "candidates"])
def test_save_refuses_non_finite_values_and_keeps_the_good_file(tmp_path, field):
    path = tiny_q().save(tmp_path / "q.npz")
    good = path.read_bytes()
    bad = tiny_q()
    getattr(bad, field).flat[0] = math.nan if field != "scale" else math.inf
    with pytest.raises(QFileError, match=rf"refusing to save.*non-finite {field}"):
        bad.save(path)
    assert path.read_bytes() == good and sorted(p.name for p in tmp_path.iterdir()) == ["q.npz"]
