"""The adaptation experiment's pipeline (a tiny run: the numbers mean nothing) and its prior sweep as the node
reads it."""

import json
from dataclasses import replace

import numpy as np
import pytest

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.retune import (
    RETUNE_GRID,
    EpisodeRetuner,
    RetuneConfig,
    sweep_observations,
    sweep_prior,
)
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_experiments.adapt import (
    GENERIC_WEAR,
    PROFILES,
    AdaptConfig,
    fixed_run,
    main,
    online_runs,
    prior_starts,
    reached_summary,
    release_state,
    retuner_settings,
    returns_of,
    run,
    worn_prior_starts,
)
from hopper_experiments.wear import wear_starts


def test_a_quick_adaptation_run_writes_what_a_reader_expects(tmp_path):
    summary = run(AdaptConfig.quick(), tmp_path, workers=2)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    p = on_disk["profiles"]["weak_hip"]
    assert {"n_seeds", "diff_online_vs_unchanged", "diff_online_vs_unchanged_ci_low", "pre_wear_diff_vs_hand_tuned",
            "retune_gains", "diff_retune_vs_unchanged"} <= p.keys()
    low, mean, high = (p[f"diff_online_vs_unchanged{s}"] for s in ("_ci_low", "", "_ci_high"))
    assert low <= mean <= high
    runs = json.loads((tmp_path / "runs.json").read_text())
    assert len(runs[0]["gp_ucb"]) == len(runs[0]["unchanged"]) == 8 and len(runs[0]["retune"]) == 4
    prior = sweep_prior(tmp_path / "prior_sweep.json")  # what q_scheduler's retune_prior_file reads
    assert len(prior) == len(AdaptConfig.quick().candidates) and EpisodeRetuner(prior).gains is not None
    baseline = StartBaseline.load(tmp_path / "start_baseline.json")  # and its retune_baseline_file
    adjusted = sweep_prior(tmp_path / "prior_sweep.json", baseline)
    states = [release_state(ic) for ic in prior_starts(AdaptConfig.quick(), 0)]  # one start per candidate here
    assert [g for g, _ in adjusted] == [g for g, _ in prior]
    assert [r for _, r in adjusted] == pytest.approx([baseline.adjust(r, states[0]) for _, r in prior], abs=1e-9)
    assert [r for _, r in adjusted] != pytest.approx([r for _, r in prior], abs=1e-3)
    assert on_disk["config"]["baseline_starts"] == 3
    assert on_disk["config"]["worn_prior"] == GENERIC_WEAR.changes() == {"spring": 0.85, "hip_torque": 0.75}
    assert on_disk["config"]["worn_prior_episodes"] == 1
    assert [len(r["gp_ucb_gains"]) for r in runs] == [8]  # one per episode played
    assert Gains(**runs[0]["gp_ucb_reached"]) in AdaptConfig.quick().candidates  # what it plays after the horizon
    assert p["held_out_episodes"] == 2 and p["reached_gains"] == [runs[0]["gp_ucb_reached"]]
    low, mean, high = (p[f"diff_reached_vs_unchanged{s}"] for s in ("_ci_low", "", "_ci_high"))
    assert low <= mean <= high


def test_the_share_reached_is_the_mean_gain_of_the_seeds_gains_over_the_retune_s_on_the_same_starts():
    retune, other = RETUNE_GRID[0], RETUNE_GRID[1]
    held_out = {HAND_TUNED: [400.0, 0.0, 450.0], retune: [440.0, 30.0, 470.0], other: [420.0, 0.0, 470.0]}
    runs = [{"gp_ucb_reached": g.as_dict()} for g in (retune, other, HAND_TUNED, retune)]
    p = reached_summary(runs, retune, held_out)
    assert p["diff_retune_vs_unchanged_held_out"] == pytest.approx(30.0)
    assert p["diff_reached_vs_unchanged"] == pytest.approx((30.0 + 40 / 3 + 0.0 + 30.0) / 4)
    assert p["fraction_of_retune_reached"] == pytest.approx((30.0 + 40 / 3 + 30.0) / 4 / 30.0)
    low, high = p["fraction_of_retune_reached_ci_low"], p["fraction_of_retune_reached_ci_high"]
    assert low < p["fraction_of_retune_reached"] < high <= 1.0  # no seed reached more than the retune here
    assert p["reached_gains"][2] == HAND_TUNED.as_dict()


def test_a_config_that_repeats_a_candidate_or_shares_a_stream_is_refused():
    assert len(set(AdaptConfig().candidates)) == len(AdaptConfig().candidates) == 60  # the hand-tuned once
    assert AdaptConfig().candidates[0] == HAND_TUNED
    with pytest.raises(ValueError, match="repeats"):
        AdaptConfig(candidates=(HAND_TUNED, *RETUNE_GRID))
    with pytest.raises(ValueError, match="horizon"):
        AdaptConfig(horizon=101)
    with pytest.raises(ValueError, match="block"):
        AdaptConfig(block=0)
    for seed in (999, 10_000, 20_000, 30_000):  # the retune's choice, the held-out, the baseline's and the worn
        # prior's starts: their own
        with pytest.raises(ValueError, match=f"must not include {seed}"):
            AdaptConfig(seeds=(0, seed))


def test_the_worn_prior_is_one_sweep_of_its_own_starts_shared_by_the_seeds_and_written_for_the_node(tmp_path):
    config = replace(AdaptConfig.quick(), seeds=(0, 1), worn_prior_episodes=2, held_out_episodes=0)
    run(config, tmp_path, workers=2, cache=tmp_path / "cache")
    prior, worn = sweep_prior(tmp_path / "prior_sweep.json"), sweep_prior(tmp_path / "worn_prior_sweep.json")
    assert [g for g, _ in worn] == [g for g, _ in prior for _ in range(2)]  # two starts per candidate
    data = json.loads((tmp_path / "worn_prior_sweep.json").read_text())
    assert data["starts"] == [release_state(ic, GENERIC_WEAR) for ic in worn_prior_starts(config)]
    assert data["starts"] not in ([release_state(ic) for ic in prior_starts(config, s)] for s in config.seeds)
    assert len(list((tmp_path / "cache").glob("adapt-worn-*.json"))) == len(config.candidates)  # once, not per seed
    assert GENERIC_WEAR not in PROFILES.values()  # the prior's robot is not one the retuner is measured on
    run(replace(config, worn_prior=None), tmp_path / "none", workers=2, cache=tmp_path / "cache")
    on_disk = json.loads((tmp_path / "none" / "summary.json").read_text())
    assert on_disk["config"]["worn_prior"] is None and not (tmp_path / "none" / "worn_prior_sweep.json").exists()
    with pytest.raises(ValueError, match="worn_prior_episodes"):
        replace(config, worn_prior_episodes=0)


def test_a_bad_profile_is_refused_by_name(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--profiles", "rusty", "--quick"])
    assert exc.value.code == 2
    assert "unknown profile 'rusty'" in capsys.readouterr().err


def test_a_retuner_setting_is_read_from_the_command_line_and_a_bad_one_is_refused_by_name(capsys):
    config = retuner_settings(["prior_offset_sd=0.3", "change_window=4", "length_scale=0.3,0.2,0.5"])
    assert (config.prior_offset_sd, config.change_window, config.length_scale) == (0.3, 4, (0.3, 0.2, 0.5))
    assert config.beta == RetuneConfig().beta  # the rest as it was
    for bad, says in (("beta", "NAME=VALUE"), ("speed=1", "'speed'"), ("beta=high", "'high'"),
                      ("change_window=2.5", "'2.5'"), ("beta=-1", "beta must be >= 0")):
        with pytest.raises(SystemExit) as exc:
            main(["--quick", "--retuner", bad])
        assert exc.value.code == 2 and says in capsys.readouterr().err


def test_a_second_run_takes_the_fixed_gains_runs_from_the_cache_and_gives_the_same_numbers(tmp_path):
    config, cache = AdaptConfig.quick(), tmp_path / "cache"
    first = run(config, tmp_path / "a", workers=2, cache=cache)
    kinds = sorted(p.name.split("-")[1] for p in cache.glob("adapt-*.json"))
    p = first["profiles"]["weak_hip"]
    held_out = {HAND_TUNED, Gains(**p["retune_gains"]), *(Gains(**g) for g in p["reached_gains"])}
    assert kinds.count("heldout") == len(held_out)  # the unchanged gains, the retune's and the gains reached: once each
    assert kinds.count("baseline") == len(config.candidates)  # the baseline's episodes, per candidate
    assert kinds.count("worn") == len(config.candidates)  # the worn prior's sweep, per candidate
    kinds = [k for k in kinds if k not in ("heldout", "baseline", "worn")]
    after = 1 if Gains(**p["retune_gains"]) == HAND_TUNED else 2  # the unchanged gains and the retune's, worn
    assert kinds == ["after"] * after + ["before", "choice", "prior"]  # one profile, one seed
    before = next(cache.glob("adapt-before-*.json"))
    before.write_text(json.dumps([450.0] * 4))  # what the cache holds is what the second run uses
    second = run(config, tmp_path / "b", workers=2, cache=cache)
    runs = json.loads((tmp_path / "b" / "runs.json").read_text())
    assert runs[0]["unchanged"][:4] == [450.0] * 4
    assert runs[0]["unchanged"][4:] == json.loads((tmp_path / "a" / "runs.json").read_text())[0]["unchanged"][4:]
    assert runs[0]["gp_ucb"] == json.loads((tmp_path / "a" / "runs.json").read_text())[0]["gp_ucb"]
    assert second["profiles"]["weak_hip"]["retune_gains"] == first["profiles"]["weak_hip"]["retune_gains"]


def test_the_episodes_before_the_wear_are_played_once_for_every_profile_and_change_no_number():
    """The learner's and the unchanged gains' episodes before the wear are shared by the profiles: each profile's
    runs are those of one learner (and one fixed policy) playing the seed's whole sequence on its own."""
    config = replace(AdaptConfig.quick(), profiles=tuple(PROFILES), baseline_starts=0, worn_prior=None,
                     candidates=(HAND_TUNED, *RETUNE_GRID[:3]))
    sweep = {"candidates": [g.as_dict() for g in config.candidates],
             "returns": [[400.0 + 10 * i] for i in range(len(config.candidates))]}
    shared = online_runs(config, 0, None, sweep)
    w = config.episodes_before
    starts = wear_starts(0, w + config.episodes_after)
    for name in PROFILES:
        alone = EpisodeRetuner(sweep_observations(sweep), config.retuner, config.candidates)
        assert shared[name]["gp_ucb"] == returns_of(alone, starts, w, PROFILES[name])
        assert shared[name]["gp_ucb_gains"] == [alone.candidates[i].as_dict() for i in alone.played]
        assert (fixed_run(config, None, 0, HAND_TUNED) + fixed_run(config, name, 0, HAND_TUNED)
                == returns_of(FixedGainsPolicy(HAND_TUNED), starts, w, PROFILES[name]))
    assert shared["default"]["gp_ucb"][:w] == shared["weak_hip"]["gp_ucb"][:w]
    assert shared["default"]["gp_ucb"][w:] != shared["weak_hip"]["gp_ucb"][w:]  # the wear is each profile's


def test_the_release_state_of_a_start_is_what_the_retuner_sees_at_the_first_decision():
    """The baseline is fitted, and the prior sweeps adjusted, on the starts' release states computed from the
    initial conditions; online the retuner reads them from the scheduler's state. On the healthy robot (no
    sensor bias) they are the same."""
    for ic in prior_starts(AdaptConfig(), 3)[:3]:
        result = run_episode(ic, EpisodeRetuner([(HAND_TUNED, 450.0)]), EpisodeConfig(), record=False)
        assert result.bounds[0].state[:4] == pytest.approx(release_state(ic), abs=1e-9)
    worn = PROFILES["weak_hip"]  # a pitch bias of -4 degrees: the worn robot reports it, and so must the sweep's
    for ic in prior_starts(AdaptConfig(), 3)[:2]:
        result = run_episode(ic, EpisodeRetuner([(HAND_TUNED, 450.0)]),
                             replace(EpisodeConfig(), robot=worn.apply(DEFAULT_PARAMS)), record=False)
        state = result.bounds[0].state[:4]
        assert state[2:] == pytest.approx(release_state(ic, worn)[2:], abs=1e-9)  # the angles exactly
        assert state[:2] == pytest.approx(release_state(ic, worn)[:2], abs=3e-3)  # the speeds in a frame 4 deg off
        assert release_state(ic, worn)[2] == pytest.approx(ic.pitch - np.radians(4.0))
