"""Bad input on the live graph: garbage on /hopper/gains, /hopper/bound and /hopper/joint_commands, and refused
parameter sets. Each is rejected with a warning naming the problem, nothing changes, and the hopper keeps hopping.

One graph (sim, controller, scheduler with fixed non-default gains) serves the gains, bound and parameter tests;
the command test runs the simulation alone with the test as its (bad) controller.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

import hopper_bringup
from hopper_bringup.graph_tools import describe_value
from hopper_bringup.launcher import find_executable
from hopper_core.control.controller import ControllerParams, RaibertController
from hopper_core.control.gains import GAIN_NAMES, HAND_TUNED, Gains
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.types import SAFE_COMMAND, JointCommand, Observation
from hopper_core.task.episode import Episode, EpisodeConfig
from hopper_ros import interfaces as hi

from .graph_harness import HOPPER, Graph, Observer, reserved_domain, running_graph, wait_for

pytestmark = pytest.mark.integration

VALID = Gains(0.07, 28.0, 0.15)  # the scheduler's fixed gains: not the nodes' defaults, so their effect shows
RATE_LIMIT_S = 5.0  # RateLimitedLog's period (hopper_ros.node_tools)
FIXED = InitialCondition(roll=0.0, pitch=0.0, drop_height=0.2, vx=0.0, vy=0.0)  # the sim's ic_* defaults


def vector(labels: list[str], data: list[float], offset: int = 0) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1) for label in labels]
    msg.layout.data_offset = offset
    msg.data = [float(v) for v in data]
    return msg


@dataclass
class LiveGraph:
    graph: Graph
    observer: Observer
    env: dict[str, str]
    bounds: list[hi.BoundMessage] = field(default_factory=list)
    unreadable_bounds: int = 0
    clients: dict[str, AsyncParameterClient] = field(default_factory=dict)

    def on_bound(self, msg: Float64MultiArray) -> None:
        try:
            self.bounds.append(hi.BoundMessage.from_msg(msg))
        except ValueError:  # the test's own bad /hopper/bound messages arrive here too
            self.unreadable_bounds += 1

    def lines(self, node: str, text: str) -> list[str]:
        return [line for line in self.graph.output if line.startswith(f"[{node}") and text in line]

    def cli(self, *args: str) -> subprocess.CompletedProcess:
        """`hopper ...` as a user types it, spinning the observer meanwhile (so it keeps up with /hopper/bound)."""
        proc = subprocess.Popen([HOPPER, *args], env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        try:
            self.observer.wait_for(lambda: proc.poll() is not None, 60, f"hopper {' '.join(args)}")
        finally:
            if proc.poll() is None:
                proc.kill()
        out, err = proc.communicate()
        return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)

    def param(self, node: str, name: str) -> str:
        """A parameter's value as `hopper param get` prints it, asked from the test's own node (faster)."""
        client = self.clients.get(node)
        if client is None:
            client = self.clients[node] = AsyncParameterClient(self.observer.node, node)
        self.observer.wait_for(lambda: client.services_are_ready(), 30, f"{node}'s parameter services")
        future = client.get_parameters([name])
        self.observer.wait_for(future.done, 30, f"{node}'s {name}")
        return describe_value(future.result().values[0])

    def hopping(self, since: int, more: int = 2) -> None:
        """Wait until ``more`` decisions after index ``since`` arrived: the hopper is still hopping."""
        self.observer.wait_for(lambda: len(self.bounds) >= since + more, 30, f"{more} more bounds")


@pytest.fixture(scope="module")
def live(request) -> Iterator[LiveGraph]:
    # gains timeouts of 5 s, not 0.5: a scheduler slowed by a loaded machine must not look like gains displaced by
    # the garbage (displaced gains never come, so they still time out and are caught)
    overrides = {"hopper_sim": {"episodes": 0, "conditions": "fixed", "gains_timeout_s": 5.0},
                 "raibert_controller": {"gains_timeout_s": 5.0},
                 "q_scheduler": {"policy": "fixed", "k_foot": VALID.k_foot, "kp_att": VALID.kp_att,
                                 "kd_att": VALID.kd_att}}
    with running_graph(overrides) as (graph, observer, _):
        env = dict(os.environ, ROS_DOMAIN_ID=graph.launcher.env["ROS_DOMAIN_ID"],
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        live = LiveGraph(graph, observer, env)
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, live.on_bound, hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: sum(b.done for b in live.bounds) >= 1, 60, "a first episode")
        failed_before = request.session.testsfailed
        yield live
        if request.session.testsfailed > failed_before:  # the graph's own account of what went wrong
            print("\n".join(graph.output[-80:]))


def check_still_hopping_with_valid_gains(live: LiveGraph, since: int) -> None:
    """Every bound reported from ``since`` on ran the scheduler's gains, none fell, the controller's are VALID."""
    later = [b for b in live.bounds[since:] if b.bound > 0 or b.done]
    assert later and all(b.gains == VALID for b in later), [b.gains for b in later]
    assert not any(b.fallen for b in live.bounds)
    for name in GAIN_NAMES:
        got = live.param("raibert_controller", name)
        assert got == f"Double value is: {getattr(VALID, name)}", (name, got)


BAD_GAINS = [  # (what, message, the text of the warning)
    ("NaN", vector(list(GAIN_NAMES), [math.nan, 28.0, 0.15]), "non-finite value(s) in k_foot"),
    ("inf", vector(list(GAIN_NAMES), [0.07, math.inf, 0.15]), "non-finite value(s) in kp_att"),
    ("out of range", vector(list(GAIN_NAMES), [0.07, 28.0, 5.0]), "gain kd_att=5.0 is outside its safe range"),
    ("wrong length", vector(list(GAIN_NAMES), [0.07, 28.0]), "expected 3 values (0 stamp + 3 named), got 2"),
    ("wrong labels", vector(["k_foot", "kp_att", "kd"], [0.07, 28.0, 0.15]),
     "layout labels ['k_foot', 'kp_att', 'kd'] differ from the expected ['k_foot', 'kp_att', 'kd_att']"),
    ("missing labels", vector([], [0.07, 28.0, 0.15]), "layout labels [] differ from the expected"),
    ("bad stamp", vector(list(GAIN_NAMES), [-5.0, 0.07, 28.0, 0.15], offset=1),
     "stamp must be whole non-negative nanoseconds, got -5.0"),
]
BURST = 3  # copies of each bad message (0.1 s apart, within the rate limit): one warning, the rest suppressed


def test_bad_gains_are_rejected_with_one_rate_limited_warning_and_the_last_valid_gains_stay(live):
    publisher = live.observer.node.create_publisher(Float64MultiArray, hi.GAINS_TOPIC, hi.GAINS_QOS)
    ignored = "ignored a /hopper/gains message: "
    live.observer.wait_for(lambda: publisher.get_subscription_count() >= 2, 30, "the sim and controller to subscribe")
    start = len(live.bounds)
    for i, (what, msg, text) in enumerate(BAD_GAINS):
        before = {node: len(live.lines(node, ignored)) for node in ("raibert_controller", "hopper_sim")}
        at = len(live.bounds)
        publisher.publish(msg)
        live.observer.wait_for(lambda b=before: all(len(live.lines(n, ignored)) > c for n, c in b.items()), 10,
                               f"the warnings about {what} gains")
        warned_at = time.monotonic()
        for _ in range(BURST - 1):  # the same again, spaced (the gains subscriptions keep only the last message)
            deadline = time.monotonic() + 0.1
            live.observer.wait_for(lambda d=deadline: time.monotonic() > d, 10, "a moment")
            publisher.publish(msg)
        for node, count in before.items():
            new = live.lines(node, ignored)[count:]
            assert len(new) == 1 and text in new[0], (what, node, new)
            if i > 0:  # the burst before was warned about once, the rest counted as suppressed
                # (the controller takes gains at once; the sim serves them between ticks, and a KEEP_LAST 1
                # subscription may drop a copy that arrives before it took the one before)
                expected = rf"\({BURST - 1} more" if node == "raibert_controller" else rf"\([1-{BURST - 1}] more"
                assert re.search(expected + " like this suppressed\\)", new[0]), new[0]
        assert f"keeping {VALID}" in live.lines("raibert_controller", ignored)[-1]
        live.hopping(since=at)
        # stay beyond the rate limit, so that the next case's warning is not suppressed; and check meanwhile
        # that no second warning came for this burst
        live.observer.wait_for(lambda t=warned_at: time.monotonic() - t > RATE_LIMIT_S + 0.1, 10, "the rate limit")
        for node, count in before.items():
            assert len(live.lines(node, ignored)) == count + 1, (what, node)
    check_still_hopping_with_valid_gains(live, start)
    shown = live.cli("param", "get", "raibert_controller", "kd_att")  # what a user sees
    assert shown.stdout.strip() == f"Double value is: {VALID.kd_att}", shown
    # the scheduler's gains were never displaced by the garbage on their topic (with a subscription depth of 1
    # they were: the controller then waited out gains_timeout_s and ran the bound with the gains before)
    assert not live.lines("raibert_controller", "no gains for the bound")
    assert not live.lines("hopper_sim", "no gains from a scheduler")
    live.observer.node.destroy_publisher(publisher)


def test_bad_bound_messages_are_ignored_by_the_scheduler(live):
    publisher = live.observer.node.create_publisher(Float64MultiArray, hi.BOUND_TOPIC, hi.BOUND_QOS)
    live.observer.wait_for(lambda: publisher.get_subscription_count() >= 2, 30, "the scheduler to subscribe")
    good = hi.BoundMessage(episode=0, bound=1, time_ns=10**9, state=np.zeros(6), reward=1.0, steps=50,
                           gains=VALID, fallen=False, done=False).to_msg()
    nan = vector([d.label for d in good.layout.dim], [*list(good.data)[:3], math.nan, *list(good.data)[4:]])
    short = vector([d.label for d in good.layout.dim], list(good.data)[:-1])
    before = len(live.lines("q_scheduler", "ignored a /hopper/bound message"))
    start = len(live.bounds)
    for msg in (nan, short):
        publisher.publish(msg)
    live.observer.wait_for(lambda: len(live.lines("q_scheduler", "ignored a /hopper/bound message")) > before, 10,
                           "the scheduler's warning")
    assert "non-finite value(s) in xdot" in live.lines("q_scheduler", "ignored a /hopper/bound message")[before]
    live.hopping(since=start, more=4)
    assert live.unreadable_bounds >= 2  # the observer saw them too: they were on the wire
    check_still_hopping_with_valid_gains(live, start)
    live.observer.node.destroy_publisher(publisher)


PARAM_CASES = [  # (node, parameter, value typed, a word the reason must hold, the value it keeps)
    ("raibert_controller", "kp_att", "1000.0", "range", f"Double value is: {VALID.kp_att}"),
    ("raibert_controller", "kp_att", "fast", "type", f"Double value is: {VALID.kp_att}"),
    ("raibert_controller", "kp_flight", ".nan", "NaN", "Double value is: 20.0"),
    ("hopper_sim", "spring_stiffness", "100.0", "range", "Double value is: 3000.0"),
    ("hopper_sim", "spring_stiffness", "soft", "type", "Double value is: 3000.0"),
    ("hopper_sim", "control_rate_hz", "500.0", "read-only", "Double value is: 200.0"),
    ("q_scheduler", "epsilon", "2.0", "range", "Double value is: 0.2"),
    ("q_scheduler", "epsilon", "lots", "type", "Double value is: 0.2"),
    ("q_scheduler", "policy", "magic", "one of", "String value is: fixed"),
]


def test_parameter_sets_out_of_range_or_of_the_wrong_type_are_refused_with_a_reason(live):
    start = len(live.bounds)
    for node, name, value, word, kept in PARAM_CASES:
        refused = live.cli("param", "set", node, name, value)
        assert refused.returncode == 1, (node, name, value, refused)
        assert refused.stderr.startswith("Setting parameter failed: "), refused.stderr
        assert word.lower() in refused.stderr.lower(), (node, name, value, refused.stderr)
        got = live.param(node, name)
        assert got == kept, (node, name, value, got)
    check_still_hopping_with_valid_gains(live, start)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_bad_joint_commands_are_rejected_and_the_safe_command_applies(mode):
    """The sim alone; the test answers every tick with a bad command. Rejected, counted, and the safe command
    (hips still, no thrust) applies: the body moves exactly as the same episode driven by the safe command.
    In realtime too, whatever the timing: a late tick reuses the previous command, which was the safe one."""
    steps = 40  # 0.4 s: 80 ticks
    overrides = {"hopper_sim": {"episodes": 1, "conditions": "fixed", "max_steps": steps, "wait_for_scheduler": False,
                                "command_timeout_s": 0.3, "mode": mode}}
    unreadable_tick = 2 * 20  # answered with a command whose stamp is NaN: unusable, so the sim times out
    poses: dict[int, np.ndarray] = {}
    diagnostics: list[dict[str, str]] = []
    with running_graph(overrides, nodes=("hopper_sim",)) as (graph, observer, _):
        commands = observer.node.create_publisher(Float64MultiArray, hi.JOINT_COMMANDS_TOPIC, hi.STATE_QOS)
        ticks: list[int] = []

        def answer(msg: JointState) -> None:
            ns = hi.ns_of(msg.header.stamp)
            i = len(ticks)
            ticks.append(ns)
            joints = list(JOINT_NAMES)
            kind = i % 4
            if i == unreadable_tick:
                bad = vector(joints, [math.nan, 0.0, 0.0, 0.0], offset=1)
            elif kind == 0:
                bad = vector(joints, [ns, math.nan, 0.0, 50.0], offset=1)
            elif kind == 1:
                bad = vector(joints, [ns, 0.0, 0.0, math.inf], offset=1)
            elif kind == 2:
                bad = vector(joints, [ns, 1.0, 1.0], offset=1)  # wrong length
            else:
                bad = vector(["hip_roll", "hip_pitch", "knee"], [ns, 1.0, 1.0, 50.0], offset=1)  # wrong label
            commands.publish(bad)

        def on_diagnostics(msg: DiagnosticArray) -> None:
            diagnostics.extend({kv.key: kv.value for kv in s.values} for s in msg.status)

        observer.node.create_subscription(JointState, hi.JOINT_STATES_TOPIC, answer, hi.STATE_QOS)
        observer.node.create_subscription(
            Odometry, hi.ODOM_TOPIC, lambda m: poses.update({hi.ns_of(m.header.stamp): np.array(
                [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])}), hi.STATE_QOS)
        observer.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
        observer.start_sim()
        n = 2 * steps
        # topics are not ordered among themselves: the last states may be taken after the diagnostics
        observer.wait_for(lambda: any(d.get("episodes") == "1" for d in diagnostics)
                          and len(ticks) >= n and len(poses) >= n, 60, "the episode's states and diagnostics")
        log = "\n".join(graph.output)
    counts = next(d for d in diagnostics if d.get("episodes") == "1")
    assert len(ticks) == n and counts["ticks"] == str(n)
    if mode == "lockstep":
        assert counts["bad_commands"] == str(n)  # every command was bad, and counted
        assert counts["command_timeouts"] == "1"  # only the one whose stamp was unreadable waited for the timeout
    else:  # counted on arrival (the last ones may still be on their way when the episode ends), late or not
        assert 0 < int(counts["bad_commands"]) <= n
        # at least the tick whose answer had no readable stamp went without a command in time
        assert int(counts["late_ticks"]) + int(counts["command_timeouts"]) >= 1
    assert re.search(r"rejected a /hopper/joint_commands message \(non-finite value\(s\) in hip_roll\); the safe "
                     r"command \(hips still, no thrust\) applies instead", log), log[-3000:]
    assert "Traceback" not in log
    # the same episode in-process, every tick driven by the safe command
    config = EpisodeConfig(max_steps=steps)
    sim = HopperSim(DEFAULT_PARAMS)
    try:
        run = Episode(sim, FIXED, config)
        checked = 0
        while (tick := run.next_tick()) is not None:
            if tick.decision is not None:
                run.decide(HAND_TUNED)
            assert np.abs(poses[tick.time_ns] - tick.observation.position).max() <= 1e-9, tick.time_ns
            checked += 1
            run.apply(SAFE_COMMAND)
    finally:
        sim.close()
    assert checked == n


def test_bad_states_are_ignored_by_the_controller_and_it_answers_the_next_good_one():
    """The controller alone; the test plays the sim. A state pair with NaN, inf, a zero quaternion or the joints
    in the wrong order gets no command and a warning naming the problem; the good states around them are
    answered, each with a finite command stamped with its tick."""
    overrides = {"raibert_controller": {"wait_for_gains": False}}
    with running_graph(overrides, nodes=("raibert_controller",)) as (graph, observer, _):
        node = observer.node
        joints_pub = node.create_publisher(JointState, hi.JOINT_STATES_TOPIC, hi.STATE_QOS)
        odom_pub = node.create_publisher(Odometry, hi.ODOM_TOPIC, hi.STATE_QOS)
        answers: dict[int, JointCommand] = {}

        def on_command(msg: Float64MultiArray) -> None:
            ns, command = hi.msg_to_command(msg)
            answers[ns] = command

        commands = node.create_subscription(Float64MultiArray, hi.JOINT_COMMANDS_TOPIC, on_command, hi.STATE_QOS)
        observer.wait_for(lambda: joints_pub.get_subscription_count() > 0 and odom_pub.get_subscription_count() > 0
                          and commands.get_publisher_count() > 0, 30, "the controller's topics matched")
        spoilers = {
            "position": lambda j, o: setattr(o.pose.pose.position, "z", math.nan),
            "angular_velocity": lambda j, o: setattr(o.twist.twist.angular, "y", math.inf),
            "unit quaternion": lambda j, o: setattr(o.pose.pose.orientation, "w", 0.0),
            "names": lambda j, o: setattr(j, "name", ["leg", "hip_roll", "hip_pitch"]),
        }
        obs = Observation(time=0.0, position=np.array([0.0, 0.0, 0.9]), orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                          linear_velocity=np.zeros(3), angular_velocity=np.zeros(3), joint_positions=np.zeros(3),
                          joint_velocities=np.zeros(3))
        good, bad = [], []
        for i, spoil in enumerate([None, *spoilers.values(), None]):
            ns = (i + 1) * 5_000_000
            joints, odom = hi.observation_to_msgs(obs, ns)
            if spoil is not None:
                spoil(joints, odom)
            (bad if spoil else good).append(ns)
            joints_pub.publish(joints)
            odom_pub.publish(odom)
        observer.wait_for(lambda: set(good) <= set(answers), 30, "answers to the good states")
        # the controller handles pairs in stamp order: once the last good one is answered, the bad ones are past;
        # its log line comes through a pipe, which can be slower than DDS
        warning = re.compile(r"ignored a state at 10000000 ns: non-finite value\(s\) in position")
        observer.wait_for(lambda: any(warning.search(line) for line in graph.output), 30, "the warning")
        log = "\n".join(graph.output)
    assert not set(bad) & set(answers), sorted(answers)
    # each answer is what the controller law gives for the good states alone, in order (the bad ones never reached it)
    reference = RaibertController(ControllerParams(), HAND_TUNED)
    for k, ns in enumerate(good):
        state = dataclasses.replace(obs, time=ns * 1e-9)
        if k == 0:
            reference.reset(state.time)
        reference.observe(state)
        assert np.array_equal(answers[ns].as_array(), reference.command(state).as_array()), ns
    assert "Traceback" not in log


@pytest.mark.parametrize("params, problem", [
    (["-p", "checkpoint_path:={tmp}/online_q.pkl"], "must end in .npz"),
    (["-p", "checkpoint_path:={tmp}"], "must end in .npz"),
    (["-p", "initial_q_file:={tmp}/no_such_q.npz"], "is not an existing file"),
])
def test_a_bad_learning_path_stops_the_scheduler_at_start_with_one_line(tmp_path, params, problem):
    scheduler = str(find_executable("q_scheduler", "q_scheduler_node"))
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        args = [scheduler, "--ros-args", "-p", "policy:=learning", *(p.format(tmp=tmp_path) for p in params)]
        run = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().count("\n") == 0 and problem in run.stderr, run.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("params, problem", [
    ([], "policy table_bandit needs bandit_file"),
    (["-p", "bandit_file:={tmp}/no_such_bandit.npz"], "no such table bandit file"),
    (["-p", "bandit_file:={schedules}/ground-modes.npz"], "not a table bandit file (missing counts"),
])
def test_a_table_bandit_without_readable_tables_stops_the_scheduler_at_start_with_one_line(tmp_path, params, problem):
    scheduler = str(find_executable("q_scheduler", "q_scheduler_node"))
    schedules = Path(hopper_bringup.__file__).parent / "schedules"
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        args = [scheduler, "--ros-args", "-p", "policy:=table_bandit",
                *(p.format(tmp=tmp_path, schedules=schedules) for p in params)]
        run = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().count("\n") == 0 and problem in run.stderr, run.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_an_answer_sent_before_the_simulation_matched_is_sent_again_when_it_does():
    """Discovery is not symmetric in time: a state can reach the controller before the controller's command
    writer has matched the simulation's reader, and that answer goes to nobody. The controller resends its
    last answer when a reader matches, so the simulation does not wait out the tick's timeout."""
    with running_graph({"raibert_controller": {"wait_for_gains": False}}, nodes=("raibert_controller",)) as (
            _graph, observer, _):
        node = observer.node
        joints_pub = node.create_publisher(JointState, hi.JOINT_STATES_TOPIC, hi.STATE_QOS)
        odom_pub = node.create_publisher(Odometry, hi.ODOM_TOPIC, hi.STATE_QOS)
        observer.wait_for(lambda: joints_pub.get_subscription_count() > 0 and odom_pub.get_subscription_count() > 0,
                          30, "the controller's state subscriptions")
        obs = Observation(time=0.0, position=np.array([0.0, 0.0, 0.9]), orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                          linear_velocity=np.zeros(3), angular_velocity=np.zeros(3), joint_positions=np.zeros(3),
                          joint_velocities=np.zeros(3))
        for pub, msg in zip((joints_pub, odom_pub), hi.observation_to_msgs(obs, 5_000_000), strict=True):
            pub.publish(msg)
        # no reader to tell us when the answer went out: give it 1 s (it takes ~1 ms). This only keeps the test
        # able to fail; passing never depends on it
        answered_at = time.monotonic()
        wait_for(lambda: time.monotonic() - answered_at > 1.0, 2, "the answer to go out, to nobody", observer.spin)
        answers: list[int] = []  # VOLATILE: a reader created now gets nothing sent before it matched...
        node.create_subscription(Float64MultiArray, hi.JOINT_COMMANDS_TOPIC,
                                 lambda m: answers.append(hi.msg_to_command(m)[0]), hi.STATE_QOS)
        observer.wait_for(lambda: answers, 30, "the answer sent again once this reader matched")  # ...but this
    assert answers == [5_000_000]
