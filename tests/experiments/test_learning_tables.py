"""tools/learning_tables.py's target-1 table: the winning learner per scenario and both yardsticks, from files."""

import json

from .tools_loader import tool

tables = tool("learning_tables")


def learner(diff: float, low: float, atr: float) -> dict:
    return {"diff_vs_best_fixed": diff, "diff_vs_best_fixed_ci_low": low, "diff_vs_best_fixed_ci_high": diff + 5,
            "atr": atr, "training_episodes": 200}


def write(root, name: str, payload: dict) -> None:
    path = root / "results" / "scenarios" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload))


def test_the_target_table_takes_the_largest_gain_whose_ci_is_above_0_and_both_gaps(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "ROOT", tmp_path)
    write(tmp_path, "learning.json", {"scenarios": {
        "ground": {"learners": {"tree_fqi": learner(60.0, -1.0, 400.0),  # larger, but its CI reaches below 0
                                "modes": learner(40.0, 30.0, 380.0)}},
        "speed": {"learners": {"imitation": learner(5.0, 4.0, 465.0)}},
        "push": {"learners": {"tree_fqi": learner(0.0, -1.0, 382.0)}}}})  # no oracle on all 300: no row
    write(tmp_path, "oracle_gap_ground.json", {"diff_oracle_vs_best_fixed": 100.0})
    write(tmp_path, "oracle_gap_speed.json", {"diff_oracle_vs_best_fixed": 10.0})
    write(tmp_path, "nudged_gains_ground.json", {"oracle": {"nudged_replay_diff_vs_nudged_best_fixed": 60.0,
                                                            "nudged_best_fixed_atr": 350.0}})
    rows = tables.target_table().splitlines()[2:]
    assert rows == ["| ground | told modes | +40.0 [30.0, 45.0] | 200 | 100.0 | 0.40 | 60.0 | 0.50 |",
                    "| speed | the oracle's imitation | +5.0 [4.0, 10.0] | 200 | 10.0 | 0.50 | n/a | n/a |"]
