"""The per-bound oracle's gap over the best fixed gains on every held-out episode of a scenario, not only the
subset ``make headroom`` plays (``n_oracle``, 60): what a captured fraction on all held-out episodes divides by.

    python tools/oracle_gap_all.py --scenario terrain --out results/scenarios/oracle_gap_terrain.json

Runs in chunks kept in the headroom's cache (``results/cache/headroom``), so a stopped run resumes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hopper_core.control.gains import Gains
from hopper_core.task.scenarios import SCENARIOS
from hopper_experiments.headroom import HeadroomConfig, Runner
from hopper_experiments.stats import bootstrap_ci


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="terrain", choices=sorted(SCENARIOS))
    parser.add_argument("--headroom", type=Path, default=Path("results/scenarios/headroom.json"))
    parser.add_argument("--cache", type=Path, default=Path("results/cache/headroom"))
    parser.add_argument("--chunk", type=int, default=60)
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    start = time.perf_counter()
    headroom = json.loads(args.headroom.read_text())["scenarios"][args.scenario]
    scenario, best, config = SCENARIOS[args.scenario], Gains(**headroom["best_fixed_gains"]), HeadroomConfig()
    runner = Runner(args.workers, args.cache)
    n = headroom["n_heldout"]
    fixed = runner.fixed(scenario, "heldout", range(n), [best])[0]
    oracle = []
    for first in range(0, n, args.chunk):
        oracle += runner.oracle(scenario, range(first, min(n, first + args.chunk)), best, config)
        print(f"{args.scenario}: the oracle on {len(oracle)} of {n} held-out episodes", flush=True)
    diff = bootstrap_ci(np.array([o.score for o in oracle]) - np.array([f.score for f in fixed]))
    out = {"scenario": args.scenario, "n_heldout": n, "best_fixed_gains": best.as_dict(),
           "oracle_scores": [o.score for o in oracle], "best_fixed_scores": [f.score for f in fixed],
           "oracle_falls": sum(o.fallen for o in oracle), "best_fixed_falls": sum(f.fallen for f in fixed),
           "diff_oracle_vs_best_fixed": diff.mean, "diff_ci_low": diff.low, "diff_ci_high": diff.high,
           "wall_s": round(time.perf_counter() - start, 1)}
    args.out.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    print(f"{args.scenario}: oracle minus best fixed on all {n} held-out episodes {diff.mean:+.2f} "
          f"[{diff.low:+.2f}, {diff.high:+.2f}] (falls {out['oracle_falls']} vs {out['best_fixed_falls']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
