"""The three real node processes over real DDS: behaviour a user checks on the live graph."""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from hopper_bringup.launcher import find_executable
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import RandomGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.robot.types import quaternion_to_rpy
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_ros import interfaces as hi

from .graph_harness import (
    EVERY_MESSAGE_QOS,
    HOPPER,
    NodeOutput,
    Observer,
    hopper_launch,
    mapped_segments,
    processes_with,
    reserved_domain,
    running_graph,
    ticks_seen,
    wait_for,
    write_config,
)

pytestmark = pytest.mark.integration

NODES_AND_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/hopper/odom": "nav_msgs/msg/Odometry",
    "/hopper/joint_commands": "std_msgs/msg/Float64MultiArray",
    "/hopper/gains": "std_msgs/msg/Float64MultiArray",
    "/hopper/bound": "std_msgs/msg/Float64MultiArray",
}


def collect_bounds(observer, bounds: list) -> None:
    observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                      lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)


def test_lockstep_graph_reproduces_the_in_process_trajectory():
    """Same seed, same (random, per-bound) gains: body pose within 1e-9 over a 5 s episode."""
    case = 3
    # generous timeouts: on a loaded machine a timeout (safe command, kept gains) would be a legitimate
    # difference; the protocol itself must never make one
    overrides = {"hopper_sim": {"episodes": 1, "first_condition": case, "command_timeout_s": 30.0,
                                "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0},
                 "q_scheduler": {"policy": "random", "seed": 11}}
    poses: dict[int, np.ndarray] = {}
    bounds: list[hi.BoundMessage] = []
    reference = run_episode(test_set()[case], RandomGainsPolicy(seed=11), EpisodeConfig(), record=True, episode=0)
    ref = reference.trajectory
    last = round(ref[-2, 0] * 1e9)  # the last tick's odometry can arrive after the done bound (another topic)
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Odometry, hi.ODOM_TOPIC,
                                          lambda m: poses.update({hi.ns_of(m.header.stamp): m}), EVERY_MESSAGE_QOS)
        collect_bounds(observer, bounds)
        observer.start_sim()
        observer.wait_for(lambda: any(b.done for b in bounds) and last in poses, 120, "the episode to finish")
    # the state after reward step i is the state at the start of tick 2(i+1)
    index = {round(ref[i, 0] * 1e9): i for i in range(len(ref) - 1)}
    assert len(index) == 499
    for ns in ticks_seen(poses, ref[:-1, 0]):
        i = index[ns]
        p, q = poses[ns].pose.pose.position, poses[ns].pose.pose.orientation
        position_error = np.abs(np.array([p.x, p.y, p.z]) - ref[i, 1:4]).max()
        assert position_error <= 1e-9, f"position differs by {position_error} at t={ref[i, 0]:.2f} s"
        roll, pitch, yaw = quaternion_to_rpy(np.array([q.x, q.y, q.z, q.w]))
        attitude_error = np.abs(np.array([roll, pitch, yaw]) - ref[i, 4:7]).max()
        assert attitude_error <= 1e-9, f"attitude differs by {attitude_error} at t={ref[i, 0]:.2f} s"
    final = next(b for b in bounds if b.done)
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)
    assert final.fallen == reference.fallen
    used = [b.gains for b in bounds if b.bound > 0 or b.done]
    assert used == [r.gains for r in reference.bounds]
    assert len(set(used)) > 1  # really scheduled: the gains changed from bound to bound


def test_names_types_clock_and_ten_seconds_of_hopping():
    overrides = {"hopper_sim": {"episodes": 1, "max_steps": 1000, "conditions": "fixed",
                                "ic_roll": 0.2, "ic_drop_height": 0.2}}
    clock: list[int] = []
    bounds: list[hi.BoundMessage] = []
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Clock, hi.CLOCK_TOPIC, lambda m: clock.append(hi.ns_of(m.clock)),
                                          hi.CLOCK_QOS)
        collect_bounds(observer, bounds)
        observer.start_sim()

        def graph_complete() -> bool:
            names = {n for n, _ in observer.node.get_node_names_and_namespaces()}
            topics = dict(observer.node.get_topic_names_and_types())
            return set(hi.NODE_NAMES) <= names and all(t in topics for t in NODES_AND_TYPES)

        observer.wait_for(graph_complete, 30, "all nodes and topics")
        topics = dict(observer.node.get_topic_names_and_types())
        for topic, type_name in NODES_AND_TYPES.items():
            assert topics[topic] == [type_name], topic
        observer.wait_for(lambda: len(clock) > 10, 30, "/clock to tick")
        assert all(b > a for a, b in itertools.pairwise(clock))  # sim time advances monotonically
        observer.wait_for(lambda: any(b.done for b in bounds), 120, "10 s of hopping")
    final = next(b for b in bounds if b.done)
    assert not final.fallen
    assert final.time_ns == 10 * 10**9
    assert len(bounds) >= 15  # a decision at release and at every liftoff, about two a second
    assert sum(b.steps for b in bounds) == 1000


def test_gains_published_on_the_topic_take_effect_from_the_next_bound():
    # No scheduler: a person (here, the test) publishes untagged gains on /hopper/gains.
    overrides = {"hopper_sim": {"episodes": 1, "max_steps": 1000, "conditions": "fixed", "wait_for_scheduler": False},
                 "raibert_controller": {"wait_for_gains": False}}
    new = Gains(0.05, 25.0, 0.2)
    bounds: list[hi.BoundMessage] = []
    with running_graph(overrides, nodes=("hopper_sim", "raibert_controller")) as (_graph, observer, _):
        collect_bounds(observer, bounds)
        publisher = observer.node.create_publisher(Float64MultiArray, hi.GAINS_TOPIC, hi.GAINS_QOS)
        observer.start_sim()
        observer.wait_for(lambda: len(bounds) >= 3, 60, "three decisions")
        published_at = len(bounds)  # the bound started by decision published_at - 1 is running now
        publisher.publish(hi.gains_to_msg(new))
        observer.wait_for(lambda: len(bounds) >= published_at + 2, 60, "two more decisions")
    assert all(b.gains == HAND_TUNED for b in bounds[1:published_at])  # bounds before: hand-tuned
    # bounds[published_at] reports the bound that was running when the gains arrived (still old, unless the
    # message was slow enough that this bound already was the next one); bounds[published_at + 1] the next.
    assert bounds[published_at + 1].gains == new


def test_cli_verbs_against_the_live_graph(tmp_path):

    with running_graph({"hopper_sim": {"episodes": 0}}) as (graph, observer, _):
        env = dict(os.environ, ROS_DOMAIN_ID=graph.launcher.env["ROS_DOMAIN_ID"],
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")

        def run(*args: str) -> subprocess.CompletedProcess:
            return subprocess.run([HOPPER, *args], env=env, capture_output=True, text=True, timeout=60)

        observer.start_sim()
        observer.wait_for(lambda: len(observer.node.get_node_names()) >= 4, 30, "the nodes")
        # discovery is eventually consistent: ask again until everything shows (as a user would)
        expected_nodes = {"/hopper_sim", "/raibert_controller", "/q_scheduler"}
        wait_for(lambda: expected_nodes <= set(run("node", "list").stdout.split()), 60, "hopper node list")
        expected_topics = {f"{t} [{ty}]" for t, ty in NODES_AND_TYPES.items()}
        wait_for(lambda: expected_topics <= set(run("topic", "list", "-t").stdout.splitlines()), 60,
                 "hopper topic list -t")
        echo = run("topic", "echo", "/clock", "--once", "--timeout", "20")
        assert echo.returncode == 0 and "clock:" in echo.stdout and "nanosec:" in echo.stdout
        assert echo.stdout.rstrip().endswith("---")
        hz = run("topic", "hz", "/joint_states", "--duration", "2")
        assert hz.returncode == 0 and float(hz.stdout.split()[2]) > 1  # the rate itself is a benchmark figure
        assert run("param", "get", "raibert_controller", "k_foot").stdout.strip() == "Double value is: 0.08"
        refused = run("param", "set", "raibert_controller", "kp_att", "1000.0")
        assert refused.returncode == 1 and "Setting parameter failed" in refused.stderr
        assert run("param", "get", "raibert_controller", "kp_att").stdout.strip() == "Double value is: 30.0"
        # (the gains themselves belong to the scheduler, which sets them again at every bound)
        accepted = run("param", "set", "raibert_controller", "kp_flight", "25.0")
        assert accepted.returncode == 0 and accepted.stdout.strip() == "Set parameter successful"
        assert run("param", "get", "raibert_controller", "kp_flight").stdout.strip() == "Double value is: 25.0"
        wrong_choice = run("param", "set", "hopper_sim", "mode", "sideways")
        assert wrong_choice.returncode == 1 and "one of" in wrong_choice.stderr
        listed = run("param", "list", "hopper_sim").stdout.split()
        assert {"mode", "control_rate_hz", "use_sim_time"} <= set(listed)
        missing = run("param", "get", "no_such_node", "x")
        assert missing.returncode == 1 and "not found" in missing.stderr


def test_realtime_mode_is_paced_by_the_wall_clock():
    """Lockstep runs as fast as it can (faster than real time here); realtime never runs ahead of the wall."""

    clock: list[tuple[float, int]] = []
    overrides = {"hopper_sim": {"mode": "realtime", "episodes": 0}, "raibert_controller": {"wait_for_gains": False}}
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Clock, hi.CLOCK_TOPIC,
                                          lambda m: clock.append((time.monotonic(), hi.ns_of(m.clock))), hi.CLOCK_QOS)
        observer.start_sim()
        observer.wait_for(lambda: clock and clock[-1][1] > 2 * 10**9, 60, "2 s of simulated time")
    (w0, s0), (w1, s1) = clock[0], clock[-1]
    # how fast it runs below real time depends on the machine's load (a benchmark measures it); the pacing does not
    assert (s1 - s0) * 1e-9 <= (w1 - w0) * 1.05 + 0.05


def test_bad_config_is_refused_with_one_line(tmp_path):

    bad = tmp_path / "bad.yaml"
    bad.write_text("hopper_sim:\n  ros__parameters:\n    wingspan: 3\n")
    result = subprocess.run([HOPPER, "launch", "--config", str(bad)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "unknown parameter(s) for hopper_sim: wingspan" in result.stderr
    (tmp_path / "broken.yaml").write_text("hopper_sim: [unclosed\n")
    broken = subprocess.run([HOPPER, "launch", "--config", str(tmp_path / "broken.yaml")], capture_output=True,
                            text=True, timeout=60)
    assert broken.returncode == 2 and "not valid YAML" in broken.stderr


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_hopper_launch_stopped_exits_cleanly_and_leaves_no_process_or_shared_memory(tmp_path, stop):
    clock: list[int] = []
    with hopper_launch(tmp_path, {"hopper_sim": {"episodes": 0}}) as (launch, config, domain):
        observer = Observer(domain)
        try:
            observer.node.create_subscription(Clock, hi.CLOCK_TOPIC, lambda m: clock.append(hi.ns_of(m.clock)),
                                              hi.CLOCK_QOS)
            observer.wait_for(lambda: len(clock) > 20, 60, "the launched graph to run")
            nodes = processes_with(f"--params-file {config}")
            assert len(nodes) == 3  # the three nodes, each its own process
            segments = mapped_segments(nodes)
            assert segments  # Fast DDS talks through shared memory here
            launch.send_signal(stop)
            output, _ = launch.communicate(timeout=30)
        finally:
            observer.close()
        assert launch.returncode == 0, output
        assert "Traceback" not in output, output[-4000:]
        for node in ("hopper_sim", "raibert_controller", "q_scheduler"):
            assert f"[{node}" in output  # output is prefixed with the node's name
        wait_for(lambda: not processes_with(str(config)), 10, "every node process to be gone")
        # every participant (three nodes, the observer) released its shared memory: nothing for `fastdds shm clean`
        # (a port segment goes with the last participant that maps it, which may end a moment after the nodes; a
        # leak stays for good)
        left = lambda: [p for p in segments if p.exists()]  # noqa: E731
        with contextlib.suppress(AssertionError):
            wait_for(lambda: not left(), 10, "the nodes' shared memory to be released")
        assert left() == []


@pytest.mark.parametrize("package, executable", [("hopper_sim", "hopper_sim_node"),
                                                 ("raibert_controller", "raibert_controller_node"),
                                                 ("q_scheduler", "q_scheduler_node")])
def test_a_lone_node_stops_cleanly_on_sigterm_and_leaves_no_shared_memory(tmp_path, package, executable):
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        config = write_config(tmp_path, {})
        node = NodeOutput([str(find_executable(package, executable)), "--ros-args", "--params-file", str(config)],
                          env)
        try:
            wait_for(lambda: node.find(r"waiting for") is not None, 60, f"{executable} to wait for its peers")
            segments = mapped_segments([node.process.pid])
        finally:
            code = node.stop(signal.SIGTERM)
    assert code == 0, node.lines
    assert not any("Traceback" in line for line in node.lines), node.lines
    assert segments and [p for p in segments if p.exists()] == []


def node_environment(pid: int) -> dict[str, str]:
    entries = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return dict(e.decode(errors="replace").split("=", 1) for e in entries if b"=" in e)


def test_hopper_launch_keeps_dds_on_this_host_unless_told_otherwise(tmp_path):
    with hopper_launch(tmp_path, {"hopper_sim": {"episodes": 0}}, quiet=True,
                       unset_env=["ROS_AUTOMATIC_DISCOVERY_RANGE"]) as (_launch, config, domain):
        def nodes() -> list[int]:  # exec'd node processes only (a child between fork and exec looks like its parent)
            return processes_with(f"--params-file {config}")

        wait_for(lambda: len(nodes()) == 3, 60, "the three nodes")
        environments = [node_environment(pid) for pid in nodes()]
    assert [e.get("ROS_AUTOMATIC_DISCOVERY_RANGE") for e in environments] == ["LOCALHOST"] * 3
    assert [e.get("ROS_DOMAIN_ID") for e in environments] == [str(domain)] * 3


def test_killing_the_launcher_takes_its_nodes_down(tmp_path):
    with hopper_launch(tmp_path, {"hopper_sim": {"episodes": 0}}, quiet=True) as (launch, config, _domain):
        wait_for(lambda: len(set(processes_with(str(config))) - {launch.pid}) == 3, 60, "the three nodes")
        launch.send_signal(signal.SIGKILL)  # no chance to clean up
        launch.wait(timeout=10)
        wait_for(lambda: not processes_with(str(config)), 20, "the orphaned nodes to exit")


def test_a_node_runs_alone_with_ros_args_and_stops_cleanly(tmp_path):


    controller = str(find_executable("raibert_controller", "raibert_controller_node"))
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        config = write_config(tmp_path, {})
        node = subprocess.Popen([controller, "--ros-args", "--params-file", str(config), "-p", "k_foot:=0.1"],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            def live_k_foot() -> str:
                return subprocess.run([HOPPER, "param", "get", "raibert_controller", "k_foot"], env=env,
                                      capture_output=True, text=True, timeout=60).stdout.strip()

            wait_for(lambda: live_k_foot() == "Double value is: 0.1", 60, "the lone controller's k_foot")
            assert node.poll() is None  # it waits politely for a simulation instead of exiting
            node.send_signal(signal.SIGINT)
            output, _ = node.communicate(timeout=30)
        finally:
            if node.poll() is None:
                node.kill()
        assert node.returncode == 0 and "Traceback" not in output
        bad = subprocess.run([controller, "--ros-args", "-p", "kp_att:=1000.0"], env=env, capture_output=True,
                             text=True, timeout=60)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "kp_att" in bad.stderr and "out of range" in bad.stderr


def test_reset_service_ends_the_episode_and_starts_the_next():

    bounds: list[hi.BoundMessage] = []
    with running_graph({"hopper_sim": {"episodes": 2}}) as (_graph, observer, _):
        collect_bounds(observer, bounds)
        client = observer.node.create_client(Trigger, hi.RESET_SERVICE)
        observer.start_sim()
        observer.wait_for(lambda: len(bounds) >= 3, 60, "three decisions of episode 0")
        observer.wait_for(client.service_is_ready, 30, "the reset service")
        client.call_async(Trigger.Request())
        observer.wait_for(lambda: any(b.done and b.episode == 1 for b in bounds), 120, "episode 1 to finish")
    first_end = next(b for b in bounds if b.done and b.episode == 0)
    assert first_end.time_ns < 5 * 10**9  # cut short by the reset
    assert any(b.episode == 1 and b.bound == 0 for b in bounds)  # and the next episode started from release
    assert next(b for b in bounds if b.done and b.episode == 1).time_ns == 5 * 10**9


def test_hopper_launch_reports_a_dead_node_and_exits_non_zero(tmp_path):
    with hopper_launch(tmp_path, {"hopper_sim": {"episodes": 0}}) as (launch, config, _domain):
        def controller_pids() -> list[int]:
            return [p for p in processes_with(str(config)) if p != launch.pid
                    and b"raibert_controller_node" in Path(f"/proc/{p}/cmdline").read_bytes()]

        wait_for(lambda: len(controller_pids()) == 1, 60, "the controller process")
        os.kill(controller_pids()[0], signal.SIGKILL)
        output, _ = launch.communicate(timeout=60)
        assert launch.returncode != 0
        assert "raibert_controller died (killed by signal 9)" in output
        wait_for(lambda: not processes_with(str(config)), 20, "the other nodes to be stopped")
