"""The learner experiment's pipeline (a tiny run: the numbers mean nothing)."""

import json

import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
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


def test_a_quick_imitation_run_adds_its_learner_keeps_the_other_and_reuses_the_oracle_s_episodes(tmp_path):
    from hopper_core.learning.imitation import ImitationSchedule
    from hopper_experiments.imitation import ImitationConfig

    headroom = tmp_path / "headroom.json"
    headroom.write_text(json.dumps({"scenarios": {"speed": {"best_fixed_gains": HAND_TUNED.as_dict(),
                                                            "diff_oracle_per_bound_vs_best_fixed": 10.0,
                                                            "n_heldout": 4, "n_oracle": 2}}}))
    out = tmp_path / "out"
    out.mkdir()
    earlier = {"n_seeds": 5, "scenarios": {"speed": {"learners": {"tree_fqi": {"atr": 1.5}}}}}
    (out / "learning.json").write_text(json.dumps(earlier))
    config, cache = ImitationConfig.quick(), tmp_path / "cache"
    summary = run(config, headroom, out, workers=2, schedules=tmp_path / "schedules", cache=cache)
    on_disk = json.loads((out / "learning.json").read_text())
    assert on_disk == json.loads(json.dumps(summary)) and on_disk["n_seeds"] == 5  # tree FQI's, kept
    assert on_disk["scenarios"]["speed"]["learners"]["tree_fqi"] == {"atr": 1.5}
    r = on_disk["scenarios"]["speed"]["learners"]["imitation"]
    assert r["diff_vs_best_fixed_ci_low"] <= r["diff_vs_best_fixed"] <= r["diff_vs_best_fixed_ci_high"]
    assert r["captured_fraction"] == r["diff_vs_best_fixed"] / 10.0 and r["training_episodes"] == 2 + 2
    assert on_disk["imitation"]["n_seeds"] == 1 and r["per_seed_choice"][0]["shrink"] in config.shrinks
    assert r["per_seed_choice"][0]["decisions"] > 2  # one per bound of the oracle's episodes
    schedule = load_schedule(tmp_path / "schedules" / "speed-imitation.npz")
    assert isinstance(schedule, ImitationSchedule) and schedule.shrink == r["per_seed_choice"][0]["shrink"]
    assert (r["min_samples_leaf"], r["shrink"]) == (1, schedule.shrink)  # the one choice, on all seeds' validation
    assert r["pooled_validation_diff"] == r["per_seed_choice"][0]["validation_diff"]  # one seed: its own
    assert r["pooled_validation_episodes"] == 2
    kept = list(cache.glob("imitation-speed-*.json"))
    assert len(kept) == 1 and len(json.loads(kept[0].read_text())) == 2
    # the next run takes the oracle's episodes from the cache: told there that the oracle chose the best fixed
    # gains everywhere, it imitates them exactly
    episodes = json.loads(kept[0].read_text())
    for e in episodes:
        e["gains"] = [HAND_TUNED.as_array().tolist()] * len(e["gains"])
    kept[0].write_text(json.dumps(episodes))
    again = run(config, headroom, tmp_path / "again", workers=2, cache=cache)
    assert again["scenarios"]["speed"]["learners"]["imitation"]["per_seed_diff"] == [pytest.approx(0.0, abs=1e-6)]


def test_a_quick_mode_schedule_run_writes_its_learner_and_the_schedule_the_node_loads(tmp_path):
    from hopper_core.learning.modes import ModeSchedule
    from hopper_experiments.modes import ModesConfig

    best = Gains(0.1, 25.0, 0.3)
    headroom = tmp_path / "headroom.json"
    headroom.write_text(json.dumps({"scenarios": {"ground": {"best_fixed_gains": best.as_dict(),
                                                             "diff_oracle_per_bound_vs_best_fixed": 10.0,
                                                             "n_heldout": 4, "n_oracle": 2}}}))
    config = ModesConfig.quick()
    summary = run(config, headroom, tmp_path / "out", workers=2, schedules=tmp_path / "schedules")
    r = summary["scenarios"]["ground"]["learners"]["modes"]
    assert summary["modes"]["n_seeds"] == 1 and r["training_episodes"] == 3 + 2
    assert r["captured_fraction"] == r["diff_vs_best_fixed"] / 10.0
    choice = r["per_seed_choice"][0]
    # the start, then k_foot 0 in each of the four modes (the other levels are the start's): 5 tables of 3 episodes
    assert choice["tables_tried"] == 5 and choice["episode_runs"] == 5 * 3 + 2 * 2
    schedule = load_schedule(tmp_path / "schedules" / "ground-modes.npz")
    assert isinstance(schedule, ModeSchedule)
    assert schedule.table.tolist() == (choice["table"] if choice["kept"] else [best.as_array().tolist()] * 4)


def test_an_unknown_scenario_or_learner_is_a_usage_error_naming_it(capsys):
    from hopper_experiments.learn import main

    for argv, message in [(["--scenarios", "speed,moon"], "unknown scenario 'moon'"),
                          (["--learner", "oracle"], "invalid choice: 'oracle'"),
                          (["--seeds", "0"], "--seeds must be >= 1"),
                          (["--first-seed", "-1"], "--first-seed must be 0 or more, not -1"),
                          (["--learner", "imitation", "--oracle-episodes", "0"], "--oracle-episodes must be >= 1"),
                          (["--oracle-episodes", "200"], "--oracle-episodes is an option of --learner imitation"),
                          (["--learner", "modes", "--scenarios", "speed"],
                           "unknown scenario with told modes 'speed'; choose from ground")]:
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2 and message in capsys.readouterr().err


def test_the_command_line_sets_the_imitation_s_oracle_episodes_seeds_and_scenarios():
    from hopper_experiments.imitation import ImitationConfig
    from hopper_experiments.learn import config_of, parser_of

    parser = parser_of()
    config = config_of(parser, parser.parse_args(["--learner", "imitation", "--scenarios", "terrain", "--seeds", "3",
                                                  "--oracle-episodes", "200"]))
    assert isinstance(config, ImitationConfig) and config.oracle_episodes == 200 and config.budget == 200 + 80
    assert config.scenarios == ("terrain",) and config.seeds == (0, 1, 2)
    replication = parser.parse_args(["--learner", "imitation", "--first-seed", "5"])
    assert config_of(parser, replication).seeds == (5, 6, 7, 8, 9)  # fresh training episodes, as many seeds
    assert config_of(parser, parser.parse_args(["--first-seed", "5", "--seeds", "2"])).seeds == (5, 6)
    assert config_of(parser, parser.parse_args(["--learner", "imitation"])) == ImitationConfig()


def test_figures_that_do_not_exist_are_none_not_nan():
    """A --quick run (4 held-out episodes) against the real headroom file, whose oracle played 60 of 300: no
    figure on the oracle's subset (it was NaN, and the JSON write failed); a gap of 0: no captured fraction."""
    import numpy as np

    from hopper_core.task.scenarios import SCENARIOS
    from hopper_experiments.learn import against_headroom

    learned, fixed = np.array([[460.0, 470.0, 480.0, 490.0]]), np.array([450.0, 470.0, 470.0, 480.0])
    real = {"diff_oracle_per_bound_vs_best_fixed": 20.0, "n_heldout": 300, "n_oracle": 60}
    r = against_headroom(learned, fixed, SCENARIOS["speed"], real)
    assert r["diff_vs_best_fixed"] == 7.5 and r["captured_fraction"] == 7.5 / 20.0
    assert r["diff_vs_best_fixed_on_oracle_subset"] is None and r["captured_fraction_on_oracle_subset"] is None
    json.dumps(r, allow_nan=False)  # what learning.json's write needs
    r = against_headroom(learned, fixed, SCENARIOS["speed"], {**real, "diff_oracle_per_bound_vs_best_fixed": 0.0,
                                                               "n_heldout": 4, "n_oracle": 2})
    assert r["captured_fraction"] is None and r["diff_vs_best_fixed_on_oracle_subset"] is not None
