"""The RBF Q-function: hand-computed values, both update rules, candidates, files."""

import math

import numpy as np
import pytest

from hopper_core.control.gains import GAIN_RANGES, HAND_TUNED
from hopper_core.learning.qfunction import (
    QFileError,
    RBFQFunction,
    apply_rule,
    candidate_actions,
    fit_scaler,
    kernel_features,
    kernel_weighted_update,
    q_learning_target,
    sarsa_target,
    semi_gradient_update,
    semi_mdp_discount,
    standardise,
)


def test_standardise_gives_zero_mean_unit_variance_and_survives_constant_columns():
    data = np.array([[1.0, 5.0, 2.0], [3.0, 5.0, 4.0], [5.0, 5.0, 9.0]])
    mean, scale = fit_scaler(data)
    z = standardise(data, mean, scale)
    assert z.mean(axis=0) == pytest.approx([0, 0, 0], abs=1e-12)
    assert z[:, 0].std() == pytest.approx(1.0) and z[:, 2].std() == pytest.approx(1.0)
    assert scale[1] == 1.0 and np.all(z[:, 1] == 0.0)  # constant column: no division by zero


def test_kernel_features_by_hand():
    centres = np.array([[0.0, 0.0], [3.0, 4.0]])
    k = kernel_features(np.array([[0.0, 0.0]]), centres, sigma2=25.0, kernel_norm="none")
    # |x - mu|^2 = 0 and 25: exp(0) = 1, exp(-25 / 50) = exp(-0.5)
    assert k[0] == pytest.approx([1.0, math.exp(-0.5)])
    report = kernel_features(np.array([[0.0, 0.0]]), centres, sigma2=25.0)  # the report's constant, the default
    assert report[0, 0] == pytest.approx(1.0 / math.sqrt((2 * math.pi) ** 2 * 25.0))
    partition = kernel_features(np.array([[0.0, 0.0]]), centres, sigma2=25.0, kernel_norm="partition")
    assert partition[0] == pytest.approx([1.0 / (1 + math.exp(-0.5)), math.exp(-0.5) / (1 + math.exp(-0.5))])
    with pytest.raises(ValueError, match="kernel_norm"):
        kernel_features(np.zeros((1, 2)), centres, kernel_norm="unit")


def test_kernel_features_are_vectorised_and_match_the_definition():
    rng = np.random.default_rng(0)
    x, centres = rng.normal(size=(7, 9)), rng.normal(size=(11, 9))
    direct = np.array([[math.exp(-np.sum((xi - c) ** 2) / 50.0) for c in centres] for xi in x])
    assert kernel_features(x, centres, kernel_norm="none") == pytest.approx(direct, rel=1e-10)


@pytest.mark.parametrize("kernel_norm", ["report", "none", "partition"])
def test_factorised_candidate_values_equal_the_direct_sum(kernel_norm):
    q = small_q(kernel_norm=kernel_norm)
    q.weights = np.random.default_rng(1).normal(size=q.n_kernels)
    states = np.random.default_rng(2).normal(size=(5, 6))
    fast = q.candidate_values(states)
    direct = np.array([q.features(s, q.candidates) @ q.weights for s in states])
    assert fast == pytest.approx(direct, rel=1e-9, abs=1e-15)
    assert q.values(states[0]) == pytest.approx(direct[0], rel=1e-9, abs=1e-15)
    q.candidates = q.candidates[:3]  # a new candidate array invalidates the cached gains kernels
    assert q.values(states[0]).shape == (3,)


def test_the_two_update_rules_on_a_hand_computed_case():
    weights, k = np.array([1.0, 2.0]), np.array([0.5, 0.25])
    # Q(s, a) = 0.5 * 1 + 0.25 * 2 = 1.0; target 3, alpha 0.4
    # report's rule:   Q_i + 0.4 k_i (3 - Q_i)      -> [1 + 0.2 * 2, 2 + 0.1 * 1] = [1.4, 2.1]
    assert kernel_weighted_update(weights, k, 3.0, 0.4) == pytest.approx([1.4, 2.1])
    # semi-gradient:   Q_i + 0.4 k_i (3 - Q(s, a)) -> [1 + 0.2 * 2, 2 + 0.1 * 2] = [1.4, 2.2]
    assert semi_gradient_update(weights, k, 3.0, 0.4) == pytest.approx([1.4, 2.2])
    assert apply_rule("kernel_weighted", weights, k, 3.0, 0.4) == pytest.approx([1.4, 2.1])
    with pytest.raises(ValueError, match="update rule"):
        apply_rule("magic", weights, k, 3.0, 0.4)


def test_targets_and_semi_mdp_discount():
    assert semi_mdp_discount(0.9, 50) == 0.9  # the report: one gamma per decision
    assert semi_mdp_discount(0.9, 3, per_step=True) == pytest.approx(0.729)
    assert sarsa_target(1.0, 0.9, 10.0, terminal=False) == pytest.approx(10.0)
    assert sarsa_target(1.0, 0.9, 10.0, terminal=True) == 1.0
    assert q_learning_target(1.0, 0.5, np.array([2.0, 6.0, 4.0]), terminal=False) == pytest.approx(4.0)


def test_candidates_are_centre_gains_plus_hand_tuned_within_safe_ranges():
    mean, scale = np.zeros(9), np.ones(9)
    mean[6:], scale[6:] = [0.02, 10.0, 0.1], [0.5, 2.0, 1.0]  # the centres are standardised, gains parts included
    centres = np.zeros((3, 9))
    # in gains: (0.1, 20, 0.5), (9, -5, 0.2) which is out of range, and (0.1, 20, 0.5) again
    centres[:, 6:] = [[0.16, 5.0, 0.4], [17.96, -7.5, 0.1], [0.16, 5.0, 0.4]]
    cands = candidate_actions(centres, mean, scale)
    # de-standardised, the hand-tuned gains added, clipped to the safe ranges, each once (sorted)
    expected = [HAND_TUNED.as_array(), [0.1, 20.0, 0.5], [GAIN_RANGES["k_foot"][1], GAIN_RANGES["kp_att"][0], 0.2]]
    assert cands.shape == (3, 3) and np.allclose(cands, expected, rtol=0, atol=1e-12), cands


def small_q(seed: int = 0, kernel_norm: str = "none") -> RBFQFunction:
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(60, 6))
    actions = HAND_TUNED.as_array() + rng.normal(scale=[0.02, 3.0, 0.05], size=(60, 3))
    return RBFQFunction.fit(states, actions, n_kernels=8, seed=seed, kernel_norm=kernel_norm)


def test_updates_move_q_toward_the_target_and_greedy_follows():
    q = small_q()
    state = np.zeros(6)
    best = q.candidates[3]
    k = q.features(state, best)[0]
    alpha = 0.5 / float(k @ k)  # a stable step for the semi-gradient rule: alpha |k|^2 < 2
    for _ in range(50):
        q.update(state, best, target=10.0, alpha=alpha, rule="semi_gradient")
    assert q.values(state, best[None])[0] == pytest.approx(10.0, abs=0.5)
    assert q.values(state)[q.greedy(state)] >= q.values(state, best[None])[0] - 1e-9
    with pytest.raises(ValueError, match="update rule"):
        q.update(state, best, 1.0, 0.1, rule="magic")


def test_save_and_load_round_trip(tmp_path):
    q = small_q()
    q.weights = np.arange(8, dtype=float)
    q.settings = {"gamma": 0.9, "rule": "semi_gradient"}
    path = q.save(tmp_path / "q.npz")
    back = RBFQFunction.load(path)
    for name in ("mean", "scale", "centres", "weights", "candidates"):
        assert np.array_equal(getattr(back, name), getattr(q, name)), name
    assert back.sigma2 == q.sigma2 and back.kernel_norm == "none"
    assert back.settings == {"gamma": "0.9", "rule": "semi_gradient"}
    assert not list(tmp_path.glob("*.tmp"))  # the atomic write left no temporary file


def test_bad_files_give_a_clear_error(tmp_path):
    with pytest.raises(QFileError, match="no such Q-function file"):
        RBFQFunction.load(tmp_path / "missing.npz")
    good = small_q().save(tmp_path / "q.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(QFileError, match=r"not a readable \.npz"):
        RBFQFunction.load(truncated)
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(tmp_path / "old.npz", **{**arrays, "version": np.array(99)})
    with pytest.raises(QFileError, match="format version 99"):
        RBFQFunction.load(tmp_path / "old.npz")
    np.savez(tmp_path / "norm.npz", **{**arrays, "kernel_norm": np.array("unit")})
    with pytest.raises(QFileError, match="kernel_norm must be one of"):
        RBFQFunction.load(tmp_path / "norm.npz")
    np.savez(tmp_path / "shape.npz", **{**arrays, "weights": np.zeros(5)})
    with pytest.raises(QFileError, match="mismatched dimensions"):
        RBFQFunction.load(tmp_path / "shape.npz")
    assert np.array_equal(RBFQFunction.load(good).weights, np.zeros(8))  # the good file is untouched
