"""Retuning under wear (``make adapt``): episode-level GP-UCB against the unchanged gains and the best retune.

Per wear profile and seed, one sequence of starts (those of ``make wear``) is played three ways on the same robot,
worn after ``episodes_before`` episodes:

* ``unchanged``: the hand-tuned gains throughout;
* ``gp_ucb``: :class:`~hopper_core.learning.retune.EpisodeRetuner`, its prior a pre-wear sweep in simulation of
  the healthy robot (every candidate on ``prior_episodes`` starts of the seed's own prior stream) and a sweep of a
  generic worn robot (:data:`GENERIC_WEAR`, not a profile measured; every candidate on ``worn_prior_episodes``
  starts of a stream of its own, shared by the seeds), observed when its change detector flags the wear
  (``--no-worn-prior``: none); learning from every episode it plays;
* ``retune``: after the wear, the best fixed gains for the worn robot (the candidate with the best mean over
  ``retune_episodes`` worn starts of another stream, shared by the seeds): what a perfect retune would earn.

The retuner's returns, and its prior's, are adjusted for their starts by a baseline (a ridge regression of the
return on the release state) fitted on ``baseline_starts`` starts of the healthy robot in simulation, each played
by two random candidates, shared by the seeds.

Measured (paired, same starts): online minus unchanged after the wear; online minus hand-tuned before it (the
price of exploring); and the fraction of the retune's gain the online learner earns in the block of episodes
that ends ``horizon`` episodes after the wear: (online - unchanged) / (retune - unchanged) on those episodes.
Means over seeds and episodes with 95% bootstrap intervals.

That block is 25 episodes of a fall counter per seed, so its share is mostly the luck of which starts fall. What
the retuner has *reached* after ``horizon`` worn episodes (the gains it plays next) is measured apart, on
``held_out_episodes`` worn starts of a stream of their own, against the unchanged gains and the retune on the same
starts: (reached - unchanged) / (retune - unchanged), resampling seeds and starts.

Everything but the online learner's runs (the prior sweeps, the retune's choice, the fixed gains' runs) is kept in
the cache, keyed by its settings and the simulation's code, so a change of the learner reruns only its episodes.
The episodes before the wear are the same for every profile (the same starts, the healthy robot, a deterministic
learner), so they are played once per seed and the profiles go on from there.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.retune import RETUNE_GRID, EpisodeRetuner, RetuneConfig, sweep_observations
from hopper_core.robot.initial_conditions import SET_SPEED_SD, InitialCondition, sample_initial_conditions
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.wear import DEFAULT_WEAR, WearProfile
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.parallel import parallel_map
from hopper_experiments.experiment_cli import add_backend_options, known_names, on_backend
from hopper_experiments.reproduce import SIMULATION_MODULES, source_digest
from hopper_experiments.stats import bootstrap_ci, bootstrap_ratio_ci
from hopper_experiments.wear import wear_starts

PRIOR_SEED = 20_261_216  # the starts of the pre-wear sweep (per seed) and of the retune's choice
RETUNE_CHOICE_STREAM = 999  # [PRIOR_SEED, this]: the worn starts that choose the retune
HELD_OUT_STREAM = 10_000  # [PRIOR_SEED, this]: the worn starts on which the gains reached are measured
BASELINE_STREAM = 20_000  # [PRIOR_SEED, this]: the healthy starts (and candidates) the start baseline is fitted on
WORN_PRIOR_STREAM = 30_000  # [PRIOR_SEED, this]: the starts of the generic worn robot's sweep (the worn prior)
RESERVED_STREAMS = (RETUNE_CHOICE_STREAM, HELD_OUT_STREAM, BASELINE_STREAM, WORN_PRIOR_STREAM)
PROFILES = {"default": DEFAULT_WEAR, "weak_hip": WearProfile(spring=0.8, hip_torque=0.5, pitch_bias_deg=-4.0)}
"""The project's default wear, and the held-out profile of issue 13's measurement (a one-line retune, kp_att 15,
won +96 there)."""
HEALTHY = WearProfile()
GENERIC_WEAR = WearProfile(spring=0.85, hip_torque=0.75)
"""The worn robot of the retuner's second prior: weaker in the spring and the hip actuators, the way robots wear,
with no sensor bias (its sign is not known in advance). Chosen before it was measured and never tuned; it is
neither of :data:`PROFILES`, which are what the retuner is measured on."""


@dataclass(frozen=True)
class AdaptConfig:
    profiles: tuple[str, ...] = tuple(PROFILES)
    seeds: tuple[int, ...] = tuple(range(10))  # 10, not 5: the share of the retune at 100 episodes is a ratio of
    # two noisy means (0.78 [0.10, 1.22] on 5 seeds), so it takes more seeds to say anything about 0.8
    episodes_before: int = 100
    episodes_after: int = 100
    horizon: int = 100  # the target: the block ending this many episodes after the wear
    block: int = 25
    prior_episodes: int = 10  # per candidate, healthy robot, simulation (3 let two falls of the starts set the level)
    retune_episodes: int = 30  # per candidate, worn robot: the retune's choice
    held_out_episodes: int = 200  # worn starts measuring the gains reached (0: not measured; a fall is 2 points)
    # of the healthy robot, two random candidates each, for the start baseline (0: none). 600: the best of fits on
    # 150, 300 and 600 starts (tools/start_effect.py), and 1,200 episodes are minutes of simulation
    baseline_starts: int = 600
    # the prior's level learned (prior_offset_sd 0.6): by the replays with the worn prior (the share reached 0.84 ->
    # 0.91 on the default wear), then these seeds (0.88 -> 0.95, no seed under 0.81); docs/learning.md
    retuner: RetuneConfig = field(default_factory=lambda: RetuneConfig(prior_offset_sd=0.6))
    candidates: tuple[Gains, ...] = tuple(dict.fromkeys((HAND_TUNED, *RETUNE_GRID)))  # the hand-tuned are on it
    # the robot of a second sweep, observed at a flagged change (None: none). On by measurement (docs/learning.md:
    # the replays, and +6.9 [2.7, 12.2] after the default wear in make adapt); one sweep shared by the seeds, as the
    # baseline's, since per-seed sweeps would have taken a cold make adapt past its hour
    worn_prior: WearProfile | None = GENERIC_WEAR
    worn_prior_episodes: int = 10  # per candidate, as the healthy prior's (what the replays and make adapt measured)
    worn_prior_stream: int = WORN_PRIOR_STREAM  # [PRIOR_SEED, this]: its starts (another: another sweep, to see
    # how much the result owes to the one the seeds share)

    def __post_init__(self) -> None:
        repeated = [g for g, n in Counter(self.candidates).items() if n > 1]
        if repeated:  # a sweep would simulate them twice and the prior would weigh them double
            raise ValueError(f"AdaptConfig.candidates repeats {repeated[0]}")
        if not 0 < self.block <= self.horizon <= self.episodes_after or self.held_out_episodes < 0:
            raise ValueError(f"AdaptConfig needs 0 < block <= horizon <= episodes_after and held_out_episodes >= 0, "
                             f"got {self.block}, {self.horizon}, {self.episodes_after}, {self.held_out_episodes}")
        if self.worn_prior is not None and self.worn_prior_episodes < 1:
            raise ValueError(f"AdaptConfig.worn_prior_episodes must be >= 1 with a worn prior, got "
                             f"{self.worn_prior_episodes!r}")
        if self.baseline_starts < 0 or self.baseline_starts == 1:
            raise ValueError(f"AdaptConfig.baseline_starts must be 0 (no baseline) or >= 2, got "
                             f"{self.baseline_starts!r}")
        if self.worn_prior_stream in set(RESERVED_STREAMS) - {WORN_PRIOR_STREAM}:
            raise ValueError(f"AdaptConfig.worn_prior_stream {self.worn_prior_stream} is another reserved stream's")
        shared = ({*RESERVED_STREAMS, self.worn_prior_stream}) & set(self.seeds)
        if shared:  # a seed's prior sweep would be run on the starts that choose or measure the retune
            raise ValueError(f"AdaptConfig.seeds must not include {sorted(shared)[0]}: its prior stream is "
                             f"[PRIOR_SEED, {sorted(shared)[0]}], the retune's choice's, the held-out, the "
                             f"baseline's or the worn prior's starts")

    @classmethod
    def quick(cls) -> AdaptConfig:
        return cls(profiles=("weak_hip",), seeds=(0,), episodes_before=4, episodes_after=4, horizon=4, block=2,
                   prior_episodes=1, retune_episodes=1, held_out_episodes=2, baseline_starts=3, worn_prior_episodes=1,
                   candidates=(HAND_TUNED, *RETUNE_GRID[:5]))


def cache_file(cache: Path | None, kind: str, key: dict[str, Any] | None) -> Path | None:
    """Where the result of these settings and this simulation code is kept (None: no cache, or a ``key`` of
    None: a result that is never kept)."""
    if cache is None or key is None:
        return None
    code = source_digest((*SIMULATION_MODULES, "hopper_core.robot.wear", "hopper_experiments.wear"))
    digest = hashlib.sha256(json.dumps({**key, "code": code}, sort_keys=True, default=str).encode()).hexdigest()
    return cache / f"adapt-{kind}-{digest[:16]}.json"


def _call(job: tuple[Callable[..., Any], tuple]) -> Any:
    fn, args = job
    return fn(*args)


def keep(path: Path | None, value: Any) -> Any:
    """``value`` read back through JSON (a fresh value reads as a cached one), written whole or not at all to
    ``path`` (a temporary file renamed over it; None: not kept)."""
    text = json.dumps(value)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return json.loads(text)


def cached_value(path: Path | None, make: Callable[[], Any]) -> Any:
    """``make()`` (JSON-able), from ``path`` if it was kept there before."""
    return json.loads(path.read_text()) if path is not None and path.is_file() else keep(path, make())


def cached_calls(cache: Path | None, calls: list[tuple[str, dict[str, Any] | None, Callable[..., Any], tuple]],
                 workers: int) -> list[Any]:
    """``fn(*args)`` (JSON-able) of each ``(kind, key, fn, args)``: from the cache where the same settings and
    simulation code made it, the rest in one batch on the current backend, stored by this process (the driver:
    workers need no shared file system). Calls of the same cache entry are made once."""
    paths = [cache_file(cache, kind, key) for kind, key, _, _ in calls]
    values = [json.loads(p.read_text()) if p is not None and p.is_file() else None for p in paths]
    first = {p: i for i, p in reversed(list(enumerate(paths))) if p is not None}  # the first call of each entry
    todo = [i for i, v in enumerate(values) if v is None and (paths[i] is None or first[paths[i]] == i)]
    for i, value in zip(todo, parallel_map(_call, [calls[i][2:] for i in todo], workers), strict=True):
        values[i] = keep(paths[i], value)
    return [values[first[p]] if v is None and p is not None else v for p, v in zip(paths, values, strict=True)]


def returns_of(policy: GainsPolicy, starts: list, healthy_until: int, profile: WearProfile, first: int = 0
               ) -> list[float]:
    """The returns of ``policy`` over these starts in order, the robot worn from episode ``healthy_until`` (of
    these starts); ``first`` is the number the policy is told the first of them has."""
    healthy = EpisodeConfig()
    worn = replace(healthy, robot=profile.apply(DEFAULT_PARAMS))
    out = []
    with HopperSim(healthy.robot) as sim:
        for episode, ic in enumerate(starts):
            result = run_episode(ic, policy, worn if episode >= healthy_until else healthy, sim=sim,
                                 episode=first + episode)
            out.append(float(result.total_reward))
    if isinstance(policy, EpisodeRetuner):
        policy.finish_episode()
    return out


def sweep(candidates: tuple[Gains, ...], starts: list, profile: WearProfile) -> np.ndarray:
    """(candidates, starts) returns of every candidate on every start of this robot (worn if ``profile``)."""
    return np.array([returns_of(FixedGainsPolicy(g), starts, 0, profile) for g in candidates])


def mean_return(gains: Gains, starts: list, profile: WearProfile) -> float:
    """The mean return of fixed gains over these starts of this robot."""
    return float(np.mean(returns_of(FixedGainsPolicy(gains), starts, 0, profile)))


def release_state(ic: InitialCondition, robot: WearProfile = HEALTHY) -> list[float]:
    """What the retuner sees of a start at its first decision: (vx, vy, pitch, roll) of the release (the first
    four of the scheduler's state), the angles with this robot's IMU biases (the speeds as without them: a pitch bias
    of 4 degrees turns the frame they are reported in enough to change them by 0.2%)."""
    return [ic.vx, ic.vy, float(ic.pitch + np.radians(robot.pitch_bias_deg)),
            float(ic.roll + np.radians(robot.roll_bias_deg))]


def prior_starts(config: AdaptConfig, seed: int) -> list[InitialCondition]:
    return sample_initial_conditions(config.prior_episodes, [PRIOR_SEED, seed], speed_sd=SET_SPEED_SD)


def with_starts(config: AdaptConfig, seed: int, data: dict[str, list]) -> dict[str, list]:
    """A seed's prior sweep with the release states of its starts (which the baseline adjusts for)."""
    return {**data, "starts": [release_state(ic) for ic in prior_starts(config, seed)]}


def prior_sweep(config: AdaptConfig, seed: int) -> dict[str, list]:
    """The healthy robot's sweep of one seed (every candidate on ``prior_episodes`` starts), as the JSON that
    ``hopper_core.learning.retune.sweep_prior`` and the node's ``retune_prior_file`` read (its starts are added by
    :func:`with_starts`, after the cache)."""
    return {"candidates": [g.as_dict() for g in config.candidates],
            "returns": sweep(config.candidates, prior_starts(config, seed), HEALTHY).tolist()}


def worn_prior_starts(config: AdaptConfig) -> list[InitialCondition]:
    return sample_initial_conditions(config.worn_prior_episodes, [PRIOR_SEED, config.worn_prior_stream],
                                     speed_sd=SET_SPEED_SD)


def worn_prior_sweep(config: AdaptConfig, candidate: int) -> list[float]:
    """One candidate's returns on the worn prior's starts, on the robot of ``config.worn_prior``."""
    return returns_of(FixedGainsPolicy(config.candidates[candidate]), worn_prior_starts(config), 0,
                      config.worn_prior)


def worn_prior_data(config: AdaptConfig, workers: int, cache: Path | None) -> dict[str, list] | None:
    """The generic worn robot's sweep, shared by the seeds (a job and a cache entry per candidate), as the JSON the
    node's ``retune_worn_prior_file`` reads; None without a worn prior."""
    if config.worn_prior is None:
        return None
    key = {"wear": config.worn_prior.changes(), "episodes": config.worn_prior_episodes,
           "stream": [PRIOR_SEED, config.worn_prior_stream], "candidates": [g.as_dict() for g in config.candidates]}
    returns = cached_calls(cache, [("worn", {**key, "candidate": c}, worn_prior_sweep, (config, c))
                                   for c in range(len(config.candidates))], workers)
    return {"candidates": [g.as_dict() for g in config.candidates], "returns": returns,
            "starts": [release_state(ic, config.worn_prior) for ic in worn_prior_starts(config)]}


def baseline_plan(config: AdaptConfig) -> tuple[list[InitialCondition], np.ndarray]:
    """The baseline's starts and the two candidates (indices) that play each, drawn independently (now and then
    the same one twice)."""
    stream = [PRIOR_SEED, BASELINE_STREAM]
    starts = sample_initial_conditions(config.baseline_starts, stream, speed_sd=SET_SPEED_SD)
    return starts, np.random.default_rng(stream).integers(len(config.candidates), size=(len(starts), 2))


def baseline_returns(config: AdaptConfig, candidate: int) -> list[float]:
    """One candidate's returns on the baseline's starts it plays (healthy robot), in the plan's order."""
    starts, plan = baseline_plan(config)
    mine = [ic for ic, pair in zip(starts, plan, strict=True) for c in pair if c == candidate]
    return returns_of(FixedGainsPolicy(config.candidates[candidate]), mine, 0, HEALTHY)


def fit_baseline(config: AdaptConfig, workers: int, cache: Path | None) -> StartBaseline | None:
    """The start baseline of ``config`` (None if ``baseline_starts`` is 0), its episodes cached per candidate."""
    if not config.baseline_starts:
        return None
    return StartBaseline.fit(*baseline_episodes(config, workers, cache))


def baseline_episodes(config: AdaptConfig, workers: int, cache: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """The release states and returns the baseline is fitted on, start by start (two rows per start)."""
    starts, plan = baseline_plan(config)
    key = {"starts": config.baseline_starts, "stream": [PRIOR_SEED, BASELINE_STREAM],
           "candidates": [g.as_dict() for g in config.candidates]}
    per_candidate = iter(cached_calls(cache, [("baseline", {**key, "candidate": c}, baseline_returns, (config, c))
                                             for c in range(len(config.candidates))], workers))
    played = {c: iter(returns) for c, returns in enumerate(per_candidate)}
    states, returns = [], []
    for ic, pair in zip(starts, plan, strict=True):
        for c in pair:
            states.append(release_state(ic))
            returns.append(next(played[c]))
    return np.array(states), np.array(returns)


def online_runs(config: AdaptConfig, seed: int, baseline_data: dict[str, Any] | None,
                sweep_data: dict[str, list], worn_data: dict[str, list] | None = None) -> dict[str, dict[str, Any]]:
    """Per profile, the GP-UCB retuner's returns over the seed's starts, its prior the seed's pre-wear sweep (and,
    observed at a flagged change, its sweep of the worn robot of ``config.worn_prior``), adjusted for the starts by
    the baseline (:meth:`StartBaseline.as_dict`) if there is one.

    The episodes before the wear are the same for every profile (the same starts, the healthy robot, a
    deterministic learner), so they are played once and a copy of the learner goes on into each profile's wear."""
    baseline = None if baseline_data is None else StartBaseline.from_dict(baseline_data)
    learner = EpisodeRetuner(sweep_observations(sweep_data, baseline), config.retuner, config.candidates,
                             sweep_observations(worn_data, baseline) if worn_data is not None else [], baseline)
    w = config.episodes_before
    starts = wear_starts(seed, w + config.episodes_after)
    before = returns_of(learner, starts[:w], 0, HEALTHY)
    out = {}
    for name in config.profiles:
        worn = copy.deepcopy(learner)
        online = before + returns_of(worn, starts[w:], 0, PROFILES[name], first=w)
        reached = worn.candidates[[*worn.played, worn.current][w + config.horizon]]
        out[name] = {"gp_ucb": online, "gp_ucb_changes": worn.changes,
                     "gp_ucb_gains": [worn.candidates[i].as_dict() for i in worn.played],
                     "gp_ucb_reached": reached.as_dict()}
    return out


def fixed_run(config: AdaptConfig, name: str | None, seed: int, gains: Gains) -> list[float]:
    """Fixed gains over the seed's starts before the wear (``name`` None: the healthy robot, the same for every
    profile), or over its starts after it on the worn robot of profile ``name``."""
    starts = wear_starts(seed, config.episodes_before + config.episodes_after)
    if name is None:
        return returns_of(FixedGainsPolicy(gains), starts[:config.episodes_before], 0, HEALTHY)
    return returns_of(FixedGainsPolicy(gains), starts[config.episodes_before:], 0, PROFILES[name],
                      first=config.episodes_before)


def held_out_starts(config: AdaptConfig) -> list:
    return sample_initial_conditions(config.held_out_episodes, [PRIOR_SEED, HELD_OUT_STREAM], speed_sd=SET_SPEED_SD)


def held_out_returns(config: AdaptConfig, name: str, gains: Gains) -> list[float]:
    """Fixed gains on the held-out starts of the worn robot of this profile."""
    return returns_of(FixedGainsPolicy(gains), held_out_starts(config), 0, PROFILES[name])


def held_out_runs(config: AdaptConfig, runs: list[dict[str, Any]], retunes: dict[str, tuple[Gains, list[float]]],
                  workers: int, cache: Path | None) -> dict[str, dict[Gains, list[float]]]:
    """Per profile, the held-out returns of the unchanged gains, the retune and every seed's gains reached
    (cached: a candidate reached by several seeds or runs is simulated once)."""
    wanted = {name: list(dict.fromkeys([HAND_TUNED, retunes[name][0], *(
        Gains(**r["gp_ucb_reached"]) for r in runs if r["profile"] == name)])) for name in config.profiles}
    calls = [("heldout", {"wear": PROFILES[name].changes(), "episodes": config.held_out_episodes,
                          "stream": [PRIOR_SEED, HELD_OUT_STREAM], "gains": g.as_dict()}, held_out_returns,
              (config, name, g))
             for name, gains in wanted.items() for g in gains]
    values = iter(cached_calls(cache, calls, workers))
    return {name: {g: next(values) for g in gains} for name, gains in wanted.items()}


def reached_summary(runs: list[dict[str, Any]], retune: Gains, held_out: dict[Gains, list[float]]
                    ) -> dict[str, Any]:
    """The gains the retuner reached, per seed, on the held-out starts: minus the unchanged gains, and as a share
    of the retune's gain there (seeds and starts resampled; the retune's row is the same for every seed)."""
    unchanged = np.array(held_out[HAND_TUNED])
    gain = np.array([held_out[Gains(**r["gp_ucb_reached"])] for r in runs]) - unchanged
    retune_gain = np.broadcast_to(np.array(held_out[retune]) - unchanged, gain.shape)
    diff, share = bootstrap_ci(gain), bootstrap_ratio_ci(gain, retune_gain)
    return {"held_out_episodes": len(unchanged), "reached_gains": [r["gp_ucb_reached"] for r in runs],
            "diff_reached_vs_unchanged": diff.mean, "diff_reached_vs_unchanged_ci_low": diff.low,
            "diff_reached_vs_unchanged_ci_high": diff.high,
            "diff_retune_vs_unchanged_held_out": float(retune_gain[0].mean()),
            **{k: v if np.isfinite(v) else None for k, v in (
                ("fraction_of_retune_reached", share.mean), ("fraction_of_retune_reached_ci_low", share.low),
                ("fraction_of_retune_reached_ci_high", share.high))}}


def prior_key(config: AdaptConfig, seed: int) -> dict[str, Any]:
    """What a seed's prior sweep depends on (its cache key, with the simulation code)."""
    return {"seed": seed, "prior_episodes": config.prior_episodes,
            "candidates": [g.as_dict() for g in config.candidates]}


def choose_retunes(config: AdaptConfig, workers: int, cache: Path | None = None
                   ) -> dict[str, tuple[Gains, list[float]]]:
    """Per profile, the best candidate on ``retune_episodes`` worn starts and every candidate's mean."""
    starts = sample_initial_conditions(config.retune_episodes, [PRIOR_SEED, RETUNE_CHOICE_STREAM],
                                       speed_sd=SET_SPEED_SD)
    out = {}
    for name in config.profiles:
        key = {"wear": PROFILES[name].changes(), "episodes": config.retune_episodes,
               "candidates": [g.as_dict() for g in config.candidates]}
        means = cached_value(cache_file(cache, "choice", key), lambda name=name: parallel_map(  # a job per candidate
            _call, [(mean_return, (g, starts, PROFILES[name])) for g in config.candidates], workers))
        best = config.candidates[int(np.argmax(means))]  # the first of equal means, as max() over the candidates
        out[name] = (best, means)
    return out


def summarise(config: AdaptConfig, runs: list[dict[str, Any]], name: str, retune: Gains,
              held_out: dict[Gains, list[float]] | None = None) -> dict[str, Any]:
    """A profile's figures (with ``held_out``, the returns of :func:`held_out_runs`, those of the gains reached)."""
    mine = sorted((r for r in runs if r["profile"] == name), key=lambda r: r["seed"])
    online, unchanged = np.array([r["gp_ucb"] for r in mine]), np.array([r["unchanged"] for r in mine])
    retuned = np.array([r["retune"] for r in mine])
    w, h, b = config.episodes_before, config.horizon, config.block
    after = bootstrap_ci(online[:, w:] - unchanged[:, w:])
    pre = bootstrap_ci(online[:, :w] - unchanged[:, :w])
    block = slice(w + h - b, w + h)
    share = bootstrap_ratio_ci(online[:, block] - unchanged[:, block], retuned[:, h - b:h] - unchanged[:, block])
    fraction = "fraction_of_retune_at_100" if h == 100 else f"fraction_of_retune_at_{h}"
    blocks = [float((online[:, w + i:w + i + b] - unchanged[:, w + i:w + i + b]).mean())
              for i in range(0, config.episodes_after, b)]
    return {"n_seeds": len(mine), "wear_profile": PROFILES[name].changes(), "retune_gains": retune.as_dict(),
            "diff_online_vs_unchanged": after.mean, "diff_online_vs_unchanged_ci_low": after.low,
            "diff_online_vs_unchanged_ci_high": after.high,
            "diff_retune_vs_unchanged": float((retuned - unchanged[:, w:]).mean()),
            **{k: v if np.isfinite(v) else None for k, v in ((fraction, share.mean), (f"{fraction}_ci_low", share.low),
                                                              (f"{fraction}_ci_high", share.high))},
            "pre_wear_diff_vs_hand_tuned": pre.mean, "pre_wear_diff_vs_hand_tuned_ci_low": pre.low,
            "pre_wear_diff_vs_hand_tuned_ci_high": pre.high,
            "pre_wear_cost_fraction": float(-pre.mean / unchanged[:, :w].mean()),
            "return_hand_tuned_before": float(unchanged[:, :w].mean()),
            "return_unchanged_after": float(unchanged[:, w:].mean()),
            "return_online_after": float(online[:, w:].mean()),
            "return_retune_after": float(retuned.mean()), "diff_online_vs_unchanged_by_block": blocks,
            **(reached_summary(mine, retune, held_out) if held_out else {})}


Sweep = dict[str, list]  # a prior sweep's JSON: its candidates and their returns


def adaptation_runs(config: AdaptConfig, workers: int, cache: Path | None, online: bool = True
                    ) -> tuple[dict[str, tuple[Gains, list[float]]], dict[int, list[Sweep]], list[dict[str, Any]],
                               StartBaseline | None]:
    """The retune of every profile, the prior sweeps of every seed (its healthy one, and the worn one shared by the
    seeds if ``config.worn_prior``), the runs of every (profile, seed): the fixed gains' (unchanged, retune; cached)
    and, with ``online``, the retuner's, all in one batch; and the start baseline. The episodes before the wear,
    the unchanged gains' and the retuner's, are the same for every profile and played once per seed."""
    retunes = choose_retunes(config, workers, cache)
    baseline = fit_baseline(config, workers, cache)
    for name, (gains, _) in retunes.items():
        print(f"{name}: retune {gains}", file=sys.stderr, flush=True)
    worn = worn_prior_data(config, workers, cache)
    sweeps = cached_calls(cache, [("prior", prior_key(config, seed), prior_sweep, (config, seed))
                                  for seed in config.seeds], workers)
    priors = {seed: [with_starts(config, seed, data)] + ([worn] if worn is not None else [])
              for seed, data in zip(config.seeds, sweeps, strict=True)}
    pairs = [(name, seed) for name in config.profiles for seed in config.seeds]
    run_key = {"before": config.episodes_before, "after": config.episodes_after}
    calls = []
    if online:  # never kept: the learner is what changes; first, as the longest jobs of the batch
        calls += [("online", None, online_runs, (config, seed, baseline and baseline.as_dict(), *priors[seed]))
                  for seed in config.seeds]
    calls += [("before", {**run_key, "seed": seed, "gains": HAND_TUNED.as_dict()}, fixed_run,
               (config, None, seed, HAND_TUNED)) for seed in config.seeds]
    for name, seed in pairs:
        for gains in (HAND_TUNED, retunes[name][0]):
            calls.append(("after", {**run_key, "seed": seed, "wear": PROFILES[name].changes(),
                                    "gains": gains.as_dict()}, fixed_run, (config, name, seed, gains)))
    values = iter(cached_calls(cache, calls, workers))
    learned = {seed: next(values) for seed in config.seeds} if online else {}
    before = {seed: next(values) for seed in config.seeds}
    runs = []
    for name, seed in pairs:
        unchanged_after, retune = next(values), next(values)
        runs.append({"profile": name, "seed": seed, "unchanged": before[seed] + unchanged_after, "retune": retune,
                     **(learned[seed][name] if online else {})})
    return retunes, priors, runs, baseline


def run(config: AdaptConfig, out_dir: Path, workers: int = 0, cache: Path | None = None) -> dict[str, Any]:
    start = time.perf_counter()
    retunes, priors, runs, baseline = adaptation_runs(config, workers, cache)
    held_out = held_out_runs(config, runs, retunes, workers, cache) if config.held_out_episodes else {}
    profiles = {name: summarise(config, runs, name, retunes[name][0], held_out.get(name))
                for name in config.profiles}
    for name, p in profiles.items():
        print(f"{name}: online minus unchanged {p['diff_online_vs_unchanged']:.1f} "
              f"[{p['diff_online_vs_unchanged_ci_low']:.1f}, {p['diff_online_vs_unchanged_ci_high']:.1f}], "
              f"retune minus unchanged {p['diff_retune_vs_unchanged']:.1f}, before the wear "
              f"{p['pre_wear_diff_vs_hand_tuned']:.1f}", file=sys.stderr, flush=True)
        if "fraction_of_retune_reached" in p:
            share = p["fraction_of_retune_reached"]
            print(f"{name}: the gains reached, held out: {p['diff_reached_vs_unchanged']:+.1f} over unchanged, "
                  f"share of the retune {'n/a' if share is None else f'{share:.2f}'}", file=sys.stderr, flush=True)
    summary = {"wall_s": round(time.perf_counter() - start, 1), "config": {
        "episodes_before": config.episodes_before, "episodes_after": config.episodes_after,
        "horizon": config.horizon, "block": config.block, "prior_episodes": config.prior_episodes,
        "retune_episodes": config.retune_episodes, "held_out_episodes": config.held_out_episodes,
        "baseline_starts": config.baseline_starts, "worn_prior_episodes": config.worn_prior_episodes,
        "worn_prior_stream": config.worn_prior_stream,
        "retuner": config.retuner.__dict__,
        "worn_prior": None if config.worn_prior is None else config.worn_prior.changes(),
        "candidates": len(config.candidates)}, "profiles": profiles}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")
    (out_dir / "runs.json").write_text(json.dumps(runs) + "\n")
    first = priors[config.seeds[0]]  # the files the node's retune_prior_file and retune_worn_prior_file read
    (out_dir / "prior_sweep.json").write_text(json.dumps(first[0]) + "\n")
    if config.worn_prior is not None:
        (out_dir / "worn_prior_sweep.json").write_text(json.dumps(first[1]) + "\n")
    if baseline is not None:  # the node's retune_baseline_file
        baseline.save(out_dir / "start_baseline.json")
    (out_dir / "retune_sweep.json").write_text(json.dumps(
        {name: {"candidates": [g.as_dict() for g in config.candidates], "mean_return": means}
         for name, (_, means) in retunes.items()}) + "\n")
    return summary


def retuner_settings(texts: list[str], base: RetuneConfig | None = None) -> RetuneConfig:
    """``base`` (the defaults if None) with ``NAME=VALUE`` items of its fields set (ValueError naming the bad
    item); ``length_scale`` takes one value or three, comma-separated."""
    base = base if base is not None else RetuneConfig()
    kinds = {k: type(v) for k, v in base.__dict__.items()}
    changes: dict[str, Any] = {}
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep:
            raise ValueError(f"{text!r}: expected NAME=VALUE")
        if name not in kinds:
            raise ValueError(f"{text!r}: {name!r} is not a setting of the retuner ({', '.join(sorted(kinds))})")
        try:
            if name == "length_scale":
                parts = tuple(float(v) for v in value.split(","))
                changes[name] = parts[0] if len(parts) == 1 else parts
            else:
                changes[name] = int(value) if kinds[name] is int else float(value)
        except ValueError:
            raise ValueError(f"{text!r}: {value!r} is not a number of the kind {name} takes") from None
    return replace(base, **changes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopper adapt", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/adaptation"))
    parser.add_argument("--profiles", help=f"comma-separated, of {', '.join(PROFILES)} (default: all)")
    parser.add_argument("--seeds", type=int, help="seeds (default 10)")
    parser.add_argument("--quick", action="store_true", help="a tiny run to check the pipeline")
    parser.add_argument("--no-worn-prior", action="store_true",
                        help="no sweep of a generic worn robot (by default observed when the retuner flags a change)")
    parser.add_argument("--worn-prior-stream", type=int,
                        help=f"the stream of the worn prior's starts (default {WORN_PRIOR_STREAM}): another sweep")
    parser.add_argument("--no-baseline", action="store_true",
                        help="no start baseline: the retuner learns from the raw returns")
    parser.add_argument("--retuner", action="append", default=[], metavar="NAME=VALUE",
                        help="a setting of the retuner (RetuneConfig), e.g. prior_offset_sd=0.6; repeatable")
    parser.add_argument("--workers", type=int, default=0)
    add_backend_options(parser)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"),
                        help="cache of the prior sweeps, the retune's choice and the fixed gains' runs")
    parser.add_argument("--no-cache", action="store_true", help="simulate everything again")
    args = parser.parse_args(argv)
    config = AdaptConfig.quick() if args.quick else AdaptConfig()
    if args.profiles:
        config = replace(config, profiles=known_names(parser, args.profiles, PROFILES, "profile"))
    if args.no_worn_prior:
        config = replace(config, worn_prior=None)
    if args.no_baseline:
        config = replace(config, baseline_starts=0)
    if args.worn_prior_stream is not None:
        try:
            config = replace(config, worn_prior_stream=args.worn_prior_stream)
        except ValueError as exc:
            parser.error(str(exc))
    if args.retuner:
        try:
            config = replace(config, retuner=retuner_settings(args.retuner, config.retuner))
        except ValueError as exc:
            parser.error(str(exc))
    if args.seeds is not None:
        if args.seeds < 1:
            parser.error("--seeds must be >= 1")
        config = replace(config, seeds=tuple(range(args.seeds)))
    with on_backend(parser, args):
        run(config, args.out, args.workers, None if args.no_cache else args.cache)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
