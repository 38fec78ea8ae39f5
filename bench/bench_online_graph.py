"""Online SARSA through the real three-process graph: episode return as the scheduler learns, vs the hand-tuned gains.

The graph runs in lockstep on a reserved DDS domain (localhost), the simulation on the training conditions
(``conditions: train``: episode e runs training condition e), the scheduler with ``policy: learning`` and its
defaults (N = 200 kernels after a warm-up of 300 random bounds). An observer takes /hopper/bound (returns and
falls, as the simulation reports them), /hopper/scheduler/stats (epsilon, TD error, updates) and /diagnostics
(gains timeouts: a decision the scheduler answered late would make the run differ from the in-process one).

Then, in this process:

* the hand-tuned level, honestly: ``evaluate(FixedGainsPolicy(HAND_TUNED), training_set(N))``, the same
  conditions in the same order;
* the same learner run in-process through ``run_episode`` (``--no-replica`` skips it): in lockstep the graph
  must give the very same per-episode returns;
* the greedy policy of the final checkpoint on the 30 test conditions, beside the hand-tuned test ATR.

Writes bench/results/online_graph.json and online_graph.png (return vs episode, 20-episode moving averages of
the learner and of the hand-tuned gains on the same conditions). About 5 minutes of wall time for 200 episodes
on this machine; run it in the background. Not part of ``make bench``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.online import LearnerConfig, OnlineLearner
from hopper_core.learning.qfunction import GreedyQPolicy, RBFQFunction
from hopper_core.robot.initial_conditions import test_set, training_set
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_core.task.evaluation import evaluate
from hopper_ros import interfaces as hi

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
from tests.integration.graph_harness import running_graph  # noqa: E402

WINDOW = 20  # episodes in a moving average and in the first/last summaries


class Run:
    """What the observer saw, per episode."""

    def __init__(self) -> None:
        self.returns: dict[int, float] = {}
        self.fallen: dict[int, bool] = {}
        self.stats: dict[int, hi.SchedulerStatsMessage] = {}
        self.counters: dict[str, int] = {}
        self.started: float | None = None
        self.ended: float | None = None
        self.sim_s = 0.0
        self._sums: dict[int, float] = {}

    def on_bound(self, msg: Float64MultiArray) -> None:
        b = hi.BoundMessage.from_msg(msg)
        self.started = self.started or time.monotonic()
        self._sums[b.episode] = self._sums.get(b.episode, 0.0) + b.reward
        if b.done:
            self.returns[b.episode], self.fallen[b.episode] = self._sums.pop(b.episode), b.fallen
            self.sim_s += b.time_ns * 1e-9
            self.ended = time.monotonic()

    def on_stats(self, msg: Float64MultiArray) -> None:
        s = hi.SchedulerStatsMessage.from_msg(msg)
        self.stats[s.episode] = s
        if (s.episode + 1) % 10 == 0:
            recent = [self.returns[e] for e in range(s.episode - 9, s.episode + 1) if e in self.returns]
            print(f"  episode {s.episode + 1}: mean return of the last 10 {np.mean(recent):.1f}, epsilon "
                  f"{s.epsilon:.3f}, mean |TD| {s.mean_abs_td_error:.1f}{' (warming up)' if s.warming_up else ''}, "
                  f"{(time.monotonic() - (self.started or 0)):.0f} s", flush=True)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == hi.SIM_NODE:
                self.counters = {kv.key: int(kv.value) for kv in status.values}

    def complete(self, episodes: int) -> bool:
        return (len(self.returns) >= episodes and len(self.stats) >= episodes
                and self.counters.get("episodes", 0) >= episodes)


def run_graph(episodes: int, scheduler: dict[str, Any], checkpoint: Path, timeout: float) -> Run:
    run = Run()
    overrides = {"hopper_sim": {"conditions": "train", "episodes": episodes},
                 "q_scheduler": {"policy": "learning", "checkpoint_path": str(checkpoint), **scheduler}}
    with running_graph(overrides) as (_graph, observer, _config):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, run.on_bound, hi.BOUND_QOS)
        node.create_subscription(Float64MultiArray, hi.SCHEDULER_STATS_TOPIC, run.on_stats, hi.SCHEDULER_STATS_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", run.on_diagnostics, 10)
        observer.start_sim()
        observer.wait_for(lambda: run.complete(episodes), timeout, f"{episodes} episodes")
    return run


def in_process_replica(episodes: int, config: LearnerConfig) -> list[float]:
    learner = OnlineLearner(config)
    with HopperSim() as sim:
        for episode, ic in enumerate(training_set(episodes)):
            run_episode(ic, learner, EpisodeConfig(), sim=sim, episode=episode)
    return [s.total_reward for s in learner.history]


def moving_average(x: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    n = np.arange(1, len(x) + 1)
    lo = np.maximum(0, n - window)
    return (c[n] - c[lo]) / (n - lo)


def plot(path: Path, returns: np.ndarray, fallen: np.ndarray, hand: np.ndarray, warmup_episodes: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = np.arange(len(returns))
    fig, (ax, low) = plt.subplots(2, 1, figsize=(9, 6.4), dpi=120, sharex=True, height_ratios=(3, 1.3))
    for a in (ax, low):
        a.axvspan(-0.5, warmup_episodes - 0.5, color="0.92", label="warm-up (random gains)" if a is ax else None)
    ax.scatter(episodes[~fallen], returns[~fallen], s=8, color="tab:blue", alpha=0.45, label="episode return")
    ax.scatter(episodes[fallen], returns[fallen], s=14, marker="x", color="tab:red", label="episode with a fall")
    ax.plot(episodes, moving_average(returns), color="tab:blue", lw=2, label=f"online SARSA, {WINDOW}-episode mean")
    ax.plot(episodes, moving_average(hand), color="k", lw=1.5, ls="--",
            label=f"hand-tuned gains, same conditions, {WINDOW}-episode mean")
    ax.axhline(hand.mean(), color="0.4", lw=1, ls=":", label=f"hand-tuned mean over all {len(hand)}: {hand.mean():.1f}")
    ax.set_ylabel("episode return (max 500)")
    ax.set_title("Online SARSA of the gains through the ROS 2 graph (lockstep)")
    ax.set_ylim(bottom=max(0.0, min(returns.min(), hand.min()) - 20), top=510)
    ax.legend(loc="center left", fontsize=8)  # the empty band between the falls and the upright returns
    low.plot(episodes, np.cumsum(returns - hand), color="tab:blue")
    low.axhline(0.0, color="k", lw=0.8)
    low.set_ylabel("cumulative return\nminus hand-tuned")
    low.set_xlabel("episode (training condition)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def summarise(returns: np.ndarray, fallen: np.ndarray, hand: np.ndarray, hand_fallen: np.ndarray,
              warmup_episodes: int) -> dict[str, float]:
    first, last = slice(0, WINDOW), slice(len(returns) - WINDOW, len(returns))
    after = slice(warmup_episodes, warmup_episodes + WINDOW)
    return {
        "mean_return_first_20": float(returns[first].mean()), "fall_rate_first_20": float(fallen[first].mean()),
        "mean_return_first_20_after_warmup": float(returns[after].mean()),
        "fall_rate_first_20_after_warmup": float(fallen[after].mean()),
        "mean_return_last_20": float(returns[last].mean()), "fall_rate_last_20": float(fallen[last].mean()),
        "hand_tuned_mean_return": float(hand.mean()), "hand_tuned_fall_rate": float(hand_fallen.mean()),
        "hand_tuned_first_20": float(hand[first].mean()), "hand_tuned_last_20": float(hand[last].mean()),
        "hand_tuned_first_20_after_warmup": float(hand[after].mean()),
        "mean_return_all": float(returns.mean()), "fall_rate_all": float(fallen.mean()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--n-kernels", type=int, default=LearnerConfig.n_kernels)
    parser.add_argument("--warmup-bounds", type=int, default=LearnerConfig.warmup_bounds)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-replica", action="store_true", help="skip the in-process run of the same learner")
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "bench" / "results" / "online_graph.json")
    args = parser.parse_args()
    if args.episodes < 2 * WINDOW:
        parser.error(f"--episodes must be >= {2 * WINDOW}")
    signal.signal(signal.SIGTERM, lambda _sig, _frame: sys.exit(128 + signal.SIGTERM))  # run the clean-ups
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    config = LearnerConfig(n_kernels=args.n_kernels, warmup_bounds=args.warmup_bounds, seed=args.seed)
    scheduler = {"n_kernels": args.n_kernels, "warmup_bounds": args.warmup_bounds, "seed": args.seed}
    print(f"online SARSA through the graph: {args.episodes} episodes on the training conditions, {config}")
    with tempfile.TemporaryDirectory(prefix="online_graph_") as tmp:
        checkpoint = Path(tmp) / "online_q.npz"
        start = time.monotonic()
        run = run_graph(args.episodes, scheduler, checkpoint, timeout=max(900.0, 10.0 * args.episodes))
        wall_total = time.monotonic() - start
        final_q = RBFQFunction.load(checkpoint)
    n = args.episodes
    returns = np.array([run.returns[e] for e in range(n)])
    fallen = np.array([run.fallen[e] for e in range(n)])
    stats = [run.stats[e] for e in range(n)]
    warmup_episodes = sum(s.warming_up for s in stats)
    print("hand-tuned gains on the same conditions (in-process) ...", flush=True)
    hand_eval = evaluate(FixedGainsPolicy(HAND_TUNED), training_set(n))
    hand, hand_fallen = hand_eval.totals, hand_eval.fallen
    print("greedy policy of the final Q-function and the hand-tuned gains on the test set ...", flush=True)
    greedy_test = evaluate(GreedyQPolicy(final_q), test_set())
    hand_test = evaluate(FixedGainsPolicy(HAND_TUNED), test_set())
    replica_diff = None
    if not args.no_replica:
        print("the same learner in-process ...", flush=True)
        replica = np.array(in_process_replica(n, config))
        replica_diff = float(np.max(np.abs(replica - returns)))
    summary = summarise(returns, fallen, hand, hand_fallen, warmup_episodes)
    summary.update({
        "episodes": n, "warmup_episodes": warmup_episodes, "graph_wall_s": (run.ended or 0) - (run.started or 0),
        "wall_total_s": wall_total, "sim_s": run.sim_s, "gains_timeouts": run.counters.get("gains_timeouts"),
        "command_timeouts": run.counters.get("command_timeouts"),
        "greedy_final_q_test_atr": greedy_test.atr, "greedy_final_q_test_falls": int(greedy_test.fallen.sum()),
        "hand_tuned_test_atr": hand_test.atr, "hand_tuned_test_falls": int(hand_test.fallen.sum()),
        "graph_vs_in_process_max_abs_return_difference": replica_diff,
        "final_total_updates": stats[-1].total_bounds_learned, "final_epsilon": stats[-1].epsilon,
    })
    result = {
        "description": "online SARSA of the gains through the lockstep ROS 2 graph, training conditions 0..N-1",
        "learner": {k: (list(v) if isinstance(v, tuple) else v) for k, v in config.__dict__.items()},
        "summary": summary,
        "per_episode": {
            "return": returns.tolist(), "fallen": fallen.tolist(), "epsilon": [s.epsilon for s in stats],
            "mean_abs_td_error": [s.mean_abs_td_error for s in stats],
            "bounds_learned": [s.bounds_learned for s in stats], "warming_up": [s.warming_up for s in stats],
            "hand_tuned_return": hand.tolist(), "hand_tuned_fallen": hand_fallen.tolist(),
        },
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    plot(args.output.with_suffix(".png"), returns, fallen, hand, warmup_episodes)
    s = summary
    print(f"episodes {n} ({warmup_episodes} of warm-up), graph wall time {s['graph_wall_s']:.0f} s "
          f"({s['sim_s'] / s['graph_wall_s']:.1f}x real time), gains timeouts {s['gains_timeouts']}")
    print(f"  mean return, first {WINDOW}: {s['mean_return_first_20']:.1f} (falls {s['fall_rate_first_20']:.0%}); "
          f"first {WINDOW} after warm-up: {s['mean_return_first_20_after_warmup']:.1f} "
          f"(falls {s['fall_rate_first_20_after_warmup']:.0%}); last {WINDOW}: {s['mean_return_last_20']:.1f} "
          f"(falls {s['fall_rate_last_20']:.0%})")
    print(f"  hand-tuned on the same conditions: all {s['hand_tuned_mean_return']:.1f} "
          f"(falls {s['hand_tuned_fall_rate']:.0%}), first {WINDOW} {s['hand_tuned_first_20']:.1f}, first {WINDOW} "
          f"after warm-up {s['hand_tuned_first_20_after_warmup']:.1f}, last {WINDOW} {s['hand_tuned_last_20']:.1f}")
    print(f"  greedy final Q on the test set: ATR {greedy_test.atr:.2f}, {int(greedy_test.fallen.sum())} falls; "
          f"hand-tuned {hand_test.atr:.2f}, {int(hand_test.fallen.sum())} falls")
    if replica_diff is not None:
        print(f"  graph vs in-process, largest per-episode return difference: {replica_diff:.3g}")
    print(f"  wrote {args.output} and {args.output.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
