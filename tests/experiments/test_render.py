"""hopper_experiments.render: a headless render is a real picture of the robot hopping, not a blank GIF."""

import itertools

import numpy as np
import pytest
from PIL import Image

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import test_set
from hopper_core.task.episode import EpisodeConfig, run_episode
from hopper_experiments.render import main, render_episode

LABEL_ROWS = 14  # the time-and-gains stamp at the top of every frame


def frames_of(path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        out = []
        for i in range(gif.n_frames):
            gif.seek(i)
            out.append(np.asarray(gif.convert("RGB"), dtype=np.int16))
        return out


def orange_pixels(frame: np.ndarray) -> int:
    """Pixels of the robot's body colour (orange, lit or shaded): the ground is blue and white, the sky white."""
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    return int(np.count_nonzero((r > 120) & (g > 30) & (g < 0.75 * r) & (b < 0.35 * r)))


@pytest.fixture(scope="module")
def one_second(tmp_path_factory):
    path = tmp_path_factory.mktemp("render") / "hop.gif"
    result = render_episode(path, seconds=1.0, condition=test_set()[0], width=160, height=120)
    return result, frames_of(path), path


def test_a_short_render_has_one_frame_per_40_ms(one_second):
    result, frames, path = one_second
    assert result.frames == 25 and len(frames) == 25
    assert frames[0].shape == (120, 160, 3)
    with Image.open(path) as gif:
        assert gif.info["duration"] == 40 and gif.info.get("loop") == 0
    assert result.episode.steps == 100 and not result.episode.fallen
    # the same episode as without a camera, to the last digit: rendering does not touch the physics
    plain = run_episode(test_set()[0], FixedGainsPolicy(), EpisodeConfig(max_steps=100))
    assert result.episode.total_reward == plain.total_reward


def test_frames_show_ground_and_robot_and_change_over_time(one_second):
    _, frames, _ = one_second
    scenes = [f[LABEL_ROWS:] for f in frames]  # without the stamp, which differs anyway
    for scene in scenes:
        assert scene.std() > 20  # not black, not uniform: ground, sky and robot
        assert orange_pixels(scene) > 150  # the body is in view in every frame (370-650 pixels here)
        assert orange_pixels(scene[-20:]) == 0  # and the ground below it is not taken for the robot
    changes = [np.abs(a - b).mean() for a, b in itertools.pairwise(scenes)]
    assert min(changes) > 0.2  # every frame moves: the robot hops, the ground slides under the follow camera
    assert np.abs(scenes[0] - scenes[12]).mean() > 2


def test_a_fall_keeps_rendering_to_the_time_asked(tmp_path):
    path = tmp_path / "fall.gif"
    result = render_episode(path, seconds=1.0, policy=FixedGainsPolicy(Gains(0.5, 5.0, 0.0)), width=96, height=72)
    assert result.episode.fallen and result.episode.fall_time < 1.0
    assert result.frames == 25 and len(frames_of(path)) == 25


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli.gif"
    assert main(["--out", str(out), "--seconds", "0.4", "--condition", "3", "--gains", "0.1,25,0.2",
                 "--width", "64", "--height", "48"]) == 0
    assert "10 frames" in capsys.readouterr().out and len(frames_of(out)) == 10
    with pytest.raises(SystemExit) as bad:
        main(["--gains", "0.1,25"])
    assert bad.value.code == 2
    assert main(["--out", str(tmp_path / "x.gif"), "--fps", "7"]) == 2
