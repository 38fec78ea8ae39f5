"""How the online learner's defaults were chosen: kernel scalings, update rules and step sizes side by side.

Each setting learns from scratch, in-process, on training starts 0..E-1 in order (seed 0, N kernels, a warm-up of
W bounds); the hand-tuned gains run the same episodes. Per setting: the largest |Q_i| at the end, the mean |TD
error| over the first and last 20 episodes, the mean return (and falls) over the last 50 episodes while
learning, and the greedy schedule's ATR on the 30 test starts. A setting that diverges is reported as such.
Prints a Markdown table (docs/learning.md keeps it with this command).
Usage: .venv/bin/python tools/online_settings.py [--episodes E] [--kernels N] [--warmup W] [--workers K]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.online import LearnerConfig, LearnerDivergedError, OnlineLearner
from hopper_core.learning.qfunction import GreedyQPolicy
from hopper_core.robot.initial_conditions import test_set, training_set
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.evaluation import evaluate

SETTINGS = {  # label: LearnerConfig overrides
    "partition, report's rule, alpha 1": {"alpha": 1.0},
    "partition, report's rule, alpha 5": {"alpha": 5.0},
    "partition, report's rule, alpha 10 (default)": {},
    "partition, report's rule, alpha 20": {"alpha": 20.0},
    "partition, report's rule, alpha 40": {"alpha": 40.0},
    "report constant, report's rule, alpha 0.5": {"kernel_norm": "report", "alpha": 0.5},
    "none, semi-gradient, alpha 0.005": {"kernel_norm": "none", "rule": "semi_gradient", "alpha": 0.005},
    "none, report's rule, alpha 0.5": {"kernel_norm": "none", "alpha": 0.5},
    "partition, Q-learning, alpha 10": {"algorithm": "q_learning"},
    "partition, gamma^tau 0.998, alpha 10": {"per_step_discount": True, "gamma": 0.998},
}


def learn(label: str, episodes: int, kernels: int, warmup: int) -> dict:
    config = LearnerConfig(n_kernels=kernels, warmup_bounds=warmup, seed=0, **SETTINGS[label])
    learner = OnlineLearner(config)
    returns, falls = [], []
    try:
        with HopperSim() as sim:
            for episode, ic in enumerate(training_set(episodes)):
                result = run_episode(ic, learner, sim=sim, episode=episode)
                returns.append(result.total_reward)
                falls.append(result.fallen)
    except LearnerDivergedError:
        return {"label": label, "diverged_at": len(returns)}
    td = [s.mean_abs_td_error for s in learner.history if s.updates]
    test = evaluate(GreedyQPolicy(learner.q), test_set())
    return {"label": label, "max_q": float(np.max(np.abs(learner.q.weights))), "td_first": float(np.mean(td[:20])),
            "td_last": float(np.mean(td[-20:])), "return_last": float(np.mean(returns[-50:])),
            "falls_last": float(np.mean(falls[-50:])), "test_atr": test.atr, "test_falls": int(sum(test.fallen))}


def hand_tuned(episodes: int) -> dict:
    results = [run_episode(ic, FixedGainsPolicy()) for ic in training_set(episodes)[-50:]]
    test = evaluate(FixedGainsPolicy(), test_set())
    return {"return_last": float(np.mean([r.total_reward for r in results])),
            "falls_last": float(np.mean([r.fallen for r in results])), "test_atr": test.atr,
            "test_falls": int(sum(test.fallen))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--kernels", type=int, default=200)
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        base = pool.submit(hand_tuned, args.episodes)
        rows = list(pool.map(learn, SETTINGS, *zip(*[(args.episodes, args.kernels, args.warmup)] * len(SETTINGS),
                                                      strict=True)))
        hand = base.result()
    n = args.episodes
    print(f"Online learner settings: training starts 0-{n - 1} in order, seed 0, N = {args.kernels}, warm-up "
          f"{args.warmup} bounds; hand-tuned gains on episodes {n - 50}-{n - 1}: {hand['return_last']:.1f} "
          f"({100 * hand['falls_last']:.0f}% falls), test ATR {hand['test_atr']:.1f} ({hand['test_falls']} falls in "
          f"30). Wall time {(time.perf_counter() - start) / 60:.1f} min.\n")
    print(f"| setting | max abs Q_i | mean abs TD, first -> last 20 episodes | return, episodes {n - 50}-{n - 1} "
          "(falls) | greedy test ATR (falls in 30) |")
    print("|---|---:|---|---:|---:|")
    for r in rows:
        if "diverged_at" in r:
            print(f"| {r['label']} | diverged (an update refused) in episode {r['diverged_at']} | | | |")
            continue
        print(f"| {r['label']} | {r['max_q']:.1f} | {r['td_first']:.1f} -> {r['td_last']:.1f} | "
              f"{r['return_last']:.1f} ({100 * r['falls_last']:.0f}%) | {r['test_atr']:.1f} ({r['test_falls']}) |")


if __name__ == "__main__":
    main()
