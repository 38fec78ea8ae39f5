"""The best fixed gains nudged by a percent or two, on every held-out episode of a scenario: how much the outcome
of an episode moves with gains that are, as a schedule, the same, and what choosing the best nudge per episode
in hindsight gains. That choice schedules nothing: it is the luck within reach of any search over outcomes (the
per-bound oracle searches 28 candidates at every bound), which no schedule of what a robot measures can learn.

With ``--oracle``, the per-bound oracle plays every held-out episode too (as ``tools/oracle_gap_all.py``), and
its choices are played again, exactly and with every gain it chose nudged the same way: what is left of its gain
over the best fixed gains once its luck is taken away, a gap a schedule could be measured against like for like.

    python tools/nudged_gains.py --scenario terrain --oracle --out results/scenarios/nudged_gains_terrain.json

The fixed gains' and the oracle's episodes are kept in the headroom's cache (``results/cache/headroom``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hopper_core.control.gains import GAIN_NAMES, Gains
from hopper_core.control.policy import ReplayPolicy
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.headroom import HeadroomConfig, Runner
from hopper_experiments.stats import bootstrap_ci

NUDGES = (0.005, 0.01, 0.02)
"""Fractions by which each gain is raised and lowered, one gain at a time."""
MOVED = 50.0
"""Points of an episode's score by which a nudge counts as having changed the episode's outcome (a fall costs
~430, a finished episode's score varies by a few points)."""


def nudged(best: Gains, fractions: tuple[float, ...] = NUDGES) -> dict[str, Gains]:
    """The best fixed gains, then each gain raised and lowered by each fraction (the others unchanged)."""
    out = {"best": best}
    for fraction in fractions:
        for name in GAIN_NAMES:
            for sign, label in ((1, "+"), (-1, "-")):
                values = best.as_dict()
                values[name] *= 1 + sign * fraction
                out[f"{name}{label}{fraction:.1%}"] = Gains(**values)
    return out


def scaled(gains: Gains, best: Gains, nudge: Gains) -> Gains:
    """``gains`` with each gain scaled as ``nudge`` scales the best fixed gains (by exactly 1 where it does not)."""
    return Gains.from_array(gains.as_array() * (nudge.as_array() / best.as_array()))


def oracle_replays(scenario: Scenario, choices: list[list[Gains]], best: Gains, variants: dict[str, Gains],
                   workers: int) -> tuple[np.ndarray, list[int]]:
    """Scores (variants x episodes) and falls of the oracle's choices played again, nudged as each variant."""
    scores, falls = [], []
    drawn = [scenario.episode("heldout", i) for i in range(len(choices))]
    for nudge in variants.values():
        results = run_jobs([(i, ic, ReplayPolicy([scaled(g, best, nudge) for g in choices[i]]), config)
                            for i, (ic, config) in enumerate(drawn)], workers=workers)
        scores.append([r.score for r in results])
        falls.append(sum(r.fallen for r in results))
    return np.array(scores), falls


def oracle_luck(scenario: Scenario, best: Gains, variants: dict[str, Gains], fixed: np.ndarray, runner: Runner,
                workers: int, chunk: int = 60) -> dict[str, object]:
    """The oracle on every held-out episode, its choices played again exactly and nudged, against the best fixed."""
    n = fixed.shape[1]
    oracle = []
    for first in range(0, n, chunk):
        oracle += runner.oracle(scenario, range(first, min(n, first + chunk)), best, HeadroomConfig())
        print(f"{scenario.name}: the oracle on {len(oracle)} of {n} held-out episodes", flush=True)
    choices = [[Gains.from_array(np.array(row[-3:])) for row in o.choices] for o in oracle]
    replays, falls = oracle_replays(scenario, choices, best, variants, workers)
    gap = bootstrap_ci(np.array([o.score for o in oracle]) - fixed[0])
    nudged_gap = bootstrap_ci(replays[1:].mean(axis=0) - fixed[1:].mean(axis=0))
    return {"oracle_falls": int(sum(o.fallen for o in oracle)), "oracle_diff_vs_best_fixed": gap.mean,
            "oracle_diff_ci_low": gap.low, "oracle_diff_ci_high": gap.high,
            "replay_matches_oracle": bool(np.allclose(replays[0], [o.score for o in oracle], atol=1e-6)),
            "nudged_replay_falls": falls[1:],
            "nudged_replay_diff_vs_nudged_best_fixed": nudged_gap.mean,
            "nudged_replay_ci_low": nudged_gap.low, "nudged_replay_ci_high": nudged_gap.high,
            "nudged_replay_atr": float(replays[1:].mean()), "nudged_best_fixed_atr": float(fixed[1:].mean())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="terrain", choices=sorted(SCENARIOS))
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--cache", type=Path, default=Path("results/cache/headroom"))
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--oracle", action="store_true", help="the oracle on every held-out episode, replayed nudged")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    start = time.perf_counter()
    headroom = json.loads(args.headroom.read_text())["scenarios"][args.scenario]
    scenario, best = SCENARIOS[args.scenario], Gains(**headroom["best_fixed_gains"])
    variants = nudged(best)
    n = headroom["n_heldout"]
    runner = Runner(args.workers, args.cache)
    outcomes = runner.fixed(scenario, "heldout", range(n), list(variants.values()))
    scores = np.array([[o.score for o in row] for row in outcomes])  # variants x episodes, "best" first
    falls = [sum(o.fallen for o in row) for row in outcomes]
    hindsight = bootstrap_ci(scores.max(axis=0) - scores[0])
    per_variant = {name: {"gains": gains.as_dict(), "atr": float(scores[k].mean()), "falls": falls[k],
                          "diff_vs_best_fixed": float((scores[k] - scores[0]).mean()),
                          "episodes_moved": int((np.abs(scores[k] - scores[0]) > MOVED).sum())}
                   for k, (name, gains) in enumerate(variants.items())}
    out = {"scenario": args.scenario, "n_heldout": n, "nudges": list(NUDGES), "moved_points": MOVED,
           "variants": per_variant,
           "falls_range": [min(falls), max(falls)],
           "hindsight_best_nudge_diff": hindsight.mean, "hindsight_ci_low": hindsight.low,
           "hindsight_ci_high": hindsight.high,
           "hindsight_falls": int(sum(min(o.fallen for o in column) for column in zip(*outcomes, strict=True))),
           "episodes_moved_by_any": int((np.ptp(scores, axis=0) > MOVED).sum())}
    if args.oracle:
        out["oracle"] = oracle_luck(scenario, best, variants, scores, runner, args.workers)
    out["wall_s"] = round(time.perf_counter() - start, 1)
    args.out.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    print(f"{args.scenario}: {len(variants)} nudged gains, falls {min(falls)}..{max(falls)} (best fixed {falls[0]}); "
          f"{out['episodes_moved_by_any']} of {n} episodes moved by more than {MOVED:g} by some nudge; the best nudge "
          f"per episode in hindsight {hindsight.mean:+.2f} [{hindsight.low:+.2f}, {hindsight.high:+.2f}], "
          f"falls {out['hindsight_falls']}")
    if args.oracle:
        o = out["oracle"]
        print(f"{args.scenario}: the oracle {o['oracle_diff_vs_best_fixed']:+.2f} over the best fixed gains (falls "
              f"{o['oracle_falls']} vs {falls[0]}); its choices replayed nudged, against the nudged best fixed gains "
              f"{o['nudged_replay_diff_vs_nudged_best_fixed']:+.2f} [{o['nudged_replay_ci_low']:+.2f}, "
              f"{o['nudged_replay_ci_high']:+.2f}], falls {min(o['nudged_replay_falls'])}.."
              f"{max(o['nudged_replay_falls'])} (exact replay matches: {o['replay_matches_oracle']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
