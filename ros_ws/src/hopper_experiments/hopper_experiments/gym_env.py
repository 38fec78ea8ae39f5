"""A gymnasium environment over the gain-scheduling task: one ``step`` is one bound (hop).

The scheduler's decision points (release, then every liftoff) are the environment's steps, so an agent
faces exactly the semi-MDP the ROS scheduler node and the Q-learners see: observe the 6-D scheduler state
(:data:`hopper_core.control.policy.STATE_NAMES`), choose gains ``(k_foot, kp_att, kd_att)`` that hold until the
next decision, receive the bound's summed reward (:attr:`BoundRecord.reward`). The physics is driven by the
same :class:`~hopper_core.task.episode.Episode` tick driver and
:class:`~hopper_core.control.controller.RaibertController` as :func:`~hopper_core.task.episode.run_episode`,
so fixed gains score here exactly what they score there.

An episode is ~10 bounds. ``terminated`` means the robot fell; ``truncated`` means the 500 reward steps
(5 s) ran out. With a ``scenario`` (:mod:`hopper_core.task.scenarios`, by name or as a value) each episode is one
of the scenario's (its start, speed commands, pushes, terrain, payload, wear, length and tracking reward), and the
observation gains the operating point, the speed command in force (``cmd_vx``, ``cmd_vy``, m/s).
Importing this module registers :data:`ENV_ID`; ``gymnasium.make("hopper_experiments.gym_env:HopperGain-v0")``
imports it for you.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import gymnasium
import numpy as np
from gymnasium import spaces

from hopper_core.control.command import MAX_SPEED
from hopper_core.control.controller import RaibertController
from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import STATE_NAMES, BoundRecord, scheduler_state
from hopper_core.robot.initial_conditions import SET_SPEED_SD, InitialCondition, sample_initial_conditions
from hopper_core.robot.sim import HopperSim
from hopper_core.task.episode import Decision, Episode, EpisodeConfig, Tick
from hopper_core.task.scenarios import Scenario, Split, load_scenario

ENV_ID = "HopperGain-v0"

DEFAULT_CANDIDATES = np.array([HAND_TUNED.as_array() * s for s in (
    (1.0, 1.0, 1.0),
    (0.5, 1.0, 1.0), (2.0, 1.0, 1.0),
    (1.0, 0.5, 1.0), (1.0, 2.0, 1.0),
    (1.0, 1.0, 0.5), (1.0, 1.0, 2.0),
)])
"""Discrete actions by default: the hand-tuned gains (index 0), then each gain alone halved and doubled."""


OBSERVATION_LIMITS = {"xdot": 5.0, "ydot": 5.0, "theta_body": math.pi / 2, "phi_body": math.pi / 2,
                      "theta_hip": math.pi / 2, "phi_hip": math.pi / 2, "cmd_vx": MAX_SPEED, "cmd_vy": MAX_SPEED}
"""+- bounds of each observation (m/s, rad): beyond them the robot has fallen (tilt past 60 deg, hips past their
stops) or is far outside anything it can do; an observation is clipped to them, so it always lies in the space."""
ActionType = Literal["normalized", "box", "discrete"]


class HopperGainEnv(gymnasium.Env[np.ndarray, np.ndarray | np.int64]):
    """Choose the controller gains of each bound of a hopper episode.

    ``action_type="normalized"`` (the default, what deep-RL libraries expect): the action is in [-1, 1] per gain,
    rescaled linearly to its safe range (:func:`~hopper_core.control.gains.gain_bounds`; -1 the lowest, 1 the
    highest value); values outside [-1, 1] are clipped. ``action_type="box"``: the action is the gain vector itself,
    inside the safe ranges; values outside are clipped to them (as every scheduler's are, :meth:`Gains.clipped`).
    Non-finite values raise ``ValueError``. ``action_type="discrete"``: the action indexes ``candidates`` (C, 3),
    default :data:`DEFAULT_CANDIDATES`. Observations lie in :data:`OBSERVATION_LIMITS` (clipped to them).

    ``reset`` draws the release from the training distribution (tilt, drop height and a sideways throw
    of sd :data:`SET_SPEED_SD`), seeded from the env's ``np_random``; ``options={"initial_condition": ic}``
    forces one. With a ``scenario``, ``reset`` runs its episode ``options["episode"]`` of ``options["split"]``
    (default: a random training episode, drawn from ``np_random``; ``split`` sets the default split).
    ``info`` carries the bound index, its reward steps and duration, the episode's reward
    steps so far, the fall flag, the simulated time and the gains applied (after clipping).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # headless: no rendering

    def __init__(self, action_type: ActionType = "normalized", candidates: np.ndarray | None = None,
                 config: EpisodeConfig | None = None, scenario: Scenario | str | None = None,
                 split: Split = "train") -> None:
        if scenario is not None and config is not None:
            raise ValueError("give a config or a scenario (which makes each episode's config), not both")
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.split: Split = split
        self.config = config if config is not None else EpisodeConfig()
        low, high = gain_bounds()
        self._low, self._high = low, high
        self.candidates: np.ndarray | None = None
        if action_type in ("box", "normalized"):
            if candidates is not None:
                raise ValueError("candidates are for action_type='discrete'")
            self.action_space = (spaces.Box(low, high, dtype=np.float64) if action_type == "box"
                                 else spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float64))
        elif action_type == "discrete":
            cands = np.array(DEFAULT_CANDIDATES if candidates is None else candidates, dtype=np.float64)
            if cands.ndim != 2 or cands.shape[1] != 3 or len(cands) == 0:
                raise ValueError(f"candidates must have shape (C, 3) with C >= 1, got {cands.shape}")
            for row in cands:
                Gains.from_array(row)  # raises if a candidate leaves the safe ranges
            self.candidates = cands
            self.action_space = spaces.Discrete(len(cands))
        else:
            raise ValueError(f"action_type must be 'normalized', 'box' or 'discrete', got {action_type!r}")
        self.action_type = action_type
        names = (*STATE_NAMES, *(("cmd_vx", "cmd_vy") if self.scenario is not None else ()))
        self._limit = np.array([OBSERVATION_LIMITS[n] for n in names])
        self.observation_space = spaces.Box(-self._limit, self._limit, dtype=np.float64)
        self.sim: HopperSim | None = HopperSim(self.config.robot)
        self.episode: Episode | None = None  # the running episode (its result() once it is over)
        self._controller = RaibertController(self.config.controller)
        self._tick: Tick | None = None  # the tick whose decision step() takes next

    def gains_for(self, action: np.ndarray | int) -> Gains:
        """The gains an action stands for (Box: clipped to the safe ranges; Discrete: the candidate)."""
        if self.action_type == "discrete":
            assert self.candidates is not None
            return Gains.from_array(self.candidates[int(action)])
        values = np.asarray(action, dtype=np.float64)
        if self.action_type == "normalized":
            if not np.all(np.isfinite(values)):
                raise ValueError(f"gains must be finite, got {values!r}")
            values = self._low + (np.clip(values, -1.0, 1.0) + 1.0) / 2.0 * (self._high - self._low)
        return Gains.clipped(values)

    def action_for(self, gains: Gains) -> np.ndarray:
        """The action that stands for ``gains`` (normalized: in [-1, 1]; box: the gains themselves)."""
        if self.action_type == "normalized":
            return 2.0 * (gains.as_array() - self._low) / (self._high - self._low) - 1.0
        return gains.as_array()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self.sim is None:
            raise RuntimeError("the environment is closed")
        options = options or {}
        config = self.config
        ic = options.get("initial_condition")
        if self.scenario is not None and ic is None:
            index = options.get("episode")
            index = int(self.np_random.integers(2**31)) if index is None else int(index)
            ic, config = self.scenario.episode(options.get("split", self.split), index)
        elif ic is None:
            ic_seed = int(self.np_random.integers(2**63))
            ic = sample_initial_conditions(1, ic_seed, speed_sd=SET_SPEED_SD)[0]
        elif not isinstance(ic, InitialCondition):
            raise TypeError(f"options['initial_condition'] must be an InitialCondition, got {type(ic).__name__}")
        self.episode = Episode(self.sim, ic, config)
        self._controller = RaibertController(config.controller)  # fresh gait history, as run_episode
        self._tick = self.episode.next_tick()
        assert self._tick is not None and self._tick.decision is not None  # the release is bound 0's decision
        return self._observe(self._tick.decision), {"bound": 0, "steps": 0, "time": self.sim.time,
                                                    "initial_condition": ic}

    def _observe(self, decision: Decision) -> np.ndarray:
        """The decision's state, with the operating point when a scenario runs."""
        values = decision.state if self.scenario is None else np.concatenate([decision.state, decision.command])
        return np.clip(values, -self._limit, self._limit)

    def step(self, action: np.ndarray | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Run one bound with the gains of ``action``: from this decision up to the next, a fall, or the end."""
        run, tick, sim = self.episode, self._tick, self.sim
        if run is None or tick is None or tick.decision is None or sim is None:
            raise RuntimeError("call reset() first (the episode is over or was never started)")
        gains = self.gains_for(action)
        self._controller.set_gains(gains)
        run.decide(gains)
        record: BoundRecord | None = None
        while True:
            if tick.command is not None:
                self._controller.set_speed_command(tick.command)
            command, _ = self._controller.step(tick.observation)
            run.apply(command)
            tick = run.next_tick()
            if tick is None:
                record = run.final
                obs = self._observe(Decision(record.index + 1, scheduler_state(sim.observe()), sim.time_ns,
                                             run.operating_point))
                break
            if tick.closed is not None:
                record = tick.closed
            if tick.decision is not None:
                obs = self._observe(tick.decision)
                break
        assert record is not None
        self._tick = tick
        info = {"bound": record.index, "bound_steps": record.steps, "bound_duration": record.duration,
                "steps": run.step, "fallen": run.fallen, "time": sim.time, "gains": gains.as_array()}
        return obs, float(record.reward), run.fallen, run.done and not run.fallen, info

    def close(self) -> None:
        """Close the PyBullet world (idempotent)."""
        if self.sim is not None:
            self.sim.close()
            self.sim = None
        super().close()


if ENV_ID not in gymnasium.registry:  # a second import (or a reload) must not re-register
    gymnasium.register(id=ENV_ID, entry_point="hopper_experiments.gym_env:HopperGainEnv")
