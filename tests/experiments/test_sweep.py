"""``hopper sweep``: a small retuner sweep as real Ray Tune trials with Optuna's search, end to end."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hopper_experiments.adapt import adaptation_runs
from hopper_experiments.sweep import SPACE, SweepConfig, parse_space, trial_result

BIN = Path(sys.executable).parent


def test_a_small_sweep_runs_its_trials_on_ray_and_each_trial_is_the_retuner_with_its_settings(tmp_path):
    pytest.importorskip("ray")
    done = subprocess.run([str(BIN / "hopper"), "sweep", "--quick", "--workers", "2", "--no-cache",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "sweep.json").read_text())
    config = SweepConfig.quick()
    assert len(summary["trials"]) == config.trials and summary["seeds"] == [100]
    objectives = [t["objective"] for t in summary["trials"]]
    assert objectives == sorted(objectives, reverse=True) and all(math.isfinite(o) for o in objectives)
    for trial in summary["trials"]:
        for name, (low, high, _) in config.space.items():
            assert low <= trial["params"][name] <= high
    assert "| defaults |" in (tmp_path / "sweep.md").read_text()
    assert summary["defaults"]["params"] == {"beta": 0.05, "forget": 2.0}  # a trial too, but not in the list
    # what a Ray trial reported is what the core computes in this process for the same settings
    retunes, priors, runs, baseline = adaptation_runs(config.adapt, 1, None, online=False)
    shared = {"retunes": {n: g for n, (g, _) in retunes.items()}, "priors": priors, "runs": runs,
              "baseline": baseline and baseline.as_dict()}
    best = summary["trials"][0]
    assert trial_result(config.adapt, best["params"], shared)["objective"] == pytest.approx(best["objective"],
                                                                                          abs=1e-9)
    assert trial_result(config.adapt, {}, shared)["objective"] == pytest.approx(summary["defaults"]["objective"],
                                                                                abs=1e-9)


@pytest.mark.parametrize(("text", "problem"), [
    ("gamma=0:1", "not a numeric setting"), ("change_reference=5:30:log", "integer setting"),
    ("change_reference=5.5:30", "integer setting"), ("beta=1", "expected NAME=LOW:HIGH"), ("beta=2:1", "LOW < HIGH"),
    ("beta=0:1:log", "LOW > 0 for log"), ("beta=0.1:1:cubic", "must be 'log'"), ("beta=nan:1", "finite")])
def test_a_bad_search_space_item_is_named_in_the_error(text, problem):
    with pytest.raises(ValueError, match=problem):
        parse_space([text])


def test_the_search_space_items_parse_to_ranges():
    assert parse_space(["beta=0.1:2:log", "forget=1:50"]) == {"beta": (0.1, 2.0, "log"), "forget": (1.0, 50.0,
                                                                                                      "uniform")}
    assert parse_space(["change_reference=5:30"]) == {"change_reference": (5, 30, "int")}
    assert set(SPACE) <= set(SweepConfig().space)


def test_a_bad_param_on_the_command_line_is_a_usage_error(tmp_path):
    pytest.importorskip("ray")
    done = subprocess.run([str(BIN / "hopper"), "sweep", "--quick", "--param", "beta=2:1", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "LOW < HIGH" in done.stderr and not (tmp_path / "sweep.json").exists()
