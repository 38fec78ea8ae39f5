"""How the retuner's settings were chosen: the retuner replayed on measured landscapes, hundreds of runs a minute.

A landscape is every candidate's return on the same N starts of one robot (the healthy one, and each wear profile
of ``make adapt``), simulated once (``--sweep``, about 10 min on two cores) into
``results/adaptation/landscapes.json``; its starts are the stream of the retune's choice, not those ``make adapt``
measures on. A replay run draws the retuner's prior sweep (every candidate on 10 of the healthy landscape's
starts), then plays 100 healthy and 100 worn episodes, each return a random start's entry of the candidate played.
The change detector is not simulated: the change is flagged on the first worn episode (``--flag 100``), or never
(``--flag none``), the two ends of what the detector does in ``make adapt``.

Per setting and profile, by the landscape's means (so a run's luck with the starts does not count): the expected
share of the best candidate's gain over the hand-tuned gains in episodes 76-100 after the wear and over all 100,
and, before the wear, the played candidates' healthy mean minus the hand-tuned gains'. Prints a Markdown table.
Usage: .venv/bin/python tools/retune_replay.py [--sweep] [--runs R] [--flag 100|none] [--workers K]
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices in each worker: one thread is ten times faster
from dataclasses import replace
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.learning.retune import EpisodeRetuner, RetuneConfig
from hopper_core.robot.initial_conditions import SET_SPEED_SD, sample_initial_conditions
from hopper_core.task.parallel import parallel_map
from hopper_experiments.adapt import GENERIC_WEAR, HEALTHY, PRIOR_SEED, PROFILES, AdaptConfig, sweep

LANDSCAPES = Path("results/adaptation/landscapes.json")
SETTINGS = {  # label: RetuneConfig overrides, and "worn_prior": True for the generic worn robot's sweep at the flag
    "beta 0.5, forget 10 (before)": {"beta": 0.5, "forget": 10.0},
    "beta 0.5, forget 10, worn prior": {"beta": 0.5, "forget": 10.0, "worn_prior": True},
    "beta 0.25, forget 3": {"beta": 0.25, "forget": 3.0},
    "beta 0.1, forget 10": {"beta": 0.1, "forget": 10.0},
    "beta 0.1, forget 3": {"beta": 0.1, "forget": 3.0},
    "beta 0.1, forget 2": {"beta": 0.1, "forget": 2.0},
    "beta 0.05, forget 2 (the default)": {"beta": 0.05, "forget": 2.0},
    "beta 0.05, forget 2, worn prior": {"beta": 0.05, "forget": 2.0, "worn_prior": True},
    "beta 0, forget 2": {"beta": 0.0, "forget": 2.0},
}
EPISODES, PRIOR_STARTS = 100, 10  # before and after the wear; per candidate in the prior sweep


def make_landscapes(starts: int, workers: int) -> dict:
    """Every candidate of ``make adapt`` on the same ``starts`` starts of each robot: {robot: (candidates, starts)}."""
    config = AdaptConfig()
    ics = sample_initial_conditions(starts, [PRIOR_SEED, 999], speed_sd=SET_SPEED_SD)
    robots = {"healthy": HEALTHY, "generic": GENERIC_WEAR, **PROFILES}
    rows = parallel_map(_sweep_one, [(g, ics, robot) for robot in robots.values() for g in config.candidates],
                        workers)
    n = len(config.candidates)
    return {"candidates": [g.as_dict() for g in config.candidates],
            "returns": {name: rows[i * n:(i + 1) * n] for i, name in enumerate(robots)}}


def _sweep_one(job: tuple) -> list[float]:
    gains, ics, robot = job
    return sweep((gains,), ics, robot)[0].tolist()


def replay(job: tuple) -> list[int]:
    """One run: the candidates the retuner played in each of the 200 episodes."""
    config, candidates, healthy, worn, seed, flag, generic = job
    rng = np.random.default_rng(seed)
    prior_starts = rng.choice(healthy.shape[1], PRIOR_STARTS, replace=False)
    prior = [(g, float(healthy[i, j])) for i, g in enumerate(candidates) for j in prior_starts]
    worn_starts = np.random.default_rng([seed, 1]).choice(healthy.shape[1], PRIOR_STARTS, replace=False)
    worn_prior = [] if generic is None else [(g, float(generic[i, j])) for i, g in enumerate(candidates)
                                             for j in worn_starts]  # its own stream: the episodes stay the same
    retuner = EpisodeRetuner(prior, config, candidates, worn_prior)
    played = []
    for episode in range(2 * EPISODES):
        robot = healthy if episode < EPISODES else worn
        i = retuner.current
        played.append(i)
        retuner.observe(candidates[i], float(robot[i, rng.integers(robot.shape[1])]))
        if flag and episode == EPISODES:
            retuner.changed_at(EPISODES)
    return played


def shares(played: np.ndarray, healthy: np.ndarray, worn: np.ndarray) -> dict[str, float]:
    """Means over runs of the expected shares after the wear and the healthy difference before it."""
    h, w = healthy.mean(axis=1), worn.mean(axis=1)  # candidate 0 is the hand-tuned gains
    gain = w.max() - w[0]
    late = (w[played[:, 2 * EPISODES - 25:]].mean(axis=1) - w[0]) / gain
    after = (w[played[:, EPISODES:]].mean(axis=1) - w[0]) / gain
    return {"late": late.mean(), "late_se": late.std(ddof=1) / np.sqrt(len(late)), "after": after.mean(),
            "before": (h[played[:, :EPISODES]].mean(axis=1) - h[0]).mean()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help=f"simulate the landscapes again into {LANDSCAPES}")
    parser.add_argument("--starts", type=int, default=40, help="of each landscape (with --sweep)")
    parser.add_argument("--runs", type=int, default=60, help="replay runs per setting and profile")
    parser.add_argument("--flag", choices=("100", "none"), default="100")
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()
    if args.sweep or not LANDSCAPES.is_file():
        LANDSCAPES.write_text(json.dumps(make_landscapes(args.starts, args.workers)) + "\n")
    data = json.loads(LANDSCAPES.read_text())
    candidates = tuple(Gains(**g) for g in data["candidates"])
    land = {name: np.array(rows) for name, rows in data["returns"].items()}
    print(f"change flagged: {'at the first worn episode' if args.flag == '100' else 'never'}; {args.runs} runs each\n")
    print("| setting | " + " | ".join(f"{p}: share at 76-100 | {p}: share over 100" for p in PROFILES)
          + " | before the wear, minus hand-tuned |")
    print("|---|" + "---:|" * (2 * len(PROFILES) + 1))
    for label, overrides in SETTINGS.items():
        overrides = dict(overrides)
        generic = land["generic"] if overrides.pop("worn_prior", False) else None
        config = replace(RetuneConfig(), **overrides)
        cells = []
        for name in PROFILES:
            jobs = [(config, candidates, land["healthy"], land[name], seed, args.flag == "100", generic)
                    for seed in range(args.runs)]
            s = shares(np.array(parallel_map(replay, jobs, args.workers)), land["healthy"], land[name])
            cells += [f"{s['late']:.2f} +- {s['late_se']:.2f}", f"{s['after']:.2f}"]
        print(f"| {label} | " + " | ".join(cells) + f" | {s['before']:+.1f} |", flush=True)


if __name__ == "__main__":
    main()
