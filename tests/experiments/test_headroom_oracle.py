"""The per-bound lookahead oracle and the headroom pipeline."""

import json
import math

import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import ReplayPolicy
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.headroom import HeadroomConfig, run
from hopper_experiments.oracle import oracle_episode

FAST_COMMANDS = Scenario("fast", seed=1, command_changes=3, command_speed=(0.0, 1.5), command_heading_deg=(-30.0, 30.0))
"""A fixed design (the suite's first speed scenario), so the test's episode does not move with the suite."""
GRID = (HAND_TUNED, Gains(0.04, 10.0, 0.05), Gains(0.18, 45.0, 0.7))


def test_the_oracle_s_episode_is_exactly_the_replay_of_the_gains_it_chose():
    ic, config = SCENARIOS["push"].episode("heldout", 0)
    config = type(config)(**{**config.__dict__, "max_steps": 300})
    with HopperSim() as sim:
        result, chosen = oracle_episode(sim, ic, config, GRID, horizon=2, refine=2)
        replay = run_episode(ic, ReplayPolicy(chosen), config, sim=sim)
    assert len(chosen) == len(result.bounds) and set(chosen) <= set(GRID)
    assert replay.total_reward == result.total_reward and replay.fallen == result.fallen


def test_the_oracle_avoids_the_fall_that_a_fixed_vector_of_its_grid_makes():
    """A grid with one vector that falls on this start and one that does not: the oracle must not fall."""
    bad = Gains(0.5, 100.0, 0.0)
    with HopperSim() as sim:
        def falls(ic, config, gains: Gains) -> bool:
            return run_episode(ic, ReplayPolicy([gains]), config, sim=sim).fallen

        ic, config = next(e for e in FAST_COMMANDS.episodes("train", 10)
                          if falls(*e, bad) and not falls(*e, HAND_TUNED))
        looks: list = []
        result, chosen = oracle_episode(sim, ic, config, (bad, HAND_TUNED), horizon=2, refine=2, looks=looks)
    assert not result.fallen and chosen.count(HAND_TUNED) > chosen.count(bad)
    # what it saw: both candidates at every decision, the bad one falling somewhere, and each choice the best of
    # those looked at as far
    assert len(looks) == len(chosen) and all(set(look) == {bad, HAND_TUNED} for look in looks)
    assert any(fell for look in looks for _, fell in look[bad])
    for look, won in zip(looks, chosen, strict=True):
        assert all(look[won][-1][0] >= stages[-1][0] for stages in look.values() if len(stages) == len(look[won]))


def test_the_oracle_s_look_reaches_the_tail_for_its_finalists_and_the_base():
    ic, config = SCENARIOS["push"].episode("heldout", 0)
    config = type(config)(**{**config.__dict__, "max_steps": 300})
    looks: list = []
    with HopperSim() as sim:
        _, chosen = oracle_episode(sim, ic, config, GRID, horizon=2, refine=1, base=HAND_TUNED, tail=1, looks=looks)
    assert len(looks) == len(chosen) and all(set(look) == set(GRID) for look in looks)
    first = looks[0]
    assert len(first[HAND_TUNED]) == 3  # one bound, the horizon, the tail: the base always goes the whole way
    assert sum(len(stages) == 3 for stages in first.values()) == 2  # refine 1: the best first bound and the base
    assert all(not fell for stages in first.values() for _, fell in stages)  # the first bounds do not fall here


def test_a_quick_headroom_run_writes_the_summary_a_reader_expects(tmp_path):
    summary = run(HeadroomConfig.quick(), tmp_path / "out", tmp_path / "cache", workers=2)
    on_disk = json.loads((tmp_path / "out" / "headroom.json").read_text())
    assert on_disk["scenarios"].keys() == {"push", "payload"} and on_disk == json.loads(json.dumps(summary))
    for r in on_disk["scenarios"].values():
        assert {"n_heldout", "n_oracle", "atr_hand_tuned", "falls_hand_tuned", "atr_best_fixed", "falls_best_fixed",
                "atr_oracle_operating_point", "atr_oracle_per_bound", "falls_oracle_per_bound",
                "diff_oracle_per_bound_vs_best_fixed", "diff_oracle_per_bound_vs_best_fixed_ci_low",
                "diff_oracle_per_bound_vs_best_fixed_ci_high", "qualifies"} <= r.keys()
        assert r["diff_oracle_per_bound_vs_best_fixed_ci_low"] <= r["diff_oracle_per_bound_vs_best_fixed"] \
            <= r["diff_oracle_per_bound_vs_best_fixed_ci_high"]
        assert r["n_oracle"] == 2 and isinstance(r["qualifies"], bool)
    assert "| push |" in (tmp_path / "out" / "headroom.md").read_text()
    assert (tmp_path / "out" / "headroom.png").stat().st_size > 10_000
    cached = sorted(p.name for p in (tmp_path / "cache").iterdir())
    again = run(HeadroomConfig.quick(), tmp_path / "again", tmp_path / "cache", workers=2)
    assert again["scenarios"] == summary["scenarios"]
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == cached
    assert again["wall_s"] < summary["wall_s"]  # all from the cache


@pytest.mark.parametrize("args", [["--scenarios", "sped"]])
def test_an_unknown_scenario_is_refused_in_one_line(args, capsys):
    from hopper_experiments.headroom import main

    assert main(args) == 2 and "unknown scenario(s) sped" in capsys.readouterr().err


def test_the_oracle_s_choices_come_with_the_context_of_each_decision():
    from hopper_experiments.oracle_choices import CHOICE_FIELDS, choice_rows, explain

    scenario = Scenario("kicks", seed=2, duration_s=3.0, pushes=2, push_size=(0.4, 0.6), payload_kg=(3.0, 3.0),
                        command_speed=(0.5, 0.5))
    ic, config = scenario.episode("heldout", 1)
    with HopperSim() as sim:
        result, chosen = oracle_episode(sim, ic, config, GRID, horizon=1, refine=1)
        rows = choice_rows(sim, ic, config, chosen)
    assert len(rows) == len(chosen) == len(result.bounds) and all(len(r) == len(CHOICE_FIELDS) for r in rows)
    by_name = [dict(zip(CHOICE_FIELDS, r, strict=True)) for r in rows]
    assert [Gains(r["k_foot"], r["kp_att"], r["kd_att"]) for r in by_name] == chosen
    assert all(r["command_speed"] == pytest.approx(0.5) for r in by_name[2:])  # after the 0.5 s ramp
    payload_at, first_push = config.payloads[0].time, min(p.time for p in config.pushes)
    assert [r["payload_on"] for r in by_name] == [float(r["time"] >= payload_at) for r in by_name]
    assert [math.isinf(r["since_push"]) for r in by_name] == [r["time"] < first_push for r in by_name]
    summary = explain("push", [rows])
    assert summary["decisions"] == len(rows)
    assert summary["in_context"]["decisions"] + summary["otherwise"]["decisions"] == len(rows)
