"""``hopper``: launch the graph, run the demo, and inspect topics, nodes and parameters.

ros2cli and launch cannot be installed from the PyPI wheels, so this command provides what a user needs:

    hopper launch [--config F] [--mode lockstep|realtime] [--episodes N] [--record [FILE]]
    hopper demo [--hops N]
    hopper run PACKAGE EXECUTABLE [ARGS...]
    hopper topic list [-t] | echo TOPIC [--once] [-n N] | hz TOPIC
    hopper node list
    hopper param list NODE | get NODE NAME | set NODE NAME VALUE
    hopper bag info FILE                                  (an MCAP file of hopper launch --record)
    hopper reproduce [--quick] [--seeds N] [--out DIR]   (the report's batch experiments, no ROS)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from hopper_bringup.config import NODES, ConfigError, default_config_path, load_config
from hopper_bringup.launcher import Launcher, find_executable, graph_environment


def _config(args: argparse.Namespace) -> Path:
    path = Path(args.config) if args.config else default_config_path()
    load_config(path)  # fail here, with one line, rather than in three nodes at once
    return path


def _node_args(args: argparse.Namespace) -> dict[str, list[str]]:
    """Per-node ``--ros-args`` overrides from the command line's options."""
    sim: list[str] = []
    controller: list[str] = []
    if getattr(args, "mode", None):
        sim += ["-p", f"mode:={args.mode}"]
        # in realtime nobody waits: the controller answers every tick at once, with the gains it has
        controller += ["-p", f"wait_for_gains:={'true' if args.mode == 'lockstep' else 'false'}"]
    if getattr(args, "episodes", None) is not None:
        sim += ["-p", f"episodes:={args.episodes}"]
    return {"hopper_sim": sim, "raibert_controller": controller}


def cmd_launch(args: argparse.Namespace) -> int:
    if getattr(args, "record", None) is not None:
        return _launch_recording(args)
    launcher = Launcher(_config(args), _node_args(args))
    return launcher.run()


def _launch_recording(args: argparse.Namespace) -> int:
    """Launch with a recorder subscribed before the nodes start. The simulation starts paused and the recorder
    unpauses it once every publisher sends to it (unless the config itself starts paused: then the user does)."""
    from hopper_bringup.recording import Recorder, default_record_path

    config = _config(args)
    path = Path(args.record) if args.record else default_record_path()
    user_paused = bool(load_config(config).get("hopper_sim", {}).get("start_paused", False))
    node_args = _node_args(args)
    node_args["hopper_sim"] += ["-p", "start_paused:=true"]
    os.environ.update({k: v for k, v in graph_environment().items() if k == "ROS_AUTOMATIC_DISCOVERY_RANGE"})
    launcher = Launcher(config, node_args)
    recorder = Recorder(path, unpause=not user_paused,
                        metadata={"config": str(config), "mode": args.mode or "", "episodes": str(args.episodes)})
    code = 1
    try:
        recorder.start()
        print(f"[record] recording every topic to {path}", flush=True)
        code = launcher.run(until=lambda: recorder.problem is not None)
    finally:
        while True:  # a second Ctrl-C must not cut the file off before its summary is written
            try:
                summary = recorder.stop()
                break
            except KeyboardInterrupt:
                continue
    counts = ", ".join(f"{topic} {n}" for topic, n in sorted(summary.counts.items()))
    print(f"[record] {path}: {summary.messages} messages in {summary.duration_s:.1f} s ({counts}); "
          f"recorder CPU {summary.cpu_s:.2f} s", flush=True)
    if summary.gaps:
        print(f"[record] sequence gaps (messages not recorded): {summary.gaps}", file=sys.stderr)
    if recorder.problem:
        print(f"[record] {recorder.problem}", file=sys.stderr)
        return code or 1
    return code


def cmd_bag(args: argparse.Namespace) -> int:
    from hopper_bringup.recording import format_bag_info, read_bag_info

    path = Path(args.file)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    print(format_bag_info(read_bag_info(path)))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    executable = find_executable(args.package, args.executable)
    os.execve(str(executable), [str(executable), *args.args], graph_environment())
    return 0  # not reached


def cmd_demo(args: argparse.Namespace) -> int:
    """Launch the graph headless in lockstep, print a table of the first N hops from /hopper/bound, stop."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from hopper_bringup.graph_tools import GraphClient, start_simulation
    from hopper_ros import interfaces as hi

    os.environ.update({k: v for k, v in graph_environment().items() if k == "ROS_AUTOMATIC_DISCOVERY_RANGE"})
    node_args = _node_args(argparse.Namespace(mode="lockstep", episodes=args.episodes))
    node_args["hopper_sim"] += ["-p", "start_paused:=true"]  # unpaused once this command listens
    launcher = Launcher(_config(args), node_args, show=lambda _n, line: "WARN" in line or "ERROR" in line)
    rows: list[hi.BoundMessage] = []
    finished = threading.Event()
    print(f"Launching the graph headless (lockstep, {args.episodes} episode(s) of the test set); "
          f"showing {args.hops} hops from /hopper/bound")
    print(f"{'ep':>3} {'hop':>4} {'t_end':>6} {'xdot':>7} {'ydot':>7} {'pitch':>7} {'roll':>7}"
          f" {'k_foot':>7} {'kp_att':>7} {'kd_att':>7} {'reward':>7}")

    with GraphClient() as client:
        def on_bound(msg: Float64MultiArray) -> None:
            bound = hi.BoundMessage.from_msg(msg)
            if bound.bound > 0 or bound.done:
                rows.append(bound)
                s = bound.state
                print(f"{bound.episode:>3} {bound.bound - 1:>4} {bound.time_ns * 1e-9:>6.2f} {s[0]:>7.3f} {s[1]:>7.3f}"
                      f" {math.degrees(s[2]):>7.2f} {math.degrees(s[3]):>7.2f} {bound.gains.k_foot:>7.3f}"
                      f" {bound.gains.kp_att:>7.2f} {bound.gains.kd_att:>7.3f} {bound.reward:>7.2f}"
                      + ("  FELL" if bound.fallen else "") + ("  (episode end)" if bound.done else ""), flush=True)
            if len(rows) >= args.hops:
                finished.set()

        client.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, on_bound, hi.BOUND_QOS)

        def listen() -> None:
            start_simulation(client.node, lambda: rclpy.spin_once(client.node, timeout_sec=0.05))
            _spin_until(client, finished)

        spin = threading.Thread(target=listen, daemon=True)
        spin.start()
        code = launcher.run(until=finished.is_set)
        finished.set()
        spin.join(timeout=2.0)
    total = sum(r.reward for r in rows)
    print(f"{len(rows)} hops, reward {total:.2f} over them" + ("" if code == 0 else f"; exit code {code}"))
    return code


def _spin_until(client: object, finished: threading.Event) -> None:
    import rclpy

    while not finished.is_set() and rclpy.ok():
        rclpy.spin_once(client.node, timeout_sec=0.05)  # type: ignore[attr-defined]


def cmd_topic(args: argparse.Namespace) -> int:
    from hopper_bringup.graph_tools import GraphClient

    with GraphClient() as client:
        if args.verb == "list":
            for name, types in client.topics().items():
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
        elif args.verb == "echo":
            count = 1 if args.once else args.count
            if client.echo(args.topic, count, args.timeout) == 0:
                print(f"no message on {args.topic} within {args.timeout} s", file=sys.stderr)
                return 1
        else:
            stats = client.hz(args.topic, args.window, args.duration)
            print(f"average rate: {stats['rate']:.3f}\n\tmin: {stats['min']:.3f}s max: {stats['max']:.3f}s "
                  f"std dev: {stats['std']:.5f}s window: {stats['window']}")
    return 0


def cmd_node(args: argparse.Namespace) -> int:
    from hopper_bringup.graph_tools import GraphClient

    with GraphClient() as client:
        for name in client.node_names():
            print(name)
    return 0


def cmd_param(args: argparse.Namespace) -> int:
    from hopper_bringup.graph_tools import GraphClient, describe_value

    with GraphClient() as client:
        if args.verb == "list":
            for name in client.param_names(args.node):
                print(f"  {name}")
        elif args.verb == "get":
            print(describe_value(client.param_get(args.node, args.name)))
        else:
            ok, reason = client.param_set(args.node, args.name, args.value)
            if not ok:
                print(f"Setting parameter failed: {reason}", file=sys.stderr)
                return 1
            print("Set parameter successful")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from hopper_core.reproduce import main as reproduce_main

    return reproduce_main(args.args)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hopper", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    launch = sub.add_parser("launch", help="start the three nodes as separate processes")
    launch.add_argument("--config", help="YAML parameters of all nodes (default: hopper_bringup's)")
    launch.add_argument("--mode", choices=("lockstep", "realtime"), help="override the simulation's mode")
    launch.add_argument("--episodes", type=int, help="episodes to run before stopping (0 = until Ctrl-C)")
    launch.add_argument("--record", nargs="?", const="", metavar="FILE",
                        help="record every topic to an MCAP file (default runs/<UTC time>/graph.mcap)")
    launch.set_defaults(func=cmd_launch)

    demo = sub.add_parser("demo", help="launch headless, print a per-hop table from /hopper/bound, stop")
    demo.add_argument("--config", help="YAML parameters of all nodes (default: hopper_bringup's)")
    demo.add_argument("--hops", type=int, default=20, help="hops to show (default 20)")
    demo.add_argument("--episodes", type=int, default=3, help="episodes at most (default 3)")
    demo.set_defaults(func=cmd_demo)

    run = sub.add_parser("run", help="run one node executable, as ros2 run does")
    run.add_argument("package", choices=sorted({v[0] for v in NODES.values()}))
    run.add_argument("executable")
    run.add_argument("args", nargs=argparse.REMAINDER)
    run.set_defaults(func=cmd_run)

    topic = sub.add_parser("topic", help="list, echo or time topics")
    tsub = topic.add_subparsers(dest="verb", required=True)
    tlist = tsub.add_parser("list")
    tlist.add_argument("-t", "--show-types", action="store_true")
    echo = tsub.add_parser("echo")
    echo.add_argument("topic")
    echo.add_argument("--once", action="store_true")
    echo.add_argument("-n", "--count", type=int, default=0, help="messages to print (0 = until Ctrl-C)")
    echo.add_argument("--timeout", type=float, default=0.0, help="give up after this many seconds (0 = never)")
    hz = tsub.add_parser("hz")
    hz.add_argument("topic")
    hz.add_argument("--window", type=int, default=10000)
    hz.add_argument("--duration", type=float, default=3.0, help="seconds to listen")
    topic.set_defaults(func=cmd_topic)

    node = sub.add_parser("node", help="list nodes")
    node.add_argument("verb", choices=("list",))
    node.set_defaults(func=cmd_node)

    param = sub.add_parser("param", help="list, get or set node parameters")
    psub = param.add_subparsers(dest="verb", required=True)
    plist = psub.add_parser("list")
    plist.add_argument("node")
    pget = psub.add_parser("get")
    pget.add_argument("node")
    pget.add_argument("name")
    pset = psub.add_parser("set")
    pset.add_argument("node")
    pset.add_argument("name")
    pset.add_argument("value")
    param.set_defaults(func=cmd_param)

    bag = sub.add_parser("bag", help="inspect a recording (MCAP), as ros2 bag info does")
    bsub = bag.add_subparsers(dest="verb", required=True)
    binfo = bsub.add_parser("info")
    binfo.add_argument("file")
    bag.set_defaults(func=cmd_bag)

    reproduce = sub.add_parser("reproduce", add_help=False, help="the report's batch Q-learning experiments with "
                               "baselines and confidence intervals (hopper reproduce --help)")
    reproduce.add_argument("args", nargs=argparse.REMAINDER)
    reproduce.set_defaults(func=cmd_reproduce)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["reproduce"]:  # its own parser (argparse's REMAINDER does not pass options through)
        return cmd_reproduce(argparse.Namespace(args=argv[1:]))
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"hopper: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    except RuntimeError as exc:  # GraphError and friends: one line, no traceback
        print(f"hopper: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
