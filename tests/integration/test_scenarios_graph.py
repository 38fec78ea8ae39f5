"""Scenarios on the live graph: in lockstep a scenario's episode (speed commands on /cmd_vel, a push, terrain, a
patch, a payload, wear) is the in-process episode bit for bit; in realtime a person drives the hopper on /cmd_vel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

import hopper_bringup
from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import GainsPolicy, RandomGainsPolicy
from hopper_core.learning.fqi import load_schedule
from hopper_core.learning.imitation import ImitationSchedule, fit_imitation, imitation_features, save_imitation
from hopper_core.learning.modes import PATCH_SPEED_TESTS, ModeSchedule, save_modes
from hopper_core.task.episode import run_episode
from hopper_core.task.lookahead import AHEAD_NAMES
from hopper_core.task.scenarios import DEMO, SCENARIOS, Scenario
from hopper_ros import interfaces as hi

from .graph_harness import EVERY_MESSAGE_QOS, HOPPER, NodeOutput, running_graph, ticks_seen, wait_for
from .test_pushes_graph import world_velocity

pytestmark = pytest.mark.integration

EVERYTHING = Scenario("everything", seed=9, duration_s=4.0, command_changes=2, command_speed=(0.3, 1.0),
                      command_heading_deg=(-45.0, 45.0), pushes=1, push_size=(0.3, 0.5), blocks=1,
                      block_height=(0.02, 0.03), patches=1, patch_friction=(0.4, 0.6), payload_kg=(2.0, 4.0),
                      wear="spring=0.9,hip_torque=0.8", wear_level=(1.0, 1.0))
"""One short scenario with every part a scenario can have."""


def test_a_scenario_s_episode_through_the_lockstep_graph_is_the_in_process_one(tmp_path):
    path = tmp_path / "everything.yaml"
    path.write_text(yaml.safe_dump(EVERYTHING.to_dict()))
    index = 2
    overrides = {"hopper_sim": {"episodes": 1, "scenario": str(path), "first_condition": index,
                                "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0, "cmd_vel_mode": "stamped"},
                 "q_scheduler": {"policy": "random", "seed": 11}}
    poses: dict[int, Odometry] = {}
    commands: dict[int, tuple[float, float]] = {}
    bounds: list[hi.BoundMessage] = []
    ic, config = EVERYTHING.episode("heldout", index)
    reference = run_episode(ic, RandomGainsPolicy(seed=11), config, record=True, episode=0)
    last = round(reference.trajectory[-2, 0] * 1e9)  # its odometry can arrive after the done bound
    with running_graph(overrides) as (graph, observer, _):
        node = observer.node
        node.create_subscription(Odometry, hi.ODOM_TOPIC, lambda m: poses.update({hi.ns_of(m.header.stamp): m}),
                                 EVERY_MESSAGE_QOS)
        node.create_subscription(TwistStamped, hi.CMD_VEL_TOPIC, lambda m: commands.update(
            {hi.ns_of(m.header.stamp): (m.twist.linear.x, m.twist.linear.y)}), EVERY_MESSAGE_QOS)
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                 lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: any(b.done for b in bounds) and last in poses and last in commands, 180,
                          "the episode to finish")
    assert any(f"episode 0: everything heldout {index}, " in line for line in graph.output)
    assert config.command and config.pushes and config.terrain.blocks and config.payloads
    ref = reference.trajectory
    rows = {round(row[0] * 1e9): row for row in ref[:-1]}
    for ns in ticks_seen(poses, ref[:-1, 0]):
        p, row = poses[ns].pose.pose.position, rows[ns]
        assert np.abs(np.array([p.x, p.y, p.z]) - row[1:4]).max() <= 1e-9, f"differs at t={row[0]:.2f} s"
    for ns in ticks_seen(commands, ref[:-1, 0]):  # the profile, on /cmd_vel, stamped for its tick
        assert commands[ns] == config.command.at(rows[ns][0])
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)
    assert [b.gains for b in bounds if b.bound > 0 or b.done] == [r.gains for r in reference.bounds]
    # the operating point travels with each decision: the command in force at the bound's start
    decisions = [b for b in bounds if not b.done]
    assert [b.command for b in decisions] == [config.command.at(b.time_ns * 1e-9) for b in decisions]
    assert len({b.command for b in decisions}) > 2
    # and what lies ahead of it: the command's next change and the block in front, as in-process
    assert [b.ahead for b in decisions] == [r.ahead for r in reference.bounds][:len(decisions)]
    assert any(any(a[:4]) for a in (b.ahead for b in decisions)) and any(any(b.ahead[4:]) for b in decisions)


def test_a_person_drives_the_hopper_on_cmd_vel_in_realtime_and_a_bad_command_is_refused():
    overrides = {"hopper_sim": {"mode": "realtime", "episodes": 0, "conditions": "fixed", "max_steps": 100_000},
                 "raibert_controller": {"wait_for_gains": False}}
    odom: list[Odometry] = []
    with running_graph(overrides) as (graph, observer, _config):
        observer.node.create_subscription(Odometry, hi.ODOM_TOPIC, odom.append, EVERY_MESSAGE_QOS)
        observer.start_sim()
        observer.wait_for(lambda: len(odom) > 200, 60, "a second of hopping")

        def publish(values: str) -> None:
            pub = NodeOutput([HOPPER, "topic", "pub", "--once", hi.CMD_VEL_TOPIC, "geometry_msgs/msg/TwistStamped",
                              values], graph.launcher.env)
            wait_for(lambda: pub.process.poll() is not None, 60, "hopper topic pub", observer.spin)
            assert pub.process.returncode == 0, pub.lines

        publish("{header: {frame_id: odom}, twist: {linear: {x: 3.0}}}")  # faster than the controller goes
        observer.wait_for(lambda: any("ignored a /cmd_vel message: a speed command is at most 2.0 m/s" in line
                                      for line in graph.output), 30, "the refusal")
        publish("{header: {frame_id: odom}, twist: {linear: {x: 0.6, y: -0.2}}}")
        observer.wait_for(lambda: any("speed command (0.600, -0.200) m/s" in line for line in graph.output), 30,
                          "the command")
        sent = len(odom)
        observer.wait_for(lambda: len(odom) > sent + 1600, 90, "eight more seconds")
    velocity = np.array([world_velocity(m) for m in odom[-800:]])  # the last four seconds
    assert velocity[:, :2].mean(axis=0) == pytest.approx([0.6, -0.2], abs=0.15)
    assert not any("Traceback" in line for line in graph.output)


SHIPPED_SCHEDULE = Path(hopper_bringup.__file__).parent / "schedules" / "demo.npz"


def test_the_shipped_schedule_chooses_the_gains_on_the_graph_as_in_process_and_says_what_it_believes():
    index = 1
    overrides = {"hopper_sim": {"episodes": 1, "scenario": "demo", "first_condition": index,
                                "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0, "cmd_vel_mode": "stamped"},
                 "q_scheduler": {"policy": "schedule", "schedule_file": str(SHIPPED_SCHEDULE)}}
    bounds: list[hi.BoundMessage] = []
    beliefs: list[np.ndarray] = []
    with running_graph(overrides) as (_graph, observer, _):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                 lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        node.create_subscription(Float64MultiArray, hi.Q_VALUES_TOPIC,
                                 lambda m: beliefs.append(np.array(m.data[1:]).reshape(-1, 5)), hi.Q_VALUES_QOS)
        observer.start_sim()
        observer.wait_for(lambda: any(b.done for b in bounds), 180, "the episode to finish")
        decisions = sum(not b.done for b in bounds)
        observer.wait_for(lambda: len(beliefs) >= decisions, 30, "the Q-values of every decision")
    ic, config = DEMO.episode("heldout", index)
    reference = run_episode(ic, load_schedule(SHIPPED_SCHEDULE), config, record=False, episode=0)
    assert [b.gains for b in bounds if b.bound > 0 or b.done] == [r.gains for r in reference.bounds]
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)
    chosen = [Gains.from_array(table[table[:, 4] == 1][0, :3]) for table in beliefs]
    assert chosen == [r.gains for r in reference.bounds][:len(chosen)] and len(chosen) == decisions
    assert all(np.all(np.isfinite(table[:, 3])) for table in beliefs)


SHIPPED_IMITATION = SHIPPED_SCHEDULE.parent / "terrain-imitation.npz"


def scheduled_bounds(scenario: str, index: int, schedule: Path) -> list[hi.BoundMessage]:
    """The /hopper/bound messages of held-out episode ``index`` of ``scenario`` (a name or a YAML file) on the
    lockstep graph, with ``policy:=schedule`` playing ``schedule``."""
    overrides = {"hopper_sim": {"episodes": 1, "scenario": scenario, "first_condition": index,
                                "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
                 "raibert_controller": {"gains_timeout_s": 30.0, "cmd_vel_mode": "stamped"},
                 "q_scheduler": {"policy": "schedule", "schedule_file": str(schedule)}}
    bounds: list[hi.BoundMessage] = []
    with running_graph(overrides) as (_graph, observer, _):
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)
        observer.start_sim()
        observer.wait_for(lambda: any(b.done for b in bounds), 180, "the episode to finish")
    return bounds


class TellingNothingAhead(GainsPolicy):
    """A schedule asked without what lies ahead (``choose_ahead`` falls back to ``choose_at``)."""

    def __init__(self, schedule: GainsPolicy) -> None:
        self.schedule = schedule

    def choose(self, state, bound):
        return self.schedule.choose(state, bound)

    def choose_at(self, state, bound, command):
        return self.schedule.choose_at(state, bound, command)


def test_a_schedule_that_looks_ahead_reads_it_on_the_graph_as_in_process(tmp_path):
    """A lookahead imitation whose gains follow what lies ahead (made here, so the test fails if /hopper/bound
    does not carry it to the scheduler): the graph plays the in-process gains on an episode with command changes
    and a block."""
    rng = np.random.default_rng(0)
    n = 600
    states, commands = rng.normal(scale=0.3, size=(n, 6)), rng.uniform(0.3, 1.0, size=(n, 2))
    ahead = np.column_stack([rng.normal(scale=0.3, size=(n, 4)), rng.choice([0.0, 0.03], size=(n, 3)),
                             rng.choice([0.0, -0.5], size=(n, 4))])  # command changes, steps, a patch
    low, high = gain_bounds()
    unit = np.column_stack([0.5 + 0.4 * np.tanh(ahead[:, 1]) + 0.4 * ahead[:, 9], 0.2 + 10 * ahead[:, 5],
                            0.5 + 0.4 * np.tanh(ahead[:, 0])])
    features = imitation_features(states, commands, ahead, AHEAD_NAMES)
    forest = fit_imitation(features, low + np.clip(unit, 0, 1) * (high - low), n_estimators=5, min_samples_leaf=5)
    schedule = save_imitation(ImitationSchedule(forest, HAND_TUNED, 1.0, ahead=AHEAD_NAMES), tmp_path / "ahead.npz")
    path = tmp_path / "everything.yaml"
    path.write_text(yaml.safe_dump(EVERYTHING.to_dict()))
    index = 2
    bounds = scheduled_bounds(str(path), index, schedule)
    ic, config = EVERYTHING.episode("heldout", index)
    reference = run_episode(ic, load_schedule(schedule), config, record=False, episode=0)
    blind = run_episode(ic, TellingNothingAhead(load_schedule(schedule)), config, record=False, episode=0)
    played = [b.gains for b in bounds if b.bound > 0 or b.done]
    assert played == [r.gains for r in reference.bounds]
    assert played != [r.gains for r in blind.bounds]  # told nothing ahead, it would have played other gains


def test_a_mode_schedule_told_the_patches_ahead_plays_its_modes_on_the_graph_as_in_process(tmp_path):
    """A schedule over ground's told modes (a slippery patch under the body or ahead, a fast command), one gain
    vector per mode: through ``policy:=schedule`` the graph plays the in-process gains on a ground episode, and
    they change as the patches come (the friction ahead reaches the scheduler on /hopper/bound)."""
    rows = [(0.1, 25.0, 0.3), (0.1, 25.0, 0.7), (0.0, 25.0, 0.3), (0.0, 25.0, 0.05)]
    table = np.array(rows + [(g[0], 45.0, g[2]) for g in rows])  # fast: kp_att 45
    schedule = save_modes(ModeSchedule(PATCH_SPEED_TESTS, table), tmp_path / "ground-modes.npz")
    index = 2  # slow; patches under the body and ahead
    bounds = scheduled_bounds("ground", index, schedule)
    ic, config = SCENARIOS["ground"].episode("heldout", index)
    reference = run_episode(ic, load_schedule(schedule), config, record=False, episode=0)
    played = [b.gains for b in bounds if b.bound > 0 or b.done]
    assert played == [r.gains for r in reference.bounds]
    assert len(set(played)) == 4  # the four slow modes: clear, leaving a patch, approaching one, on one
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)


def test_the_shipped_imitation_schedule_moves_the_gains_on_the_graph_as_in_process():
    """The oracle's imitation (``hopper learn --learner imitation``) through ``policy:=schedule``: a gain vector per
    bound that changes with the state, the same as in-process, on a terrain episode."""
    index = 3
    bounds = scheduled_bounds("terrain", index, SHIPPED_IMITATION)
    ic, config = SCENARIOS["terrain"].episode("heldout", index)
    reference = run_episode(ic, load_schedule(SHIPPED_IMITATION), config, record=False, episode=0)
    played = [b.gains for b in bounds if b.bound > 0 or b.done]
    assert played == [r.gains for r in reference.bounds]
    assert len(set(played)) > len(played) // 2  # scheduled: the gains change from bound to bound
    assert sum(b.reward for b in bounds) == pytest.approx(reference.total_reward, abs=1e-9)
