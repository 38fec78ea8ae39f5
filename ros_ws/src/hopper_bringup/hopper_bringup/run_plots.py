"""``hopper plot RUN_DIR``: the pictures of a recorded run (gains, Q-values, returns, attitude and apex),
drawn from the run's MCAP bag with the same code as the live window (:mod:`hopper_bringup.run_data`)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hopper_bringup.run_data import RunCollector
from hopper_core.robot.types import quaternion_to_rpy
from hopper_experiments.plots import RunData, plot_run
from hopper_ros import interfaces as hi

TOPICS = (hi.BOUND_TOPIC, hi.Q_VALUES_TOPIC, hi.ODOM_TOPIC)


def find_bag(run: Path) -> Path:
    """The bag of a run folder (the newest .mcap in it), or the file itself."""
    if run.is_file():
        return run
    if not run.is_dir():
        raise FileNotFoundError(f"{run}: no such run folder or bag")
    bags = sorted(run.glob("*.mcap"), key=lambda p: p.stat().st_mtime)
    if not bags:
        raise FileNotFoundError(f"{run}: no .mcap bag in this folder (record one with hopper launch --record)")
    return bags[-1]


def read_bag(path: Path) -> RunData:
    """Decode the bound, Q-value and odometry messages of a bag, in log-time order."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    collector = RunCollector()
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages(topics=list(TOPICS),
                                                                                 log_time_order=True):
                try:
                    if channel.topic == hi.BOUND_TOPIC:
                        collector.add_bound(hi.BoundMessage.from_msg(msg))
                    elif channel.topic == hi.Q_VALUES_TOPIC:
                        collector.add_q_values(*hi.msg_to_q_values(msg))
                    else:
                        o = msg.pose.pose.orientation
                        roll, pitch, _ = quaternion_to_rpy(np.array([o.x, o.y, o.z, o.w]))
                        collector.add_state(hi.ns_of(msg.header.stamp), roll, pitch, msg.pose.pose.position.z)
                except ValueError:
                    continue  # a malformed message is skipped, like the nodes do
    except (McapError, EOFError, OSError) as exc:
        raise RuntimeError(f"{path}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    return collector.data()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopper plot", description="Draw the pictures of a recorded run: "
                                     "gains per bound, Q-values at each decision, returns, attitude and apex.")
    parser.add_argument("run", type=Path, help="a run folder (runs/<timestamp>/) or an .mcap file")
    parser.add_argument("--out", type=Path, default=None, help="folder for the PNG files (default: the run's)")
    args = parser.parse_args(argv)
    bag = find_bag(args.run)
    data = read_bag(bag)
    out = args.out if args.out is not None else bag.parent
    written = plot_run(data, out, title=f" ({bag.parent.name})")
    if not written:
        print(f"hopper plot: {bag} holds none of {', '.join(TOPICS)}")
        return 1
    for path in written:
        print(f"wrote {path}")
    return 0
