"""How the retuner's settings were chosen: the retuner replayed on measured landscapes, hundreds of runs a minute.

A landscape is every candidate's return on the same N starts of one robot (the healthy one, a generic worn one and
each wear profile of ``make adapt``), simulated once (``--sweep``, about 13 min on two cores) into
``results/adaptation/landscapes.json``; its starts are the stream of the retune's choice, not those ``make adapt``
measures on. A replay run splits the starts: on 10 of them the retuner's prior sweep (every candidate, healthy
robot; the generic worn robot's too for a worn prior), on the other N - 10 its 100 healthy and 100 worn episodes,
each return a random one of those starts' entries for the candidate played. The change detector is not simulated:
the change is flagged after the first worn episode (``--flag 100``; the real detector needs at least 3) or never
(``--flag none``), the two ends of what the detector does in ``make adapt``. With the start baseline (the rows
that say so; ``make adapt``'s, ``results/adaptation/start_baseline.json``), every return the retuner learns, its
prior's too, is adjusted for its start's release state (with the wear profile's IMU bias on the worn robot, as the
robot would report it).

Per setting and profile, by the landscape's means on each run's episode starts (so a run's luck with the starts
does not count): the share of the best candidate's gain over the hand-tuned gains that the candidates played earn
in episodes 76-100 after the wear and over all 100 (ratios of sums over runs; the best is the best on those same
starts, so the share is if anything understated), and, before the wear, the played candidates' healthy mean minus
the hand-tuned gains'. Prints a Markdown table.
Usage: .venv/bin/python tools/retune_replay.py [--sweep] [--runs R] [--flag 100|none] [--only TEXT] [--workers K]
"""

from __future__ import annotations

import argparse
import json
import os

if __name__ == "__main__":  # small matrices in each worker: one thread is ten times faster
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from dataclasses import replace
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.retune import EpisodeRetuner, RetuneConfig
from hopper_core.robot.initial_conditions import SET_SPEED_SD, sample_initial_conditions
from hopper_core.robot.wear import WearProfile
from hopper_core.task.parallel import parallel_map
from hopper_experiments.adapt import (
    GENERIC_WEAR,
    HEALTHY,
    PRIOR_SEED,
    PROFILES,
    RETUNE_CHOICE_STREAM,
    AdaptConfig,
    release_state,
    sweep,
)

LANDSCAPES = Path(__file__).resolve().parents[1] / "results" / "adaptation" / "landscapes.json"
BASELINE = LANDSCAPES.with_name("start_baseline.json")  # make adapt's
REPLAY_BASE = {"prior_offset_sd": 0.0}
"""The settings of every row beyond its label's: RetuneConfig's defaults of the replays that chose them (the learned
offset of the prior came on after them, by the last row)."""
SETTINGS = {  # label: RetuneConfig overrides, and "worn_prior": True for the generic worn robot's sweep at the flag
    "beta 0.5, forget 10 (before)": {"beta": 0.5, "forget": 10.0},
    "beta 0.5, forget 10, worn prior": {"beta": 0.5, "forget": 10.0, "worn_prior": True},
    "beta 0.25, forget 3": {"beta": 0.25, "forget": 3.0},
    "beta 0.1, forget 10": {"beta": 0.1, "forget": 10.0},
    "beta 0.1, forget 3": {"beta": 0.1, "forget": 3.0},
    "beta 0.1, forget 2": {"beta": 0.1, "forget": 2.0},
    "beta 0.05, forget 2": {"beta": 0.05, "forget": 2.0},
    "beta 0.05, forget 2, worn prior": {"beta": 0.05, "forget": 2.0, "worn_prior": True},
    "beta 0, forget 2": {"beta": 0.0, "forget": 2.0},
    "beta 0.05, forget 2, prior offset sd 0.5": {"beta": 0.05, "forget": 2.0, "prior_offset_sd": 0.5},
    "beta 0.05, forget 2, start baseline": {"beta": 0.05, "forget": 2.0, "baseline": True},
    "beta 0.05, forget 2, start baseline, worn prior": {"beta": 0.05, "forget": 2.0, "baseline": True,
                                                        "worn_prior": True},
    # a length scale per gain (k_foot, kp_att, kd_att): (0.3, 0.2, 0.5) is near what the marginal likelihood of the
    # healthy sweeps gives for kp_att and kd_att; k_foot's came out long (0.85 to 10), tried at 1.0 and short at 0.1
    "start baseline, worn prior, length scales (0.3, 0.2, 0.5)": {"baseline": True, "worn_prior": True,
                                                                  "length_scale": (0.3, 0.2, 0.5)},
    "start baseline, worn prior, length scales (1.0, 0.2, 0.4)": {"baseline": True, "worn_prior": True,
                                                                  "length_scale": (1.0, 0.2, 0.4)},
    "start baseline, worn prior, length scales (0.1, 0.2, 0.4)": {"baseline": True, "worn_prior": True,
                                                                  "length_scale": (0.1, 0.2, 0.4)},
    "start baseline, worn prior, prior offset sd 0.6 (the default)": {"baseline": True, "worn_prior": True,
                                                                      "prior_offset_sd": 0.6},
}
EPISODES, PRIOR_STARTS = 100, 10  # before and after the wear; per candidate in the prior sweep


def make_landscapes(starts: int, workers: int) -> dict:
    """Every candidate of ``make adapt`` on the same ``starts`` starts of each robot: {robot: (candidates, starts)}."""
    config = AdaptConfig()
    ics = sample_initial_conditions(starts, [PRIOR_SEED, RETUNE_CHOICE_STREAM], speed_sd=SET_SPEED_SD)
    robots = {"healthy": HEALTHY, "generic": GENERIC_WEAR, **PROFILES}
    rows = parallel_map(_sweep_one, [(g, ics, robot) for robot in robots.values() for g in config.candidates],
                        workers)
    n = len(config.candidates)
    return {"candidates": [g.as_dict() for g in config.candidates],
            "returns": {name: rows[i * n:(i + 1) * n] for i, name in enumerate(robots)}}


def _sweep_one(job: tuple) -> list[float]:
    gains, ics, robot = job
    return sweep((gains,), ics, robot)[0].tolist()


def release_states(starts: int, robot: WearProfile = HEALTHY) -> np.ndarray:
    """The landscapes' starts as the retuner sees them at the release on this robot (its IMU biases added)."""
    ics = sample_initial_conditions(starts, [PRIOR_SEED, RETUNE_CHOICE_STREAM], speed_sd=SET_SPEED_SD)
    return np.array([release_state(ic, robot) for ic in ics])


def adjusted(returns: np.ndarray, baseline: StartBaseline | None, states: np.ndarray) -> np.ndarray:
    """A landscape (candidates, starts) as the retuner would learn it: less each start's predicted share."""
    return returns if baseline is None else returns - (baseline.predict(states) - baseline.intercept)[None, :]


def replay(job: tuple) -> tuple[list[int], list[int]]:
    """One run: the candidates the retuner played in each of the 200 episodes and the one it would play next (what
    it has reached), and the starts its prior sweep was drawn from (the episodes are drawn from the others, so the
    prior says nothing of the starts played). The landscapes are those the retuner learns from (adjusted, with a
    baseline); it is scored on the raw ones."""
    config, candidates, healthy, worn, seed, flag, generic = job
    rng = np.random.default_rng(seed)
    order = rng.permutation(healthy.shape[1])
    prior_starts, play_starts = order[:PRIOR_STARTS], order[PRIOR_STARTS:]
    prior = [(g, float(healthy[i, j])) for i, g in enumerate(candidates) for j in prior_starts]
    worn_prior = [] if generic is None else [(g, float(generic[i, j])) for i, g in enumerate(candidates)
                                             for j in prior_starts]
    retuner = EpisodeRetuner(prior, config, candidates, worn_prior)
    if retuner.candidates != candidates:
        raise ValueError("the landscape's candidates must be distinct (the retuner's index is a row)")
    played = []
    for episode in range(2 * EPISODES):
        robot = healthy if episode < EPISODES else worn
        i = retuner.current
        played.append(i)
        retuner.observe(candidates[i], float(robot[i, rng.choice(play_starts)]))
        if flag and episode == EPISODES:
            retuner.changed_at(EPISODES)
    return [*played, retuner.current], sorted(int(j) for j in prior_starts)


def shares(runs: list[tuple[list[int], list[int]]], healthy: np.ndarray, worn: np.ndarray,
           hand_tuned: int = 0, resamples: int = 500) -> dict[str, float]:
    """Over runs, by the landscape's means on each run's episode starts: the share of the best candidate's gain
    over the hand-tuned gains that the candidates played earn after the wear (a ratio of means over runs, with a
    bootstrap standard error), that of the candidate reached after 100 worn episodes (``make adapt``'s measure
    held out), and the healthy difference before it. The best is the best on the same starts, the
    largest gain there is, so the share is if anything understated."""
    late, after, gain, before, reached = [], [], [], [], []
    for played, prior_starts in runs:
        starts = np.setdiff1d(np.arange(worn.shape[1]), prior_starts)
        w, h, p = worn[:, starts].mean(axis=1), healthy[:, starts].mean(axis=1), np.asarray(played)
        late.append(w[p[2 * EPISODES - 25:2 * EPISODES]].mean() - w[hand_tuned])
        after.append(w[p[EPISODES:2 * EPISODES]].mean() - w[hand_tuned])
        reached.append(w[p[2 * EPISODES]] - w[hand_tuned])
        gain.append(w.max() - w[hand_tuned])
        before.append(h[p[:EPISODES]].mean() - h[hand_tuned])
    late, after, gain, reached = np.array(late), np.array(after), np.array(gain), np.array(reached)
    pick = np.random.default_rng(0).integers(len(runs), size=(resamples, len(runs)))

    def share_se(part: np.ndarray) -> float:  # of the ratio of sums, runs resampled
        return float(np.std(part[pick].sum(axis=1) / gain[pick].sum(axis=1), ddof=1))

    return {"late": late.sum() / gain.sum(), "after": after.sum() / gain.sum(), "before": float(np.mean(before)),
            "late_se": share_se(late), "reached": reached.sum() / gain.sum(), "reached_se": share_se(reached)}


def distinct(candidates: tuple[Gains, ...], land: dict[str, np.ndarray]
             ) -> tuple[tuple[Gains, ...], dict[str, np.ndarray]]:
    """The candidates without repeats (the hand-tuned gains are also on the grid) and their landscape rows."""
    keep = [candidates.index(g) for g in dict.fromkeys(candidates)]
    return tuple(candidates[i] for i in keep), {name: rows[keep] for name, rows in land.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help=f"simulate the landscapes again into {LANDSCAPES}")
    parser.add_argument("--starts", type=int, default=40, help="of each landscape (with --sweep)")
    parser.add_argument("--runs", type=int, default=60, help="replay runs per setting and profile")
    parser.add_argument("--flag", choices=("100", "none"), default="100")
    parser.add_argument("--only", default="", help="the settings whose label contains this text (default: all)")
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    if args.sweep or not LANDSCAPES.is_file():
        LANDSCAPES.write_text(json.dumps(make_landscapes(args.starts, args.workers)) + "\n")
    data = json.loads(LANDSCAPES.read_text())
    candidates, land = distinct(tuple(Gains(**g) for g in data["candidates"]),
                                {name: np.array(rows) for name, rows in data["returns"].items()})
    print(f"change flagged: {'at the first worn episode' if args.flag == '100' else 'never'}; {args.runs} runs each\n")
    print("| setting | " + " | ".join(f"{p}: share at 76-100 | {p}: share over 100 | {p}: share reached"
                                     for p in PROFILES) + " | before the wear, minus hand-tuned |")
    print("|---|" + "---:|" * (3 * len(PROFILES) + 1))
    baseline = StartBaseline.load(BASELINE) if any(s.get("baseline") for s in SETTINGS.values()) else None
    starts = land["healthy"].shape[1]
    for label, overrides in SETTINGS.items():
        if args.only not in label:
            continue
        overrides = dict(overrides)
        used = baseline if overrides.pop("baseline", False) else None
        healthy = adjusted(land["healthy"], used, release_states(starts))
        generic = adjusted(land["generic"], used, release_states(starts, GENERIC_WEAR)) \
            if overrides.pop("worn_prior", False) else None
        config = replace(RetuneConfig(), **{**REPLAY_BASE, **overrides})
        cells = []
        for name in PROFILES:
            worn = adjusted(land[name], used, release_states(starts, PROFILES[name]))
            jobs = [(config, candidates, healthy, worn, seed, args.flag == "100", generic)
                    for seed in range(args.runs)]
            s = shares(parallel_map(replay, jobs, args.workers), land["healthy"], land[name])
            cells += [f"{s['late']:.2f} +- {s['late_se']:.2f}", f"{s['after']:.2f}",
                      f"{s['reached']:.2f} +- {s['reached_se']:.2f}"]
        print(f"| {label} | " + " | ".join(cells) + f" | {s['before']:+.1f} |", flush=True)  # alike per profile


if __name__ == "__main__":
    main()
