"""The table bandit's measurement (``hopper learn --learner table_bandit``): a tiny run on real ground episodes (the
numbers mean nothing), the lookups it rests on, and the options it refuses."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.table_bandit import posterior
from hopper_core.task.scenarios import SCENARIOS
from hopper_experiments import table_bandit
from hopper_experiments.learn import run
from hopper_experiments.table_bandit import TableBanditConfig, fixed_scores, learn_online, tables_of

BEST = Gains(0.1, 25.0, 0.3)
ISSUE_FIELDS = {"atr", "falls", "diff_vs_best_fixed", "diff_vs_best_fixed_ci_low", "diff_vs_best_fixed_ci_high",
                "captured_fraction", "training_episodes"}


def numbers(value):
    """Every number in a JSON value."""
    if isinstance(value, dict):
        return [x for v in value.values() for x in numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in numbers(v)]
    return [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def headroom_file(tmp_path):
    path = tmp_path / "headroom.json"
    path.write_text(json.dumps({"scenarios": {"ground": {"best_fixed_gains": BEST.as_dict(), "atr_best_fixed": 343.1,
                                                         "diff_oracle_per_bound_vs_best_fixed": 10.0,
                                                         "n_heldout": 4, "n_oracle": 2}}}))
    return path


def test_a_quick_run_writes_its_entry_keeps_the_others_and_ships_a_lookup_of_its_table_s_own_run(tmp_path,
                                                                                                  monkeypatch):
    out, cache, config = tmp_path / "out", tmp_path / "cache", TableBanditConfig.quick()
    out.mkdir()
    (out / "learning.json").write_text(json.dumps({"scenarios": {"ground": {"learners": {"modes": {"atr": 1.5}}}}}))
    summary = run(config, headroom_file(tmp_path), out, workers=2, cache=cache)
    on_disk = json.loads((out / "learning.json").read_text())
    assert on_disk == json.loads(json.dumps(summary)) and on_disk["table_bandit"]["n_seeds"] == 1
    assert on_disk["scenarios"]["ground"]["learners"]["modes"] == {"atr": 1.5}  # the other learner's, kept
    r = on_disk["scenarios"]["ground"]["learners"]["table_bandit"]
    assert r.keys() >= ISSUE_FIELDS and r["training_episodes"] == 4
    assert all(math.isfinite(x) for x in numbers(r))
    assert r["diff_vs_best_fixed_ci_low"] <= r["diff_vs_best_fixed"] <= r["diff_vs_best_fixed_ci_high"]
    assert r["captured_fraction"] == r["diff_vs_best_fixed"] / 10.0
    assert sum(r["per_seed_counts"][0]) == 4 and r["table_0_equals_best_fixed_heldout"]
    assert [b["episodes"] for b in r["while_learning"]["by_block"]] == ["1-2", "3-4"]
    assert r["per_seed_greedy"][0]["4"] == r["per_seed_shipped_table"][0]
    # the shipped table's held-out scores are its own run's: played again here, paired with the best fixed gains
    shipped = tables_of("ground", BEST, config)[r["per_seed_shipped_table"][0]]
    own = fixed_scores(SCENARIOS["ground"], shipped, "heldout", 0, 4)
    fixed = fixed_scores(SCENARIOS["ground"], FixedGainsPolicy(BEST), "heldout", 0, 4)
    assert r["atr"] == pytest.approx(np.mean(own["score"]), abs=1e-9)
    assert r["per_seed_diff"][0] == pytest.approx(np.mean(own["score"]) - np.mean(fixed["score"]), abs=1e-9)
    assert r["falls"] == sum(own["fallen"]) and r["falls_best_fixed"] == sum(fixed["fallen"])
    # a second run takes everything from the cache (no episode is played): told there that the seed would ship the
    # other table, it ships that one, its held-out figures the lookup of that table's
    kept = list(cache.glob("adapt-table_bandit-online-*.json"))
    assert len(kept) == 1 and len(list(cache.glob("adapt-table_bandit-fixed-*.json"))) == 1 + 1 + 2
    learned = json.loads(kept[0].read_text())
    other = 1 - r["per_seed_shipped_table"][0]
    learned["greedy"]["4"] = other
    kept[0].write_text(json.dumps(learned))
    monkeypatch.setattr(table_bandit, "run_episode", lambda *a, **k: pytest.fail("an episode was played again"))
    again = run(config, headroom_file(tmp_path), tmp_path / "again", workers=2, cache=cache)
    a = again["scenarios"]["ground"]["learners"]["table_bandit"]
    assert a["per_seed_shipped_table"] == [other]
    assert a["diff_vs_best_fixed"] == pytest.approx(r["tables_heldout"][other]["diff"], abs=1e-9)
    assert a["while_learning"] == r["while_learning"]  # what it played is unchanged


def test_the_bandit_plays_its_tables_own_episodes_and_learns_their_returns():
    """Each training episode's outcome is that of the table it played, run on its own (so table 0's is the best
    fixed gains'); the bandit's counts and sums are those episodes' returns."""
    scenario, config = SCENARIOS["ground"], replace(TableBanditConfig.quick(), train_episodes=4, checkpoints=(4,))
    tables = tables_of("ground", BEST, config)
    learned = learn_online(scenario, tables, 548.9, config, seed=0)
    first = table_bandit.first_episode(0)
    assert set(learned["table"]) == {0, 1}  # this seed plays both (else the check below says less)
    own = [fixed_scores(scenario, t, "train", first, 4) for t in tables]
    for k, t in enumerate(learned["table"]):
        assert learned["score"][k] == own[t]["score"][k] and learned["fallen"][k] == own[t]["fallen"][k]
    assert fixed_scores(scenario, FixedGainsPolicy(BEST), "train", first, 4) == own[0]
    played = np.array(learned["table"])
    assert learned["counts"] == np.bincount(played, minlength=2).tolist()
    returns = np.array(learned["return"])
    assert learned["sums"] == pytest.approx([returns[played == t].sum() for t in (0, 1)], rel=1e-12)
    mean, _ = posterior(np.array(learned["sums"]), played_counts := np.array(learned["counts"]), 548.9, 2.0, 240.0)
    assert played_counts.sum() == 4 and learned["greedy"] == {"4": int(np.argmax(mean))}


def test_the_config_s_blocks_follow_its_checkpoints():
    config = TableBanditConfig()
    assert config.ends == (100, 200, 400) and config.blocks == [(0, 100), (100, 200), (200, 400)]
    assert replace(config, checkpoints=(50,)).blocks == [(0, 50), (50, 400)]  # the end is always one
    assert table_bandit.first_episode(4) == 94_000 and table_bandit.first_episode(0) + 400 <= 91_000


@pytest.mark.parametrize(("changes", "message"), [
    ({"train_episodes": 0}, "train_episodes must be 1 to 1000"),
    ({"train_episodes": 1001}, "train_episodes must be 1 to 1000"),
    ({"checkpoints": (200, 100)}, "checkpoints must increase"),
    ({"checkpoints": (100, 500)}, "checkpoints must increase"),
    ({"noise_sd": 0.0}, "prior_episodes and noise_sd must be finite and > 0"),
    ({"prior_episodes": float("nan")}, "prior_episodes and noise_sd must be finite and > 0"),
    ({"n_heldout": 0}, "n_heldout must be >= 1"),
    ({"seeds": ()}, "scenarios and seeds"),
    ({"modes": ()}, "k_foot_levels and modes"),
])
def test_bad_settings_are_refused_by_name(changes, message):
    with pytest.raises(ValueError, match=message):
        replace(TableBanditConfig(), **changes)


def test_a_scenario_or_row_without_designed_tables_is_refused_by_name():
    with pytest.raises(ValueError, match="no designed tables for scenario 'terrain'"):
        table_bandit.measure("terrain", {}, TableBanditConfig(), workers=1)
    with pytest.raises(ValueError, match="modes: ground has 4 modes"):
        tables_of("ground", BEST, replace(TableBanditConfig(), modes=(2, 4)))


def test_the_command_line_takes_the_learner_and_refuses_what_it_has_not(capsys):
    from hopper_experiments.learn import config_of, main, parser_of

    parser = parser_of()
    assert config_of(parser, parser.parse_args(["--learner", "table_bandit"])) == TableBanditConfig()
    assert config_of(parser, parser.parse_args(["--learner", "table_bandit", "--quick"])) == TableBanditConfig.quick()
    assert config_of(parser, parser.parse_args(["--learner", "table_bandit", "--seeds", "2", "--first-seed", "5"])
                     ).seeds == (5, 6)
    for argv, message in [(["--learner", "table_bandit", "--scenarios", "terrain"],
                           "unknown scenario with designed mode tables 'terrain'; choose from ground"),
                          (["--learner", "table_bandit", "--oracle-episodes", "5"],
                           "--oracle-episodes is an option of --learner imitation"),
                          (["--learner", "table_bandit", "--save-schedules", "x"],
                           "--save-schedules is not an option of --learner table_bandit")]:
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2 and message in capsys.readouterr().err
