"""How much room is there for a gain schedule on this robot? A grid of fixed gains scored on every test start.

An analysis, not a method: it looks at the test set to choose, which no learner may do. For each of the 30
test starts it finds the best gains of the grid *for that start* (an oracle that knows the start and keeps
its gains for the whole episode) and compares that with the single best gains of the grid and with the
hand-tuned gains. If the per-start oracle is far above the best single gains, choosing gains by state can
pay; if the hand-tuned falls cannot be avoided by any gains of the grid, no schedule over these gains avoids
them either (a per-bound schedule may still switch within an episode, which this does not try).
Prints a Markdown summary (docs/learning.md quotes it) and writes results/headroom/summary.json.
Usage: .venv/bin/python tools/schedule_headroom.py [--workers W] [--out DIR]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time
from pathlib import Path

import numpy as np

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.task.evaluation import evaluate_many

K_FOOT = (0.03, 0.05, 0.08, 0.1, 0.12, 0.15)
KP_ATT = (10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0)
KD_ATT = (0.05, 0.1, 0.3, 0.6)


def grid() -> list[Gains]:
    """The gains scored: 168 vectors around the hand-tuned ones (which are on the grid)."""
    return [Gains(*g) for g in itertools.product(K_FOOT, KP_ATT, KD_ATT)]


def headroom(totals: np.ndarray, fallen: np.ndarray, gains: list[Gains]) -> dict[str, float | int | str]:
    """Summary of a (gains x starts) table of episode totals and falls."""
    hand = gains.index(HAND_TUNED)
    best = int(np.argmax(totals.mean(axis=1)))
    oracle = totals.max(axis=0)
    hand_falls = fallen[hand]
    return {
        "starts": totals.shape[1], "gain_vectors": totals.shape[0],
        "atr_hand_tuned": float(totals[hand].mean()), "falls_hand_tuned": int(hand_falls.sum()),
        "atr_best_fixed_on_grid": float(totals[best].mean()), "falls_best_fixed_on_grid": int(fallen[best].sum()),
        "best_fixed_on_grid": gains[best].as_dict(),
        "atr_per_start_oracle": float(oracle.mean()),
        "falls_per_start_oracle": int(fallen[np.argmax(totals, axis=0), np.arange(totals.shape[1])].sum()),
        "starts_where_every_gain_vector_falls": int(fallen.all(axis=0).sum()),
        "hand_tuned_falls_avoidable": int((hand_falls & ~fallen.all(axis=0)).sum()),
        "oracle_minus_hand_tuned_on_fall_starts": float((oracle - totals[hand])[hand_falls].sum() / totals.shape[1]),
        "oracle_minus_hand_tuned_elsewhere": float((oracle - totals[hand])[~hand_falls].sum() / totals.shape[1]),
        "gain_vectors_within_1_of_best": int((totals.mean(axis=1) >= totals[best].mean() - 1.0).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default="results/headroom")
    args = parser.parse_args()
    gains, starts = grid(), test_set()
    began = time.perf_counter()
    evaluations = evaluate_many([FixedGainsPolicy(g) for g in gains], starts, workers=args.workers,
                                progress="grid x test starts")
    totals = np.array([e.totals for e in evaluations])
    fallen = np.array([e.fallen for e in evaluations], dtype=bool)
    summary = {**headroom(totals, fallen, gains), "wall_s": round(time.perf_counter() - began, 1)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    np.savez(out / "grid_totals.npz", totals=totals, fallen=fallen, gains=np.array([g.as_array() for g in gains]))
    for key, value in summary.items():
        print(f"| {key} | {value:.1f} |" if isinstance(value, float) else f"| {key} | {value} |")


if __name__ == "__main__":
    main()
