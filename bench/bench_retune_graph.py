"""Online retuning (policy retune, GP-UCB over episodes) through the real three-process graph on a scenario, against
the same learner in-process: the returns must be the same, episode for episode.

    python bench/bench_retune_graph.py [--episodes 200] [--scenario push]

The graph runs in lockstep on a reserved DDS domain, the simulation on the scenario's training episodes (episode e
is the split's episode e), the scheduler with ``policy: retune`` from the hand-tuned gains alone (no prior sweep),
checkpointing after every episode. Then, in this process, the same retuner through ``run_episode`` on the same
episodes, and the hand-tuned gains on them. Writes bench/results/retune_graph.json. About 8 minutes for 200
episodes of 8 s on this machine. Not part of ``make bench``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from std_msgs.msg import Float64MultiArray

from hopper_core.control.gains import HAND_TUNED
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.learning.retune import EpisodeRetuner
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import load_scenario
from hopper_ros import interfaces as hi

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
from tests.integration.graph_harness import running_graph  # noqa: E402

PRIOR_RETURN = 450.0  # the node's default retune_prior_return


def graph_returns(scenario: str, episodes: int, checkpoint: Path) -> tuple[list[float], float]:
    sums: dict[int, float] = {}
    returns: dict[int, float] = {}

    def on_bound(msg: Float64MultiArray) -> None:
        b = hi.BoundMessage.from_msg(msg)
        sums[b.episode] = sums.get(b.episode, 0.0) + b.reward
        if b.done:
            returns[b.episode] = sums.pop(b.episode)
            if len(returns) % 20 == 0:
                print(f"  {len(returns)} episodes, mean of the last 20 {np.mean(list(returns.values())[-20:]):.1f}",
                      flush=True)

    overrides = {"hopper_sim": {"episodes": episodes, "scenario": scenario, "scenario_split": "train",
                                "conditions": "train", "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0, "cmd_vel_mode": "stamped"},
                 "q_scheduler": {"policy": "retune", "checkpoint_path": str(checkpoint),
                                 "retune_prior_return": PRIOR_RETURN}}
    start = time.monotonic()
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, on_bound, hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: len(returns) >= episodes, 30.0 * episodes, f"{episodes} episodes")
    return [returns[e] for e in range(episodes)], time.monotonic() - start


def in_process(scenario: str, episodes: int) -> tuple[list[float], list[float]]:
    s = load_scenario(scenario)
    retuner = EpisodeRetuner([(HAND_TUNED, PRIOR_RETURN)])
    learned, hand = [], []
    with HopperSim() as sim:
        for e in range(episodes):
            ic, config = s.episode("train", e)
            learned.append(run_episode(ic, retuner, config, sim=sim, episode=e).total_reward)
            hand.append(run_episode(ic, FixedGainsPolicy(HAND_TUNED), config, sim=sim, episode=e).total_reward)
    return learned, hand


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--scenario", default="push")
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "bench" / "results" / "retune_graph.json")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory(prefix="retune_graph_") as tmp:
        graph, wall = graph_returns(args.scenario, args.episodes, Path(tmp) / "retuner.npz")
        resumed = EpisodeRetuner.load(Path(tmp) / "retuner.npz")
    replica, hand = in_process(args.scenario, args.episodes)
    diff = np.abs(np.array(graph) - np.array(replica))
    n = args.episodes
    out = {"scenario": args.scenario, "episodes": n, "wall_s": round(wall, 1),
           "max_abs_return_difference_graph_vs_in_process": float(diff.max()),
           "identical_to_in_process": bool(diff.max() <= 1e-6), "checkpoint_episodes": resumed.episodes,
           "mean_return_graph": float(np.mean(graph)), "mean_return_hand_tuned": float(np.mean(hand)),
           "mean_return_graph_last_50": float(np.mean(graph[-50:])),
           "mean_return_hand_tuned_last_50": float(np.mean(hand[-50:])),
           "returns_graph": graph, "returns_in_process": replica, "returns_hand_tuned": hand}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1) + "\n")
    print(f"retune through the graph, {n} episodes of {args.scenario} in {wall:.0f} s: identical to in-process "
          f"{out['identical_to_in_process']} (max difference {diff.max():.2e}); mean return {np.mean(graph):.1f} "
          f"(last 50: {np.mean(graph[-50:]):.1f}) against the hand-tuned {np.mean(hand):.1f} (last 50: "
          f"{np.mean(hand[-50:]):.1f}); the checkpoint has {resumed.episodes} episodes")
    return 0 if out["identical_to_in_process"] and resumed.episodes == n else 1


if __name__ == "__main__":
    raise SystemExit(main())
