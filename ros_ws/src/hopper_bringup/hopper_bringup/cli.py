"""``hopper``: launch the graph, run the demo, and inspect topics, nodes and parameters.

ros2cli and launch cannot be installed from the PyPI wheels, so this command provides what a user needs:

    hopper launch [--config F] [--mode lockstep|realtime] [--episodes N] [--record [FILE]] [--plot] [--gui]
                  [--respawn] [--learn [CHECKPOINT]] [--bandit [CHECKPOINT]] [--schedule [FILE]]
                  [--scenario NAME] [--set NODE.NAME=VALUE ...]
    hopper demo [--hops N] [--learn [CHECKPOINT]] [--schedule [FILE]] [--scenario NAME] [--set ...]
                                      (also leaves runs/<timestamp>/: bag, plots, summary, and the checkpoint
                                       of a bare --learn)
    hopper run PACKAGE EXECUTABLE [ARGS...]
    hopper topic list [-t] | echo TOPIC [TYPE] [--once] [-n N] | hz TOPIC
                 | pub TOPIC TYPE ['YAML'] [-1 | -t N | -r HZ] [--qos-durability transient_local]
    hopper node list
    hopper param list NODE | get NODE NAME | set NODE NAME VALUE | dump NODE
    hopper service list [-t] | call SERVICE TYPE ['YAML']
    hopper bag info FILE                                  (an MCAP file of hopper launch --record)
    hopper plot RUN_DIR                                   (PNG pictures of a recorded run)
    hopper reproduce [--quick] [--seeds N] [--out DIR]   (the report's batch experiments, no ROS)
    hopper wear [--quick] [--seeds N] [--out DIR]        (adaptation under wear, no ROS)
    hopper headroom [--quick] [--scenarios A,B] [--out DIR]  (what a schedule could win per scenario, no ROS)
    hopper learn [--quick] [--learner tree_fqi|imitation|modes|table_bandit] [--scenarios A,B] [--seeds N]
                 [--oracle-episodes N] [--save-schedules DIR]  (learned schedules, no ROS)
    hopper adapt [--quick] [--profiles A,B] [--seeds N] [--no-worn-prior]  (retuning under wear by GP-UCB, no ROS)
    hopper render [--out F.gif] [--seconds S] ...        (a GIF of an episode, headless, no ROS)
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from hopper_bringup.config import NODES, ConfigError, default_config_path, known_parameters, load_config
from hopper_bringup.launcher import Launcher, find_executable, graph_environment, keep_dds_on_this_host

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.subscription import Subscription

    from hopper_bringup.live_plot import LivePlot


def _config(args: argparse.Namespace) -> Path:
    path = Path(args.config) if args.config else default_config_path()
    load_config(path)  # fail here, with one line, rather than in three nodes at once
    return path


def parameter_override(text: str) -> tuple[str, str, str]:
    """``NODE.NAME=VALUE`` (an option ``--set``) as (node, name, value), checked against what the node
    declares: ROS ignores an override of an undeclared parameter without a word, so a typo would go unseen."""
    target, equals, value = text.partition("=")
    node, dot, name = target.partition(".")
    if not (equals and dot and name and value):
        raise ConfigError(f"--set {text!r}: expected NODE.NAME=VALUE, e.g. q_scheduler.epsilon=0.1")
    if node not in NODES:
        raise ConfigError(f"--set {text!r}: unknown node {node!r}; the nodes are {', '.join(NODES)}")
    if name not in known_parameters(node):
        raise ConfigError(f"--set {text!r}: {node} has no parameter {name!r} (hopper param list {node})")
    return node, name, value


def _node_args(args: argparse.Namespace) -> dict[str, list[str]]:
    """Per-node ``--ros-args`` overrides from the command line's options (``--set`` last, so it wins)."""
    extra: dict[str, list[str]] = {node: [] for node in NODES}
    sim, controller, scheduler = extra["hopper_sim"], extra["raibert_controller"], extra["q_scheduler"]
    if getattr(args, "mode", None):
        sim += ["-p", f"mode:={args.mode}"]
        # in realtime nobody waits: the controller answers every tick at once, with the gains it has
        controller += ["-p", f"wait_for_gains:={'true' if args.mode == 'lockstep' else 'false'}"]
    if getattr(args, "episodes", None) is not None:
        sim += ["-p", f"episodes:={args.episodes}"]
    if getattr(args, "gui", False):
        sim += ["-p", "gui:=true"]
    if getattr(args, "learn", None) is not None:  # online learning on the training starts, checkpointed
        checkpoint = Path(args.learn).expanduser().absolute()
        sim += ["-p", "conditions:=train", "-p", "scenario_split:=train", *_continued_starts(checkpoint)]
        scheduler += ["-p", "policy:=learning", "-p", f"checkpoint_path:={checkpoint}"]
    if getattr(args, "schedule", None) is not None:  # a learned schedule chooses the gains of every bound
        scheduler += ["-p", "policy:=schedule", "-p", f"schedule_file:={schedule_path(args.schedule)}"]
    bandit = getattr(args, "bandit", None)
    if bandit is not None:  # one of ground's mode tables per episode, learned online on the training episodes
        checkpoint = Path(bandit).expanduser().absolute()
        sim += ["-p", "conditions:=train", "-p", "scenario_split:=train",
                *_continued_starts(checkpoint, _bandit_episodes)]
        scheduler += ["-p", "policy:=table_bandit", "-p", f"bandit_file:={SHIPPED_BANDIT}",
                      "-p", f"checkpoint_path:={checkpoint}"]
    scenario = getattr(args, "scenario", None) or ("ground" if bandit is not None else None)
    if scenario:
        sim_extra, controller_extra = scenario_args(scenario, getattr(args, "mode", None) or "lockstep")
        sim += sim_extra
        controller += controller_extra
    for text in getattr(args, "set", None) or []:
        node, name, value = parameter_override(text)
        extra[node] += ["-p", f"{name}:={value}"]
    return extra


SHIPPED_SCHEDULE = "demo"
"""``--schedule`` without a file: the schedule trained for the demo scenario (tools/demo_schedule.py)."""


def schedule_path(text: str) -> Path:
    """The schedule file of ``--schedule``: a shipped one by name, else a path; checked here, in one line."""
    from hopper_core.learning.fqi import load_schedule
    from hopper_core.learning.qfunction import QFileError

    shipped = Path(__file__).parent / "schedules" / f"{text}.npz"
    path = shipped if shipped.is_file() else Path(text).expanduser().absolute()
    try:
        load_schedule(path)
    except QFileError as exc:
        raise ConfigError(f"--schedule: {exc}") from None
    return path


def scenario_args(name: str, mode: str) -> tuple[list[str], list[str]]:
    """The simulation's and the controller's overrides that run a scenario (checked here, in one line): in
    lockstep the controller pairs the simulation's stamped /cmd_vel with each tick (the in-process trajectory);
    in realtime it takes each command from the next tick on."""
    from hopper_core.task.scenarios import NAMED, load_scenario

    try:
        scenario = load_scenario(name)
    except ValueError as exc:
        raise ConfigError(f"--scenario: {exc}") from None
    value = name if name in NAMED else str(Path(name).expanduser().absolute())
    stamped = scenario.has_command and mode == "lockstep"
    return ["-p", f"scenario:={value}"], (["-p", "cmd_vel_mode:=stamped"] if stamped else [])


def _continued_starts(checkpoint: Path, episodes_in: Callable[[Path], int | None] | None = None) -> list[str]:
    """A resumed learner goes on with the training starts after the ones it has seen: the simulation's
    ``first_condition`` is the number of episodes the checkpoint's learner has begun (``episodes_in``; default:
    the online learner's), a ``--set`` still wins."""
    if not checkpoint.is_file():
        return []
    if episodes_in is None:
        from hopper_core.learning.online import OnlineLearner

        episodes_in = OnlineLearner.episodes_in
    seen = episodes_in(checkpoint)
    if not seen:  # not a readable checkpoint: the scheduler says why and starts over, from the first start
        return []
    print(f"[launch] {checkpoint}: its learner has begun {seen} episodes; training continues from start {seen}",
          flush=True)
    return ["-p", f"first_condition:={seen}"]


def _bandit_episodes(checkpoint: Path) -> int | None:
    """The episodes a table bandit's checkpoint has learned from (None: not a readable one)."""
    from hopper_core.learning.qfunction import QFileError
    from hopper_core.learning.table_bandit import ModeTableBandit

    try:
        return ModeTableBandit.load(checkpoint).episodes
    except QFileError:
        return None


SHIPPED_BANDIT = Path(__file__).parent / "schedules" / "ground-bandit.npz"
"""``hopper launch --bandit``'s tables: ground's four (tools/bandit_tables.py)."""
BANDIT_CHECKPOINT = "table_bandit.npz"
"""Where ``hopper launch --bandit`` checkpoints without a path: the current folder, so that a restart resumes it."""


LAUNCH_CHECKPOINT = "online_q.npz"
"""Where ``hopper launch --learn`` checkpoints without a path: the current folder, so that a restart resumes it."""
IN_RUN_FOLDER = ""
"""``hopper demo --learn`` without a path: the checkpoint goes into the demo's run folder (see demo_checkpoint)."""


def _add_overrides(parser: argparse.ArgumentParser, learn_const: str = LAUNCH_CHECKPOINT,
                   learn_default: str = LAUNCH_CHECKPOINT) -> None:
    """The options that change node parameters for one run, shared by ``launch`` and ``demo``."""
    parser.add_argument("--learn", nargs="?", const=learn_const, metavar="CHECKPOINT",
                        help="learn online (scheduler policy learning, simulation on the training starts), "
                        f"checkpointing to CHECKPOINT (default {learn_default}; resumed if it exists)")
    parser.add_argument("--scenario", metavar="NAME",
                        help="run a scenario's episodes (speed, push, terrain, payload, ground, wear, demo, or a "
                        "YAML file of one): the simulation draws them and sends its speed commands on /cmd_vel, which "
                        "the controller pairs with each tick in lockstep (its held-out episodes; with --learn its "
                        "training ones)")
    parser.add_argument("--schedule", nargs="?", const=SHIPPED_SCHEDULE, metavar="FILE",
                        help="let a learned schedule (.npz of hopper learn --save-schedules) choose the gains of every "
                        f"bound (default: {SHIPPED_SCHEDULE}, the one trained for the demo scenario)")
    parser.add_argument("--set", action="append", metavar="NODE.NAME=VALUE",
                        help="set one node parameter for this run, e.g. q_scheduler.epsilon=0.1 (repeatable)")


def _live_plot(args: argparse.Namespace) -> LivePlot | None:
    """The --plot window (checked for a display before anything starts), or None."""
    if not getattr(args, "plot", False):
        return None
    from hopper_bringup.live_plot import LivePlot, require_display

    require_display()
    keep_dds_on_this_host()
    return LivePlot()


def cmd_launch(args: argparse.Namespace) -> int:
    config = _config(args)
    live = _live_plot(args)
    try:
        if getattr(args, "record", None) is not None:
            return _launch_recording(args, live)
        return Launcher(config, _node_args(args), respawn=getattr(args, "respawn", False)).run(
            until=live.step if live else lambda: False)
    finally:
        if live is not None:
            live.close()


def _launch_recording(args: argparse.Namespace, live: LivePlot | None = None) -> int:
    """Launch with a recorder subscribed before the nodes start. The simulation starts paused and the recorder
    unpauses it once every publisher sends to it (unless the config itself starts paused: then the user does)."""
    from hopper_bringup.recording import Recorder, default_record_path

    config = _config(args)
    path = Path(args.record) if args.record else default_record_path()
    user_paused = bool(load_config(config).get("hopper_sim", {}).get("start_paused", False)) or any(
        parameter_override(text)[1:] == ("start_paused", "true") for text in getattr(args, "set", None) or [])
    node_args = _node_args(args)
    node_args["hopper_sim"] += ["-p", "start_paused:=true"]
    keep_dds_on_this_host()
    launcher = Launcher(config, node_args, respawn=getattr(args, "respawn", False))
    recorder = Recorder(path, unpause=not user_paused,
                        metadata={"config": str(config), "mode": args.mode or "", "episodes": str(args.episodes)})
    code = 1
    try:
        recorder.start()
        print(f"[record] recording every topic to {path}", flush=True)
        code = launcher.run(until=lambda: recorder.problem is not None or bool(live and live.step()))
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
    """Launch the graph headless in lockstep, print a table of the first N hops from /hopper/bound, stop, and
    leave a run folder: the bag of every topic, the pictures of the run and a short Markdown summary."""
    from std_msgs.msg import Float64MultiArray

    from hopper_bringup.graph_tools import GraphClient
    from hopper_bringup.recording import Recorder, default_record_path
    from hopper_ros import interfaces as hi

    keep_dds_on_this_host()
    bag = (Path(args.out) / "graph.mcap") if args.out else default_record_path()
    node_args = _node_args(argparse.Namespace(mode="lockstep", episodes=args.episodes, set=args.set,
                                              learn=demo_checkpoint(args.learn, bag.parent), scenario=args.scenario,
                                              schedule=args.schedule))
    node_args["hopper_sim"] += ["-p", "start_paused:=true"]  # unpaused by the recorder once all listen
    config = _config(args)
    launcher = Launcher(config, node_args, show=lambda _n, line: "WARN" in line or "ERROR" in line)
    rows: list[hi.BoundMessage] = []
    lines: list[str] = []
    finished = threading.Event()
    header = (f"{'ep':>3} {'hop':>4} {'t_end':>6} {'xdot':>7} {'ydot':>7} {'pitch':>7} {'roll':>7}"
              f" {'k_foot':>7} {'kp_att':>7} {'kd_att':>7} {'reward':>7}" + (f" {'cmd_vx':>7} {'cmd_vy':>7}"
                                                                             if args.scenario else ""))
    episodes = f"scenario {args.scenario}" if args.scenario else "the test set"
    print(f"Launching the graph headless (lockstep, {args.episodes} episode(s) of {episodes}); "
          f"showing {args.hops} hops from /hopper/bound")
    print(header)

    with GraphClient() as client:
        def on_bound(msg: Float64MultiArray) -> None:
            bound = hi.BoundMessage.from_msg(msg)
            if (bound.bound > 0 or bound.done) and len(rows) < args.hops:
                rows.append(bound)
                s = bound.state
                line = (f"{bound.episode:>3} {bound.bound - 1:>4} {bound.time_ns * 1e-9:>6.2f} {s[0]:>7.3f} "
                        f"{s[1]:>7.3f} {math.degrees(s[2]):>7.2f} {math.degrees(s[3]):>7.2f} {bound.gains.k_foot:>7.3f}"
                        f" {bound.gains.kp_att:>7.2f} {bound.gains.kd_att:>7.3f} {bound.reward:>7.2f}"
                        + (f" {bound.command[0]:>7.3f} {bound.command[1]:>7.3f}" if args.scenario else "")
                        + ("  FELL" if bound.fallen else "") + ("  (episode end)" if bound.done else ""))
                lines.append(line)
                print(line, flush=True)
            if len(rows) >= args.hops:
                finished.set()

        subscription = client.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, on_bound, hi.BOUND_QOS)
        recorder = Recorder(bag, unpause=True, also_wait=sends_to(client.node, subscription, hi.SIM_NODE),
                            metadata={"config": str(config), "mode": "lockstep", "episodes": str(args.episodes)},
                            log=lambda line: None)
        recorder.start()
        spin = threading.Thread(target=_spin_until, args=(client, finished), daemon=True)
        spin.start()
        try:
            code = launcher.run(until=lambda: finished.is_set() or recorder.problem is not None)
        finally:
            finished.set()
            spin.join(timeout=2.0)
            summary = recorder.stop()
    total = sum(r.reward for r in rows)
    print(f"{len(rows)} hops, reward {total:.2f} over them" + ("" if code == 0 else f"; exit code {code}"))
    if recorder.problem:
        print(f"hopper demo: recording failed: {recorder.problem}", file=sys.stderr)
        return code or 1
    _write_run_folder(bag, header, lines, total, summary)
    return code


def demo_checkpoint(learn: str | None, run_folder: Path) -> str | None:
    """The demo's checkpoint: a path given with --learn as it is, a bare --learn's in the run folder (a demo
    leaves nothing in the current folder but runs/), None without --learn."""
    if learn == IN_RUN_FOLDER:
        return str(run_folder / "online_q.npz")
    return learn


def _write_run_folder(bag: Path, header: str, lines: list[str], total: float, summary: object) -> None:
    """Pictures from the bag and a Markdown summary beside it."""
    from hopper_bringup.run_plots import read_bag
    from hopper_experiments.plots import plot_run

    pictures = plot_run(read_bag(bag), bag.parent, title=f" ({bag.parent.name})")
    counts = getattr(summary, "counts", {})
    text = [f"# Demo run {bag.parent.name}", "",
            f"The graph in lockstep with the configured scheduler; {len(lines)} hops, reward {total:.2f} over them.",
            "", "```", header, *lines, "```", "",
            f"Bag: `{bag.name}` ({sum(counts.values())} messages; `hopper bag info {bag}`), "
            f"pictures: {', '.join(f'`{p.name}`' for p in pictures)} (`hopper plot {bag.parent}` draws them again)."]
    (bag.parent / "summary.md").write_text("\n".join(text) + "\n")
    names = ["graph.mcap", "summary.md", *(p.name for p in pictures)]
    names += ["online_q.npz"] if (bag.parent / "online_q.npz").is_file() else []  # a bare --learn's checkpoint
    print(f"run folder: {bag.parent} ({', '.join(names)})")


def sends_to(node: Node, subscription: Subscription, publisher_node: str) -> Callable[[], bool]:
    """A test, polled until true, that ``publisher_node``'s publisher sends to ``subscription`` (of ``node``).

    The subscription seeing the publisher is not enough: the publisher sends only to the readers it has matched
    itself, a discovery round trip later, and the first bounds of the demo's table were lost that way (under
    load). So, as the recorder does for its own readers, a ``list_parameters`` call from a client made after the
    subscription must be answered by that node: it learnt of the client after the subscription (one ordered
    discovery stream per participant), so by then its publisher has matched the subscription."""
    from rcl_interfaces.srv import ListParameters

    from hopper_bringup.graph_tools import RetriedCall

    call = RetriedCall(node, ListParameters, f"/{publisher_node}/list_parameters",
                       lambda: ListParameters.Request(depth=1))

    def matched() -> bool:
        call.step(time.monotonic())
        return subscription.get_publisher_count() > 0 and call.answered()

    return matched


def _spin_until(client: object, finished: threading.Event) -> None:
    import rclpy

    while not finished.is_set() and rclpy.ok():
        rclpy.spin_once(client.node, timeout_sec=0.05)  # type: ignore[attr-defined]


def cmd_topic(args: argparse.Namespace) -> int:
    from hopper_bringup.graph_tools import GraphClient, qos_profile

    with GraphClient() as client:
        if args.verb == "list":
            for name, types in client.topics().items():
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
        elif args.verb == "echo":
            count = 1 if args.once else args.count
            shown = client.echo(args.topic, count, args.timeout, args.message_type,
                                out=lambda text: print(text, flush=True))
            if shown == 0:
                print(f"hopper: no message on {args.topic} within {args.timeout:g} s", file=sys.stderr)
                return 1
        elif args.verb == "pub":
            times = 1 if args.once else args.times
            client.publish(args.topic, args.message_type, args.values,
                           qos_profile(args.qos_reliability, args.qos_durability, args.qos_depth), times=times,
                           rate=args.rate, wait_matching=args.wait_matching_subscriptions,
                           max_wait=args.max_wait_time_secs, out=lambda text: print(text, flush=True))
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
        elif args.verb == "dump":
            print(client.param_dump(args.node), end="")
        else:
            ok, reason = client.param_set(args.node, args.name, args.value)
            if not ok:
                print(f"Setting parameter failed: {reason}", file=sys.stderr)
                return 1
            print("Set parameter successful")
    return 0


def cmd_service(args: argparse.Namespace) -> int:
    from hopper_bringup.graph_tools import GraphClient

    with GraphClient() as client:
        if args.verb == "list":
            for name, types in client.services().items():
                print(f"{name} [{', '.join(types)}]" if args.show_types else name)
        else:
            client.call(args.service, args.service_type, args.values, args.timeout,
                        out=lambda text: print(text, flush=True))
    return 0


GRAPH_VERBS = (cmd_topic, cmd_node, cmd_param, cmd_service)
"""Verbs that only ask the graph: a Ctrl-C or SIGTERM ends them at once, quietly, with exit code 0."""


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {text}")
    return value


def _add_topic_verbs(sub: argparse._SubParsersAction) -> None:
    topic = sub.add_parser("topic", help="list, echo, time or publish topics")
    tsub = topic.add_subparsers(dest="verb", required=True)
    tlist = tsub.add_parser("list")
    tlist.add_argument("-t", "--show-types", action="store_true")
    echo = tsub.add_parser("echo")
    echo.add_argument("topic")
    echo.add_argument("message_type", nargs="?", help="e.g. std_msgs/msg/Float64MultiArray (default: the "
                      "publishers'; given, echo subscribes before anyone publishes)")
    echo.add_argument("--once", action="store_true")
    echo.add_argument("-n", "--count", type=_non_negative, default=0, help="messages to print (0 = until Ctrl-C)")
    echo.add_argument("--timeout", type=float, default=0.0, help="give up after this many seconds (0 = never)")
    hz = tsub.add_parser("hz")
    hz.add_argument("topic")
    hz.add_argument("--window", type=int, default=10000)
    hz.add_argument("--duration", type=_positive, default=3.0, help="seconds to listen")
    pub = tsub.add_parser("pub", help="publish a message given as YAML, as ros2 topic pub does")
    pub.add_argument("topic")
    pub.add_argument("message_type", help="e.g. std_msgs/msg/Float64MultiArray")
    pub.add_argument("values", nargs="?", default="{}", help="the fields in YAML, e.g. '{data: [0.1, 30.0, 0.1]}'")
    pub.add_argument("-r", "--rate", type=_positive, default=1.0, help="messages per second (default 1)")
    times = pub.add_mutually_exclusive_group()
    times.add_argument("-1", "--once", action="store_true", help="publish one message and exit, once it has "
                       "reached the current subscribers")
    times.add_argument("-t", "--times", type=_non_negative, default=0, help="publish N messages and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=_non_negative, default=None, metavar="N",
                     help="subscriptions to wait for first (default 1 with --once or --times, else 0)")
    pub.add_argument("--max-wait-time-secs", type=_positive, default=10.0, metavar="S",
                     help="longest wait for them (default 10)")
    pub.add_argument("--qos-durability", choices=("volatile", "transient_local"), default="volatile")
    pub.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default="reliable")
    pub.add_argument("--qos-depth", type=int, default=10)
    topic.set_defaults(func=cmd_topic)


def _add_graph_verbs(sub: argparse._SubParsersAction) -> None:
    _add_topic_verbs(sub)
    node = sub.add_parser("node", help="list nodes")
    node.add_argument("verb", choices=("list",))
    node.set_defaults(func=cmd_node)

    param = sub.add_parser("param", help="list, get, set or dump node parameters")
    psub = param.add_subparsers(dest="verb", required=True)
    psub.add_parser("list").add_argument("node")
    pget = psub.add_parser("get")
    pget.add_argument("node")
    pget.add_argument("name")
    pset = psub.add_parser("set")
    pset.add_argument("node")
    pset.add_argument("name")
    pset.add_argument("value")
    psub.add_parser("dump", help="all parameters of NODE as a --params-file (YAML)").add_argument("node")
    param.set_defaults(func=cmd_param)

    service = sub.add_parser("service", help="list or call services")
    ssub = service.add_subparsers(dest="verb", required=True)
    slist = ssub.add_parser("list")
    slist.add_argument("-t", "--show-types", action="store_true")
    call = ssub.add_parser("call")
    call.add_argument("service")
    call.add_argument("service_type", help="e.g. std_srvs/srv/Trigger")
    call.add_argument("values", nargs="?", default="{}", help="the request's fields in YAML, e.g. '{data: true}'")
    call.add_argument("--timeout", type=_positive, default=10.0,
                      help="seconds to wait for the service, and then for its response (default 10)")
    service.set_defaults(func=cmd_service)


PASS_THROUGH = {"reproduce": "hopper_experiments.reproduce", "plot": "hopper_bringup.run_plots",
                "wear": "hopper_experiments.wear", "render": "hopper_experiments.render",
                "headroom": "hopper_experiments.headroom", "learn": "hopper_experiments.learn",
                "adapt": "hopper_experiments.adapt", "sweep": "hopper_experiments.sweep"}
"""Verbs with their own argument parsers (``main(argv)`` of the module), imported only when used."""


class OneLineParser(argparse.ArgumentParser):
    """argparse, whose usage errors are one line too (``hopper: <problem> (hopper topic pub --help)``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"hopper: {message} ({self.prog} --help)\n")


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="hopper", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)

    launch = sub.add_parser("launch", help="start the three nodes as separate processes")
    launch.add_argument("--config", help="YAML parameters of all nodes (default: hopper_bringup's)")
    launch.add_argument("--mode", choices=("lockstep", "realtime"), help="override the simulation's mode")
    launch.add_argument("--episodes", type=int, help="episodes to run before stopping (0 = until Ctrl-C)")
    launch.add_argument("--record", nargs="?", const="", metavar="FILE",
                        help="record every topic to an MCAP file (default runs/<UTC time>/graph.mcap)")
    launch.add_argument("--plot", action="store_true", help="a window with the gains and Q-values as they change "
                        "(needs a display)")
    launch.add_argument("--gui", action="store_true", help="the PyBullet GUI (needs a display; slow in lockstep)")
    launch.add_argument("--respawn", action="store_true", help="restart a node that dies (reported with its exit "
                        "code) instead of stopping the graph")
    _add_overrides(launch)
    launch.add_argument("--bandit", nargs="?", const=BANDIT_CHECKPOINT, metavar="CHECKPOINT",
                        help="learn online which of ground's mode tables to play, one per episode (scheduler policy "
                        "table_bandit over the shipped schedules/ground-bandit.npz; the simulation on the training "
                        "episodes of ground, or of --scenario), checkpointing to CHECKPOINT (default "
                        f"{BANDIT_CHECKPOINT}; resumed if it exists, with the training episodes that follow)")
    launch.set_defaults(func=cmd_launch)

    demo = sub.add_parser("demo", help="launch headless, print a per-hop table from /hopper/bound, stop")
    demo.add_argument("--config", help="YAML parameters of all nodes (default: hopper_bringup's)")
    demo.add_argument("--hops", type=int, default=20, help="hops to show (default 20)")
    demo.add_argument("--episodes", type=int, default=3, help="episodes at most (default 3)")
    demo.add_argument("--out", help="run folder (default runs/<UTC timestamp>/)")
    _add_overrides(demo, learn_const=IN_RUN_FOLDER, learn_default="online_q.npz in the run folder")
    demo.set_defaults(func=cmd_demo)

    run = sub.add_parser("run", help="run one node executable, as ros2 run does")
    run.add_argument("package", choices=sorted({v[0] for v in NODES.values()}))
    run.add_argument("executable")
    run.add_argument("args", nargs=argparse.REMAINDER)
    run.set_defaults(func=cmd_run)

    _add_graph_verbs(sub)

    bag = sub.add_parser("bag", help="inspect a recording (MCAP), as ros2 bag info does")
    bsub = bag.add_subparsers(dest="verb", required=True)
    binfo = bsub.add_parser("info")
    binfo.add_argument("file")
    bag.set_defaults(func=cmd_bag)

    for name, text in (("headroom", "how much a gain schedule could win per scenario (hopper headroom --help)"),
                       ("learn", "learned schedules on the scenarios against the headroom (hopper learn --help)"),
                       ("adapt", "retuning the gains under wear by GP-UCB over episodes (hopper adapt --help)"),
                       ("sweep", "the retuner's hyperparameters searched as Ray Tune trials (hopper sweep --help)"),
                       ("plot", "PNG pictures of a recorded run (hopper plot --help)"),
                       ("wear", "adaptation under wear: fixed, frozen and online schedules (hopper wear --help)"),
                       ("render", "a GIF of one episode, headless (hopper render --help)")):
        sub.add_parser(name, add_help=False, help=text).add_argument("args", nargs=argparse.REMAINDER)
    reproduce = sub.add_parser("reproduce", add_help=False, help="the report's batch Q-learning experiments with "
                               "baselines and confidence intervals (hopper reproduce --help)")
    reproduce.add_argument("args", nargs=argparse.REMAINDER)
    return p


STOP_ASKED = threading.Event()
"""Set by Ctrl-C or SIGTERM during a graph verb. Python drops a KeyboardInterrupt raised inside a weakref
callback (``Exception ignored in: ... _get_module_lock``, seen in a test run), so the verb can go on and end
with an error; the stop the user asked for is then honoured from this flag."""


def _stop_quietly(_sig: int, _frame: object) -> None:
    STOP_ASKED.set()
    raise KeyboardInterrupt


def _stop_again(unraisable: object) -> None:
    """``sys.unraisablehook`` of a graph verb: a stop that Python dropped is asked again (the handler runs once
    more, outside the callback that swallowed it), quietly; anything else is reported as Python would."""
    import _thread

    if isinstance(getattr(unraisable, "exc_value", None), KeyboardInterrupt) and STOP_ASKED.is_set():
        _thread.interrupt_main(signal.SIGINT)
        return
    sys.__unraisablehook__(unraisable)  # type: ignore[arg-type]


def _run_verb(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"hopper: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    except RuntimeError as exc:  # GraphError (exit_code 1), BadInputError (2) and friends: one line, no traceback
        if STOP_ASKED.is_set():
            return 0
        print(f"hopper: {exc}", file=sys.stderr)
        return getattr(exc, "exit_code", 1)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one verb. Exit codes: 0 done (or stopped by Ctrl-C/SIGTERM: a stop the user asked for), 1 the graph
    could not do it (no such node, topic, parameter or service; a refused value), 2 unusable input (bad YAML,
    unknown field or type, a bad config)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] and argv[0] in PASS_THROUGH:  # their own parsers (argparse's REMAINDER drops leading options)
        try:
            return importlib.import_module(PASS_THROUGH[argv[0]]).main(argv[1:])
        except (FileNotFoundError, RuntimeError) as exc:
            print(f"hopper: {exc}", file=sys.stderr)
            return 1
    args = parser().parse_args(argv)
    if args.func in GRAPH_VERBS:  # SIGTERM and Ctrl-C: the verb unwinds (its node destroyed) and exits 0, also
        # where Ctrl-C was inherited ignored (a job started in the background of a script)
        STOP_ASKED.clear()
        signal.signal(signal.SIGTERM, _stop_quietly)
        signal.signal(signal.SIGINT, _stop_quietly)
        sys.unraisablehook = _stop_again
    code = _run_verb(args)
    if STOP_ASKED.is_set():  # stopped: a stop asked again by _stop_again and not yet taken must not land now
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        return 0
    return code


if __name__ == "__main__":
    sys.exit(main())
