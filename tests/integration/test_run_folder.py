"""make demo's run folder (bag, pictures, summary), hopper plot on it, and the display-less refusals."""

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.integration.graph_harness import HOPPER, clean_shared_memory, processes_with, reserved_domain


def run_hopper(args, env, timeout=120):
    return subprocess.run([HOPPER, *args], env=env, capture_output=True, text=True, timeout=timeout)


def test_demo_leaves_a_run_folder_that_hopper_plot_can_draw_again(tmp_path):
    run = tmp_path / "run"
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        try:
            demo = run_hopper(["demo", "--hops", "12", "--out", str(run)], env)
        finally:
            clean_shared_memory()
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert "12 hops" in demo.stdout and f"run folder: {run}" in demo.stdout
    names = {p.name for p in run.iterdir()}
    assert {"graph.mcap", "summary.md", "gains.png", "attitude.png", "returns.png"} <= names, names
    summary = (run / "summary.md").read_text()
    assert summary.count("\n  0 ") + summary.count("\n  1 ") == 12  # the same 12 hop rows as printed
    for name in ("gains.png", "attitude.png"):
        image = Image.open(run / name)
        assert image.size[0] > 500 and len(np.unique(np.asarray(image.convert("L")))) > 20  # not blank

    info = run_hopper(["bag", "info", str(run / "graph.mcap")], env)
    assert info.returncode == 0 and "/hopper/bound" in info.stdout and "/joint_states" in info.stdout

    again = tmp_path / "again"
    plot = run_hopper(["plot", str(run), "--out", str(again)], env)
    assert plot.returncode == 0, plot.stderr
    assert {p.name for p in again.iterdir()} == {"gains.png", "attitude.png", "returns.png"}
    missing = run_hopper(["plot", str(tmp_path / "nothing")], env)
    assert missing.returncode == 1 and "no such run folder" in missing.stderr


def test_make_demo_s_command_shows_the_shipped_schedule_moving_the_gains(tmp_path):
    run = tmp_path / "run"
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        try:  # what `make demo` runs
            demo = run_hopper(["demo", "--scenario", "demo", "--schedule", "--hops", "16", "--episodes", "1",
                               "--out", str(run)], env)
        finally:
            clean_shared_memory()
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    rows = [line.split() for line in demo.stdout.splitlines() if line.startswith("  0 ")]
    gains = {tuple(row[7:10]) for row in rows}
    assert len(rows) == 16 and ("0.080", "30.00", "0.100") in gains and len(gains) > 1  # scheduled, not constant
    assert {"gains.png", "q_values.png"} <= {p.name for p in run.iterdir()}  # what the schedule believed, drawn
    bad = run_hopper(["demo", "--schedule", str(tmp_path / "none.npz")], env, timeout=60)
    assert bad.returncode != 0 and "--schedule" in bad.stderr and "no such schedule file" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_plot_and_gui_without_a_display_are_refused_with_one_line_before_anything_starts(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    result = run_hopper(["launch", "--plot", "--episodes", "1"], env, timeout=60)
    assert result.returncode == 1
    assert "--plot needs a display" in result.stderr and "Traceback" not in result.stderr
    assert not processes_with("hopper_sim_node --ros-args --params-file")  # nothing was started


def test_render_verb_writes_a_gif(tmp_path):
    out = tmp_path / "hop.gif"
    result = run_hopper(["render", "--out", str(out), "--seconds", "0.4", "--width", "96", "--height", "72"],
                        dict(os.environ))
    assert result.returncode == 0, result.stderr
    assert Image.open(out).n_frames == 10


LEARN_QUICKLY = ["--set", "q_scheduler.n_kernels=10", "--set", "q_scheduler.warmup_bounds=10", "--hops", "20",
                 "--episodes", "2"]  # the Q-function is fitted after 10 bounds, so the stop writes a checkpoint


def run_demo(args, cwd):
    with reserved_domain() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        try:
            return subprocess.run([HOPPER, "demo", *args], env=env, cwd=cwd, capture_output=True, text=True,
                                  timeout=300)
        finally:
            clean_shared_memory()


def test_demo_learn_without_a_path_checkpoints_into_its_run_folder(tmp_path):
    demo = run_demo(["--learn", *LEARN_QUICKLY], cwd=tmp_path)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]  # nothing left in the current folder
    (run,) = (tmp_path / "runs").iterdir()  # runs/<UTC timestamp>/
    assert (run / "online_q.npz").is_file() and (run / "graph.mcap").is_file()
    assert f"run folder: runs/{run.name} (" in demo.stdout and "online_q.npz)" in demo.stdout


def test_demo_learn_with_a_path_checkpoints_there(tmp_path):
    demo = run_demo(["--learn", "mine.npz", "--out", "out", *LEARN_QUICKLY], cwd=tmp_path)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert (tmp_path / "mine.npz").is_file()  # relative to where the user ran it, as given
    assert (tmp_path / "out" / "graph.mcap").is_file() and not (tmp_path / "out" / "online_q.npz").exists()


def test_where_learn_checkpoints_by_default_launch_here_and_demo_in_its_run_folder(tmp_path):
    from hopper_bringup.cli import _node_args, demo_checkpoint, parser

    launch = parser().parse_args(["launch", "--learn"])
    assert launch.learn == "online_q.npz"  # hopper launch --learn keeps its default: resumed by the next launch
    assert f"checkpoint_path:={Path('online_q.npz').absolute()}" in _node_args(launch)["q_scheduler"]
    demo = parser().parse_args(["demo", "--learn", "--out", str(tmp_path)])
    assert demo_checkpoint(demo.learn, Path(demo.out)) == str(tmp_path / "online_q.npz")
    given = parser().parse_args(["demo", "--learn", "x.npz"])
    assert demo_checkpoint(given.learn, tmp_path) == "x.npz"
    assert demo_checkpoint(parser().parse_args(["demo"]).learn, tmp_path) is None  # no --learn: no checkpoint


def test_demo_shows_a_scenario_with_its_speed_commands_in_the_hop_table(tmp_path):
    from hopper_core.control.policy import FixedGainsPolicy
    from hopper_core.task.episode import run_episode
    from hopper_core.task.scenarios import SCENARIOS

    demo = run_demo(["--scenario", "speed", "--hops", "8", "--episodes", "1", "--out", "out"], cwd=tmp_path)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    lines = demo.stdout.splitlines()
    assert "1 episode(s) of scenario speed" in lines[0] and lines[1].split()[-2:] == ["cmd_vx", "cmd_vy"]
    rows = [line.split() for line in lines[2:10]]
    ic, config = SCENARIOS["speed"].episode("heldout", 0)  # the demo's episode: the first held-out one
    reference = run_episode(ic, FixedGainsPolicy(), config)  # the demo's scheduler holds the hand-tuned gains
    for row, bound in zip(rows, reference.bounds[1:], strict=False):  # row k ends at bound k + 1's decision
        assert float(row[2]) == pytest.approx(bound.start_time, abs=0.006)
        assert [float(v) for v in row[-2:]] == pytest.approx(config.command.at(bound.start_time), abs=6e-4)
    assert (tmp_path / "out" / "graph.mcap").is_file()
