"""Episodes: release the robot, hop for 500 reward steps or until it falls, one gain decision per bound.

Timing (all in simulated time): physics at ``HopperParams.physics_rate_hz`` (1 kHz), the controller at
``EpisodeConfig.control_rate_hz`` (200 Hz: each command holds for 5 physics steps), the reward every 10 ms.
At each control tick, in this order: the bound tracker sees the true state and, at a liftoff, the policy
is asked for the next gains; the controller computes its command from the measured state with the gains
now in force; the simulation applies it and steps.

:class:`BoundTracker` is the bookkeeping the ROS simulation node reuses: it detects bounds on the true
state, adds up the reward of each bound and reports falls.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hopper_core.controller import ControllerParams, RaibertController
from hopper_core.gains import Gains
from hopper_core.initial_conditions import InitialCondition
from hopper_core.params import DEFAULT_PARAMS, HopperParams
from hopper_core.phase import LIFTOFF, PhaseDetector
from hopper_core.policy import BoundRecord, GainsPolicy, scheduler_state
from hopper_core.reward import EPISODE_STEPS, REWARD_LAMBDA, REWARD_PERIOD, step_reward
from hopper_core.sim import HopperSim
from hopper_core.types import Observation


@dataclass(frozen=True)
class EpisodeConfig:
    """How an episode runs (the robot, the controller's fixed parameters, timing, reward)."""

    robot: HopperParams = DEFAULT_PARAMS
    controller: ControllerParams = field(default_factory=ControllerParams)
    control_rate_hz: float = 200.0
    max_steps: int = EPISODE_STEPS
    reward_lambda: float = REWARD_LAMBDA

    def __post_init__(self) -> None:
        if self.control_rate_hz <= 0 or self.control_rate_hz > self.robot.physics_rate_hz:
            raise ValueError(
                f"control_rate_hz must be in (0, {self.robot.physics_rate_hz}], got {self.control_rate_hz}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        _whole("physics steps per control tick", self.robot.physics_rate_hz / self.control_rate_hz)
        _whole("control ticks per 10 ms reward step", REWARD_PERIOD * self.control_rate_hz)

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.robot.physics_rate_hz / self.control_rate_hz)

    @property
    def ticks_per_step(self) -> int:
        """Control ticks per 10 ms reward step."""
        return round(REWARD_PERIOD * self.control_rate_hz)


def _whole(name: str, ratio: float) -> None:
    if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f"{name} must be a whole number >= 1, got {ratio:g}")


TRAJECTORY_FIELDS = ("time", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz",
                     "hip_roll", "hip_pitch", "leg", "reward")
"""Columns of :attr:`EpisodeResult.trajectory`: true state at each reward step (SI units, rad)."""


@dataclass
class EpisodeResult:
    total_reward: float
    steps: int  # reward steps completed (500 unless it fell)
    fallen: bool
    bounds: list[BoundRecord]
    fall_time: float | None = None  # s
    trajectory: np.ndarray | None = None  # (steps, len(TRAJECTORY_FIELDS)) when recorded

    def column(self, name: str) -> np.ndarray:
        """One column of the recorded trajectory."""
        if self.trajectory is None:
            raise ValueError("this episode was run without record=True")
        return self.trajectory[:, TRAJECTORY_FIELDS.index(name)]


class BoundTracker:
    """Detects bounds on the true state, sums each bound's reward, and builds :class:`BoundRecord` s."""

    def __init__(self, config: EpisodeConfig) -> None:
        self.config = config
        self.detector = PhaseDetector(config.controller.phase)
        self.records: list[BoundRecord] = []
        self._open: dict | None = None

    def start(self, obs: Observation, state: np.ndarray, gains: Gains, step: int) -> None:
        """Open a bound at a decision."""
        self._open = {
            "episode_step": step, "index": len(self.records), "start_time": obs.time, "state": state,
            "gains": gains, "reward": 0.0, "steps": 0, "apex_height": -np.inf, "apex_vx": 0.0, "apex_vy": 0.0,
            "apex_roll": 0.0, "apex_pitch": 0.0,
        }

    def update(self, obs: Observation) -> set[str]:
        """Feed one true observation per control tick; returns the gait events."""
        events = self.detector.update(
            obs.time, float(obs.joint_positions[2]), float(obs.joint_velocities[2]), float(obs.linear_velocity[2])
        )
        bound = self._open
        if bound is not None and obs.position[2] > bound["apex_height"]:
            roll, pitch, _ = obs.roll_pitch_yaw
            bound.update(apex_height=float(obs.position[2]), apex_vx=float(obs.linear_velocity[0]),
                         apex_vy=float(obs.linear_velocity[1]), apex_roll=roll, apex_pitch=pitch)
        return events

    def add_reward(self, reward: float) -> None:
        assert self._open is not None
        self._open["reward"] += reward
        self._open["steps"] += 1

    def close(self, time: float, fallen: bool, complete: bool) -> BoundRecord:
        """Close the open bound and return its record."""
        assert self._open is not None
        bound = self._open
        start = bound.pop("start_time")
        record = BoundRecord(start_time=start, duration=time - start, fallen=fallen, complete=complete, **bound)
        self.records.append(record)
        self._open = None
        return record


def run_episode(
    ic: InitialCondition,
    policy: GainsPolicy,
    config: EpisodeConfig | None = None,
    sim: HopperSim | None = None,
    episode: int = 0,
    record: bool = False,
) -> EpisodeResult:
    """Run one episode from ``ic``; the policy picks the gains at release and at every liftoff.

    Pass ``sim`` to reuse a simulation (it is reset here); otherwise one is made and closed. With
    ``record``, the true state at every reward step is kept in :attr:`EpisodeResult.trajectory`.
    """
    config = config if config is not None else EpisodeConfig()
    own_sim = sim is None
    sim = sim if sim is not None else HopperSim(config.robot)
    try:
        return _run(sim, ic, policy, config, episode, record)
    finally:
        if own_sim:
            sim.close()


def _run(sim: HopperSim, ic: InitialCondition, policy: GainsPolicy, config: EpisodeConfig,
         episode: int, record: bool) -> EpisodeResult:
    if sim.params != config.robot:
        sim.params = config.robot
    sim.reset(ic)
    controller = RaibertController(config.controller)
    tracker = BoundTracker(config)
    policy.begin_episode(episode)
    desired = config.controller.desired_velocity
    total, fallen, fall_time, step = 0.0, False, None, 0
    rows: list[tuple[float, ...]] = []

    def decide(true_obs: Observation, step: int) -> None:
        state = scheduler_state(sim.observe(true_obs))
        gains = policy.choose(state, len(tracker.records))
        controller.set_gains(gains)
        tracker.start(true_obs, state, gains, step)

    true_obs = sim.true_observation()
    decide(true_obs, 0)
    for step in range(config.max_steps):
        for _ in range(config.ticks_per_step):
            true_obs = sim.true_observation()
            if LIFTOFF in tracker.update(true_obs):
                policy.end_bound(tracker.close(true_obs.time, fallen=False, complete=True))
                decide(true_obs, step)
            command, _ = controller.step(sim.observe(true_obs))
            sim.command(command)
            sim.step(config.substeps)
        true_obs = sim.true_observation()
        if sim.fallen(true_obs):
            fallen, fall_time = True, true_obs.time
            break
        roll, pitch, yaw = true_obs.roll_pitch_yaw
        vx, vy = true_obs.linear_velocity[:2]
        r = step_reward(roll, pitch, float(vx), float(vy), desired, config.reward_lambda)
        total += r
        tracker.add_reward(r)
        if record:
            pos, vel, q = true_obs.position, true_obs.linear_velocity, true_obs.joint_positions
            rows.append((true_obs.time, *pos, roll, pitch, yaw, *vel, *q, r))
    steps = step if fallen else config.max_steps
    policy.end_bound(tracker.close(true_obs.time, fallen=fallen, complete=False))
    trajectory = np.array(rows).reshape(-1, len(TRAJECTORY_FIELDS)) if record else None
    return EpisodeResult(total_reward=total, steps=steps, fallen=fallen, bounds=tracker.records,
                         fall_time=fall_time, trajectory=trajectory)
