"""The learner experiment's pipeline (a tiny run: the numbers mean nothing)."""

import json

from hopper_core.control.gains import HAND_TUNED
from hopper_core.learning.fqi import load_schedule
from hopper_experiments.learn import LearnConfig, run


def test_a_quick_learning_run_writes_what_a_reader_expects(tmp_path):
    headroom = tmp_path / "headroom.json"
    headroom.write_text(json.dumps({"scenarios": {"speed": {"best_fixed_gains": HAND_TUNED.as_dict(),
                                                            "diff_oracle_per_bound_vs_best_fixed": 10.0,
                                                            "n_heldout": 4, "n_oracle": 2}}}))
    summary = run(LearnConfig.quick(), headroom, tmp_path / "out", workers=2, schedules=tmp_path / "schedules")
    on_disk = json.loads((tmp_path / "out" / "learning.json").read_text())
    assert on_disk == json.loads(json.dumps(summary)) and on_disk["n_seeds"] == 1
    r = on_disk["scenarios"]["speed"]["learners"]["tree_fqi"]
    assert {"atr", "falls", "diff_vs_best_fixed", "diff_vs_best_fixed_ci_low", "diff_vs_best_fixed_ci_high",
            "captured_fraction", "training_episodes"} <= r.keys()
    assert r["diff_vs_best_fixed_ci_low"] <= r["diff_vs_best_fixed"] <= r["diff_vs_best_fixed_ci_high"]
    assert r["captured_fraction"] == r["diff_vs_best_fixed"] / 10.0 and r["training_episodes"] == 6 + 2
    assert [c["margin"] in (0.0, 3.0) for c in r["per_seed_choice"]] == [True]  # chosen on validation episodes
    schedule = load_schedule(tmp_path / "schedules" / "speed.npz")  # what the scheduler node loads
    assert schedule.margin == r["per_seed_choice"][0]["margin"]
