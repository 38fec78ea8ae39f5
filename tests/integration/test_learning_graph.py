"""The learning scheduler in the live three-process graph: it schedules, learns, checkpoints, and resumes."""

from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from std_msgs.msg import Float64MultiArray

import hopper_bringup
from hopper_bringup import graph_tools
from hopper_bringup.launcher import find_executable
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.learning.baseline import StartBaseline
from hopper_core.learning.online import q_digest
from hopper_core.learning.qfunction import RBFQFunction
from hopper_core.learning.retune import EpisodeRetuner, RetuneConfig, sweep_prior
from hopper_core.learning.table_bandit import ModeTableBandit
from hopper_core.robot.initial_conditions import training_set
from hopper_core.task.episode import run_episode
from hopper_core.task.scenarios import SCENARIOS, Scenario
from hopper_ros import interfaces as hi

from .graph_harness import (
    NodeOutput,
    Observer,
    hopper_launch,
    launch_env,
    reserved_domain,
    running_graph,
    training_episodes,
    wait_for,
)

pytestmark = pytest.mark.integration
SHIPPED_BANDIT = Path(hopper_bringup.__file__).parent / "schedules" / "ground-bandit.npz"


def set_paused(observer: Observer, paused: bool) -> None:
    """Pause or resume the simulation between ticks (idempotent: repeated until an answer arrives)."""
    graph_tools.set_paused(observer.node, observer.spin, paused, timeout=60)


def test_learning_scheduler_learns_checkpoints_and_resumes_the_same_q(tmp_path):
    checkpoint = tmp_path / "online_q.npz"
    overrides = {
        "hopper_sim": {"conditions": "train", "episodes": 0},
        "q_scheduler": {"policy": "learning", "n_kernels": 10, "warmup_bounds": 20, "epsilon": 0.5, "seed": 4,
                        "checkpoint_path": str(checkpoint), "checkpoint_every_bounds": 5},
    }
    bounds: list[hi.BoundMessage] = []
    stats: list[hi.SchedulerStatsMessage] = []
    q_values: list[tuple[int, np.ndarray]] = []
    restarted: NodeOutput | None = None
    with running_graph(overrides) as (graph, observer, _config):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                 lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        node.create_subscription(Float64MultiArray, hi.SCHEDULER_STATS_TOPIC,
                                 lambda m: stats.append(hi.SchedulerStatsMessage.from_msg(m)), hi.SCHEDULER_STATS_QOS)
        node.create_subscription(Float64MultiArray, hi.Q_VALUES_TOPIC, lambda m: q_values.append(hi.msg_to_q_values(m)),
                                 hi.Q_VALUES_QOS)
        observer.start_sim()
        def episode_ended(episode: int) -> bool:
            return any(b.done and b.episode == episode for b in bounds)

        # stats and bounds are separate topics from separate processes: a stats message may overtake its episode's
        # last bound, so wait for both sides of every episode compared below
        observer.wait_for(lambda: sum(not s.warming_up for s in stats) >= 2 and checkpoint.exists()
                          and all(episode_ended(s.episode) for s in stats), 60,
                          "two learning episodes, their last bounds and a checkpoint")
        assert any("warm-up over: fitted 10 kernels" in line for line in graph.output)
        assert stats[0].warming_up and stats[0].epsilon == 1.0 and stats[0].bounds_learned == 0
        learned = [s for s in stats if not s.warming_up]
        assert all(s.bounds_learned > 0 and np.isfinite(s.mean_abs_td_error) for s in learned)
        assert [s.episode for s in stats] == list(range(len(stats)))
        for s in stats:  # the stats agree with what the simulation reported
            ended = next(b for b in bounds if b.done and b.episode == s.episode)
            assert s.fallen == ended.fallen
            assert s.total_reward == pytest.approx(sum(b.reward for b in bounds if b.episode == s.episode))
        learning_from = next(s.episode for s in learned)
        used = {tuple(b.gains.as_array()) for b in bounds if b.episode > learning_from and (b.bound > 0 or b.done)}
        assert len(used) > 1  # the gains change from bound to bound while learning
        # the Q-values of the candidates at each decision; the chosen row holds the gains then in force
        index = {id(b): i for i, b in enumerate(bounds)}
        decisions = [b for b in bounds if not b.done]
        offset = next(k for k in range(len(decisions)) if all(
            decisions[k + i].time_ns == stamp for i, (stamp, _) in enumerate(q_values[:len(decisions) - k])))
        checked = 0
        for decision, (_stamp, table) in zip(decisions[offset:], q_values, strict=False):
            assert table.shape == (11, 5) and table[:, 4].sum() == 1 and np.all(np.isfinite(table[:, 3]))
            after = index[id(decision)] + 1
            if after < len(bounds) and bounds[after].episode == decision.episode:
                assert tuple(table[table[:, 4] == 1][0, :3]) == tuple(bounds[after].gains.as_array())
                checked += 1
        assert checked >= 5

        # stop the scheduler with the simulation paused, check what it saved, start a new one on the same file
        set_paused(observer, True)
        scheduler = next(p for p in graph.launcher.procs if p.name == hi.SCHEDULER_NODE)
        os.killpg(scheduler.process.pid, signal.SIGINT)
        assert scheduler.process.wait(timeout=20) == 0
        wait_for(lambda: any("saved checkpoint" in line for line in scheduler.tail), 10, "the shutdown checkpoint")
        saved = RBFQFunction.load(checkpoint)
        saved_updates = int(float(saved.settings["online_total_updates"]))
        saved_seen = int(float(saved.settings["online_episodes_seen"]))
        assert saved_updates >= learned[-1].total_bounds_learned
        restarted = NodeOutput(scheduler.command, graph.launcher.env)
        try:
            wait_for(lambda: restarted.find(r"resumed from checkpoint") is not None, 30, "the scheduler to resume")
            resumed = restarted.find(r"Q_i digest (\w+), episodes_seen (\d+), updates (\d+)")
            assert resumed is not None, restarted.lines
            assert resumed.groups() == (q_digest(saved), str(saved_seen), str(saved_updates))
            wait_for(lambda: restarted.find(r"ready; policy") is not None, 30, "the new scheduler to be ready")
            before = len(stats)
            set_paused(observer, False)
            observer.wait_for(lambda: len(stats) >= before + 2, 60, "two episodes with the resumed scheduler")
            first = stats[before]
            assert first.episodes_seen == saved_seen + 1  # the learner's own count goes on
            assert first.total_bounds_learned >= saved_updates and not first.warming_up
        finally:
            code = restarted.stop()
        assert code == 0 and restarted.find("saved checkpoint") is not None
    final = RBFQFunction.load(checkpoint)
    assert int(float(final.settings["online_total_updates"])) > saved_updates
    assert np.array_equal(final.centres, saved.centres)  # the same Q-function, learned further
    assert not np.array_equal(final.weights, saved.weights)


def test_a_corrupt_checkpoint_is_moved_aside_and_learning_starts_over(tmp_path):
    checkpoint = tmp_path / "online_q.npz"
    checkpoint.write_bytes(b"garbage, not an npz")
    overrides = {
        "hopper_sim": {"conditions": "train", "episodes": 2},
        "q_scheduler": {"policy": "learning", "n_kernels": 10, "warmup_bounds": 10,
                        "checkpoint_path": str(checkpoint), "checkpoint_every_bounds": 3},
    }
    with running_graph(overrides) as (graph, observer, _config):
        observer.start_sim()
        observer.wait_for(lambda: any("episode 1: total reward" in line for line in graph.output), 60,
                          "two episodes")
        observer.wait_for(checkpoint.exists, 30, "a fresh checkpoint")
    errors = [line for line in graph.output if "checkpoint unusable" in line]
    assert len(errors) == 1 and "not a readable .npz file" in errors[0]
    aside = list(tmp_path.glob("online_q.npz.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == b"garbage, not an npz"  # kept, not overwritten
    assert RBFQFunction.load(checkpoint).n_kernels == 10


def small_q_file(path: Path) -> Path:
    """A small valid Q-function file (8 kernels over random data around the hand-tuned gains)."""
    rng = np.random.default_rng(0)
    states, actions = rng.normal(size=(60, 6)), HAND_TUNED.as_array() + rng.normal(scale=[0.02, 3.0, 0.05],
                                                                                     size=(60, 3))
    return RBFQFunction.fit(states, actions, n_kernels=8, seed=0).save(path)


def stopped_lone_scheduler(*params: str) -> NodeOutput:
    """The learning scheduler alone with ``-p`` params, run until it waits for bounds, then sent SIGTERM (what a
    service manager or `docker stop` sends)."""
    with reserved_domain() as domain:
        args = [str(find_executable("q_scheduler", "q_scheduler_node")), "--ros-args", "-p", "policy:=learning"]
        scheduler = NodeOutput([*args, *(a for p in params for a in ("-p", p))], launch_env(domain))
        try:
            wait_for(lambda: scheduler.find(r"waiting for /hopper/bound") is not None, 60, "the scheduler to start")
        finally:
            scheduler.stop(signal.SIGTERM)
    assert scheduler.process.returncode == 0, scheduler.lines
    assert not any("Traceback" in line for line in scheduler.lines), scheduler.lines
    return scheduler


def test_sigterm_of_a_learning_scheduler_writes_its_checkpoint_and_exits_cleanly(tmp_path):
    initial = small_q_file(tmp_path / "batch_q.npz")
    checkpoint = tmp_path / "run" / "online_q.npz"
    scheduler = stopped_lone_scheduler(f"initial_q_file:={initial}", f"checkpoint_path:={checkpoint}")
    assert scheduler.find(rf"saved checkpoint {re.escape(str(checkpoint))}") is not None, scheduler.lines
    assert q_digest(RBFQFunction.load(checkpoint)) == q_digest(RBFQFunction.load(initial))  # nothing to learn from


@pytest.mark.parametrize("damage, problem", [
    ("truncated", r"not a readable \.npz file"),
    ("version", "format version 99"),
    ("dimensions", "mismatched dimensions"),
])
def test_a_damaged_checkpoint_is_moved_aside_untouched_and_the_initial_q_is_used(tmp_path, damage, problem):
    initial = small_q_file(tmp_path / "batch_q.npz")
    checkpoint = tmp_path / "online_q.npz"
    good = small_q_file(tmp_path / "good.npz")
    if damage == "truncated":
        checkpoint.write_bytes(good.read_bytes()[:300])
    else:
        with np.load(good) as z:
            arrays = {k: z[k] for k in z.files}
        arrays.update({"version": np.array(99)} if damage == "version" else {"weights": np.zeros(5)})
        np.savez(checkpoint, **arrays)
    damaged = checkpoint.read_bytes()
    scheduler = stopped_lone_scheduler(f"initial_q_file:={initial}", f"checkpoint_path:={checkpoint}")
    errors = [line for line in scheduler.lines if "checkpoint unusable" in line]
    assert len(errors) == 1 and re.search(problem, errors[0]), scheduler.lines
    assert scheduler.find(r"learning from .*batch_q\.npz") is not None, scheduler.lines  # the documented fallback
    aside = list(tmp_path.glob("online_q.npz.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_bytes() == damaged  # kept as it was, never overwritten
    assert q_digest(RBFQFunction.load(checkpoint)) == q_digest(RBFQFunction.load(initial))  # a fresh checkpoint


def test_hopper_launch_learn_learns_online_and_leaves_a_checkpoint_shaped_by_set(tmp_path):
    checkpoint = tmp_path / "online_q.npz"
    sets = ["q_scheduler.n_kernels=50", "q_scheduler.n_kernels=10", "q_scheduler.warmup_bounds=10"]
    with hopper_launch(tmp_path, {}, "--learn", str(checkpoint), "--episodes", "3",
                       *(a for s in sets for a in ("--set", s))) as (launch, _config, _domain):
        output, _ = launch.communicate(timeout=180)
    assert launch.returncode == 0, output[-3000:]
    assert "learning from scratch: 10 warm-up bounds" in output, output[-3000:]
    assert f"episode 0: {training_set(1)[0]}" in output  # the training starts, not the test set
    q = RBFQFunction.load(checkpoint)
    assert q.n_kernels == 10  # the last --set of a parameter wins
    assert int(float(q.settings["online_episodes_seen"])) == 3


def test_hopper_launch_bandit_learns_ground_s_tables_and_a_second_launch_resumes_them(tmp_path):
    checkpoint = tmp_path / "bandit.npz"
    for launched, expected in ((1, "table bandit from"), (2, "table bandit resumed from checkpoint")):
        with hopper_launch(tmp_path, {}, "--bandit", str(checkpoint), "--episodes", "1") as (launch, _config, _):
            output, _ = launch.communicate(timeout=180)
        assert launch.returncode == 0, output[-3000:]
        assert expected in output, output[-3000:]
        assert ModeTableBandit.load(checkpoint).episodes == launched  # saved after every episode
    assert "training continues from start 1" in output  # the second launch plays the next training episode


def test_a_diverging_learner_stops_the_graph_with_one_line_and_leaves_its_checkpoint_as_it_was(tmp_path):
    """A checkpoint whose Q_i are already huge (finite: a valid file) resumed with an update that overshoots
    (alpha 1000, no step cap): within a few bounds an update would overflow. The scheduler refuses it, says why
    in one line and exits 2; the graph stops; the file on disk is the one it started from, still loadable."""
    q = RBFQFunction.load(small_q_file(tmp_path / "start.npz"))
    q.weights = np.full(q.n_kernels, 1e300)
    q.kernel_norm = "partition"
    checkpoint = q.save(tmp_path / "online_q.npz")
    good = checkpoint.read_bytes()
    sets = ["q_scheduler.alpha=1000.0", "q_scheduler.step_cap=0.0", "q_scheduler.checkpoint_every_bounds=0"]
    with hopper_launch(tmp_path, {}, "--learn", str(checkpoint), "--episodes", "20",
                       *(a for s in sets for a in ("--set", s))) as (launch, _config, _domain):
        output, _ = launch.communicate(timeout=180)
    assert launch.returncode == 2, output[-3000:]
    errors = [line for line in output.splitlines() if "error:" in line and line.startswith("[q_scheduler")]
    assert len(errors) == 1 and "q_scheduler: the Q-function diverged" in errors[0], output[-3000:]
    assert "is kept, nothing after it saved" in errors[0] and "Traceback" not in output
    assert "q_scheduler died (exit code 2)" in output
    assert checkpoint.read_bytes() == good  # no shutdown checkpoint after the refused update
    assert np.all(RBFQFunction.load(checkpoint).weights == 1e300)


def test_a_resumed_hopper_launch_learn_continues_with_the_training_starts_it_has_not_seen(tmp_path):
    checkpoint = tmp_path / "online_q.npz"
    sets = ["--set", "q_scheduler.n_kernels=5", "--set", "q_scheduler.warmup_bounds=5"]
    outputs = []
    for _ in range(2):
        with hopper_launch(tmp_path, {}, "--learn", str(checkpoint), "--episodes", "2", *sets) as (launch, _c, _d):
            output, _ = launch.communicate(timeout=180)
        assert launch.returncode == 0, output[-3000:]
        outputs.append(output)
    starts = training_set(4)
    assert f"episode 0: {starts[0]}" in outputs[0] and f"episode 1: {starts[1]}" in outputs[0]
    assert "its learner has begun 2 episodes; training continues from start 2" in outputs[1]
    assert f"episode 0: {starts[2]}" in outputs[1] and f"episode 1: {starts[3]}" in outputs[1]
    assert int(float(RBFQFunction.load(checkpoint).settings["online_episodes_seen"])) == 4


def episodes_learned(overrides: dict, episodes: int, checkpoint: Path, load) -> tuple[list[str], list[hi.BoundMessage],
                                                                                    list[np.ndarray]]:
    """Run the graph until ``episodes`` have ended and the checkpoint (read by ``load``) has learned them all: the
    nodes' output, every /hopper/bound message and every /hopper/scheduler/q_values table."""
    bounds: list[hi.BoundMessage] = []
    beliefs: list[np.ndarray] = []
    with running_graph(overrides) as (graph, observer, _):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        observer.node.create_subscription(Float64MultiArray, hi.Q_VALUES_TOPIC,
                                          lambda m: beliefs.append(hi.msg_to_q_values(m)[1]), hi.Q_VALUES_QOS)
        observer.start_sim()
        observer.wait_for(lambda: sum(b.done for b in bounds) >= episodes, 240, f"{episodes} episodes")
        observer.wait_for(lambda: checkpoint.exists() and load(checkpoint).episodes >= episodes, 30,
                          "the checkpoint of the last episode")
    return graph.output, bounds, beliefs  # the output after the graph stopped: its shutdown's too


def test_the_retune_policy_keeps_one_vector_per_episode_learns_as_in_process_and_checkpoints(tmp_path):
    short = Scenario("short", seed=3, duration_s=4.0, command_speed=(0.2, 0.5), tilt_sd_deg=4.0)  # >= 7 bounds
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(short.to_dict()))
    checkpoint = tmp_path / "retuner.npz"
    worn = {"candidates": [Gains(0.08, 15.0, 0.1).as_dict(), HAND_TUNED.as_dict()], "returns": [[470.0], [440.0]],
            "starts": [[0.2, 0.0, 0.1, 0.0]]}
    worn_file = tmp_path / "worn_prior_sweep.json"
    worn_file.write_text(json.dumps(worn))  # the worn robot's sweep: kept for a change the node may flag
    releases = np.random.default_rng(0).normal(0.0, 0.3, (40, 4))  # a made-up baseline: the tilt costs
    baseline = StartBaseline.fit(releases, 600.0 - 800.0 * np.hypot(releases[:, 2], releases[:, 3]) ** 2)
    baseline_file = baseline.save(tmp_path / "start_baseline.json")
    episodes = 4
    overrides = training_episodes(str(path), episodes, {
        "policy": "retune", "checkpoint_path": str(checkpoint), "retune_prior_return": 600.0,
        "retune_change_threshold": 5.0, "retune_worn_prior_file": str(worn_file),
        "retune_baseline_file": str(baseline_file)})
    output, bounds, beliefs = episodes_learned(overrides, episodes, checkpoint, EpisodeRetuner.load)
    per_episode = [{b.gains for b in bounds if b.episode == e and (b.bound > 0 or b.done)} for e in range(episodes)]
    assert all(len(g) == 1 for g in per_episode)  # one gain vector for a whole episode
    reference = EpisodeRetuner([(HAND_TUNED, 600.0)], RetuneConfig(change_threshold=5.0),
                               worn_prior=sweep_prior(worn_file, baseline), baseline=baseline)
    played = []
    for e in range(episodes):
        ic, config = short.episode("train", e)
        result = run_episode(ic, reference, config, episode=e)
        played.append(result.bounds[0].gains)
        assert sum(b.reward for b in bounds if b.episode == e) == pytest.approx(result.total_reward, abs=1e-9)
    assert [next(iter(g)) for g in per_episode] == played
    assert len(set(played)) > 1  # it tried more than the gains it started from
    reference.finish_episode()
    saved = EpisodeRetuner.load(checkpoint)
    assert saved.episodes == episodes and saved.gains == reference.gains
    assert saved.worn_prior == reference.worn_prior  # and in the checkpoint, adjusted for its start
    assert [g for g, _ in saved.worn_prior] == [Gains(0.08, 15.0, 0.1), HAND_TUNED]
    # what it learned from each episode: the return adjusted for the release state the messages gave
    np.testing.assert_allclose([r for _, r, _ in saved.observed], [r for _, r, _ in reference.observed], rtol=0,
                               atol=1e-9)
    assert saved.observed[-1][1] != pytest.approx(sum(b.reward for b in bounds if b.episode == episodes - 1))
    # the hop signatures from the messages (times in ns, states) are those of the episode's own records
    assert len(saved.detector.arrays()["reference"]) == episodes
    np.testing.assert_array_equal(saved.detector.arrays()["reference"], reference.detector.arrays()["reference"])
    chosen = {Gains.from_array(t[t[:, 4] == 1][0, :3]) for t in beliefs}
    assert chosen == set(played) and all(np.all(np.isfinite(t[:, 3])) for t in beliefs)
    assert not any("Traceback" in line for line in output)


def test_the_table_bandit_plays_a_table_per_episode_learns_as_in_process_and_checkpoints(tmp_path):
    """``policy:=table_bandit`` from the shipped ground tables: within an episode the gains follow the told modes of
    one table, the table changes between episodes as in-process (the same Thompson draws from the same returns), and
    the checkpoint after the last episode holds what the in-process bandit learned."""
    checkpoint = tmp_path / "bandit.npz"
    episodes = 4
    overrides = training_episodes("ground", episodes, {"policy": "table_bandit", "bandit_file": str(SHIPPED_BANDIT),
                                                       "seed": 0, "checkpoint_path": str(checkpoint)})
    output, bounds, beliefs = episodes_learned(overrides, episodes, checkpoint, ModeTableBandit.load)
    reference = ModeTableBandit.load(SHIPPED_BANDIT, seed=0)
    tables = []
    for e in range(episodes):
        ic, config = SCENARIOS["ground"].episode("train", e)
        result = run_episode(ic, reference, config, episode=e)
        tables.append(reference.current)
        assert [b.gains for b in bounds if b.episode == e and (b.bound > 0 or b.done)] == \
            [r.gains for r in result.bounds]
        assert sum(b.reward for b in bounds if b.episode == e) == pytest.approx(result.total_reward, abs=1e-9)
    believed = reference.posterior()[0]  # at the last episode's decisions, before it learned from that episode
    reference.finish_episode()
    assert len(set(tables)) > 1  # it tried more than one table
    assert any(len({b.gains for b in bounds if b.episode == e}) > 1 for e in range(episodes))  # modes within one
    saved = ModeTableBandit.load(checkpoint)
    assert saved.counts.tolist() == reference.counts.tolist() and saved.episodes == episodes
    np.testing.assert_allclose(saved.sums, reference.sums, rtol=0, atol=1e-9)
    # what it believes of each table, with the gains each table plays at that decision; the played one flagged
    assert all(t.shape == (len(reference.tables), 5) and t[:, 4].sum() == 1 for t in beliefs)
    np.testing.assert_allclose(beliefs[-1][:, 3], believed, rtol=1e-12)
    assert {Gains.from_array(t[t[:, 4] == 1][0, :3]) for t in beliefs} == \
        {b.gains for b in bounds if b.bound > 0 or b.done}
    assert not any("Traceback" in line for line in output)
