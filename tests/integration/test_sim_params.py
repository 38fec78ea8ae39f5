"""Parameters of the simulation node on the live graph: wear set at runtime, and the GUI without a display."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Float64MultiArray

from hopper_bringup.launcher import find_executable
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_ros import interfaces as hi

from .graph_harness import HOPPER, reserved_domain, running_graph, wait_for

pytestmark = pytest.mark.integration

STEPS = 200  # 2 s episodes: many of them in a short test
FIXED = InitialCondition(roll=0.0, pitch=0.0, drop_height=0.2, vx=0.0, vy=0.0)  # the sim's ic_* defaults
Signature = tuple[tuple[int, int, float], ...]


def signature(messages: list[hi.BoundMessage]) -> Signature:
    """What an episode did, as /hopper/bound tells it: (bound, start ns, reward of the bound before) each."""
    return tuple((m.bound, m.time_ns, round(m.reward, 9)) for m in messages)


def reference(stiffness: float, **body: float) -> tuple[Signature, float]:
    """The same episode in-process with this leg spring (and body): its signature and its mean complete-bound
    duration."""
    robot = DEFAULT_PARAMS.with_changes(spring_stiffness=stiffness, **body)
    result = run_episode(FIXED, FixedGainsPolicy(), EpisodeConfig(robot=robot, max_steps=STEPS))
    bounds = result.bounds
    rows = [(i, round(b.start_time * 1e9), round(bounds[i - 1].reward if i else 0.0, 9)) for i, b in enumerate(bounds)]
    rows.append((len(bounds), STEPS * 10**7, round(bounds[-1].reward, 9)))  # the done message
    complete = [b.duration for b in bounds if b.complete]
    return tuple(rows), sum(complete) / len(complete)


def episode_kinds(bounds: list[hi.BoundMessage], default: Signature, worn: Signature) -> str:
    """Each episode seen whole, in order: D if it did what the nominal robot does, W if what the worn one does,
    X if neither (a change that cut through it)."""
    per_episode: dict[int, list[hi.BoundMessage]] = {}
    for b in bounds:
        per_episode.setdefault(b.episode, []).append(b)
    finished = [e for e in sorted(per_episode) if per_episode[e][-1].done and per_episode[e][0].bound == 0]
    return "".join("D" if signature(per_episode[e]) == default else "W" if signature(per_episode[e]) == worn
                   else "X" for e in finished)


def test_spring_stiffness_set_on_the_running_sim_changes_the_hopping_and_survives_episode_resets():
    default, default_period = reference(DEFAULT_PARAMS.spring_stiffness)
    worn, worn_period = reference(1500.0)
    assert worn_period > default_period + 0.05  # a softer leg: longer stances, so longer bounds
    overrides = {"hopper_sim": {"episodes": 0, "conditions": "fixed", "max_steps": STEPS,
                                "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0}}
    bounds: list[hi.BoundMessage] = []
    with running_graph(overrides) as (graph, observer, _):
        env = dict(os.environ, ROS_DOMAIN_ID=graph.launcher.env["ROS_DOMAIN_ID"],
                   ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")

        def param(*args: str) -> subprocess.CompletedProcess:
            """`hopper param ...`, spinning the observer meanwhile (it must not fall behind /hopper/bound)."""
            proc = subprocess.Popen([HOPPER, "param", *args], env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            try:
                observer.wait_for(lambda: proc.poll() is not None, 60, f"hopper param {' '.join(args)}")
            finally:
                if proc.poll() is None:
                    proc.kill()
            out, err = proc.communicate()
            return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)

        def episodes_done() -> int:
            return sum(b.done for b in bounds)

        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: episodes_done() >= 2, 120, "two episodes with the nominal spring")
        assert param("get", "hopper_sim", "spring_stiffness").stdout.strip() == "Double value is: 3000.0"
        accepted = param("set", "hopper_sim", "spring_stiffness", "1500.0")
        assert accepted.returncode == 0 and accepted.stdout.strip() == "Set parameter successful"
        assert param("get", "hopper_sim", "spring_stiffness").stdout.strip() == "Double value is: 1500.0"
        for name, value in (("spring_stiffness", "100.0"), ("imu_roll_bias", "1.0")):
            refused = param("set", "hopper_sim", name, value)
            assert refused.returncode == 1 and "Setting parameter failed" in refused.stderr, refused
        assert param("get", "hopper_sim", "spring_stiffness").stdout.strip() == "Double value is: 1500.0"
        assert param("get", "hopper_sim", "imu_roll_bias").stdout.strip() == "Double value is: 0.0"
        after_refusals = episodes_done()
        observer.wait_for(lambda: episodes_done() >= after_refusals + 3, 120, "three more episodes")
        log = "\n".join(graph.output)
    assert "wear: spring_stiffness 3000.0 -> 1500.0 N/m" in log
    assert log.count("wear: ") == 1  # the refused values were never applied

    kinds = episode_kinds(bounds, default, worn)
    # nominal episodes, at most one that the change cut through, then every episode with the softer spring:
    # the change is live at once and survives every episode reset, and the refused sets changed nothing
    assert re.fullmatch("D{2,}X?W{3,}", kinds), kinds


def test_gui_without_a_display_exits_with_one_line():
    sim = str(find_executable("hopper_sim", "hopper_sim_node"))
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    absent = next(n for n in range(97, 200) if not os.path.exists(f"/tmp/.X11-unix/X{n}"))
    with reserved_domain() as domain:
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")

        def sim_with(*params: str, **extra_env: str) -> subprocess.CompletedProcess:
            args = [a for p in params for a in ("-p", p)]
            return subprocess.run([sim, "--ros-args", *args], env=dict(env, **extra_env), capture_output=True,
                                  text=True, timeout=60)

        unset = sim_with("gui:=true")
        unreachable = sim_with("gui:=true", DISPLAY=f":{absent}")  # PyBullet alone would kill the process
        bad_wear = sim_with("imu_pitch_bias:=0.5")
    for run in (unset, unreachable, bad_wear):
        assert run.returncode == 2, run
        assert run.stderr.strip().count("\n") == 0 and "Traceback" not in run.stderr + run.stdout, run
    assert "gui:=true" in unset.stderr and "DISPLAY is not set" in unset.stderr
    assert f"cannot reach the X display DISPLAY=:{absent}" in unreachable.stderr
    assert "imu_pitch_bias" in bad_wear.stderr and "out of range" in bad_wear.stderr


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (apt-get install xvfb) for a display")
def test_gui_opens_where_there_is_a_display():
    sim = str(find_executable("hopper_sim", "hopper_sim_node"))
    number = next(n for n in range(97, 200) if not os.path.exists(f"/tmp/.X11-unix/X{n}"))
    xvfb = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: os.path.exists(f"/tmp/.X11-unix/X{number}"), 20, "Xvfb")
        with reserved_domain() as domain:
            env = dict(os.environ, DISPLAY=f":{number}", ROS_DOMAIN_ID=str(domain),
                       ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
            # no peers: past the GUI, the node waits for a controller, gives up after 3 s, and says so
            run = subprocess.run([sim, "--ros-args", "-p", "gui:=true", "-p", "peer_timeout_s:=3.0"], env=env,
                                 capture_output=True, text=True, timeout=60)
    finally:
        xvfb.terminate()
        xvfb.wait(timeout=10)
    assert run.returncode == 2 and "did not appear within peer_timeout_s" in run.stderr, run
    assert "waiting for a controller" in run.stdout + run.stderr


def test_a_body_change_set_on_the_running_sim_acts_from_the_next_episode_whole():
    """hip_limit and body_mass are baked into the body: set mid-episode, the running episode finishes with the
    old body and every later one runs the new body, exactly as in-process."""
    body = {"hip_limit": 0.2, "body_mass": 14.0}
    default, _ = reference(DEFAULT_PARAMS.spring_stiffness)
    worn, _ = reference(DEFAULT_PARAMS.spring_stiffness, **body)
    assert worn != default
    overrides = {"hopper_sim": {"episodes": 0, "conditions": "fixed", "max_steps": STEPS,
                                "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0}}
    bounds: list[hi.BoundMessage] = []
    with running_graph(overrides) as (graph, observer, _):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        client = AsyncParameterClient(observer.node, hi.SIM_NODE)
        observer.wait_for(client.services_are_ready, 30, "the simulation's parameter services")
        observer.start_sim()
        observer.wait_for(lambda: sum(b.done for b in bounds) >= 2 and not bounds[-1].done, 120,
                          "two episodes with the nominal body, and the third one running")
        future = client.set_parameters([Parameter(name, value=value) for name, value in body.items()])
        observer.wait_for(future.done, 30, "the parameter set")
        assert all(r.successful for r in future.result().results)
        set_during = bounds[-1].episode
        observer.wait_for(lambda: sum(b.done for b in bounds) >= set_during + 3, 120, "two more episodes")
        log = "\n".join(graph.output)
    assert "wear: hip_limit 0.7853981633974483 -> 0.2 rad (a new body from the next episode" in log
    kinds = episode_kinds(bounds, default, worn)
    # the set lands in episode 2 or later (the sim runs on meanwhile): no episode is cut through by it
    assert re.fullmatch("D{3,}W{2,}", kinds), kinds
