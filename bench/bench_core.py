"""Throughput of the in-process hopper simulation, in one process on one core.

Two rates, measured in the same run so they share the machine and its load:

* raw: ``pybullet.stepSimulation`` for this robot with nothing else in the loop (the ceiling);
* loop: physics steps per wall-second of a full ``run_episode`` (sim + bound tracking + Raibert controller
  + reward) over a 5 s episode with the hand-tuned fixed gains from the default upright drop.

Training runs many episodes, so the loop should run well faster than real time (target >= 30x) and the
Python around the physics should not cost more than the physics itself (target: loop >= 40% of raw).
Each rate is the median of N timed repetitions after one warm-up repetition.

Also: the latency of one greedy gain decision of the RBF Q-function (N = 200 kernels, the default
candidate set) and of the shipped schedules and the table bandit, target p99 <= 1 ms, so the scheduler answers a bound
well within a control tick; and the episode learners' (the retuner's, the bandit's) step between episodes.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.bullet import pybullet
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode

REPO_ROOT = Path(__file__).resolve().parent.parent
RAW_STEPS = 5000
TARGET_REALTIME = 30.0  # full loop, x real time
TARGET_FRACTION = 0.40  # full loop / raw stepping rate


def raw_rate(sim: HopperSim, steps: int = RAW_STEPS) -> float:
    """Bare ``stepSimulation`` calls per second, from a fresh reset."""
    sim.reset(InitialCondition())
    step, cid = pybullet.stepSimulation, sim._cid
    start = time.perf_counter()
    for _ in range(steps):
        step(physicsClientId=cid)
    return steps / (time.perf_counter() - start)


def loop_rate(sim: HopperSim, config: EpisodeConfig) -> float | None:
    """Physics steps per second of one full episode, or None if it fell (a short episode is not comparable)."""
    physics_steps = config.max_steps * config.ticks_per_step * config.substeps
    start = time.perf_counter()
    result = run_episode(InitialCondition(), FixedGainsPolicy(), config, sim=sim)
    elapsed = time.perf_counter() - start
    return None if result.fallen else physics_steps / elapsed


def commit() -> str:
    """Short HEAD hash, plus "-dirty" if the work tree has changes; "unknown" if git fails."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=True).stdout
    try:
        return git("rev-parse", "--short", "HEAD").strip() + ("-dirty" if git("status", "--porcelain").strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_model() -> str:
    try:
        names = [ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                 if ln.startswith("model name")]
    except OSError:
        names = []
    return names[0] if names else platform.processor() or "unknown"


def decision_latency_ms(n_kernels: int = 200, decisions: int = 2000, seed: int = 0) -> tuple[float, float, int]:
    """Median and p99 time (ms) of one greedy decision (state in, argmax over the candidate gains out) at
    N kernels, with the default candidate set (the centres' gains plus the hand-tuned ones)."""
    import numpy as np

    from hopper_core.control.gains import HAND_TUNED
    from hopper_core.learning.qfunction import RBFQFunction

    rng = np.random.default_rng(seed)
    states = rng.normal(scale=[0.3, 0.3, 0.1, 0.1, 0.2, 0.2], size=(5 * n_kernels, 6))
    actions = HAND_TUNED.as_array() + rng.normal(scale=[0.02, 3.0, 0.05], size=(5 * n_kernels, 3))
    q = RBFQFunction.fit(states, actions, n_kernels=n_kernels, seed=seed)
    q.weights = rng.normal(size=n_kernels)
    times = []
    for state in states[:decisions]:
        start = time.perf_counter()
        q.candidates[q.greedy(state)]
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times), 1e3 * statistics.quantiles(times, n=100)[98], len(q.candidates)


def timed_ms(calls) -> tuple[float, float]:
    """Median and p99 (ms) of calling each of ``calls`` (zero-argument functions) once."""
    times = []
    for call in calls:
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times), 1e3 * statistics.quantiles(times, n=100)[98]


SCHEDULES = REPO_ROOT / "ros_ws/src/hopper_bringup/hopper_bringup/schedules"


def schedule_latency_ms(decisions: int = 2000, seed: int = 0, name: str = "demo.npz") -> tuple[float, float, int]:
    """One decision of a shipped schedule (the tree-FQI demo's: features, Q of every candidate, the choice over the
    baseline; an imitation's: features, what lies ahead if it reads it, the forest's gains; a mode schedule's: its
    tests on what it is told, a row of its table): median, p99 and the candidates (0: none)."""
    from hopper_core.learning.fqi import load_schedule

    policy = load_schedule(SCHEDULES / name)
    median, p99 = timed_ms(decisions_of(policy, decisions, seed))
    return median, p99, len(policy.q.candidates) if hasattr(policy, "q") else 0


def decisions_of(policy, decisions: int, seed: int) -> list:
    """``decisions`` calls of ``policy.choose_ahead`` on random states, commands and lookahead values."""
    import numpy as np

    rng = np.random.default_rng(seed)
    states = rng.normal(scale=[0.3, 0.3, 0.1, 0.1, 0.2, 0.2], size=(decisions, 6))
    commands = rng.uniform(0.0, 1.2, size=(decisions, 2))
    ahead = np.column_stack([rng.normal(scale=0.3, size=(decisions, 4)), rng.uniform(-0.06, 0.06, (decisions, 3)),
                             rng.choice([0.0, -0.85], size=(decisions, 4))])  # command changes, heights, frictions
    return [lambda s=s, c=c, a=a: policy.choose_ahead(s, 1, (c[0], c[1]), tuple(a))
            for s, c, a in zip(states, commands, ahead, strict=True)]


def bandit_latency_ms(decisions: int = 2000, episodes: int = 200, seed: int = 0) -> tuple[float, float, float, float]:
    """The table bandit from the shipped ground tables: one decision (its tests on what it is told, every table's
    row) and its step between episodes (the return in, the next table drawn): medians and p99s."""
    import numpy as np

    from hopper_core.learning.table_bandit import ModeTableBandit

    bandit = ModeTableBandit.load(SCHEDULES / "ground-bandit.npz")
    bandit.begin_episode(0)
    decision = timed_ms(decisions_of(bandit, decisions, seed))
    rng = np.random.default_rng(seed)

    def step(episode: int) -> None:
        bandit.observe(bandit.current, float(rng.normal(549, 240)))
        bandit.begin_episode(episode)

    return (*decision, *timed_ms([lambda e=e: step(e) for e in range(1, episodes + 1)]))


def retune_latency_ms(episodes: int = 200, seed: int = 0) -> tuple[float, float]:
    """The episode retuner's learning step (one episode's return in, the next episode's gains out) with a
    pre-wear prior of 180 observations (the grid holds the hand-tuned gains) and up to ``episodes`` more: median
    and p99. Its per-bound decision is a lookup."""
    import numpy as np

    from hopper_core.learning.retune import RETUNE_GRID, EpisodeRetuner

    rng = np.random.default_rng(seed)
    retuner = EpisodeRetuner([(g, float(rng.normal(450, 30))) for g in RETUNE_GRID for _ in range(3)])
    return timed_ms([lambda: retuner.observe(retuner.gains, float(rng.normal(450, 30))) for _ in range(episodes)])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=7, help="timed repetitions after one warm-up")
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "bench" / "results" / "latest.json")
    args = parser.parse_args()
    if args.repetitions < 1:
        parser.error("--repetitions must be >= 1")
    config = EpisodeConfig()
    with HopperSim(config.robot) as sim:
        raw_rate(sim), loop_rate(sim, config)  # warm-up
        pairs = [(raw_rate(sim), loop_rate(sim, config)) for _ in range(args.repetitions)]  # interleaved
    raws = [raw for raw, _ in pairs]
    runs = [run for _, run in pairs]
    loops = [r for r in runs if r is not None]
    try:
        pybullet_version = importlib.metadata.version("pybullet")
    except importlib.metadata.PackageNotFoundError:
        pybullet_version = "unknown"
    if not loops:
        raise RuntimeError("every benchmark episode fell: no loop rate to report")
    raw, loop = statistics.median(raws), statistics.median(loops)
    decision_median, decision_p99, n_candidates = decision_latency_ms()
    schedule_median, schedule_p99, schedule_candidates = schedule_latency_ms()
    imitation_median, imitation_p99, _ = schedule_latency_ms(name="terrain-imitation.npz")
    ahead_median, ahead_p99, _ = schedule_latency_ms(name="speed-imitation.npz")
    modes_median, modes_p99, _ = schedule_latency_ms(name="ground-modes.npz")
    retune_median, retune_p99 = retune_latency_ms()
    bandit_median, bandit_p99, bandit_step_median, bandit_step_p99 = bandit_latency_ms()
    rt, frac = loop / config.robot.physics_rate_hz, loop / raw
    results = {
        "raw_steps_per_s": raw, "raw_steps_per_s_min": min(raws), "raw_steps_per_s_max": max(raws),
        "loop_steps_per_s": loop, "loop_steps_per_s_min": min(loops), "loop_steps_per_s_max": max(loops),
        "inprocess_realtime_factor": rt, "loop_fraction_of_raw": frac, "repetitions": args.repetitions,
        "decision_latency_median_ms": decision_median, "decision_latency_p99_ms": decision_p99,
        "decision_candidates": n_candidates,
        "schedule_decision_median_ms": schedule_median, "schedule_decision_p99_ms": schedule_p99,
        "schedule_candidates": schedule_candidates,
        "imitation_decision_median_ms": imitation_median, "imitation_decision_p99_ms": imitation_p99,
        "lookahead_imitation_decision_median_ms": ahead_median, "lookahead_imitation_decision_p99_ms": ahead_p99,
        "mode_schedule_decision_median_ms": modes_median, "mode_schedule_decision_p99_ms": modes_p99,
        "retune_update_median_ms": retune_median, "retune_update_p99_ms": retune_p99,
        "table_bandit_decision_median_ms": bandit_median, "table_bandit_decision_p99_ms": bandit_p99,
        "table_bandit_update_median_ms": bandit_step_median, "table_bandit_update_p99_ms": bandit_step_p99,
        "fallen_episodes": len(runs) - len(loops), "cpu_model": cpu_model(), "commit": commit(),
        "python": platform.python_version(), "pybullet_version": pybullet_version,
        "timestamp_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=2) + "\n")

    r = results
    print(f"hopper_core benchmark: single process (one core), median of {args.repetitions} after 1 warm-up")
    print(f"  {r['cpu_model']} | Python {r['python']} | pybullet {r['pybullet_version']} | {r['commit']}")
    print(f"  {'physics steps/s':<26}{'median':>9}{'min':>9}{'max':>9}")
    print(f"  {'raw stepSimulation':<26}{raw:>9.0f}{min(raws):>9.0f}{max(raws):>9.0f}")
    print(f"  {'full sim+controller loop':<26}{loop:>9.0f}{min(loops):>9.0f}{max(loops):>9.0f}"
          + (f"  ({r['fallen_episodes']} fallen episode(s) excluded)" if r["fallen_episodes"] else ""))
    verdict = {True: "PASS", False: "MISS"}
    print(f"  real-time factor {rt:6.1f}x  target >= {TARGET_REALTIME:.0f}x   {verdict[rt >= TARGET_REALTIME]}")
    print(f"  loop / raw       {frac:6.1%}  target >= {TARGET_FRACTION:.0%}  {verdict[frac >= TARGET_FRACTION]}")
    print(f"  greedy decision, N=200, {n_candidates} candidates: median {decision_median:.3f} ms, "
          f"p99 {decision_p99:.3f} ms  target p99 <= 1 ms  {verdict[decision_p99 <= 1.0]}")
    print(f"  tree-FQI schedule decision, {schedule_candidates} candidates: median {schedule_median:.3f} ms, "
          f"p99 {schedule_p99:.3f} ms  target p99 <= 1 ms  {verdict[schedule_p99 <= 1.0]}")
    print(f"  imitation schedule decision (terrain, looking ahead): median {imitation_median:.3f} ms, "
          f"p99 {imitation_p99:.3f} ms  target p99 <= 1 ms  {verdict[imitation_p99 <= 1.0]}")
    print(f"  imitation schedule decision (speed, looking ahead, leaves of 1): median {ahead_median:.3f} ms, "
          f"p99 {ahead_p99:.3f} ms  target p99 <= 1 ms  {verdict[ahead_p99 <= 1.0]}")
    print(f"  mode schedule decision (ground, told the friction ahead): median {modes_median:.3f} ms, "
          f"p99 {modes_p99:.3f} ms  target p99 <= 1 ms  {verdict[modes_p99 <= 1.0]}")
    print(f"  episode retuner (GP-UCB), its step between episodes: median {retune_median:.3f} ms, "
          f"p99 {retune_p99:.3f} ms (per bound: a lookup)")
    print(f"  table bandit decision (ground, 4 tables, told the friction ahead): median {bandit_median:.3f} ms, "
          f"p99 {bandit_p99:.3f} ms  target p99 <= 1 ms  {verdict[bandit_p99 <= 1.0]}; its step between episodes: "
          f"median {bandit_step_median:.3f} ms, p99 {bandit_step_p99:.3f} ms")
    print(f"  written to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
