"""The parameters of raibert_controller_node: the live gains, the controller's fixed settings, the waits.

Kept apart from the node so that ``hopper launch --set`` and the config check can read them without starting it.
"""

from __future__ import annotations

from typing import Any

from hopper_core.control.controller import ControllerParams
from hopper_core.control.gains import GAIN_NAMES, GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.robot.model import JOINT_NAMES
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import ParamSpec

CMD_VEL_MODES = ("latest", "stamped")

PARAMS = [
    ParamSpec("k_foot", HAND_TUNED.k_foot, "foot placement gain, s (m of foot offset per m/s of speed error)",
              *GAIN_RANGES["k_foot"]),
    ParamSpec("kp_att", HAND_TUNED.kp_att, "stance attitude gain, 1/s (hip rad/s per rad of tilt)",
              *GAIN_RANGES["kp_att"]),
    ParamSpec("kd_att", HAND_TUNED.kd_att, "stance attitude rate gain (hip rad/s per rad/s of body rate)",
              *GAIN_RANGES["kd_att"]),
    ParamSpec("joints", list(JOINT_NAMES), "order of the values in /hopper/joint_commands", read_only=True),
    ParamSpec("desired_velocity_x", 0.0, "speed command along odom x, m/s", -2.0, 2.0),
    ParamSpec("desired_velocity_y", 0.0, "speed command along odom y, m/s", -2.0, 2.0),
    ParamSpec("cmd_vel_mode", "latest", "how /cmd_vel sets the speed command: latest = from the next tick on, until "
              "another comes (a person driving); stamped = each tick waits for the /cmd_vel stamped with it (lockstep "
              "with a scenario's profile: the in-process trajectory)", choices=CMD_VEL_MODES, read_only=True),
    ParamSpec("target_apex_height", 0.75, "body height at the top of flight, m", 0.65, 1.0),
    ParamSpec("kp_flight", 20.0, "flight hip servo, 1/s (hip rad/s per rad of angle error)", 1.0, 100.0),
    ParamSpec("wait_for_gains", True, "at a bound start, wait for the scheduler's tagged gains (lockstep)"),
    ParamSpec("gains_timeout_s", 0.5, "wall time to wait for a scheduler's gains before keeping the current",
              0.0, 60.0),
]

WAITS = {"wait_for_gains", "gains_timeout_s", "use_sim_time", "cmd_vel_mode"}
"""Parameters that are neither gains nor the controller's settings (read where they are used)."""


def controller_params(values: dict[str, Any]) -> ControllerParams:
    return ControllerParams(desired_velocity=(values["desired_velocity_x"], values["desired_velocity_y"]),
                            target_apex_height=values["target_apex_height"], kp_flight=values["kp_flight"])


def gains(values: dict[str, Any]) -> Gains:
    return Gains(*(float(values[name]) for name in GAIN_NAMES))


def check(values: dict[str, Any]) -> str | None:
    return hi.joints_problem(values["joints"])
