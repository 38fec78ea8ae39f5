"""Scenarios: families of episodes where the best gains may change within an episode or between episodes.

A :class:`Scenario` is one flat, YAML-able configuration: how starts, speed commands, pushes, terrain, payload,
ground patches and wear are drawn, how long an episode lasts and how it is rewarded (the tracking reward, scored
per 500 steps). Episode ``i`` of a split is drawn from the generator seeded by ``(SCENARIO_SEED, the scenario's
seed, split, i)``: the same configuration gives the same episodes in any order, the training and held-out splits
never share a draw, and the scheduler is never told what was drawn (it has to sense it).

:data:`SCENARIOS` is the suite; ``Scenario.from_dict`` / ``to_dict`` read and write one as a mapping.
Nothing here imports PyBullet or ROS.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from hopper_core.control.command import MAX_SPEED, SpeedProfile
from hopper_core.robot.initial_conditions import MAX_TILT, InitialCondition
from hopper_core.robot.params import DEFAULT_PARAMS
from hopper_core.robot.pushes import PayloadChange, PushConfig, PushKind
from hopper_core.robot.terrain import Block, Terrain, patch
from hopper_core.robot.wear import WearProfile
from hopper_core.task.episode import EpisodeConfig
from hopper_core.task.reward import REWARD_PERIOD, TrackingReward

SCENARIO_SEED = 20_261_216
Split = Literal["train", "heldout"]
SPLITS: tuple[Split, ...] = get_args(Split)
HELDOUT_STARTS = 300
"""Episodes in every scenario's held-out set (one fall in 300 is a third of a point of the mean score)."""
Range = tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """How one scenario's episodes are drawn (uniform in every range; units in the names)."""

    name: str
    seed: int = 0
    duration_s: float = 10.0
    # starts: tilt per axis ~ N(0, sd) clipped at 45 deg, drop height, horizontal speed ~ N(0, sd) per axis
    tilt_sd_deg: float = 8.0
    drop_m: Range = (0.15, 0.25)
    start_speed_sd: float = 0.2
    # speed commands: ``command_changes`` set points after the first (at 0 s), at uniform times
    command_changes: int = 0
    command_speed: Range = (0.0, 0.0)  # m/s, the magnitude of each set point
    command_heading_deg: Range = (0.0, 0.0)  # along odom x = 0 deg
    command_ramp_s: float = 0.5
    # pushes
    pushes: int = 0  # per episode
    push_size: Range = (0.5, 1.0)  # m/s or N s
    push_kind: PushKind = "velocity"
    # terrain ahead (along +x): blocks one after another, with gaps, each a step or (with slope_share) a slope
    blocks: int = 0
    block_height: Range = (0.02, 0.05)  # m
    block_length: Range = (0.5, 1.5)  # m
    block_gap: Range = (0.3, 1.0)  # m
    slope_share: float = 0.0  # of the blocks that are slopes (from the ground up to their height, then a step down)
    # ground patches ahead: low friction and / or soft ground
    patches: int = 0
    patch_friction: Range = (1.0, 1.0)
    patch_stiffness: Range = (0.0, 0.0)  # N/m of the patch's contact (soft ground); (0, 0): as rigid as the ground
    patch_length: Range = (0.5, 1.5)  # m
    # payload put on the body at a uniform time
    payload_kg: Range = (0.0, 0.0)
    # wear: every episode's robot worn part of the way to this profile (a level uniform in wear_level)
    wear: str = ""  # a WearProfile as text, e.g. "spring=0.7,hip_torque=0.5"
    wear_level: Range = (0.0, 0.0)
    # the reward
    speed_weight: float = 1.0
    attitude_weight: float = 1.0

    def __post_init__(self) -> None:
        ranges = {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), tuple)}
        for name, (low, high) in ranges.items():
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"scenario {self.name}: {name} must be a range low <= high, got {(low, high)}")
        if self.command_speed[1] > MAX_SPEED:
            raise ValueError(f"scenario {self.name}: command_speed is at most {MAX_SPEED} m/s")
        if self.duration_s < 1.0 or min(self.command_changes, self.pushes, self.blocks, self.patches) < 0:
            raise ValueError(f"scenario {self.name}: duration_s >= 1 and counts >= 0 are needed")
        if self.patch_stiffness != (0.0, 0.0) and self.patch_stiffness[0] <= 0:
            raise ValueError(f"scenario {self.name}: patch_stiffness is N/m > 0 (or (0, 0): rigid)")
        if not 0.0 <= self.slope_share <= 1.0 or not 0.0 <= self.wear_level[0] <= self.wear_level[1] <= 1.0:
            raise ValueError(f"scenario {self.name}: slope_share and wear_level lie in [0, 1]")
        WearProfile.parse(self.wear)  # a bad profile fails here, naming the problem
        TrackingReward(self.speed_weight, self.attitude_weight)

    # --- files ---
    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scenario:
        """From a mapping (a YAML file's); unknown keys are refused, naming them."""
        known = {f.name: f for f in fields(cls)}
        if unknown := set(data) - set(known):
            raise ValueError(f"unknown scenario key(s): {', '.join(sorted(map(str, unknown)))}")
        values = {k: tuple(float(x) for x in v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**values)

    # --- episodes ---
    @property
    def has_command(self) -> bool:
        """Whether its episodes carry a speed command profile (else the controller's desired velocity holds)."""
        return not (self.command_speed == (0.0, 0.0) and self.command_changes == 0)

    @property
    def steps(self) -> int:
        return round(self.duration_s / REWARD_PERIOD)

    def rng(self, split: Split, index: int) -> np.random.Generator:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        return np.random.default_rng([SCENARIO_SEED, self.seed, SPLITS.index(split), index])

    def episode(self, split: Split, index: int) -> tuple[InitialCondition, EpisodeConfig]:
        """The start and configuration of episode ``index`` of ``split``."""
        rng = self.rng(split, index)
        ic = self._start(rng)
        robot = DEFAULT_PARAMS
        if self.wear:
            robot = WearProfile.parse(self.wear).scaled(float(rng.uniform(*self.wear_level))).apply(robot)
        config = EpisodeConfig(robot=robot, max_steps=self.steps, command=self._command(rng),
                               pushes=self._pushes(rng, index), terrain=self._terrain(rng),
                               payloads=self._payload(rng), reward=TrackingReward(self.speed_weight,
                                                                                  self.attitude_weight))
        return ic, config

    def episodes(self, split: Split, n: int, first: int = 0) -> list[tuple[InitialCondition, EpisodeConfig]]:
        return [self.episode(split, i) for i in range(first, first + n)]

    def _start(self, rng: np.random.Generator) -> InitialCondition:
        roll, pitch = np.clip(rng.normal(0.0, math.radians(self.tilt_sd_deg), 2), -MAX_TILT, MAX_TILT)
        vx, vy = rng.normal(0.0, self.start_speed_sd, 2) if self.start_speed_sd > 0 else (0.0, 0.0)
        return InitialCondition(roll=float(roll), pitch=float(pitch), drop_height=float(rng.uniform(*self.drop_m)),
                                vx=float(vx), vy=float(vy))

    def _set_point(self, rng: np.random.Generator, time: float) -> tuple[float, float, float]:
        speed = float(rng.uniform(*self.command_speed))
        heading = math.radians(float(rng.uniform(*self.command_heading_deg)))
        return (time, speed * math.cos(heading), speed * math.sin(heading))

    def _command(self, rng: np.random.Generator) -> SpeedProfile | None:
        if not self.has_command:
            return None
        times = sorted(rng.uniform(1.0, self.duration_s - 1.0, self.command_changes))
        points = [self._set_point(rng, 0.0), *(self._set_point(rng, float(t)) for t in times)]
        return SpeedProfile(tuple(points), self.command_ramp_s)

    def _pushes(self, rng: np.random.Generator, index: int) -> tuple:
        if self.pushes == 0:
            return ()
        config = PushConfig(random_count=self.pushes, random_size=self.push_size,
                            random_window=(1.0, self.duration_s - 1.0), kind=self.push_kind,
                            seed=int(rng.integers(2**31)))
        return config.for_episode(index)

    def _terrain(self, rng: np.random.Generator) -> Terrain:
        pieces: list[Block] = []
        x = 0.6  # clear of the start
        for _ in range(self.blocks):
            x += float(rng.uniform(*self.block_gap))
            length, height = float(rng.uniform(*self.block_length)), float(rng.uniform(*self.block_height))
            slope = rng.random() < self.slope_share
            pieces.append(Block(x, x + length, height=0.003 if slope else height, height_end=height if slope else None))
            x += length
        x = 0.6
        for _ in range(self.patches):
            x += float(rng.uniform(*self.block_gap))
            length = float(rng.uniform(*self.patch_length))
            friction = float(rng.uniform(*self.patch_friction))
            soft = float(rng.uniform(*self.patch_stiffness)) if self.patch_stiffness != (0.0, 0.0) else None
            pieces.append(patch(x, x + length, friction=friction, stiffness=soft))
            x += length
        return Terrain(tuple(pieces))

    def _payload(self, rng: np.random.Generator) -> tuple[PayloadChange, ...]:
        if self.payload_kg == (0.0, 0.0):
            return ()
        return (PayloadChange(float(rng.uniform(1.0, self.duration_s - 1.0)), float(rng.uniform(*self.payload_kg))),)


SUITE_DURATION_S = 8.0
"""Episodes of the suite last 8 s: time for 4 command changes or 5 pushes, and what the per-bound oracle costs
(``make headroom`` within its hour on two cores)."""
SCENARIOS: dict[str, Scenario] = {s.name: replace(s, duration_s=SUITE_DURATION_S) for s in (
    Scenario("speed", seed=1, command_changes=4, command_speed=(0.0, 1.2), command_heading_deg=(-45.0, 45.0)),
    Scenario("push", seed=2, pushes=5, push_size=(0.4, 0.9), command_speed=(0.0, 0.5)),
    Scenario("terrain", seed=3, blocks=4, block_height=(0.02, 0.06), slope_share=0.3, command_speed=(0.4, 0.8)),
    Scenario("payload", seed=4, payload_kg=(4.0, 10.0), command_speed=(0.3, 1.2), command_heading_deg=(-90.0, 90.0)),
    Scenario("ground", seed=5, patches=4, patch_friction=(0.08, 0.2), command_speed=(0.6, 1.2)),
    Scenario("wear", seed=6, wear="spring=0.6,hip_torque=0.3,pitch_bias_deg=-6", wear_level=(0.3, 1.0),
             command_speed=(0.3, 1.0), command_heading_deg=(-90.0, 90.0)),
)}
"""The suite, second designs (docs/scenarios.md lists every design tried and its numbers)."""
DEMO = Scenario("demo", seed=7, duration_s=SUITE_DURATION_S, command_changes=2, command_speed=(0.0, 1.2),
                pushes=1, push_size=(0.5, 0.8))
"""``make demo``'s scenario (not part of the suite): two speed steps along x and one kick, so a schedule has an
operating point to follow and a disturbance to answer."""
NAMED: dict[str, Scenario] = {**SCENARIOS, DEMO.name: DEMO}


def with_changes(scenario: Scenario, **changes: Any) -> Scenario:
    """A variant of a scenario (validated)."""
    return replace(scenario, **changes)


def load_scenario(name_or_path: str) -> Scenario:
    """A scenario of the suite by name, or one from a YAML file (a mapping of :class:`Scenario` fields).

    Raises ValueError naming the problem: an unknown name, a missing or unreadable file, a bad field."""
    if name_or_path in NAMED:
        return NAMED[name_or_path]
    path = Path(name_or_path).expanduser()
    if path.suffix not in (".yaml", ".yml") or not path.is_file():
        raise ValueError(f"unknown scenario {name_or_path!r}: the suite has {', '.join(SCENARIOS)} (and {DEMO.name}, "
                         "the demo's); or give a YAML file (.yaml) of one")
    import yaml  # only for files

    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"scenario file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {path}: expected a mapping of scenario fields, got {type(data).__name__}")
    data.setdefault("name", path.stem)
    try:
        return Scenario.from_dict(data)
    except TypeError as exc:
        raise ValueError(f"scenario file {path}: {exc}") from None
