"""`colcon build` of ros_ws lays the packages out where `ros2 run` on a full ROS 2 install looks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
EXECUTABLES = {
    "hopper_sim": "hopper_sim_node",
    "raibert_controller": "raibert_controller_node",
    "q_scheduler": "q_scheduler_node",
}
PACKAGES = ["hopper_core", "hopper_ros", *EXECUTABLES, "hopper_bringup"]


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("colcon")
    shutil.copytree(REPO / "ros_ws" / "src", work / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    colcon = Path(sys.prefix) / "bin" / "colcon"
    result = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=work, capture_output=True, text=True,
                            timeout=600, env=dict(os.environ, COLCON_HOME=str(work / ".colcon")))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return work / "install"


def test_every_package_builds_and_is_in_the_ament_index(install):
    for package in PACKAGES:
        marker = install / package / "share" / "ament_index" / "resource_index" / "packages" / package
        assert marker.is_file(), f"{package} missing from the ament index"
        assert (install / package / "share" / package / "package.xml").is_file()


def test_executables_land_where_ros2_run_looks(install):
    for package, executable in EXECUTABLES.items():
        path = install / package / "lib" / package / executable
        assert path.is_file() and os.access(path, os.X_OK), f"{path} missing"


def test_the_config_is_installed_in_share(install):
    assert (install / "hopper_bringup" / "share" / "hopper_bringup" / "config" / "hopper.yaml").is_file()


def test_the_launch_file_is_installed_in_share(install):
    launch = install / "hopper_bringup" / "share" / "hopper_bringup" / "launch" / "hopper.launch.py"
    assert launch.is_file(), "ros2 launch hopper_bringup hopper.launch.py would not find it"
    source = REPO / "ros_ws" / "src" / "hopper_bringup" / "launch" / "hopper.launch.py"
    assert launch.read_text() == source.read_text()
