"""A probe for issue 13's target 1: a schedule that imitates the per-bound oracle, against the best fixed gains.

Why: tree FQI from exploration data captured none of the oracle's gap (``make learn``). The oracle's choices carry
what a schedule should do bound by bound; whether a causal schedule (one that sees only what a scheduler measures
at a liftoff: the speed error, the command, the tilt and the hip angles) can follow them is the question.

Per scenario: the oracle of ``make headroom`` (the designed grid plus the best fixed gains, a look of 2 bounds, the
best fixed gains after it) plays ``--train`` training-split episodes in simulation; an extra-trees regressor maps
each decision's features to the gains it chose (scaled to [0, 1] over the safe ranges); the schedule plays the
regressor's gains, shrunk toward the best fixed gains by a factor chosen on ``--validation`` further training
episodes; then it and the best fixed gains play the same ``--heldout`` held-out episodes. The training data cost
simulation only (the oracle needs the simulator as a model), like the retuner's prior sweep.

    python tools/oracle_imitation.py --scenarios speed,push,ground --out results/scenarios/imitation.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from sklearn.ensemble import ExtraTreesRegressor

from hopper_core.control.gains import Gains, gain_bounds
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.fqi import decision_features, unit_gains
from hopper_core.robot.sim import HopperSim
from hopper_core.task.evaluation import run_jobs
from hopper_core.task.parallel import parallel_map
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments.headroom import DESIGNED_GRID
from hopper_experiments.learn import episodes
from hopper_experiments.oracle import oracle_episode
from hopper_experiments.stats import bootstrap_ci

TRAIN_FROM, VALIDATION_FROM = 50_000, 60_000  # training-split indices apart from make learn's (10,000 per seed)
SHRINKS = (0.25, 0.5, 1.0)

_sim: HopperSim | None = None


def oracle_decisions(job: tuple[Scenario, Gains, int]) -> tuple[np.ndarray, np.ndarray, float]:
    """One training episode played by the oracle: each decision's features, the gains it chose, the score."""
    global _sim
    scenario, best, index = job
    if _sim is None:
        _sim = HopperSim()
    ic, config = scenario.episode("train", index)
    grid = tuple(dict.fromkeys((*DESIGNED_GRID, best)))
    result, _ = oracle_episode(_sim, ic, config, grid, 2, 8, base=best, tail=2)
    bounds = result.bounds
    features = decision_features(np.array([b.state for b in bounds]), np.array([b.command for b in bounds]))
    return features, np.array([b.gains.as_array() for b in bounds]), result.score


class ImitationPolicy(GainsPolicy):
    """The regressor's gains for the decision's features, ``shrink`` of the way from the best fixed gains."""

    def __init__(self, model: ExtraTreesRegressor, best: Gains, shrink: float) -> None:
        self.model, self.best, self.shrink = model, best.as_array(), shrink
        self.low, self.high = gain_bounds()

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.choose_at(state, bound, (0.0, 0.0))

    def choose_at(self, state: np.ndarray, bound: int, command: tuple[float, float]) -> Gains:
        unit = self.model.predict(decision_features(state, np.array(command)))[0]
        gains = self.best + self.shrink * (self.low + unit * (self.high - self.low) - self.best)
        return Gains.from_array(np.clip(gains, self.low, self.high))


def scores(scenario: Scenario, split: str, indices: range, policy: GainsPolicy) -> tuple[np.ndarray, int]:
    results = run_jobs(episodes(scenario, split, indices, policy), workers=0)
    return np.array([r.score for r in results]), sum(r.fallen for r in results)


def probe(name: str, headroom: dict, n_train: int, n_validation: int, n_heldout: int) -> dict:
    start = time.perf_counter()
    scenario, best = SCENARIOS[name], Gains(**headroom["best_fixed_gains"])
    data = parallel_map(oracle_decisions, [(scenario, best, i) for i in range(TRAIN_FROM, TRAIN_FROM + n_train)])
    features, targets = np.vstack([d[0] for d in data]), unit_gains(np.vstack([d[1] for d in data]))
    model = ExtraTreesRegressor(n_estimators=50, min_samples_leaf=20, random_state=0).fit(features, targets)
    validation = range(VALIDATION_FROM, VALIDATION_FROM + n_validation)
    fixed_v, _ = scores(scenario, "train", validation, FixedGainsPolicy(best))
    by_shrink = {s: float((scores(scenario, "train", validation, ImitationPolicy(model, best, s))[0] - fixed_v).mean())
                 for s in SHRINKS}
    shrink = max(by_shrink, key=lambda s: (by_shrink[s], -s))  # ties: nearer the best fixed gains
    fixed, fixed_falls = scores(scenario, "heldout", range(n_heldout), FixedGainsPolicy(best))
    learned, falls = scores(scenario, "heldout", range(n_heldout), ImitationPolicy(model, best, shrink))
    diff = bootstrap_ci(learned - fixed)
    gap = headroom["diff_oracle_per_bound_vs_best_fixed"]
    out = {"atr": float(learned.mean()), "falls": falls, "atr_best_fixed": float(fixed.mean()),
           "falls_best_fixed": fixed_falls, "diff_vs_best_fixed": diff.mean, "diff_vs_best_fixed_ci_low": diff.low,
           "diff_vs_best_fixed_ci_high": diff.high, "captured_fraction": diff.mean / gap, "oracle_gap": gap,
           "shrink": shrink, "validation_diff_by_shrink": by_shrink, "oracle_training_episodes": n_train,
           "oracle_training_score": float(np.mean([d[2] for d in data])), "decisions": len(features),
           "validation_episodes": n_validation, "heldout_episodes": n_heldout,
           "wall_s": round(time.perf_counter() - start, 1)}
    print(f"{name}: imitation minus best fixed {diff.mean:+.2f} [{diff.low:+.2f}, {diff.high:+.2f}] on {n_heldout} "
          f"held-out episodes (falls {falls} vs {fixed_falls}), {diff.mean / gap:.2f} of the oracle's {gap:.1f}; "
          f"shrink {shrink}; {out['wall_s']:.0f} s", file=sys.stderr, flush=True)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--scenarios", default="speed,push,ground")
    parser.add_argument("--train", type=int, default=100, help="oracle episodes to imitate")
    parser.add_argument("--validation", type=int, default=40)
    parser.add_argument("--heldout", type=int, default=300)
    parser.add_argument("--out", type=Path, default=Path("results/scenarios/imitation.json"))
    args = parser.parse_args()
    headroom = json.loads(args.headroom.read_text())["scenarios"]
    unknown = [n for n in args.scenarios.split(",") if n not in headroom]
    if unknown:
        parser.error(f"unknown scenario {unknown[0]!r}; the headroom has {', '.join(headroom)}")
    results: dict[str, dict] = {}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for name in args.scenarios.split(","):  # written after each scenario: a stopped run keeps what it measured
        results[name] = probe(name, headroom[name], args.train, args.validation, args.heldout)
        args.out.write_text(json.dumps({"scenarios": results}, indent=1, allow_nan=False) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
