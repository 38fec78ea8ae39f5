"""Throughput and timing of the real three-process ROS 2 graph, against what DDS itself allows on this machine.

Three measurements, run one after another on reserved DDS domains kept on this host (LOCALHOST discovery):

* DDS round-trip ceiling: two OS processes (this script and itself with ``--pong``) ping-pong a
  ``std_msgs/Float64MultiArray`` shaped like a joint command (4 doubles), with the QoS of the state topics
  (RELIABLE, KEEP_LAST 100) and a SingleThreadedExecutor on each side, as the nodes use. A lockstep tick
  needs at least one round trip (state out, command back), so ``round trips/s / control_rate_hz`` is the
  highest real-time factor a lockstep graph could reach here.
* Lockstep graph: simulated seconds per wall second of sim + controller + scheduler over two 5 s episodes,
  from the /hopper/bound messages an observer receives (the first release to the last episode end). The
  observer does not take /clock here: on 2 cores, taking 600 messages a second would slow the graph it
  measures. Targets: >= 2x real time, and >= 50% of the round-trip ceiling.
* Realtime graph: one 60 s episode paced by the wall clock (the same light observer); the share of ticks
  whose command was late
  (``late_ticks / ticks`` from /diagnostics). Target: < 0.5%.

The figures are merged into bench/results/latest.json, which bench_core.py wrote earlier in the same
``make bench`` run (its keys are kept), and the in-process real-time factor is printed beside the graph's.
This is a benchmark, not a test: it exits 0 whether the targets are met or missed, non-zero only on a crash.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from hopper_bringup.config import default_config_path
from hopper_core.robot.model import JOINT_NAMES
from hopper_ros import interfaces as hi

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))
from tests.integration.graph_harness import (  # noqa: E402
    clean_shared_memory,
    reserved_domain,
    running_graph,
    wait_for,
)

PING_TOPIC = "/bench/ping"
PONG_TOPIC = "/bench/pong"
DIAGNOSTICS_TOPIC = "/diagnostics"
LOCKSTEP_OVERRIDES = {"hopper_sim": {"episodes": 2}}
# as `hopper launch --mode realtime` sets it: in realtime nobody waits for the scheduler's gains
REALTIME_OVERRIDES = {"hopper_sim": {"mode": "realtime", "episodes": 1, "max_steps": 6000},
                      "raibert_controller": {"wait_for_gains": False}}
TARGET_LOCKSTEP_REALTIME = 2.0  # x real time
TARGET_FRACTION_OF_CEILING = 0.50  # lockstep real-time factor / round-trip ceiling
TARGET_LATE_FRACTION = 0.005  # realtime: late ticks / ticks


# --- DDS round trips ---
class Endpoint:
    """One side of the ping-pong: an rclpy node in a context of its own on ``domain``."""

    def __init__(self, domain: int, name: str, send: str, receive: str) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(name, context=self.context)
        self.publisher = self.node.create_publisher(Float64MultiArray, send, hi.STATE_QOS)
        self.subscription = self.node.create_subscription(Float64MultiArray, receive, self.on_message, hi.STATE_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.last_seq = -1

    def on_message(self, msg: Float64MultiArray) -> None:
        self.last_seq = int(msg.data[0])

    def matched(self) -> bool:
        return self.publisher.get_subscription_count() > 0 and self.subscription.get_publisher_count() > 0

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Pong(Endpoint):
    """Sends every ping straight back."""

    def on_message(self, msg: Float64MultiArray) -> None:
        self.publisher.publish(msg)


def run_pong(domain: int) -> int:
    """The ``--pong`` child: echo until SIGINT/SIGTERM or until the parent is gone."""
    parent = os.getppid()
    pong = Pong(domain, "bench_pong", PONG_TOPIC, PING_TOPIC)
    try:
        while pong.context.ok() and os.getppid() == parent:
            pong.executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        pong.close()
    return 0


def ping_message() -> Float64MultiArray:
    """A message laid out like /hopper/joint_commands: a stamp (here the sequence number) and 3 values."""
    return hi.labelled_vector(JOINT_NAMES, [0.0] * len(JOINT_NAMES), stamp_ns=0)


def round_trip(ping: Endpoint, msg: Float64MultiArray, seq: int, timeout: float) -> float | None:
    """Seconds from publishing ping ``seq`` to receiving its echo, or None if none came within ``timeout``."""
    msg.data[0] = float(seq)
    start = time.perf_counter()
    deadline = start + timeout
    ping.publisher.publish(msg)
    while ping.last_seq != seq:
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            return None
        ping.executor.spin_once(timeout_sec=remaining)
    return time.perf_counter() - start


def stop_process(process: subprocess.Popen[bytes], grace: float = 5.0) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each only if the process is still running."""
    for stop in (lambda: process.send_signal(signal.SIGINT), process.terminate, process.kill):
        if process.poll() is not None:
            return
        stop()
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(grace)


@contextlib.contextmanager
def pong_process(domain: int) -> Iterator[subprocess.Popen[bytes]]:
    """This script with ``--pong`` on ``domain``, stopped on the way out whatever happened."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    command = [sys.executable, str(Path(__file__).resolve()), "--pong", "--domain", str(domain)]
    process = subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        yield process
    finally:
        stop_process(process)
        clean_shared_memory()


def warm_up(ping: Endpoint, msg: Float64MultiArray, count: int, timeout: float = 60.0) -> int:
    """``count`` answered round trips, resending lost pings (discovery may still be settling); the next seq."""
    deadline = time.monotonic() + timeout
    answered = seq = 0
    while answered < count:
        if time.monotonic() > deadline:
            raise RuntimeError(f"only {answered} of {count} warm-up pings answered within {timeout} s")
        answered += round_trip(ping, msg, seq, 1.0) is not None
        seq += 1
    return seq


def measure_round_trips(warmup: int, count: int) -> dict[str, float]:
    """Round trips per second and their latency (ms) between this process and a pong child."""
    with reserved_domain() as domain, pong_process(domain) as child:
        ping = Endpoint(domain, "bench_ping", PING_TOPIC, PONG_TOPIC)
        try:
            def ready() -> bool:
                if child.poll() is not None:
                    raise RuntimeError(f"the pong process exited with code {child.returncode}")
                return ping.matched()

            wait_for(ready, 30.0, "the ping-pong publishers and subscriptions to match",
                     lambda: ping.executor.spin_once(timeout_sec=0.02))
            msg = ping_message()
            first = warm_up(ping, msg, warmup)
            latencies = []
            start = time.perf_counter()
            for seq in range(first, first + count):
                latency = round_trip(ping, msg, seq, 5.0)
                if latency is None:
                    raise RuntimeError(f"round trip {seq} got no answer within 5 s (RELIABLE, matched)")
                latencies.append(latency)
            elapsed = time.perf_counter() - start
        finally:
            ping.close()
    return {"dds_roundtrips_per_s": count / elapsed, "dds_roundtrip_median_ms": 1e3 * statistics.median(latencies),
            "dds_roundtrip_p99_ms": 1e3 * statistics.quantiles(latencies, n=100)[98]}


# --- the graph ---
@dataclass
class GraphRun:
    """What an observer saw of one graph run: bounds (with wall time of receipt) and the sim's counters."""

    bounds: list[hi.BoundMessage] = field(default_factory=list)
    bound_times: list[float] = field(default_factory=list)
    counters: list[dict[str, int]] = field(default_factory=list)

    def on_bound(self, msg: Float64MultiArray) -> None:
        self.bounds.append(hi.BoundMessage.from_msg(msg))
        self.bound_times.append(time.perf_counter())

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == hi.SIM_NODE:
                self.counters.append({kv.key: int(kv.value) for kv in status.values})

    def finished(self, episodes: int) -> bool:
        """Every episode's done message and the counters published after the last one have arrived."""
        done = sum(b.done for b in self.bounds)
        return done >= episodes and any(c.get("episodes", 0) >= episodes for c in self.counters)

    def final_counters(self, episodes: int) -> dict[str, int]:
        return next(c for c in self.counters if c.get("episodes", 0) >= episodes)

    def sim_seconds(self) -> float:
        """Simulated time from the first release to the last episode end (from /hopper/bound: light to watch)."""
        return sum(b.time_ns for b in self.bounds if b.done) * 1e-9

    def wall_seconds(self) -> float:
        last_done = max(i for i, b in enumerate(self.bounds) if b.done)
        return self.bound_times[last_done] - self.bound_times[0]


def run_graph(overrides: dict[str, dict[str, Any]], episodes: int, timeout: float) -> GraphRun:
    """Run the three nodes with ``overrides`` until ``episodes`` episodes are reported (``timeout`` s of wall).

    The observer takes /hopper/bound and /diagnostics only: taking every /clock message would cost CPU the
    graph shares (2 cores) and slow what is measured.
    """
    run = GraphRun()
    with running_graph(overrides) as (_graph, observer, _config):
        node = observer.node
        node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, run.on_bound, hi.BOUND_QOS)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, run.on_diagnostics, 10)
        observer.start_sim()
        observer.wait_for(lambda: run.finished(episodes), timeout, f"{episodes} episode(s) and their diagnostics")
    return run


def default_control_rate() -> float:
    config = yaml.safe_load(default_config_path().read_text())
    return float(config["hopper_sim"]["ros__parameters"]["control_rate_hz"])


def measure_lockstep(round_trips_per_s: float, control_rate: float) -> tuple[dict[str, float], GraphRun]:
    run = run_graph(LOCKSTEP_OVERRIDES, episodes=2, timeout=300.0)
    sim, wall = run.sim_seconds(), run.wall_seconds()
    factor = sim / wall
    return {"lockstep_graph_realtime_factor": factor, "lockstep_sim_s": sim, "lockstep_wall_s": wall,
            "lockstep_fraction_of_ceiling": factor / (round_trips_per_s / control_rate)}, run


def measure_realtime() -> tuple[dict[str, float], GraphRun]:
    run = run_graph(REALTIME_OVERRIDES, episodes=1, timeout=120.0)
    counters = run.final_counters(1)
    ticks, late = counters["ticks"], counters["late_ticks"]
    return {"realtime_late_tick_fraction": late / ticks if ticks else float("nan"), "realtime_ticks": ticks,
            "realtime_late_ticks": late}, run


# --- report ---
def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def describe_run(name: str, run: GraphRun, episodes: int) -> str:
    """Cross-checks: the ticks simulated and the counters that flag waiting or lateness."""
    c = run.final_counters(episodes)
    falls = sum(b.fallen for b in run.bounds if b.done)
    return (f"  {name}: {c['ticks']} ticks, command_timeouts "
            f"{c['command_timeouts']}, gains_timeouts {c['gains_timeouts']}, late_ticks {c['late_ticks']}, "
            f"bad_commands {c['bad_commands']}, falls {falls}")


def report(r: dict[str, Any], control_rate: float, lockstep: GraphRun, realtime: GraphRun, output: Path) -> None:
    ceiling = r["dds_roundtrips_per_s"] / control_rate
    inprocess = r.get("inprocess_realtime_factor")
    rt, frac = r["lockstep_graph_realtime_factor"], r["lockstep_fraction_of_ceiling"]
    late = r["realtime_late_tick_fraction"]
    print(f"hopper graph benchmark: 3 node processes over DDS (localhost), control rate {control_rate:.0f} Hz")
    print(f"  DDS round trip (2 processes)  {r['dds_roundtrips_per_s']:8.0f} /s   median "
          f"{r['dds_roundtrip_median_ms']:.3f} ms, p99 {r['dds_roundtrip_p99_ms']:.3f} ms")
    print(f"  lockstep ceiling              {ceiling:8.2f}x  (round trips/s / {control_rate:.0f} Hz)")
    print(f"  lockstep graph                {rt:8.2f}x  ({r['lockstep_sim_s']:.2f} sim s in "
          f"{r['lockstep_wall_s']:.2f} wall s)  target >= {TARGET_LOCKSTEP_REALTIME:.0f}x   "
          f"{verdict(rt >= TARGET_LOCKSTEP_REALTIME)}")
    print(f"  lockstep / ceiling            {frac:8.1%}   target >= {TARGET_FRACTION_OF_CEILING:.0%}  "
          f"{verdict(frac >= TARGET_FRACTION_OF_CEILING)}")
    print("  in-process (bench_core)      " + (f"{inprocess:8.2f}x" if inprocess is not None else "     n/a"))
    print(f"  realtime late ticks           {late:8.3%}   ({r['realtime_late_ticks']} of {r['realtime_ticks']})  "
          f"target < {TARGET_LATE_FRACTION:.1%}  {verdict(late < TARGET_LATE_FRACTION)}")
    realtime_pace = realtime.sim_seconds() / realtime.wall_seconds()
    print(f"  realtime pace (sanity)        {realtime_pace:8.3f}x")
    print(describe_run("lockstep", lockstep, 2))
    print(describe_run("realtime", realtime, 1))
    print(f"  merged into {output}")


def load_existing(path: Path) -> dict[str, Any]:
    """The results bench_core.py wrote earlier in this run ({} if there are none)."""
    if not path.exists():
        print(f"warning: {path} does not exist (run bench_core.py first); writing the graph figures alone")
        return {}
    return json.loads(path.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pong", action="store_true", help="run as the echoing side of the round-trip test")
    parser.add_argument("--domain", type=int, default=0, help="ROS domain id (with --pong)")
    parser.add_argument("--warmup", type=int, default=200, help="untimed round trips first")
    parser.add_argument("--roundtrips", type=int, default=3000, help="timed round trips")
    parser.add_argument("--output", type=Path, default=REPO_ROOT / "bench" / "results" / "latest.json")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.pong:
        return run_pong(args.domain)
    signal.signal(signal.SIGTERM, lambda _sig, _frame: sys.exit(128 + signal.SIGTERM))  # run the clean-ups
    control_rate = default_control_rate()
    results = measure_round_trips(args.warmup, args.roundtrips)
    lockstep, lockstep_run = measure_lockstep(results["dds_roundtrips_per_s"], control_rate)
    realtime, realtime_run = measure_realtime()
    merged = {**load_existing(args.output), **results, **lockstep, **realtime}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(merged, indent=2) + "\n")
    report(merged, control_rate, lockstep_run, realtime_run, args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
