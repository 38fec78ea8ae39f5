"""The reproduction pipeline end to end on a tiny budget, its cache, and the statistics it reports."""

import csv
import json

import numpy as np
import pytest

from hopper_core.control.gains import GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.tuning import best_fixed_gains
from hopper_core.robot.initial_conditions import test_set
from hopper_core.task.evaluation import evaluate, evaluate_deterministic
from hopper_experiments.reproduce import METHODS, ReproduceConfig, run
from hopper_experiments.stats import bootstrap_ci, bootstrap_ratio_ci, paired_comparison

TINY = ReproduceConfig(seeds=(0, 1), n_episodes=16, n_test=4, n_kernels=8, exp1_passes=2, exp2_passes=2,
                       exp2_eval_every=1, fqi_iterations=5, cma_conditions_per_candidate=1)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    summary = run(TINY, root / "out", root / "cache", workers=2)
    return root, summary


def test_the_run_writes_summary_table_cases_and_figures(tiny_run):
    root, summary = tiny_run
    out = root / "out"
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == summary
    assert summary["n_seeds"] == 2 and summary["n_test_cases"] == 4 and summary["wall_s"] > 0
    per_seed = on_disk["best_fixed_gains_per_seed"]  # data, not JSON inside a string
    assert len(per_seed) == 2 and all(set(g) == {"k_foot", "kp_att", "kd_att"} for g in per_seed)
    rows = list(csv.DictReader((out / "results.csv").read_text().splitlines()))
    assert [r["method"] for r in rows] == list(METHODS)
    cases = list(csv.reader((out / "per_case.csv").read_text().splitlines()))
    assert len(cases) == 1 + 1 + 2 * (len(METHODS) - 1)  # header, hand-tuned once, every other method per seed
    per_case = {m: np.array([[float(v) for v in row[2:]] for row in cases[1:] if row[0] == m]) for m in METHODS}
    for m, row in zip(METHODS, rows, strict=True):
        # the ATR is the mean total reward over the seeds and test cases of per_case.csv, the same in every file
        assert per_case[m].shape == (1 if m == "hand_tuned" else 2, 4), m
        assert summary[f"atr_{m}"] == pytest.approx(per_case[m].mean(), abs=1e-3), m
        assert float(row["atr"]) == pytest.approx(summary[f"atr_{m}"], abs=1e-4), m
        assert summary[f"atr_{m}_ci_low"] <= summary[f"atr_{m}"] <= summary[f"atr_{m}_ci_high"], m
        # a fall rate is a count of falls over those episodes
        falls = summary[f"fall_rate_{m}"] * per_case[m].size
        assert falls == pytest.approx(round(falls), abs=1e-3) and 0 <= round(falls) <= per_case[m].size, m
    # the paired difference is the mean per-case difference of the two methods (same seed, same case)
    difference = per_case["learned_exp1"] - per_case["best_fixed"]
    assert summary["diff_learned_exp1_vs_best_fixed"] == pytest.approx(difference.mean(), abs=1e-3)
    assert summary["diff_learned_exp1_vs_best_fixed_ci_low"] <= summary["diff_learned_exp1_vs_best_fixed"]
    assert "| method | ATR |" in (out / "results.md").read_text()
    for fig in ("fig2_exp1.png", "fig3_exp2.png"):
        assert (out / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / fig).stat().st_size > 10_000


def test_a_second_run_reuses_the_cache_and_gives_the_same_numbers(tiny_run):
    root, summary = tiny_run
    cached = sorted(p.name for p in (root / "cache").iterdir())
    assert sum(n.startswith("data-") for n in cached) == 2 and sum(n.startswith("seed-") for n in cached) == 2
    mtimes = {p.name: p.stat().st_mtime_ns for p in (root / "cache").iterdir()}
    again = run(TINY, root / "again", root / "cache", workers=1)
    assert {k: v for k, v in again.items() if k != "wall_s"} == {k: v for k, v in summary.items() if k != "wall_s"}
    assert {p.name: p.stat().st_mtime_ns for p in (root / "cache").iterdir()} == mtimes  # nothing re-simulated


def test_bootstrap_intervals_cover_the_mean_and_collapse_without_spread():
    rng = np.random.default_rng(0)
    values = rng.normal(400.0, 30.0, size=(5, 30))
    ci = bootstrap_ci(values)
    assert ci.low < values.mean() < ci.high and ci.high - ci.low < 40
    flat = bootstrap_ci(np.full((3, 10), 7.0))
    assert flat.mean == flat.low == flat.high == 7.0


def test_paired_comparison_counts_wins_and_broadcasts_a_seed_free_reference():
    reference = np.array([[100.0, 200.0, 300.0, 400.0]])
    method = np.array([[110.0, 200.0, 290.0, 420.0], [110.0, 200.0, 290.0, 420.0]])
    c = paired_comparison(method, reference)
    assert (c.wins, c.losses, c.ties) == (2, 1, 1)
    assert c.difference.mean == pytest.approx(5.0)


def test_deterministic_policies_that_choose_alike_share_episodes_exactly():
    starts = test_set()[:3]
    hand, other = FixedGainsPolicy(HAND_TUNED), FixedGainsPolicy(Gains(0.1, 30.0, 0.1))
    evals, ran = evaluate_deterministic([hand, other, FixedGainsPolicy(HAND_TUNED)], starts, workers=1)
    assert ran == 6  # the third policy chooses like the first: its episodes are reused
    direct = evaluate(FixedGainsPolicy(HAND_TUNED), starts)
    assert np.array_equal(evals[2].totals, direct.totals) and np.array_equal(evals[0].totals, direct.totals)
    assert not np.array_equal(evals[1].totals, direct.totals)


def test_cma_es_stays_within_budget_and_safe_ranges():
    result = best_fixed_gains(test_set()[:3], budget_episodes=15, conditions_per_candidate=1, seed=0, workers=1)
    assert result.episodes <= 15 and result.generations == 2 and len(result.history) == 2
    for name, value in zip(GAIN_RANGES, result.gains.as_array(), strict=True):
        low, high = GAIN_RANGES[name]
        assert low <= value <= high


def test_a_ratio_interval_covers_the_ratio_and_is_refused_when_the_denominator_is_not_resolved():
    rng = np.random.default_rng(1)
    gain = rng.normal(30.0, 60.0, size=(5, 25))  # a noisy gain: a share of 0.75 of the one below
    headroom = rng.normal(40.0, 60.0, size=(5, 25))
    ci = bootstrap_ratio_ci(gain, headroom)
    assert ci.mean == pytest.approx(gain.mean() / headroom.mean())
    assert ci.low < ci.mean < ci.high and ci.high - ci.low > 0.5  # 125 noisy episodes do not pin a share down
    exact = bootstrap_ratio_ci(np.full((3, 10), 8.0), np.full((3, 10), 10.0))
    assert exact.low == exact.high == pytest.approx(0.8)
    unresolved = bootstrap_ratio_ci(rng.normal(0, 60, (5, 25)), rng.normal(1.0, 60, (5, 25)))
    assert np.isnan(unresolved.low) and np.isnan(unresolved.high)
    # one case of 200 at -490: a replicate's mean is <= 0 when it draws that case 4 times or more (about 2% of
    # them, fewer than the tail holds): the interval stays, its low end finite
    few_below = np.where(np.arange(200) == 0, -490.0, 10.0)[None, :]
    some = bootstrap_ratio_ci(np.full((1, 200), 8.0), few_below)
    assert np.isfinite(some.low) and some.low <= some.mean <= some.high
    with pytest.raises(ValueError, match="shapes differ"):
        bootstrap_ratio_ci(np.ones((2, 3)), np.ones((3, 2)))
