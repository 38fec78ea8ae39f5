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


def test_the_bandit_table_gives_the_shipped_tables_against_both_gaps_and_the_learning_curve(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "ROOT", tmp_path)
    block = {"diff": 10.0, "ci_low": 5.0, "ci_high": 15.0}
    bandit = {**learner(20.0, 10.0, 370.0), "falls": 150.2, "falls_best_fixed": 170, "wall_s": 600.0,
              "per_seed_shipped_table": [3, 2], "heldout_at_checkpoints": {"100": learner(18.0, 8.0, 368.0)},
              "while_learning": {**block, "falls": 700, "falls_best_fixed": 800,
                                 "by_block": [{"episodes": "1-100", **block}]},
              "tables_heldout": [{"label": "best fixed", "diff": 0.0, "ci_low": 0.0, "ci_high": 0.0, "falls": 170}]}
    write(tmp_path, "learning.json", {"scenarios": {"ground": {"learners": {"table_bandit": bandit}},
                                                    "speed": {"learners": {"imitation": learner(5.0, 4.0, 465.0)}}}})
    write(tmp_path, "oracle_gap_ground.json", {"diff_oracle_vs_best_fixed": 100.0})
    write(tmp_path, "nudged_gains_ground.json", {"oracle": {"nudged_replay_diff_vs_nudged_best_fixed": 60.0,
                                                            "nudged_best_fixed_atr": 350.0}})
    text = tables.bandit_table()
    assert text.splitlines()[2] == ("| ground | 3, 2 | +20.0 [10.0, 25.0] | 150.2 (170) | 0.20 | 0.33 "
                                    "| 100: +18.0 [8.0, 23.0] | +10.0 [5.0, 15.0] (700 falls, best fixed 800) "
                                    "| 1-100: +10.0 [5.0, 15.0] | 200 | 10.0 |")
    assert text.endswith("ground: table 0 (best fixed) +0.0 [0.0, 0.0], 170 falls")
    assert tables.LEARNER_LABELS["table_bandit"] == "online table bandit"
