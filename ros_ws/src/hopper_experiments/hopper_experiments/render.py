"""Headless rendering of one episode to an animated GIF (``hopper render``).

Why: to see what a gain schedule does (a fall, a rocking recovery, a drift) without a display. The episode
is :func:`hopper_core.task.episode.run_episode` itself, its per-tick hook taking the frames (one loop to keep);
a frame is taken every ``1 / fps`` simulated seconds with PyBullet's CPU TinyRenderer
(:meth:`hopper_core.robot.sim.HopperSim.camera_image`), from a camera that follows the body over the ground (its
height stays fixed, so hops show as the robot rising and falling over the checker). Each frame is stamped
with the simulated time and the gains in force. If the robot falls, the world keeps running with the safe
command (hips still, no thrust) so the GIF shows the fall and lasts the time asked.

Cost here (one core): about 25 ms per 320x240 frame and 50 ms per 480x360 frame, so a 5 s episode at the
default size takes about 7 s. Rendering changes nothing in the physics: the episode's reward is
``run_episode``'s to the last digit (a test checks it).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition, test_set
from hopper_core.robot.sim import HopperSim
from hopper_core.robot.types import SAFE_COMMAND
from hopper_core.task.episode import Episode, EpisodeConfig, EpisodeResult, Tick, run_episode
from hopper_core.task.reward import REWARD_PERIOD


@dataclass(frozen=True)
class Camera:
    """An orbit camera that follows the body in x and y (angles in degrees, PyBullet's convention)."""

    distance: float = 2.2  # m from the target
    yaw: float = 35.0  # deg about z
    pitch: float = -10.0  # deg; negative looks down (low, so the foot's touchdowns and liftoffs show)
    height: float = 0.45  # m, the target's fixed height (the body's x, y)
    fov: float = 50.0  # deg, vertical field of view


@dataclass
class RenderResult:
    """What was written: the GIF, its frame count and rate, and the episode's outcome."""

    path: Path
    frames: int
    fps: float
    episode: EpisodeResult
    size: tuple[int, int]  # width, height in pixels


def render_episode(out: str | Path, seconds: float = 5.0, condition: InitialCondition | None = None,
                   policy: GainsPolicy | None = None, width: int = 480, height: int = 360, fps: float = 25.0,
                   config: EpisodeConfig | None = None, camera: Camera = Camera()) -> RenderResult:
    """Run one episode of ``seconds`` simulated seconds and write it to ``out`` as a looping GIF.

    ``condition`` defaults to the first test condition, ``policy`` to the hand-tuned gains at every bound,
    ``config`` to :class:`EpisodeConfig` (its ``max_steps`` is set from ``seconds``). The GIF has
    ``round(seconds * fps)`` frames, the first at release; ``fps`` must divide the control rate so frames fall
    on control ticks. Raises ValueError for a bad size, duration or rate.
    """
    config = config if config is not None else EpisodeConfig()
    if not (math.isfinite(seconds) and math.isfinite(fps) and seconds * fps >= 1):
        raise ValueError(f"seconds and fps must be finite and give at least one frame, got {seconds} s at {fps} fps")
    steps = max(1, round(seconds / REWARD_PERIOD))
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise ValueError(f"width and height must lie in [16, 4096] pixels, got {width}x{height}")
    ticks_per_frame = config.control_rate_hz / fps if fps > 0 else 0.0
    if ticks_per_frame < 1 or abs(ticks_per_frame - round(ticks_per_frame)) > 1e-9:
        raise ValueError(f"fps must divide the control rate {config.control_rate_hz:g} Hz, got {fps}")
    config = EpisodeConfig(robot=config.robot, controller=config.controller, control_rate_hz=config.control_rate_hz,
                           max_steps=steps, reward_lambda=config.reward_lambda)
    condition = condition if condition is not None else test_set()[0]
    policy = policy if policy is not None else FixedGainsPolicy(HAND_TUNED)
    sim = HopperSim(config.robot)
    try:
        camera_man = _FrameTaker(sim, round(seconds * fps), round(ticks_per_frame), (width, height), camera)
        result = run_episode(condition, policy, config, sim=sim, on_tick=camera_man.on_tick)  # runs to its end
        while not camera_man.full:  # fell: keep the world going with the safe command for the rest of the frames
            camera_man.tick(fallen=result.fallen)
            sim.command(SAFE_COMMAND)
            sim.step(config.substeps)
    finally:
        sim.close()
    frames = camera_man.frames
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0,
                   optimize=False, disposal=1)
    return RenderResult(path=path, frames=len(frames), fps=fps, episode=result, size=(width, height))


class _FrameTaker:
    """Counts control ticks and takes a frame every ``every`` of them until it has ``n_frames``."""

    def __init__(self, sim: HopperSim, n_frames: int, every: int, size: tuple[int, int], camera: Camera) -> None:
        self.sim, self.n_frames, self.every, self.size, self.camera = sim, n_frames, every, size, camera
        self.frames: list[Image.Image] = []
        self.ticks = 0
        self.gains = HAND_TUNED  # the gains in force, for the stamp

    @property
    def full(self) -> bool:
        return len(self.frames) >= self.n_frames

    def on_tick(self, run: Episode, tick: Tick, gains: Gains) -> None:
        """The :func:`run_episode` hook: the world at this tick, before its command."""
        self.gains = gains
        self.tick(fallen=False)

    def tick(self, fallen: bool) -> None:
        if self.ticks % self.every == 0 and not self.full:
            self.frames.append(_frame(self.sim, *self.size, self.camera, self.gains, fallen=fallen))
        self.ticks += 1


def _frame(sim: HopperSim, width: int, height: int, camera: Camera, gains: Gains, fallen: bool) -> Image.Image:
    """One picture of the world, stamped with the time and gains (so no two frames are identical, which also
    keeps Pillow from merging frames and the frame count exact)."""
    x, y, _ = sim.true_observation().position
    pixels = sim.camera_image(width, height, [float(x), float(y), camera.height], camera.distance, camera.yaw,
                              camera.pitch, fov=camera.fov)
    image = Image.fromarray(pixels)
    label = (f"t {sim.time:5.2f} s   k_foot {gains.k_foot:.3g}  kp_att {gains.kp_att:.3g}  "
             f"kd_att {gains.kd_att:.3g}" + ("   FELL" if fallen else ""))
    ImageDraw.Draw(image).text((4, 2), label, fill=(0, 0, 0))
    return image


def _gains(text: str) -> Gains:
    try:
        values = [float(v) for v in text.split(",")]
        return Gains.from_array(np.array(values))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected k_foot,kp_att,kd_att within the safe ranges: {exc}") from None


def build_parser(prog: str = "hopper render") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="Render one episode (headless) to an animated GIF.")
    parser.add_argument("--out", type=Path, default=Path("hopper.gif"), help="GIF file to write (default hopper.gif)")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds (default 5, one episode)")
    parser.add_argument("--condition", type=int, default=0, help=f"index into the test set, 0-{len(test_set()) - 1}")
    parser.add_argument("--gains", type=_gains, default=HAND_TUNED, metavar="K,KP,KD",
                        help="fixed gains k_foot,kp_att,kd_att (default the hand-tuned 0.08,30,0.1)")
    parser.add_argument("--width", type=int, default=480, help="pixels (default 480)")
    parser.add_argument("--height", type=int, default=360, help="pixels (default 360)")
    parser.add_argument("--fps", type=float, default=25.0, help="frames per simulated second (default 25)")
    return parser


def main(argv: list[str] | None = None, prog: str = "hopper render") -> int:
    """The command line; returns an exit code (2 with one line for bad arguments)."""
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    conditions = test_set()
    if not 0 <= args.condition < len(conditions):
        parser.error(f"--condition must be in 0-{len(conditions) - 1}, got {args.condition}")
    try:
        result = render_episode(args.out, seconds=args.seconds, condition=conditions[args.condition],
                                policy=FixedGainsPolicy(args.gains), width=args.width, height=args.height,
                                fps=args.fps)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ep = result.episode
    print(f"wrote {result.path}: {result.frames} frames at {result.fps:g} fps, {args.width}x{args.height}; "
          f"test condition {args.condition}, reward {ep.total_reward:.2f} in {ep.steps} steps"
          + (f", fell at {ep.fall_time:.2f} s" if ep.fallen else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
