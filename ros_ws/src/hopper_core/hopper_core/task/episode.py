"""Episodes: release the robot, hop for 500 reward steps or until it falls, one gain decision per bound.

Timing (all in simulated time): physics at ``HopperParams.physics_rate_hz`` (1 kHz), the controller at
``EpisodeConfig.control_rate_hz`` (200 Hz: each command holds for 5 physics steps), the reward every 10 ms.
At each control tick, in this order: the bound tracker sees the true state and, at a liftoff, the policy
is asked for the next gains; the controller computes its command from the measured state with the gains
now in force; the pushes due at this tick act (``EpisodeConfig.pushes``); the simulation applies the command
and steps.

:class:`BoundTracker` is the bookkeeping the ROS simulation node reuses: it detects bounds on the true
state, adds up the reward of each bound and reports falls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hopper_core.control.command import SpeedProfile
from hopper_core.control.controller import ControllerParams, RaibertController
from hopper_core.control.gains import Gains
from hopper_core.control.policy import BoundRecord, GainsPolicy, scheduler_state
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.phase import LIFTOFF, PhaseDetector
from hopper_core.robot.pushes import PayloadChange, Push, PushQueue
from hopper_core.robot.simulator import Simulator
from hopper_core.robot.terrain import FLAT, Terrain
from hopper_core.robot.types import JointCommand, Observation
from hopper_core.task.lookahead import lookahead
from hopper_core.task.reward import EPISODE_STEPS, REWARD_LAMBDA, REWARD_PERIOD, TrackingReward, step_reward


@dataclass(frozen=True)
class EpisodeConfig:
    """How an episode runs (the robot, the controller's fixed parameters, timing, reward)."""

    robot: HopperParams = DEFAULT_PARAMS
    controller: ControllerParams = field(default_factory=ControllerParams)
    control_rate_hz: float = 200.0
    max_steps: int = EPISODE_STEPS
    reward_lambda: float = REWARD_LAMBDA
    pushes: tuple[Push, ...] = ()  # horizontal disturbances of this episode (hopper_core.robot.pushes)
    command: SpeedProfile | None = None  # a speed command over time; None: the controller's desired_velocity
    terrain: Terrain = FLAT  # blocks, slopes and patches on the ground (hopper_core.robot.terrain)
    payloads: tuple[PayloadChange, ...] = ()  # the body's mass changed at these times
    reward: TrackingReward | None = None  # None: the report's reward (lambda above); else the scenarios' reward

    def __post_init__(self) -> None:
        if self.control_rate_hz <= 0 or self.control_rate_hz > self.robot.physics_rate_hz:
            raise ValueError(
                f"control_rate_hz must be in (0, {self.robot.physics_rate_hz}], got {self.control_rate_hz}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        _whole("physics steps per control tick", self.robot.physics_rate_hz / self.control_rate_hz)
        _whole("control ticks per 10 ms reward step", REWARD_PERIOD * self.control_rate_hz)
        if not all(isinstance(p, Push) for p in self.pushes):
            raise ValueError(f"pushes must be hopper_core.robot.pushes.Push values, got {self.pushes!r}")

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
    max_steps: int = EPISODE_STEPS  # reward steps the episode would have had without a fall
    speed_error_sq: float = 0.0  # sum over the upright steps of |v - v_cmd|^2, (m/s)^2
    attitude_sq: float = 0.0  # sum over the upright steps of roll^2 + pitch^2, rad^2
    apex_target: float = 0.75  # m, the body height the controller regulates the top of each flight to

    @property
    def score(self) -> float:
        """The total reward per 500 steps (a fall's lost steps count as 0): the same scale for any length."""
        return self.total_reward / self.max_steps * EPISODE_STEPS

    @property
    def speed_rms(self) -> float:
        """RMS speed-tracking error over the upright steps, m/s."""
        return float(np.sqrt(self.speed_error_sq / self.steps)) if self.steps else float("nan")

    @property
    def attitude_rms(self) -> float:
        """RMS body tilt (roll and pitch together) over the upright steps, rad."""
        return float(np.sqrt(self.attitude_sq / self.steps)) if self.steps else float("nan")

    @property
    def apex_height_rms(self) -> float:
        """RMS error of the flight apex heights against the controller's target, m, over the complete bounds after
        the release (bound 0's apex is the drop)."""
        apexes = [b.apex_height for b in self.bounds if b.index > 0 and b.complete]
        if not apexes:
            return float("nan")
        return float(np.sqrt(np.mean((np.array(apexes) - self.apex_target) ** 2)))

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

    def start(self, obs: Observation, state: np.ndarray, gains: Gains, step: int,
              command: tuple[float, float] = (0.0, 0.0), ahead: tuple[float, ...] = ()) -> None:
        """Open a bound at a decision (``command``: the operating point then; ``ahead``: what lay ahead)."""
        self._open = {
            "episode_step": step, "index": len(self.records), "start_time": obs.time, "state": state,
            "gains": gains, "reward": 0.0, "steps": 0, "apex_height": -np.inf, "apex_vx": 0.0, "apex_vy": 0.0,
            "apex_roll": 0.0, "apex_pitch": 0.0, "command": command, "ahead": ahead,
        }

    def update(self, obs: Observation) -> set[str]:
        """Feed one true observation per control tick; returns the gait events."""
        events = self.detector.update(
            obs.time, float(obs.joint_positions[2]), float(obs.joint_velocities[2]), float(obs.world_velocity[2])
        )
        bound = self._open
        if bound is not None and obs.position[2] > bound["apex_height"]:
            roll, pitch, _ = obs.roll_pitch_yaw
            bound.update(apex_height=float(obs.position[2]), apex_vx=float(obs.world_velocity[0]),
                         apex_vy=float(obs.world_velocity[1]), apex_roll=roll, apex_pitch=pitch)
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


@dataclass(frozen=True)
class Decision:
    """A gain decision is due: bound ``bound`` starts now (release or liftoff) in ``state``."""

    bound: int
    state: np.ndarray  # 6-D scheduler state, from the measured observation
    time_ns: int  # simulated time of the decision
    command: tuple[float, float] = (0.0, 0.0)  # the operating point: the speed command in force, m/s (odom x, y)
    ahead: tuple[float, ...] = ()  # what lies ahead (hopper_core.task.lookahead.AHEAD_NAMES)


@dataclass(frozen=True)
class Tick:
    """The start of one control tick: what the controller sees, and what the scheduler must do first."""

    time_ns: int
    observation: Observation  # measured (IMU bias included)
    decision: Decision | None  # a new bound starts at this tick: choose its gains before the command
    closed: BoundRecord | None  # the bound that ended at this tick, if one did
    command: tuple[float, float] | None = None  # the speed command of this tick (None: the controller's own)


class Episode:
    """One episode as a sequence of control ticks, driven from outside.

    A driver (the in-process :func:`run_episode`, or the ROS simulation node) repeats: ``tick =
    next_tick()``; if ``tick.decision``, get gains and call :meth:`decide`; get the controller's command for
    ``tick.observation`` and call :meth:`apply`. Both drivers share this class, so the ROS graph and the
    in-process runner produce the same trajectory for the same commands.
    """

    def __init__(self, sim: Simulator, ic: InitialCondition, config: EpisodeConfig, record: bool = False) -> None:
        sim.use_params(config.robot)  # a reused simulation takes on this episode's robot, body included
        sim.use_terrain(config.terrain)
        self.sim, self.config, self.record = sim, config, record
        sim.reset(ic)
        self.tracker = BoundTracker(config)
        self.total, self.fallen, self.fall_time = 0.0, False, None
        self.step, self.tick_in_step, self.done = 0, 0, False
        self._rows: list[tuple[float, ...]] = []
        self._released = False
        self._pending: Decision | None = None
        self._true: Observation | None = None
        self.pushes = PushQueue(config.pushes, 1.0 / config.control_rate_hz)
        self.command: tuple[float, float] | None = None
        self._payloads = sorted(config.payloads, key=lambda change: change.time)
        self.speed_error_sq, self.attitude_sq = 0.0, 0.0

    def next_tick(self) -> Tick | None:
        """Read the state at the start of the next tick; None once the episode is over."""
        if self.done:
            return None
        sim, tracker = self.sim, self.tracker
        true_obs = sim.true_observation()
        measured = sim.observe(true_obs)
        closed = None
        if self.config.command is not None:
            self.command = self.config.command.at(true_obs.time)
        if not self._released:
            self._released = True
            self._pending = Decision(0, scheduler_state(measured), sim.time_ns, self.operating_point,
                                     self._ahead(measured))
            self._true = true_obs
            return Tick(sim.time_ns, measured, self._pending, None, self.command)
        if LIFTOFF in tracker.update(true_obs):
            closed = tracker.close(true_obs.time, fallen=False, complete=True)
            self._pending = Decision(len(tracker.records), scheduler_state(measured), sim.time_ns,
                                     self.operating_point, self._ahead(measured))
            self._true = true_obs
        return Tick(sim.time_ns, measured, self._pending, closed, self.command)

    def _ahead(self, measured: Observation) -> tuple[float, ...]:
        """What lies ahead of a decision, from the command profile and the terrain with its friction (as a planner
        and a terrain map would tell it) and the measured position."""
        return lookahead(self.config.command, self.config.terrain, measured.time, measured.position[:2],
                         self.operating_point, self.config.robot.foot_friction)

    @property
    def operating_point(self) -> tuple[float, float]:
        """The speed command in force (the profile's, else the controller's desired velocity), m/s."""
        if self.command is not None:
            return (float(self.command[0]), float(self.command[1]))
        vx, vy = self.config.controller.desired_velocity
        return (float(vx), float(vy))

    def decide(self, gains: Gains) -> None:
        """Open the bound of the pending decision with these gains."""
        if self._pending is None or self._true is None:
            raise RuntimeError("no decision is pending")
        pending = self._pending
        self.tracker.start(self._true, pending.state, gains, self.step, pending.command, pending.ahead)
        if self._pending.bound == 0:
            self.tracker.update(self._true)  # the release is bound 0's first sample (and its apex)
        self._pending = None

    def apply(self, command: JointCommand) -> None:
        """Apply the controller's command for this tick and advance the physics to the next tick."""
        if self._pending is not None:
            raise RuntimeError("a gain decision is pending: call decide() first")
        sim, config = self.sim, self.config
        while self._payloads and self._payloads[0].time_ns <= sim.time_ns:
            sim.set_payload(self._payloads.pop(0).kg)
        kick, force = self.pushes.at_tick(sim.time_ns)
        if kick is not None:
            sim.push_velocity(*kick)
        sim.hold_push_force(*force)
        sim.command(command)
        sim.step(config.substeps)
        self.tick_in_step += 1
        if self.tick_in_step < config.ticks_per_step:
            return
        self.tick_in_step = 0
        true_obs = sim.true_observation()
        if sim.fallen(true_obs):
            self.fallen, self.fall_time = True, true_obs.time
            self._finish(true_obs)
            return
        roll, pitch, yaw = true_obs.roll_pitch_yaw
        vx, vy = true_obs.world_velocity[:2]
        desired = self.operating_point
        ex, ey = float(vx) - desired[0], float(vy) - desired[1]
        self.speed_error_sq += ex * ex + ey * ey
        self.attitude_sq += roll * roll + pitch * pitch
        if config.reward is None:
            r = step_reward(roll, pitch, float(vx), float(vy), desired, config.reward_lambda)
        else:
            r = config.reward.step(roll, pitch, ex * ex + ey * ey)
        self.total += r
        self.tracker.add_reward(r)
        if self.record:
            pos, vel, q = true_obs.position, true_obs.world_velocity, true_obs.joint_positions
            self._rows.append((true_obs.time, *pos, roll, pitch, yaw, *vel, *q, r))
        self.step += 1
        if self.step >= config.max_steps:
            self._finish(true_obs)

    def stop(self) -> None:
        """End the episode now (a reset was requested): the open bound closes incomplete."""
        if not self.done:
            self._pending = None
            self._finish(self.sim.true_observation())

    def _finish(self, true_obs: Observation) -> None:
        self.done = True
        self.final = self.tracker.close(true_obs.time, fallen=self.fallen, complete=False)

    def result(self) -> EpisodeResult:
        if not self.done:
            raise RuntimeError("the episode is still running")
        trajectory = np.array(self._rows).reshape(-1, len(TRAJECTORY_FIELDS)) if self.record else None
        return EpisodeResult(total_reward=self.total, steps=self.step, fallen=self.fallen,
                             bounds=self.tracker.records, fall_time=self.fall_time, trajectory=trajectory,
                             max_steps=self.config.max_steps, speed_error_sq=self.speed_error_sq,
                             attitude_sq=self.attitude_sq, apex_target=self.config.controller.target_apex_height)


TickHook = Callable[[Episode, Tick, Gains], None]
"""A per-tick observer for :func:`run_episode`: the episode, the tick, and the gains in force for it."""


def run_episode(
    ic: InitialCondition,
    policy: GainsPolicy,
    config: EpisodeConfig | None = None,
    sim: Simulator | None = None,
    episode: int = 0,
    record: bool = False,
    on_tick: TickHook | None = None,
) -> EpisodeResult:
    """Run one episode from ``ic``; the policy picks the gains at release and at every liftoff.

    Pass ``sim`` to reuse a simulation (it is reset here); otherwise one is made and closed. With
    ``record``, the true state at every reward step is kept in :attr:`EpisodeResult.trajectory`.
    ``on_tick`` is called at every control tick once its gains are decided, before its command is applied, so
    an observer (the GIF renderer) sees each tick's world without a second copy of this loop.
    """
    config = config if config is not None else EpisodeConfig()
    own_sim = sim is None
    if sim is None:
        from hopper_core.robot.sim import HopperSim  # PyBullet, only when no simulator is given

        sim = HopperSim(config.robot)
    try:
        run = Episode(sim, ic, config, record)
        controller = RaibertController(config.controller)
        policy.begin_episode(episode)
        while (tick := run.next_tick()) is not None:
            if tick.closed is not None:
                policy.end_bound(tick.closed)
            if tick.decision is not None:
                d = tick.decision
                gains = policy.choose_ahead(d.state, d.bound, d.command, d.ahead)
                controller.set_gains(gains)
                run.decide(gains)
            if tick.command is not None:
                controller.set_speed_command(tick.command)
            if on_tick is not None:
                on_tick(run, tick, controller.gains)
            command, _ = controller.step(tick.observation)
            run.apply(command)
        policy.end_bound(run.final)
        return run.result()
    finally:
        if own_sim:
            sim.close()
