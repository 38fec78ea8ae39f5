"""Cost of running the project's batches on Ray instead of the local process pool, on a 2-CPU local Ray instance.

Every experiment's batches go through ``hopper_core.task.parallel`` (``--backend local|ray``), so moving them
to Ray should cost next to nothing on the same machine, use both workers, and change no number. One fixed
batch is measured: ``evaluate(FixedGainsPolicy(HAND_TUNED), training_set(N))`` (N = ``--episodes``), through
``evaluation.run_jobs`` exactly as the experiments call it (its chunk sizes, its per-worker simulators):

* ``ray_speedup_2_workers``: episodes/s with ``workers=2`` over ``workers=1``, both on the same local Ray
  instance of 2 CPUs. Target >= 1.8.
* ``ray_overhead_fraction``: (Ray wall - local pool wall) / local pool wall, same batch, 2 workers each (the
  local pool forks its 2 workers afresh for every batch, as it does in the experiments). Target <= 0.05.
* ``ray_identical_to_local``: every Ray run gives the local pool's per-episode totals, fallen flags and
  step counts exactly (bit for bit).

The speedup cannot exceed what the machine gives two processes, so beside it ``cpu_scaling_2_processes`` is
measured in every repetition: a pure-Python CPU loop run in 1 process, then the same loop in each of 2 forked
processes at once, 2 x t1 / t2 (2.0 on two free cores; less where the 2 vCPUs share a physical core or the host
is busy). It is context, not a target.

What is and is not charged: Ray is started once (``ray_init_s``), then a small warm-up batch on 2 workers
starts the Ray worker processes, imports the project in them and opens each worker's PyBullet world; its wall
time on the fresh instance is ``ray_cold_start_s`` (the same small batch again, warm, is
``ray_warm_small_batch_s``, so the one-off cost is the difference). The timed runs then see warm workers, as
every batch after the first does in an experiment. They are repeated (``--repetitions``), interleaving local
pool and Ray (alternating which goes first) with the 1-worker Ray run after them; the figures are medians,
with min and max beside them.

The figures are merged into bench/results/latest.json (the keys written there before are kept). This is a
benchmark, not a test: it exits 0 whether the targets are met or missed, non-zero only on a crash.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import os
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition, training_set
from hopper_core.task.evaluation import Evaluation, evaluate
from hopper_core.task.parallel import Backend, using

REPO_ROOT = Path(__file__).resolve().parent.parent
RAY_CPUS = 2
TARGET_SPEEDUP = 1.8  # episodes/s, 2 Ray workers over 1
TARGET_OVERHEAD = 0.05  # (Ray wall - local pool wall) / local pool wall, 2 workers each
BURN_ITERATIONS = 10_000_000  # the CPU-scaling loop, about 0.5 s in one process


def burn(n: int) -> int:
    """A pure-Python CPU-bound loop (no memory traffic, no I/O)."""
    total = 0
    for i in range(n):
        total += i * i
    return total


def cpu_scaling(n: int = BURN_ITERATIONS) -> float:
    """2 x (the loop in 1 process) / (the loop in each of 2 forked processes at once): 2.0 on two free cores."""
    start = time.perf_counter()
    burn(n)
    one = time.perf_counter() - start
    # a pool that ends its processes by a sentinel, not SIGTERM (forked from the Ray driver, they have its handler)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
        list(pool.map(burn, [1000, 1000]))  # the processes are up before the clock starts
        start = time.perf_counter()
        list(pool.map(burn, [n, n]))
        two = time.perf_counter() - start
    return 2 * one / two


def timed(conditions: Sequence[InitialCondition], workers: int) -> tuple[float, Evaluation]:
    """Wall seconds of one ``evaluate`` of the hand-tuned gains on ``conditions`` (current backend), and its result."""
    start = time.perf_counter()
    evaluation = evaluate(FixedGainsPolicy(HAND_TUNED), conditions, workers=workers)
    return time.perf_counter() - start, evaluation


def same(a: Evaluation, b: Evaluation) -> bool:
    """Exactly the same per-episode outcomes (totals bit for bit, fallen flags, steps)."""
    return (np.array_equal(a.totals, b.totals) and np.array_equal(a.fallen, b.fallen)
            and np.array_equal(a.steps, b.steps))


def spread(prefix: str, values: Sequence[float]) -> dict[str, float]:
    """``prefix`` (the median), ``prefix_min`` and ``prefix_max``."""
    return {prefix: statistics.median(values), f"{prefix}_min": min(values), f"{prefix}_max": max(values)}


def measure(episodes: int, warmup: int, repetitions: int) -> dict[str, Any]:
    conditions = training_set(episodes)
    small = conditions[:warmup]
    local_s: list[float] = []
    ray2_s: list[float] = []
    ray1_s: list[float] = []
    scaling: list[float] = []
    local_evals: list[Evaluation] = []
    ray_evals: list[Evaluation] = []
    start = time.perf_counter()
    with using(Backend("ray", num_cpus=RAY_CPUS)):
        init_s = time.perf_counter() - start
        import ray

        cold_s, _ = timed(small, RAY_CPUS)  # starts the workers: imports, PyBullet worlds
        warm_small_s, _ = timed(small, RAY_CPUS)
        cluster_cpus = ray.cluster_resources().get("CPU", 0)
        for rep in range(repetitions):
            scaling.append(cpu_scaling())
            def run_local() -> None:
                with using(Backend("local")):
                    seconds, evaluation = timed(conditions, RAY_CPUS)
                local_s.append(seconds)
                local_evals.append(evaluation)

            def run_ray() -> None:
                seconds, evaluation = timed(conditions, RAY_CPUS)
                ray2_s.append(seconds)
                ray_evals.append(evaluation)

            for run in (run_local, run_ray) if rep % 2 == 0 else (run_ray, run_local):
                run()
            seconds, evaluation = timed(conditions, 1)
            ray1_s.append(seconds)
            ray_evals.append(evaluation)
        version = ray.__version__
    reference = local_evals[0]
    local, ray2, ray1 = statistics.median(local_s), statistics.median(ray2_s), statistics.median(ray1_s)
    return {
        "ray_speedup_2_workers": ray1 / ray2,
        "ray_overhead_fraction": (ray2 - local) / local,
        # the same fraction within each repetition (Ray and local pool run back to back), smallest and largest
        "ray_overhead_fraction_paired_min": min((r - lo) / lo for r, lo in zip(ray2_s, local_s, strict=True)),
        "ray_overhead_fraction_paired_max": max((r - lo) / lo for r, lo in zip(ray2_s, local_s, strict=True)),
        **spread("cpu_scaling_2_processes", scaling),
        "ray_identical_to_local": all(same(reference, e) for e in [*local_evals, *ray_evals]),
        **spread("ray_2w_wall_s", ray2_s), **spread("ray_1w_wall_s", ray1_s), **spread("local_2w_wall_s", local_s),
        "ray_2w_episodes_per_s": episodes / ray2, "ray_1w_episodes_per_s": episodes / ray1,
        "local_2w_episodes_per_s": episodes / local,
        "ray_init_s": init_s, "ray_cold_start_s": cold_s, "ray_warm_small_batch_s": warm_small_s,
        "ray_warmup_episodes": len(small), "ray_batch_episodes": episodes, "ray_repetitions": repetitions,
        "ray_batch_fall_rate": reference.fall_rate, "ray_batch_atr": reference.atr,
        "ray_cluster_cpus": cluster_cpus, "ray_version": version, "cpu_count": os.cpu_count(),
        "ray_timestamp_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def load_existing(path: Path) -> dict[str, Any]:
    """The results written earlier (by bench_core.py and bench_graph.py), {} if there are none."""
    if not path.exists():
        print(f"warning: {path} does not exist (run bench_core.py first); writing the Ray figures alone")
        return {}
    return json.loads(path.read_text())


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def report(r: dict[str, Any], wall_s: float, output: Path) -> None:
    n, reps = r["ray_batch_episodes"], r["ray_repetitions"]
    speedup, overhead = r["ray_speedup_2_workers"], r["ray_overhead_fraction"]
    print(f"hopper Ray benchmark: {n} episodes, local Ray {r['ray_version']} of {r['ray_cluster_cpus']:.0f} CPUs, "
          f"median of {reps} after a {r['ray_warmup_episodes']}-episode warm-up")
    print(f"  {'wall s':<22}{'median':>9}{'min':>9}{'max':>9}{'episodes/s':>12}")
    for label, key in (("local pool, 2 workers", "local_2w"), ("Ray, 2 workers", "ray_2w"),
                       ("Ray, 1 worker", "ray_1w")):
        print(f"  {label:<22}{r[key + '_wall_s']:>9.2f}{r[key + '_wall_s_min']:>9.2f}{r[key + '_wall_s_max']:>9.2f}"
              f"{r[key + '_episodes_per_s']:>12.2f}")
    print(f"  Ray start {r['ray_init_s']:.2f} s; first {r['ray_warmup_episodes']}-episode batch (cold) "
          f"{r['ray_cold_start_s']:.2f} s, warm {r['ray_warm_small_batch_s']:.2f} s")
    print(f"  speedup 2 / 1 Ray workers   {speedup:6.2f}x   target >= {TARGET_SPEEDUP}x   "
          f"{verdict(speedup >= TARGET_SPEEDUP)}")
    print(f"  machine: CPU loop, 2 / 1 processes {r['cpu_scaling_2_processes']:.2f}x "
          f"(min {r['cpu_scaling_2_processes_min']:.2f}, max {r['cpu_scaling_2_processes_max']:.2f}): "
          "the ceiling of the speedup here")
    print(f"  Ray overhead vs local pool  {overhead:+6.1%}   target <= {TARGET_OVERHEAD:.0%}    "
          f"{verdict(overhead <= TARGET_OVERHEAD)}   (per repetition {r['ray_overhead_fraction_paired_min']:+.1%}"
          f" .. {r['ray_overhead_fraction_paired_max']:+.1%})")
    print(f"  identical to the local pool {r['ray_identical_to_local']!s:>6}   "
          f"(totals, falls, steps of every run)  {verdict(r['ray_identical_to_local'])}")
    print(f"  benchmark wall time {wall_s:.0f} s; merged into {output}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=96, help="episodes in the timed batch")
    parser.add_argument("--warmup", type=int, default=8, help="episodes in the untimed warm-up batch")
    parser.add_argument("--repetitions", type=int, default=7,
                        help="timed repetitions of each run (3 of 160 episodes did not resolve 5%% here)")
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "bench" / "results" / "latest.json")
    args = parser.parse_args()
    if args.episodes < 2 or args.warmup < 2 or args.repetitions < 1:
        parser.error("--episodes and --warmup must be >= 2, --repetitions >= 1")
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # before Ray starts (parallel.py imports it only then)
    start = time.perf_counter()
    results = measure(args.episodes, args.warmup, args.repetitions)
    wall_s = time.perf_counter() - start
    merged = {**load_existing(args.output), **results, "ray_bench_wall_s": wall_s}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(merged, indent=2) + "\n")
    report(merged, wall_s, args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
