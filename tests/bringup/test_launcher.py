"""What `hopper launch` gives its nodes before any of them starts: the environment, and a refused config."""

import argparse
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hopper_bringup.cli import _node_args, parameter_override
from hopper_bringup.config import ConfigError, load_config
from hopper_bringup.launcher import graph_environment

HOPPER = str(Path(sys.prefix) / "bin" / "hopper")


def test_dds_stays_on_this_host_unless_the_user_set_a_range():
    assert graph_environment({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    chosen = graph_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "42"})
    assert chosen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and chosen["ROS_DOMAIN_ID"] == "42"


def test_a_missing_config_is_one_clear_line_and_exit_code_2(tmp_path):
    missing = tmp_path / "nowhere.yaml"
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(missing)
    run = subprocess.run([HOPPER, "launch", "--config", str(missing)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "no such config file" in run.stderr, run.stderr


def test_set_overrides_a_declared_parameter_and_refuses_typos_in_one_line():
    args = argparse.Namespace(mode=None, episodes=None, gui=False, learn=None,
                              set=["q_scheduler.epsilon=0.05", "hopper_sim.ic_vx=0.5"])
    extra = _node_args(args)
    assert extra["q_scheduler"] == ["-p", "epsilon:=0.05"] and extra["hopper_sim"] == ["-p", "ic_vx:=0.5"]
    for text, problem in [("q_scheduler.epsilom=0.1", "has no parameter 'epsilom'"),
                          ("scheduler.epsilon=0.1", "unknown node 'scheduler'"),
                          ("q_scheduler.epsilon", "expected NODE.NAME=VALUE"),
                          ("q_scheduler.epsilon=", "expected NODE.NAME=VALUE"),
                          ("epsilon=0.1", "expected NODE.NAME=VALUE")]:
        with pytest.raises(ConfigError, match=re.escape(problem)):
            parameter_override(text)
    run = subprocess.run([HOPPER, "launch", "--set", "q_scheduler.epsilom=0.1"], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "epsilom" in run.stderr


def test_learn_switches_to_online_learning_on_the_training_starts_and_set_wins(tmp_path):
    checkpoint = tmp_path / "q.npz"
    args = argparse.Namespace(mode="lockstep", episodes=3, gui=False, learn=str(checkpoint),
                              set=["hopper_sim.conditions=test"])
    extra = _node_args(args)
    assert extra["q_scheduler"] == ["-p", "policy:=learning", "-p", f"checkpoint_path:={checkpoint}"]
    assert extra["hopper_sim"] == ["-p", "mode:=lockstep", "-p", "episodes:=3", "-p", "conditions:=train",
                                   "-p", "scenario_split:=train", "-p", "conditions:=test"]  # the last wins: --set


def test_learn_expands_the_home_directory(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    args = argparse.Namespace(mode=None, episodes=None, gui=False, learn="~/q.npz", set=None)
    assert f"checkpoint_path:={tmp_path / 'q.npz'}" in _node_args(args)["q_scheduler"]


def test_a_node_whose_launcher_is_gone_does_not_start():
    """A node follows the launcher named in its environment (it asks for SIGTERM when that process dies); if
    that process is not its parent any more, the launcher died before the node could ask: it must not start."""
    from hopper_bringup.launcher import find_executable
    from hopper_ros.node_tools import LAUNCHER_PID_ENV

    node = str(find_executable("q_scheduler", "q_scheduler_node"))
    not_the_parent = "1"
    run = subprocess.run([node], env={**graph_environment(), LAUNCHER_PID_ENV: not_the_parent}, capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 1 and "the launcher (pid 1) that started this node is gone" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr


def test_learn_from_an_existing_checkpoint_continues_with_the_next_training_starts(tmp_path, capsys):
    import numpy as np

    from hopper_core.learning.qfunction import RBFQFunction

    q = RBFQFunction(np.zeros(9), np.ones(9), np.zeros((1, 9)), np.zeros(1), np.zeros((1, 3)),
                     settings={"online_episodes_seen": "7.0"})
    checkpoint = q.save(tmp_path / "q.npz")
    args = argparse.Namespace(mode=None, episodes=None, gui=False, learn=str(checkpoint),
                              set=["hopper_sim.first_condition=0"])
    sim = _node_args(args)["hopper_sim"]
    assert sim == ["-p", "conditions:=train", "-p", "scenario_split:=train", "-p", "first_condition:=7",
                   "-p", "first_condition:=0"]  # --set wins
    assert "has begun 7 episodes; training continues from start 7" in capsys.readouterr().out
    (tmp_path / "junk.npz").write_bytes(b"junk")  # unreadable: the scheduler moves it aside and starts over
    assert _node_args(argparse.Namespace(mode=None, episodes=None, gui=False, learn=str(tmp_path / "junk.npz"),
                                         set=None))["hopper_sim"] == ["-p", "conditions:=train",
                                                                      "-p", "scenario_split:=train"]


def test_bandit_learns_ground_s_tables_online_on_its_training_episodes_and_a_resume_continues_them(tmp_path, capsys):
    from hopper_bringup.cli import SHIPPED_BANDIT
    from hopper_core.learning.table_bandit import ModeTableBandit

    checkpoint = tmp_path / "bandit.npz"
    args = argparse.Namespace(mode=None, episodes=None, gui=False, learn=None, set=None, bandit=str(checkpoint))
    extra = _node_args(args)
    assert extra["q_scheduler"] == ["-p", "policy:=table_bandit", "-p", f"bandit_file:={SHIPPED_BANDIT}",
                                    "-p", f"checkpoint_path:={checkpoint}"]
    assert extra["hopper_sim"] == ["-p", "conditions:=train", "-p", "scenario_split:=train", "-p", "scenario:=ground"]
    bandit = ModeTableBandit.load(SHIPPED_BANDIT)
    bandit.observe(1, 500.0)
    bandit.observe(2, 700.0)
    bandit.save(checkpoint)  # two episodes learned: the simulation goes on from the third training episode
    args.scenario = "terrain"  # and --scenario, if given, is the one it runs
    assert _node_args(args)["hopper_sim"] == ["-p", "conditions:=train", "-p", "scenario_split:=train",
                                              "-p", "first_condition:=2", "-p", "scenario:=terrain"]
    assert "has begun 2 episodes; training continues from start 2" in capsys.readouterr().out


def test_scenario_runs_the_scenario_and_in_lockstep_the_controller_pairs_its_commands(tmp_path):
    from hopper_bringup.cli import scenario_args

    args = argparse.Namespace(mode=None, episodes=None, gui=False, learn=None, set=None, scenario="push")
    extra = _node_args(args)
    assert extra["hopper_sim"] == ["-p", "scenario:=push"]
    assert extra["raibert_controller"] == ["-p", "cmd_vel_mode:=stamped"]
    assert scenario_args("push", "realtime") == (["-p", "scenario:=push"], [])  # a person's /cmd_vel: latest
    still = tmp_path / "still.yaml"
    still.write_text("name: still\npushes: 2\n")  # no speed command: nothing to pair
    assert scenario_args(str(still), "lockstep") == (["-p", f"scenario:={still}"], [])
    for bad, says in (("pussh", "unknown scenario 'pussh': the suite has speed, push"),
                      (str(tmp_path / "none.yaml"), "unknown scenario"),):
        with pytest.raises(ConfigError, match=says):
            scenario_args(bad, "lockstep")
    typo = tmp_path / "typo.yaml"
    typo.write_text("name: typo\npushs: 2\n")
    with pytest.raises(ConfigError, match=r"unknown scenario key.*pushs"):
        scenario_args(str(typo), "lockstep")
