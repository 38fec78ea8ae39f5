"""Faults on the live three-process graph (issue 6): a node killed with SIGKILL, a restarted simulation, --respawn.

Every test runs the real executables on a reserved domain (graph_harness). A killed node makes the harness's
``check_alive`` fail on purpose, so after a kill the tests wait with :func:`wait_for` and the observer's spin.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from hopper_bringup import graph_tools
from hopper_core.control.gains import Gains
from hopper_core.learning.online import q_digest
from hopper_core.learning.qfunction import RBFQFunction
from hopper_ros import interfaces as hi

from .graph_harness import (
    HOPPER,
    NodeOutput,
    launch_env,
    processes_with,
    reap,
    reserved_domain,
    running_graph,
    wait_for,
)
from .graph_harness import write_config as write_graph_config
from .test_learning_graph import set_paused

pytestmark = pytest.mark.integration

# a benign start (upright, no speed), the same every episode: the hand-tuned gains and their neighbours hop it
CALM_START = {"conditions": "fixed", "ic_roll": 0.0, "ic_pitch": 0.0, "ic_drop_height": 0.2, "ic_vx": 0.0,
              "ic_vy": 0.0}
# every gains message the scheduler sends (the topic's own QoS keeps only the last one)
QUIET_S = 1.0  # wall seconds without a /clock message: the paused simulation has finished its tick
ALL_GAINS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1000,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def counters(msg: DiagnosticArray) -> dict[str, int]:
    """The simulation's counters from one /diagnostics message."""
    return {kv.key: int(kv.value) for kv in msg.status[0].values}


def controller_gains(observer) -> Gains:
    """The gains in force in the controller: its k_foot, kp_att, kd_att parameters (one GetParameters call)."""
    client = observer.node.create_client(GetParameters, f"/{hi.CONTROLLER_NODE}/get_parameters")
    wait_for(client.service_is_ready, 20, "the controller's parameter service", observer.spin)
    future = client.call_async(GetParameters.Request(names=["k_foot", "kp_att", "kd_att"]))
    wait_for(future.done, 20, "the controller's parameters", observer.spin)
    return Gains(*(v.double_value for v in future.result().values))


def kill9(process: subprocess.Popen) -> None:
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=10)


def test_scheduler_killed_gains_stay_hopping_goes_on_and_a_restart_resumes_the_checkpoint(tmp_path):
    checkpoint = tmp_path / "online_q.npz"
    every = 5  # checkpoint_every_bounds: at most every - 1 decisions of learning are lost
    overrides = {
        "hopper_sim": {**CALM_START, "episodes": 0, "max_steps": 200},
        "q_scheduler": {"policy": "learning", "n_kernels": 10, "warmup_bounds": 20, "epsilon": 0.3, "seed": 4,
                        "checkpoint_path": str(checkpoint), "checkpoint_every_bounds": every},
    }
    bounds: list[hi.BoundMessage] = []
    gains: list[tuple] = []
    stats: list[hi.SchedulerStatsMessage] = []
    diagnostics: list[dict[str, int]] = []
    with running_graph(overrides) as (graph, observer, _config):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                 lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        node.create_subscription(Float64MultiArray, hi.GAINS_TOPIC, lambda m: gains.append(hi.msg_to_gains(m)),
                                 ALL_GAINS_QOS)
        node.create_subscription(Float64MultiArray, hi.SCHEDULER_STATS_TOPIC,
                                 lambda m: stats.append(hi.SchedulerStatsMessage.from_msg(m)), hi.SCHEDULER_STATS_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.append(counters(m)), 10)
        clock_seen = [time.monotonic()]
        node.create_subscription(Clock, hi.CLOCK_TOPIC, lambda _m: clock_seen.append(time.monotonic()), hi.CLOCK_QOS)
        observer.start_sim()
        # learning (warm-up over), a checkpoint written, and the kill placed 3 decisions after a checkpoint
        observer.wait_for(lambda: checkpoint.exists() and any(not s.warming_up for s in stats)
                          and len(gains) % every == every - 2, 90, "learning, a checkpoint, the decision to kill at")
        # kill between two messages: a gains message whose writer is SIGKILLed while it is being delivered can reach
        # some readers and not others (seen in CI: the sim had the last gains, the controller not), which no DDS
        # reliability setting can repair without a live writer. Paused, the graph is quiet: the clock stands still.
        set_paused(observer, True)
        observer.wait_for(lambda: time.monotonic() - clock_seen[-1] > QUIET_S, 60, "the paused simulation")
        assert controller_gains(observer) == gains[-1][0]  # paused, every reader has the last gains
        scheduler = next(p for p in graph.launcher.procs if p.name == hi.SCHEDULER_NODE)
        kill9(scheduler.process)
        killed_at = time.monotonic()
        assert scheduler.process.returncode == -signal.SIGKILL
        wait_for(lambda: time.monotonic() - killed_at > 0.5, 2, "in-flight messages", observer.spin)
        decided = len(gains)  # decisions of the killed scheduler (the sim waits for each one's answer)
        last_gains = gains[-1][0]
        saved = RBFQFunction.load(checkpoint)
        saved_decisions = int(float(saved.settings["online_decisions"]))
        saved_seen = int(float(saved.settings["online_episodes_seen"]))
        saved_updates = int(float(saved.settings["online_total_updates"]))
        lost = decided - saved_decisions
        assert saved_decisions % every == 0 and 0 <= lost <= every - 1, (decided, saved_decisions)

        # the outage: bounds keep coming (each decision waits gains_timeout_s), with the last gains, no fall
        seen = len(bounds)
        set_paused(observer, False)
        wait_for(lambda: sum(not b.done for b in bounds[seen:]) >= 4 and any(b.done for b in bounds[seen:]), 60,
                 "four decisions and an episode end without a scheduler", observer.spin)
        outage = bounds[seen:]
        closed = [b for b in outage if b.bound > 0 or b.done]
        assert closed and all(b.gains == last_gains for b in closed[1:]), [b.gains for b in closed]
        assert not any(b.fallen for b in outage)
        assert controller_gains(observer) == last_gains  # the controller's live parameters: the last valid gains
        wait_for(lambda: diagnostics and diagnostics[-1]["gains_timeouts"] > 0, 30, "a gains timeout counted",
                 observer.spin)
        wait_for(lambda: any("no gains from a scheduler" in line for line in graph.output), 10, "the warning",
                 observer.spin)

        restarted = NodeOutput(scheduler.command, graph.launcher.env)
        try:
            wait_for(lambda: restarted.find(r"resumed from checkpoint") is not None, 30, "the scheduler to resume",
                     observer.spin)
            resumed = restarted.find(r"Q_i digest (\w+), episodes_seen (\d+), updates (\d+)")
            assert resumed is not None, restarted.lines
            assert resumed.groups() == (q_digest(saved), str(saved_seen), str(saved_updates))
            before_stats, before_gains = len(stats), len(gains)
            wait_for(lambda: len(stats) >= before_stats + 2 and len(gains) > before_gains + 3, 60,
                     "two episodes with the restarted scheduler", observer.spin)
            first = stats[before_stats]
            assert first.episodes_seen == saved_seen + 1 and not first.warming_up
            assert first.total_bounds_learned >= saved_updates
        finally:
            code = restarted.stop()
        assert code == 0 and restarted.find("saved checkpoint") is not None
    final = RBFQFunction.load(checkpoint)
    assert int(float(final.settings["online_decisions"])) > saved_decisions
    assert int(float(final.settings["online_total_updates"])) > saved_updates


def test_controller_killed_the_sim_times_out_applies_the_safe_command_and_resumes_with_a_new_one():
    overrides = {"hopper_sim": {**CALM_START, "episodes": 0, "max_steps": 60, "command_timeout_s": 0.25}}
    diagnostics: list[dict[str, int]] = []
    with running_graph(overrides) as (graph, observer, _config):
        observer.node.create_subscription(DiagnosticArray, "/diagnostics",
                                          lambda m: diagnostics.append(counters(m)), 10)
        observer.start_sim()
        observer.wait_for(lambda: len(diagnostics) >= 2, 60, "two episodes")
        assert diagnostics[-1]["command_timeouts"] == 0
        controller = next(p for p in graph.launcher.procs if p.name == hi.CONTROLLER_NODE)
        kill9(controller.process)
        seen = len(diagnostics)
        wait_for(lambda: len(diagnostics) > seen and diagnostics[-1]["command_timeouts"] >= 20, 60,
                 "an episode with command timeouts", observer.spin)
        wait_for(lambda: any("applied the safe command" in line for line in graph.output), 10, "the warning",
                 observer.spin)

        restarted = NodeOutput(controller.command, graph.launcher.env)
        try:
            def a_clean_episode() -> bool:
                """An episode of all its 120 ticks (60 reward steps, calm: no fall), none of them timed out."""
                after = diagnostics[seen + 1:]
                return any(b["command_timeouts"] == a["command_timeouts"] and b["episodes"] == a["episodes"] + 1
                           and b["ticks"] - a["ticks"] == 120 for a, b in itertools.pairwise(after))

            wait_for(a_clean_episode, 60, "a whole episode without a command timeout", observer.spin)
        finally:
            code = restarted.stop()
        assert code == 0


def test_controller_killed_in_realtime_ticks_are_late_then_get_the_safe_command_until_a_new_one_answers():
    overrides = {"hopper_sim": {**CALM_START, "mode": "realtime", "episodes": 0, "max_steps": 60,
                                "command_timeout_s": 0.1},
                 "raibert_controller": {"wait_for_gains": False}}
    diagnostics: list[dict[str, int]] = []
    with running_graph(overrides) as (graph, observer, _config):
        observer.node.create_subscription(DiagnosticArray, "/diagnostics",
                                          lambda m: diagnostics.append(counters(m)), 10)
        observer.start_sim()
        observer.wait_for(lambda: len(diagnostics) >= 2, 60, "two episodes")
        controller = next(p for p in graph.launcher.procs if p.name == hi.CONTROLLER_NODE)
        kill9(controller.process)

        def late_per_episode(since: int) -> list[tuple[int, int]]:
            """(late ticks, command timeouts, ticks) of each whole episode reported since diagnostics[since]."""
            after = diagnostics[since:]
            return [tuple(b[k] - a[k] for k in ("late_ticks", "command_timeouts", "ticks"))
                    for a, b in itertools.pairwise(after) if b["episodes"] == a["episodes"] + 1]

        seen = len(diagnostics)
        # a whole episode with no controller: once no command has come for command_timeout_s, every tick gets
        # the safe command, not the last command, and is counted once, as a command timeout
        wait_for(lambda: any(timeouts == ticks > 0 and late == 0 for late, timeouts, ticks in late_per_episode(seen)),
                 30, "an episode of ticks given the safe command", observer.spin)
        wait_for(lambda: any("applied the safe command" in line for line in graph.output), 10, "the warning",
                 observer.spin)
        restarted = NodeOutput(controller.command, graph.launcher.env)
        try:
            seen = len(diagnostics)
            # most ticks answered in time again (a few late ones are this shared machine's scheduling)
            wait_for(lambda: any(late + timeouts < ticks / 4 for late, timeouts, ticks in late_per_episode(seen)), 60,
                     "an episode answered by the new controller", observer.spin)
        finally:
            code = restarted.stop()
        assert code == 0


def test_a_restarted_simulation_is_a_new_episode_for_the_scheduler_and_no_transition_spans_it():
    overrides = {
        "hopper_sim": {**CALM_START, "episodes": 0},
        "q_scheduler": {"policy": "learning", "n_kernels": 3, "warmup_bounds": 3, "epsilon": 0.3, "seed": 1},
    }
    bounds: list[hi.BoundMessage] = []
    stats: list[hi.SchedulerStatsMessage] = []
    diagnostics: list[dict[str, int]] = []
    with running_graph(overrides) as (graph, observer, _config):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                 lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        node.create_subscription(Float64MultiArray, hi.SCHEDULER_STATS_TOPIC,
                                 lambda m: stats.append(hi.SchedulerStatsMessage.from_msg(m)), hi.SCHEDULER_STATS_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.append(counters(m)), 10)
        answered: list[int] = []  # the bound times the scheduler sent gains for
        node.create_subscription(Float64MultiArray, hi.GAINS_TOPIC,
                                 lambda m: answered.append(hi.msg_to_gains(m)[1]), hi.GAINS_SUBSCRIPTION_QOS)
        observer.start_sim()
        # kill the simulation inside its episode 0, once learning has begun (warm-up: decisions 0-3) and the
        # scheduler has answered the seventh decision (a bound the observer saw may not have reached it yet)
        observer.wait_for(lambda: sum(not b.done for b in bounds) >= 7
                          and bounds[6].time_ns in answered, 60, "seven decisions of episode 0, answered")
        sim = next(p for p in graph.launcher.procs if p.name == hi.SIM_NODE)
        kill9(sim.process)
        deadline = time.monotonic() + 0.5
        wait_for(lambda: time.monotonic() > deadline, 2, "in-flight messages", observer.spin)
        assert not any(b.done for b in bounds) and {b.episode for b in bounds} == {0}
        assert not stats  # episode 0 has not ended for the scheduler
        # what both saw: a kill -9 can cut the sim's delivery of its last bound between the two readers
        before = len(bounds)
        last = max(i for i, b in enumerate(bounds) if b.time_ns in answered)
        old = bounds[:last + 1]
        assert len(old) >= 7
        # the observer knows only its own side of a match: the scheduler's writer may match its reader after the
        # first answers, and (transient local, reliable) it then gets the latest and all that follow, so at most a
        # prefix of the answers is missing, never one in the middle
        tagged = set(answered) - {hi.UNTAGGED}
        missed = next(i for i, b in enumerate(old) if b.time_ns in tagged)
        assert missed <= 3 and tagged == {b.time_ns for b in old[missed:]}

        restarted = NodeOutput(sim.command, graph.launcher.env)
        try:
            # unpause the new simulation itself: the killed one's pause service lingers in discovery, can take the
            # call and then vanish, which a plain start_sim takes for a simulation that ran and exited (seen twice)
            wait_for(lambda: restarted.find(r"paused: call") is not None, 60, "the new simulation, paused",
                     observer.spin)
            graph_tools.start_simulation(observer.node, observer.spin, 60, gone_is_done=False)
            wait_for(lambda: len(stats) >= 2, 60, "the interrupted and the new episode 0 in the scheduler's stats",
                     observer.spin)
            wait_for(lambda: any(b.done for b in bounds[before:]) and diagnostics, 30,
                     "the new episode 0 to end (bound and diagnostics)", observer.spin)
        except AssertionError as exc:  # seen once in CI-like runs: say what the new simulation and the graph did
            raise AssertionError(f"{exc}; {len(bounds) - before} bounds and {len(stats)} stats since the restart; "
                                 f"the restarted simulation said: {restarted.lines[-12:]}; the graph said: "
                                 f"{list(graph.output)[-12:]}") from None
        finally:
            code = restarted.stop()
        assert code == 0
        new = bounds[before:]
        new = new[:next(i for i, b in enumerate(new) if b.done) + 1]
        assert new[0].episode == 0 and new[0].time_ns < old[-1].time_ns  # simulated time went back
        interrupted, fresh = stats[0], stats[1]
        # the interrupted episode ends when the new simulation's first bound arrives, with only its own bounds
        decisions = sum(not b.done for b in old)
        assert interrupted.episode == 0 and not interrupted.fallen
        assert interrupted.bounds == decisions - 1
        assert interrupted.total_reward == pytest.approx(sum(b.reward for b in old))
        assert interrupted.bounds_learned == decisions - 1 - 3  # the first 3 transitions were the warm-up
        # the new episode: its own bounds, one update per transition inside it, none across the restart
        new_decisions = sum(not b.done for b in new)
        fell = new[-1].fallen
        assert fresh.episode == 0 and fresh.episodes_seen == interrupted.episodes_seen + 1
        assert fresh.bounds == new_decisions  # new_decisions - 1 closed at a liftoff, the last at the end
        assert fresh.total_reward == pytest.approx(sum(b.reward for b in new))
        assert fresh.bounds_learned == new_decisions - 1 + int(fell)
        assert fresh.total_bounds_learned == interrupted.total_bounds_learned + fresh.bounds_learned
        # the controller took the new simulation's time going back as a new episode and answered every tick
        assert diagnostics and diagnostics[-1]["episodes"] >= 1 and diagnostics[-1]["command_timeouts"] == 0


@contextlib.contextmanager
def hopper_launch_respawn(directory: Path, overrides: dict) -> Iterator[tuple[NodeOutput, Path]]:
    """`hopper launch --respawn` on a reserved domain, its output collected; nothing outlives the test."""
    with reserved_domain() as domain:
        config = write_graph_config(directory, overrides)
        launch = NodeOutput([HOPPER, "launch", "--respawn", "--config", str(config)], launch_env(domain))
        try:
            yield launch, config
        finally:
            launch.stop()
            reap(config)


def test_hopper_launch_respawn_restarts_a_killed_node_and_the_graph_goes_on(tmp_path):
    overrides = {"hopper_sim": {**CALM_START, "episodes": 0, "max_steps": 60, "command_timeout_s": 0.1}}
    with hopper_launch_respawn(tmp_path, overrides) as (launch, config):
        def episodes_done() -> int:
            return sum(bool(re.search(r"\[hopper_sim\s*\] .*episode \d+: total reward", line))
                       for line in list(launch.lines))

        wait_for(lambda: episodes_done() >= 2, 60, "two episodes")

        def controllers() -> list[int]:
            return sorted(set(processes_with(str(config))) & set(processes_with("raibert_controller_node")))

        (old,) = controllers()
        os.kill(old, signal.SIGKILL)
        wait_for(lambda: launch.find(r"raibert_controller died \(killed by signal 9\); restarting it") is not None,
                 20, "the death to be reported")
        wait_for(lambda: len(controllers()) == 1 and controllers()[0] != old, 20, "a new controller")
        after = episodes_done()
        wait_for(lambda: episodes_done() >= after + 2, 60, "two episodes with the respawned controller")
        assert launch.process.poll() is None
        os.killpg(launch.process.pid, signal.SIGINT)
        assert launch.process.wait(timeout=30) == 0


def test_hopper_launch_respawn_gives_up_on_a_node_that_keeps_dying_at_start(tmp_path):
    missing = tmp_path / "no_such_q.npz"  # the scheduler refuses to start without it: exit code 2, every time
    overrides = {"q_scheduler": {"policy": "learning", "initial_q_file": str(missing)}}
    with hopper_launch_respawn(tmp_path, overrides) as (launch, config):
        assert launch.process.wait(timeout=90) == 2
    deaths = [line for line in launch.lines if line.startswith("[launch] q_scheduler died (exit code 2)")]
    assert len(deaths) == 3, launch.lines
    assert all("restarting it" in line for line in deaths[:2])
    assert "3 times in a row" in deaths[2] and "stopping the graph" in deaths[2]
    assert not processes_with(str(config))
