"""What `hopper launch` gives its nodes before any of them starts: the environment, and a refused config."""

import subprocess
import sys
from pathlib import Path

import pytest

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
