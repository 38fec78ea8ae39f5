"""Online learning over whole episodes through the real three-process graph on a scenario, against the same learner
in-process: the returns must be the same, episode for episode.

    python bench/bench_episodes_graph.py [--policy retune] [--episodes 200] [--scenario push]
    python bench/bench_episodes_graph.py --policy table_bandit --scenario ground

The graph runs in lockstep on a reserved DDS domain, the simulation on the scenario's training episodes (episode e
is the split's episode e), the scheduler checkpointing after every episode, with ``policy: retune`` from the
hand-tuned gains alone (no prior sweep), or ``policy: table_bandit`` from the shipped ground tables
(``schedules/ground-bandit.npz``, seed 0). Then, in this process, the same learner through ``run_episode`` on the
same episodes, and the fixed gains it starts from on them (the hand-tuned ones; the bandit's first table, the best
fixed gains). Writes bench/results/<policy>_graph.json. About 8 minutes for 200 episodes of 8 s on this machine. Not
part of ``make bench``.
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

import hopper_bringup
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.learning.retune import EpisodeRetuner
from hopper_core.learning.table_bandit import ModeTableBandit
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import load_scenario
from hopper_ros import interfaces as hi

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
from tests.integration.graph_harness import running_graph, training_episodes  # noqa: E402

PRIOR_RETURN = 450.0  # the node's default retune_prior_return
SHIPPED_BANDIT = Path(hopper_bringup.__file__).parent / "schedules" / "ground-bandit.npz"
SCHEDULER = {"retune": {"policy": "retune", "retune_prior_return": PRIOR_RETURN},
             "table_bandit": {"policy": "table_bandit", "bandit_file": str(SHIPPED_BANDIT), "seed": 0}}
"""The scheduler's parameters per policy (besides its checkpoint)."""


def learner(policy: str) -> tuple[EpisodeRetuner | ModeTableBandit, Gains]:
    """The in-process replica of the node's learner, and the fixed gains it starts from."""
    if policy == "retune":
        return EpisodeRetuner([(HAND_TUNED, PRIOR_RETURN)]), HAND_TUNED
    bandit = ModeTableBandit.load(SHIPPED_BANDIT, seed=0)
    return bandit, Gains.from_array(bandit.tables[0].table[0])


def load_checkpoint(policy: str, path: Path) -> EpisodeRetuner | ModeTableBandit:
    return EpisodeRetuner.load(path) if policy == "retune" else ModeTableBandit.load(path)


def graph_returns(policy: str, scenario: str, episodes: int, checkpoint: Path) -> tuple[list[float], float]:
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

    overrides = training_episodes(scenario, episodes, {**SCHEDULER[policy], "checkpoint_path": str(checkpoint)})
    start = time.monotonic()
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, on_bound, hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: len(returns) >= episodes, 30.0 * episodes, f"{episodes} episodes")
    return [returns[e] for e in range(episodes)], time.monotonic() - start


def in_process(policy: str, scenario: str, episodes: int) -> tuple[list[float], list[float], Gains]:
    s = load_scenario(scenario)
    replica, fixed_gains = learner(policy)
    fixed: GainsPolicy = FixedGainsPolicy(fixed_gains)
    learned, baseline = [], []
    with HopperSim() as sim:
        for e in range(episodes):
            ic, config = s.episode("train", e)
            learned.append(run_episode(ic, replica, config, sim=sim, episode=e).total_reward)
            baseline.append(run_episode(ic, fixed, config, sim=sim, episode=e).total_reward)
    return learned, baseline, fixed_gains


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", choices=sorted(SCHEDULER), default="retune")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--scenario", default=None, help="default: push for retune, ground for table_bandit")
    parser.add_argument("--output", type=Path, default=None, help="default: bench/results/<policy>_graph.json")
    args = parser.parse_args()
    scenario = args.scenario or {"retune": "push", "table_bandit": "ground"}[args.policy]
    output = args.output or REPO_ROOT / "bench" / "results" / f"{args.policy}_graph.json"
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory(prefix=f"{args.policy}_graph_") as tmp:
        graph, wall = graph_returns(args.policy, scenario, args.episodes, Path(tmp) / "learner.npz")
        resumed = load_checkpoint(args.policy, Path(tmp) / "learner.npz")
    replica, fixed, fixed_gains = in_process(args.policy, scenario, args.episodes)
    diff = np.abs(np.array(graph) - np.array(replica))
    n = args.episodes
    out = {"policy": args.policy, "scenario": scenario, "episodes": n, "wall_s": round(wall, 1),
           "max_abs_return_difference_graph_vs_in_process": float(diff.max()),
           "identical_to_in_process": bool(diff.max() <= 1e-6), "checkpoint_episodes": resumed.episodes,
           "fixed_gains": fixed_gains.as_dict(), "mean_return_graph": float(np.mean(graph)),
           "mean_return_fixed": float(np.mean(fixed)), "mean_return_graph_last_50": float(np.mean(graph[-50:])),
           "mean_return_fixed_last_50": float(np.mean(fixed[-50:])),
           "returns_graph": graph, "returns_in_process": replica, "returns_fixed": fixed}
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{args.policy} through the graph, {n} episodes of {scenario} in {wall:.0f} s: identical to in-process "
          f"{out['identical_to_in_process']} (max difference {diff.max():.2e}); mean return {np.mean(graph):.1f} "
          f"(last 50: {np.mean(graph[-50:]):.1f}) against the fixed gains {fixed_gains}: {np.mean(fixed):.1f} "
          f"(last 50: {np.mean(fixed[-50:]):.1f}); the checkpoint has {resumed.episodes} episodes")
    return 0 if out["identical_to_in_process"] and resumed.episodes == n else 1


if __name__ == "__main__":
    raise SystemExit(main())
