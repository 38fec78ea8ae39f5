"""Variants of the oracle's imitation, compared on one training set (what chose ``hopper learn --learner
imitation``'s design; docs/learning.md).

Per scenario: the oracle of ``make headroom`` (the designed grid plus the best fixed gains, a look of 2 bounds, the
best fixed gains after it) plays ``--train`` training-split episodes in simulation (those of training seed 0 of
``hopper learn --learner imitation``, in its cache); a learner maps each decision's features to the gains the oracle
chose; the schedule plays them, shrunk toward the best fixed gains by a factor chosen on ``--validation`` further
training episodes; then it and the best fixed gains play the same ``--heldout`` held-out episodes. The training
data cost simulation only (the oracle needs the simulator as a model), like the retuner's prior sweep.

Learners (``--learners``, the one of best validation score is the one held out):

* ``regress``: extra-trees regression of the chosen gains (scaled to [0, 1]) on FQI's 7 features (the learner of
  ``hopper learn --learner imitation``);
* ``regress_history``: the same with what the last bound showed (its duration, apex height, reward per step, and
  whether there was one), which senses a context the state at a liftoff does not (a payload, a slippery patch);
* ``classify_history``: an extra-trees classifier over the candidates on the same features, playing the most
  probable one (no averaging between the oracle's modes);
* ``regress_preview``: the regression with what lies ahead beside FQI's 7 features (``hopper_core.task.lookahead``:
  the speed command's next change, as the planner that sets it knows, and the ground's height in front, as a robot
  that perceives the terrain sees): the oracle sees both coming through its lookahead (the learner of ``hopper
  learn --learner imitation`` since it was measured here);
* with ``--dagger N``: one round of DAgger for the best of them (N more episodes played by it, unshrunk, each
  decision labelled with the oracle's choice there).

    python tools/oracle_imitation.py --scenarios terrain,payload --out results/scenarios/imitation.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier, ExtraTreesRegressor

from hopper_core.control.controller import RaibertController
from hopper_core.control.gains import Gains, gain_bounds
from hopper_core.control.policy import BoundRecord, FixedGainsPolicy, GainsPolicy
from hopper_core.learning.fqi import decision_features, unit_gains
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import Episode
from hopper_core.task.lookahead import lookahead
from hopper_core.task.parallel import parallel_map
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_experiments import oracle
from hopper_experiments.adapt import keep
from hopper_experiments.headroom import oracle_grid
from hopper_experiments.imitation import scores
from hopper_experiments.oracle_data import CODE, TRAIN_FROM, VALIDATION_FROM, last_bound, oracle_data
from hopper_experiments.reproduce import source_digest
from hopper_experiments.stats import bootstrap_ci

SHRINKS = (0.25, 0.5, 1.0)
LEARNERS = ("regress", "regress_history", "classify_history", "regress_preview")
DAGGER_FROM = TRAIN_FROM + 5_000  # apart from the oracle's own episodes
_sim: HopperSim | None = None


def history(record: BoundRecord | None) -> np.ndarray:
    return np.array(last_bound(record))


def labelled_decisions(job: tuple[Scenario, Gains, int, GainsPolicy]) -> dict[str, list]:
    """One training episode played by ``policy``, each of its decisions labelled with the gains the oracle would
    choose there (DAgger, Ross et al. 2011: the oracle's advice on the states the learner itself reaches)."""
    global _sim
    scenario, best, index, policy = job
    if _sim is None:
        _sim = HopperSim()
    ic, config = scenario.episode("train", index)
    run, controller, last = Episode(_sim, ic, config), RaibertController(config.controller), None
    rows: dict[str, list] = {"ahead": [], "state": [], "command": [], "history": [], "gains": []}
    policy.begin_episode(index)
    tick = run.next_tick()
    while tick is not None:
        if tick.closed is not None:
            policy.end_bound(tick.closed)
            last = tick.closed
        if tick.decision is not None:
            d = tick.decision
            label = oracle.choose(_sim, oracle._State(run, controller, tick), oracle_grid(best), 2, 8, best, 2)
            for key, value in (("ahead", list(d.ahead)), ("state", d.state.tolist()), ("command", list(d.command)),
                               ("history", history(last).tolist()), ("gains", label.as_array().tolist())):
                rows[key].append(value)
            gains = policy.choose_ahead(d.state, d.bound, d.command, d.ahead)
            controller.set_gains(gains)
            run.decide(gains)
        if tick.command is not None:
            controller.set_speed_command(tick.command)
        run.apply(controller.step(tick.observation)[0])
        tick = run.next_tick()
    return {**rows, "score": run.result().score}


def dagger_data(scenario: Scenario, best: Gains, policy: GainsPolicy, tag: str, n: int, cache: Path
                ) -> list[dict[str, list]]:
    """``n`` further training episodes played by ``policy`` (fitted on the first ``tag``), labelled by the oracle."""
    first = DAGGER_FROM
    key = json.dumps([scenario.to_dict(), best.as_array().tolist(), first, source_digest(CODE), tag], sort_keys=True)
    path = cache / f"dagger-{scenario.name}-{hashlib.sha256(key.encode()).hexdigest()[:12]}.json"
    kept = json.loads(path.read_text()) if path.is_file() else []
    if len(kept) < n:
        kept = keep(path, kept + parallel_map(labelled_decisions, [(scenario, best, first + i, policy)
                                                                   for i in range(len(kept), n)]))
    return kept[:n]


def ahead_of(scenario: Scenario, index: int, d: dict[str, list]) -> np.ndarray:
    """What lay ahead of an episode's decisions: kept with them, or (oracle episodes kept before the lookahead, with
    the decisions' times) computed again from the episode's command profile on flat ground."""
    if "ahead" in d:
        return np.array(d["ahead"])
    config = scenario.episode("train", index)[1]
    if config.terrain.blocks:
        raise ValueError("the terrain ahead needs the decisions' positions: play the oracle's episodes again")
    return np.array([lookahead(config.command, config.terrain, t, (0.0, 0.0), c)
                     for t, c in zip(d["time"], d["command"], strict=True)])


def features(kind: str, state: np.ndarray, command: np.ndarray, past: np.ndarray, ahead: np.ndarray) -> np.ndarray:
    base = decision_features(state, command)
    if kind == "regress_preview":
        return np.column_stack([base, np.atleast_2d(ahead)])
    return np.column_stack([base, np.atleast_2d(past)]) if kind != "regress" else base


class ImitationPolicy(GainsPolicy):
    """The learner's gains for the decision's features, ``shrink`` of the way from the best fixed gains."""

    def __init__(self, model, kind: str, best: Gains, grid: np.ndarray, shrink: float) -> None:
        self.model, self.kind, self.best, self.grid, self.shrink = model, kind, best.as_array(), grid, shrink
        self.low, self.high = gain_bounds()
        self.last: BoundRecord | None = None

    def begin_episode(self, episode: int) -> None:
        self.last = None

    def end_bound(self, record: BoundRecord) -> None:
        self.last = record

    def choose(self, state: np.ndarray, bound: int) -> Gains:
        return self.choose_at(state, bound, (0.0, 0.0))

    def choose_at(self, state: np.ndarray, bound: int, command: tuple[float, float]) -> Gains:
        return self.choose_ahead(state, bound, command, (0.0,) * 7)

    def choose_ahead(self, state: np.ndarray, bound: int, command: tuple[float, float], ahead) -> Gains:
        x = features(self.kind, state, np.array(command), history(self.last), np.array(ahead))
        if self.kind.startswith("classify"):
            target = self.grid[int(self.model.predict(x)[0])]
        else:
            target = self.low + self.model.predict(x)[0] * (self.high - self.low)
        return Gains.from_array(np.clip(self.best + self.shrink * (target - self.best), self.low, self.high))


def fit(kind: str, data: list[dict[str, list]], grid: np.ndarray, ahead: list[np.ndarray], leaf: int = 20):
    """The learner of ``kind`` from training episodes' decisions (``ahead``: what lay ahead of each episode's)."""
    x = np.vstack([features(kind, np.array(d["state"]), np.array(d["command"]), np.array(d["history"]), a)
                   for d, a in zip(data, ahead, strict=True)])
    gains = np.vstack([np.array(d["gains"]) for d in data])
    if kind.startswith("classify"):
        labels = np.argmin(np.abs(gains[:, None, :] - grid[None]).sum(axis=2), axis=1)
        return ExtraTreesClassifier(n_estimators=50, min_samples_leaf=leaf, random_state=0).fit(x, labels)
    return ExtraTreesRegressor(n_estimators=50, min_samples_leaf=leaf, random_state=0).fit(x, unit_gains(gains))


def probe(name: str, headroom: dict, learners: tuple[str, ...], n_train: int, n_validation: int, n_heldout: int,
          cache: Path, n_dagger: int = 0, shrinks: tuple[float, ...] = SHRINKS, leaf: int = 20) -> dict:
    start = time.perf_counter()

    scenario, best = SCENARIOS[name], Gains(**headroom["best_fixed_gains"])
    grid = np.array([g.as_array() for g in oracle_grid(best)])
    data = oracle_data(scenario, best, TRAIN_FROM, n_train, cache, 0)
    validation = range(VALIDATION_FROM, VALIDATION_FROM + n_validation)
    fixed_v, _ = scores(scenario, "train", validation, FixedGainsPolicy(best), 0)
    trained_on = [ahead_of(scenario, TRAIN_FROM + i, d) for i, d in enumerate(data)]
    models = {kind: fit(kind, data, grid, trained_on, leaf) for kind in learners}

    def validate(model: str) -> dict[str, float]:
        kind = model.split("+")[0]
        policies = {s: ImitationPolicy(models[model], kind, best, grid, s) for s in shrinks}
        return {f"{model}@{s}": float((scores(scenario, "train", validation, p, 0)[0] - fixed_v).mean())
                for s, p in policies.items()}

    def chosen(values: dict[str, float]) -> tuple[str, float]:
        c = max(values, key=lambda c: (values[c], -float(c.split("@")[1])))  # ties: nearer the best fixed gains
        return c.split("@")[0], float(c.split("@")[1])

    by_choice = {k: v for kind in learners for k, v in validate(kind).items()}
    if n_dagger:  # one round of DAgger for the best of the plain imitations, played unshrunk
        kind = chosen(by_choice)[0]
        tag = f"{kind}-{n_train}"
        extra = dagger_data(scenario, best, ImitationPolicy(models[kind], kind, best, grid, 1.0), tag, n_dagger,
                            cache)
        models[f"{kind}+dagger"] = fit(kind, data + extra, grid, trained_on + [np.array(d["ahead"]) for d in extra],
                                       leaf)
        by_choice |= validate(f"{kind}+dagger")
    model_name, shrink = chosen(by_choice)
    kind = model_name.split("+")[0]
    fixed, fixed_falls = scores(scenario, "heldout", range(n_heldout), FixedGainsPolicy(best), 0)
    learned, falls = scores(scenario, "heldout", range(n_heldout),
                            ImitationPolicy(models[model_name], kind, best, grid, shrink), 0)
    diff = bootstrap_ci(learned - fixed)
    gap = headroom["diff_oracle_per_bound_vs_best_fixed"]
    out = {"atr": float(learned.mean()), "falls": falls, "atr_best_fixed": float(fixed.mean()),
           "falls_best_fixed": fixed_falls, "diff_vs_best_fixed": diff.mean, "diff_vs_best_fixed_ci_low": diff.low,
           "diff_vs_best_fixed_ci_high": diff.high, "captured_fraction": diff.mean / gap, "oracle_gap": gap,
           "learner": model_name, "shrink": shrink, "min_samples_leaf": leaf, "dagger_episodes": n_dagger,
           "validation_diff": by_choice,
           "oracle_training_episodes": n_train,
           "oracle_training_score": float(np.mean([d["score"] for d in data])),
           "decisions": sum(len(d["gains"]) for d in data), "validation_episodes": n_validation,
           "heldout_episodes": n_heldout, "training_episodes": n_train + n_dagger + n_validation,
           "wall_s": round(time.perf_counter() - start, 1)}
    print(f"{name}: {model_name} (shrink {shrink}) minus best fixed {diff.mean:+.2f} [{diff.low:+.2f}, "
          f"{diff.high:+.2f}] "
          f"on {n_heldout} held-out episodes (falls {falls} vs {fixed_falls}), {diff.mean / gap:.2f} of the "
          f"oracle's {gap:.1f}; validation {by_choice}; {out['wall_s']:.0f} s", file=sys.stderr, flush=True)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--scenarios", default="speed,push,ground")
    parser.add_argument("--learners", default=",".join(LEARNERS))
    parser.add_argument("--train", type=int, default=100, help="oracle episodes to imitate")
    parser.add_argument("--dagger", type=int, default=0, help="episodes of one DAgger round (0: none)")
    parser.add_argument("--validation", type=int, default=40)
    parser.add_argument("--shrinks", default=",".join(map(str, SHRINKS)),
                        help="the shrinks validated, comma-separated (above 1: past the learner's gains, away from "
                             "the best fixed ones, clipped to the safe ranges)")
    parser.add_argument("--heldout", type=int, default=300)
    parser.add_argument("--leaf", type=int, default=20, help="the forests' min_samples_leaf")
    parser.add_argument("--cache", type=Path, default=Path("results/cache/learn"))
    parser.add_argument("--out", type=Path, default=Path("results/scenarios/imitation.json"))
    args = parser.parse_args()
    headroom = json.loads(args.headroom.read_text())["scenarios"]
    unknown = [n for n in args.scenarios.split(",") if n not in headroom]
    if unknown:
        parser.error(f"unknown scenario {unknown[0]!r}; the headroom has {', '.join(headroom)}")
    learners = tuple(args.learners.split(","))
    try:
        shrinks = tuple(float(v) for v in args.shrinks.split(","))
    except ValueError:
        parser.error(f"--shrinks {args.shrinks!r}: expected numbers separated by commas")
    if not all(v >= 0 for v in shrinks):
        parser.error(f"--shrinks {args.shrinks!r}: a shrink must be >= 0")
    if bad := [k for k in learners if k not in LEARNERS]:
        parser.error(f"unknown learner {bad[0]!r}; choose from {', '.join(LEARNERS)}")
    previous = json.loads(args.out.read_text())["scenarios"] if args.out.is_file() else {}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for name in args.scenarios.split(","):  # written after each scenario: a stopped run keeps what it measured
        previous[name] = probe(name, headroom[name], learners, args.train, args.validation, args.heldout,
                               args.cache, args.dagger, shrinks, args.leaf)
        args.out.write_text(json.dumps({"scenarios": previous}, indent=1, allow_nan=False) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
