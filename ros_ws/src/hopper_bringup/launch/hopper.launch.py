"""``ros2 launch hopper_bringup hopper.launch.py [config:=FILE] [mode:=lockstep|realtime] [episodes:=N] [scenario:=S]``

The ROS 2 launch twin of ``hopper launch``: the same three executables, each started with
``--ros-args --params-file CONFIG`` (by default the installed share/hopper_bringup/config/hopper.yaml, the file
``hopper launch`` reads), the config checked first by the same ``load_config``, and the same overrides for
``mode``, ``episodes`` and ``scenario`` (empty: keep the config's values). When any node exits the whole launch
stops.

tests/test_launch_file.py checks this file statically (``launch`` is not installable from the PyPI wheels).
"""

import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

# node name -> (package, executable): hopper_bringup.config.NODES, spelled out (a test keeps the two equal)
NODES = {
    "hopper_sim": ("hopper_sim", "hopper_sim_node"),
    "raibert_controller": ("raibert_controller", "raibert_controller_node"),
    "q_scheduler": ("q_scheduler", "q_scheduler_node"),
}


def overrides(mode: str, episodes: str, scenario: str = "", scenario_has_command: bool = True) -> dict:
    """Per-node parameters over the config, as ``hopper launch --mode M --episodes N --scenario S`` sets them."""
    params = {name: {} for name in NODES}
    if mode:
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, not {mode!r}")
        params["hopper_sim"]["mode"] = mode
        # in realtime nobody waits: the controller answers every tick at once, with the gains it has
        params["raibert_controller"]["wait_for_gains"] = mode == "lockstep"
    if episodes:
        params["hopper_sim"]["episodes"] = int(episodes)
    if scenario:
        params["hopper_sim"]["scenario"] = scenario
        if scenario_has_command and mode != "realtime":  # lockstep: each tick waits for its stamped /cmd_vel
            params["raibert_controller"]["cmd_vel_mode"] = "stamped"
    return params


def start_nodes(context, *_args, **_kwargs):
    from hopper_bringup.config import load_config

    config = LaunchConfiguration("config").perform(context)
    load_config(Path(config))  # unknown nodes or parameters fail here, with one line, as in hopper launch
    scenario = LaunchConfiguration("scenario").perform(context)
    if scenario:
        from hopper_core.task.scenarios import load_scenario

        scenario_has_command = load_scenario(scenario).has_command  # an unknown one fails here, in one line
    else:
        scenario_has_command = False
    params = overrides(LaunchConfiguration("mode").perform(context), LaunchConfiguration("episodes").perform(context),
                       scenario, scenario_has_command)
    return [Node(package=package, executable=executable, name=name,
                 parameters=[config, params[name]] if params[name] else [config],
                 output="screen", on_exit=Shutdown(reason=f"{name} exited"))
            for name, (package, executable) in NODES.items()]


def generate_launch_description():
    default_config = os.path.join(get_package_share_directory("hopper_bringup"), "config", "hopper.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("config", default_value=default_config, description="the graph's YAML config"),
        DeclareLaunchArgument("mode", default_value="", description="lockstep | realtime; empty: the config's"),
        DeclareLaunchArgument("episodes", default_value="", description="episodes to run; empty: the config's"),
        DeclareLaunchArgument("scenario", default_value="", description="a scenario (name or YAML file); empty: none"),
        # as hopper launch: DDS stays on this host unless the caller chose otherwise
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")),
        SetEnvironmentVariable("PYTHONUNBUFFERED", "1"),
        OpaqueFunction(function=start_nodes),
    ])
