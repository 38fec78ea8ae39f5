"""The parameters of hopper_sim_node: what each means, its unit and range, and what they make in the core.

Kept apart from the node so that ``hopper launch --set`` and the config check can read them without starting a
simulation.
"""

from __future__ import annotations

from typing import Any

from hopper_core.robot.initial_conditions import CONDITION_SETS, InitialCondition
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.pushes import PUSH_KINDS, PushConfig, parse_pushes
from hopper_core.robot.sim import RUNTIME_PARAMS, URDF_FIELDS
from hopper_core.task.episode import EpisodeConfig
from hopper_core.task.lockstep import MODES
from hopper_core.task.scenarios import SPLITS, Scenario, load_scenario
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import ParamSpec

PARAMS = [
    ParamSpec("mode", "lockstep", "lockstep: wait for each command; realtime: paced by the wall clock",
              choices=MODES),
    ParamSpec("control_rate_hz", 200.0, "control ticks per simulated second (physics stays at 1 kHz); "
              "must divide 1000 and be a multiple of 100", 200.0, 1000.0, read_only=True),
    ParamSpec("command_timeout_s", 1.0, "wall time without a command before the safe command is applied "
              "(lockstep: waited per tick; realtime: since the last command, late ticks before that reuse it)",
              0.001, 60.0),
    ParamSpec("gains_timeout_s", 0.5, "lockstep: wall time to wait for the scheduler's gains at a decision",
              0.0, 60.0),
    ParamSpec("wait_for_scheduler", True, "lockstep: wait for the scheduler's gains at each decision"),
    ParamSpec("episodes", 0, "episodes to run, then exit (0 = run until stopped)", 0, 1_000_000_000),
    ParamSpec("max_steps", 500, "reward steps (10 ms) per episode", 1, 100_000_000),
    ParamSpec("conditions", "test", "initial conditions: the fixed test or training set, seeded random "
              "draws, or the fixed ic_* parameters", choices=CONDITION_SETS),
    ParamSpec("first_condition", 0, "index of the condition for the first episode (episode e uses "
              "first_condition + e)", 0, 1_000_000_000),
    ParamSpec("seed", 0, "conditions=random: episode e draws from the seed sequence (seed, e)", 0, 2**31 - 1),
    ParamSpec("ic_roll", 0.0, "conditions=fixed: initial body roll, rad", -1.5, 1.5),
    ParamSpec("ic_pitch", 0.0, "conditions=fixed: initial body pitch, rad", -1.5, 1.5),
    ParamSpec("ic_drop_height", 0.2, "conditions=fixed: foot clearance at release, m", 0.0, 2.0),
    ParamSpec("ic_vx", 0.0, "conditions=fixed: initial velocity along x, m/s", -3.0, 3.0),
    ParamSpec("ic_vy", 0.0, "conditions=fixed: initial velocity along y, m/s", -3.0, 3.0),
    ParamSpec("peer_timeout_s", 0.0, "wall time to wait for a controller before giving up (0 = forever)",
              0.0, 3600.0),
    ParamSpec("start_paused", False, "wait for a call of ~/pause (data: false) before the first episode, "
              "so recorders and test observers can connect first"),
    ParamSpec("pushes", "", "pushes of every episode: 'T,X,Y; T,X,Y' (s after release; X Y along odom x y, "
              "m/s of velocity change or N s of impulse, by push_kind), e.g. '1.0,0.5,0; 3.0,0,-0.8'; from the "
              "next episode"),
    ParamSpec("push_kind", "velocity", "what the pushes (fixed and random) are: velocity changes or force impulses",
              choices=PUSH_KINDS),
    ParamSpec("push_duration_s", 0.05, "an impulse is spread over this long (whole control ticks), s", 0.005, 1.0),
    ParamSpec("random_pushes", 0, "random pushes per episode (uniform time, size and heading), drawn from "
              "(push_seed, condition index)", 0, 1000),
    ParamSpec("random_push_min", 0.5, "smallest random push, m/s or N s (by push_kind)", 0.0, 100.0),
    ParamSpec("random_push_max", 1.0, "largest random push, m/s or N s (by push_kind)", 0.0, 100.0),
    ParamSpec("random_push_from_s", 0.5, "random pushes fall between this time after release ...", 0.0, 1e6),
    ParamSpec("random_push_to_s", 4.5, "... and this one, s", 0.0, 1e6),
    ParamSpec("push_seed", 0, "random pushes: seed (condition index e draws from (push_seed, e))", 0, 2**31 - 1),
    ParamSpec("scenario", "", "run a scenario's episodes (hopper_core.task.scenarios: speed, push, terrain, payload, "
              "ground, wear; or a YAML file of one): its starts, speed command profile (sent on /cmd_vel), pushes, "
              "terrain, payload, wear and length replace conditions, pushes, the wear parameters and max_steps; "
              "'' = none", read_only=True),
    ParamSpec("scenario_split", "heldout", "scenario: which of its episode sets (episode e is its episode "
              "first_condition + e)", choices=SPLITS),
    ParamSpec("gui", False, "open the PyBullet GUI (needs a display)", read_only=True),
    ParamSpec("joints", list(JOINT_NAMES), "order of the values in /hopper/joint_commands", read_only=True),
]

_D = DEFAULT_PARAMS
WEAR_PARAMS = [
    # below about m g / stroke = 420 N/m the robot's own weight would put the leg on its stop
    ParamSpec("spring_stiffness", _D.spring_stiffness, "wear: leg spring stiffness, N/m (from the next physics "
              "step, kept across episodes)", 500.0, 10000.0),
    ParamSpec("spring_damping", _D.spring_damping, "wear: leg spring damping, N s/m (critical is about 350)",
              0.0, 200.0),
    ParamSpec("hip_torque_limit", _D.hip_torque_limit, "wear: most torque a hip velocity servo may use, N m",
              0.5, 50.0),
    ParamSpec("hip_velocity_limit", _D.hip_velocity_limit, "wear: fastest hip speed the servos follow, rad/s",
              0.5, 20.0),
    ParamSpec("foot_friction", _D.foot_friction, "wear: friction coefficient of foot and ground", 0.05, 2.0),
    ParamSpec("imu_roll_bias", _D.imu_roll_bias, "wear: bias added to the measured body roll, rad "
              "(in /hopper/odom and what the controller sees; the reward and falls use the true attitude)",
              -0.35, 0.35),
    ParamSpec("imu_pitch_bias", _D.imu_pitch_bias, "wear: bias added to the measured body pitch, rad", -0.35, 0.35),
]
"""Runtime robot parameters (a subset of :data:`hopper_core.robot.sim.RUNTIME_PARAMS`), defaults from DEFAULT_PARAMS."""
BODY_PARAMS = [
    ParamSpec("hip_limit", _D.hip_limit, "wear: +- range of both hip joints, rad (a new body: from the next "
              "episode)", 0.05, 1.5),
    ParamSpec("body_mass", _D.body_mass, "wear or payload: body mass, kg (a new body: from the next episode)",
              1.0, 100.0),
]
"""Robot parameters baked into the body (:data:`hopper_core.robot.sim.URDF_FIELDS`): they act from the next episode."""
WEAR_UNITS = {"spring_stiffness": "N/m", "spring_damping": "N s/m", "hip_torque_limit": "N m",
              "hip_velocity_limit": "rad/s", "foot_friction": "", "imu_roll_bias": "rad", "imu_pitch_bias": "rad",
              "hip_limit": "rad", "body_mass": "kg"}
if not ({s.name for s in WEAR_PARAMS} <= RUNTIME_PARAMS and {s.name for s in BODY_PARAMS} <= URDF_FIELDS
        and set(WEAR_UNITS) == {s.name for s in WEAR_PARAMS + BODY_PARAMS}):
    raise ImportError("WEAR_PARAMS must be runtime and BODY_PARAMS body parameters of HopperSim, each with a unit")
PARAMS += WEAR_PARAMS + BODY_PARAMS


def wear(robot: HopperParams, changed: dict[str, Any]) -> tuple[HopperParams, dict[str, float], list[str]]:
    """The robot after a parameter set (its wear parameters among ``changed``), the runtime part of the change
    (for the running simulation, at once) and one line for the log per change."""
    changes = {name: float(value) for name, value in changed.items()
               if name in WEAR_UNITS and getattr(robot, name) != float(value)}
    runtime = {name: value for name, value in changes.items() if name in RUNTIME_PARAMS}
    lines = []
    for name, value in changes.items():
        unit = f" {WEAR_UNITS[name]}" if WEAR_UNITS[name] else ""
        when = "from the next physics step" if name in runtime else "a new body from the next episode"
        lines.append(f"wear: {name} {getattr(robot, name)!r} -> {value!r}{unit} ({when}, kept across episodes)")
    return (robot.with_changes(**changes) if changes else robot), runtime, lines


def robot(values: dict[str, Any]) -> HopperParams:
    """The robot with the wear parameters' values (validated: raises ValueError)."""
    return DEFAULT_PARAMS.with_changes(**{spec.name: float(values[spec.name]) for spec in WEAR_PARAMS + BODY_PARAMS})


def episode_config(values: dict[str, Any]) -> EpisodeConfig:
    """The episodes' configuration (robot, rate, length), pushes aside: they are drawn per episode."""
    return EpisodeConfig(robot=robot(values), control_rate_hz=values["control_rate_hz"], max_steps=values["max_steps"])


def push_config(values: dict[str, Any]) -> PushConfig:
    """The pushes of every episode (raises ValueError naming the problem)."""
    kind, duration = values["push_kind"], values["push_duration_s"]
    return PushConfig(fixed=parse_pushes(values["pushes"], kind, duration), random_count=values["random_pushes"],
                      random_size=(values["random_push_min"], values["random_push_max"]),
                      random_window=(values["random_push_from_s"], values["random_push_to_s"]), kind=kind,
                      duration=duration, seed=values["push_seed"])


def fixed_start(values: dict[str, Any]) -> InitialCondition:
    """The start of ``conditions: fixed``."""
    return InitialCondition(roll=values["ic_roll"], pitch=values["ic_pitch"], drop_height=values["ic_drop_height"],
                            vx=values["ic_vx"], vy=values["ic_vy"])


def scenario(values: dict[str, Any]) -> Scenario | None:
    """The scenario to run, or None (raises ValueError naming the problem)."""
    return load_scenario(values["scenario"]) if values["scenario"] else None


def check(values: dict[str, Any]) -> str | None:
    """Why a whole set of values cannot work together (None: it can)."""
    try:
        scenario(values)
        episode_config(values)
        push_config(values)
        fixed_start(values)
    except ValueError as exc:
        return str(exc)
    return hi.joints_problem(values["joints"])
