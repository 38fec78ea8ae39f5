"""Run the real node executables as subprocesses on an isolated DDS domain, and watch them from the test.

* Every graph gets a ROS domain of its own, reserved the way ros-jazzy-domain-coordinator does it: by
  holding a localhost port per domain id for as long as the graph runs, so parallel runs never share one.
* DDS stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
* Waiting is always on a condition with a deadline; teardown stops every process (SIGINT, then SIGTERM,
  SIGKILL) even when the test failed, and removes Fast DDS shared memory left by killed processes.
"""

from __future__ import annotations

import contextlib
import os
import random
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hopper_bringup.config import default_config_path
from hopper_bringup.graph_tools import start_simulation
from hopper_bringup.launcher import Launcher

VENV_BIN = Path(sys.prefix) / "bin"
DOMAIN_PORT_BASE = 22119  # domain_coordinator's base port


EVERY_MESSAGE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100_000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
"""An observer of a per-tick topic: a reader history that never drops what the writer delivered."""

MIN_TICKS_SEEN = 0.25
"""Share of an episode's ticks a per-tick observer must have seen, all of them after its first. The writers keep a
whole episode (interfaces.PER_TICK_DEPTH), so a RELIABLE reader loses nothing once both sides have matched; but the
publisher's side can match the observer a while after the observer's side matched it (on 2 cores under a load of
6 an observer saw only 161 of 499 /hopper/odom messages), and what was published before that is gone (VOLATILE).
So the observer may miss a prefix, never a message in the middle; the comparison is made on every tick it saw."""


def ticks_seen(received: Mapping[int, object], times_s: Sequence[float]) -> list[int]:
    """The stamps (ns) of these ticks that the observer received: a missed prefix at most, then every one of them,
    and at least MIN_TICKS_SEEN of all."""
    stamps = [round(t * 1e9) for t in times_s]
    seen = [ns for ns in stamps if ns in received]
    assert len(seen) >= MIN_TICKS_SEEN * len(stamps), f"the observer saw {len(seen)} of {len(stamps)} ticks"
    first = stamps.index(seen[0])
    assert seen == stamps[first:], f"the observer lost ticks in the middle: {len(stamps) - first - len(seen)} of " \
                                   f"{len(stamps) - first} after its first"
    return seen


@contextlib.contextmanager
def reserved_domain() -> Iterator[int]:
    """A ROS domain id no other graph on this machine uses while the context is open."""
    ids = list(range(1, 101))
    random.Random(os.getpid()).shuffle(ids)
    for domain in ids:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.bind(("127.0.0.1", DOMAIN_PORT_BASE + domain))
        except OSError:
            sock.close()
            continue
        try:
            yield domain
        finally:
            sock.close()
        return
    raise RuntimeError("no free ROS domain id")


def training_episodes(scenario: str, episodes: int, scheduler: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Overrides of a lockstep run of ``episodes`` of a scenario's training split (episode e is the split's episode
    e, as ``Scenario.episode("train", e)`` in-process), the controller pairing its stamped commands, patient
    timeouts for a loaded machine, and these scheduler parameters."""
    return {"hopper_sim": {"episodes": episodes, "scenario": scenario, "scenario_split": "train",
                           "conditions": "train", "command_timeout_s": 30.0, "gains_timeout_s": 30.0},
            "raibert_controller": {"gains_timeout_s": 30.0, "cmd_vel_mode": "stamped"},
            "q_scheduler": dict(scheduler)}


def write_config(directory: Path, overrides: dict[str, dict[str, Any]]) -> Path:
    """The default config with some parameters changed, as a new YAML file."""
    config = yaml.safe_load(default_config_path().read_text())
    for node, params in overrides.items():
        config[node]["ros__parameters"].update(params)
    path = directory / "hopper.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def wait_for(condition: Callable[[], bool], timeout: float, what: str, spin: Callable[[], None] | None = None) -> None:
    """Wait until ``condition()``, spinning ``spin`` meanwhile; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)


class Observer:
    """An rclpy node in the test process, on the graph's domain, in a context of its own."""

    def __init__(self, domain: int, alive: Callable[[], None] = lambda: None) -> None:
        self.alive = alive  # raises if the graph under observation has lost a node
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("test_observer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self) -> None:
        self.executor.spin_once(timeout_sec=0.02)

    def wait_for(self, condition: Callable[[], bool], timeout: float, what: str) -> None:
        def spin() -> None:
            self.alive()
            self.spin()

        wait_for(condition, timeout, what, spin)

    def start_sim(self, timeout: float = 60.0) -> None:
        """Once every subscription of this observer is matched, unpause the simulation (started paused)."""
        start_simulation(self.node, self.spin, timeout)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class Graph:
    """Nodes launched from a config (by :class:`Launcher`, which runs the real executables)."""

    def __init__(self, domain: int, config: Path, nodes: tuple[str, ...]) -> None:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self.output: list[str] = []
        self.launcher = Launcher(config, nodes=nodes, env=env, show=self._keep)
        self.launcher.start()

    def _keep(self, node: str, line: str) -> bool:
        self.output.append(f"[{node}] {line}")
        return False

    def stop(self) -> None:
        self.launcher.stop()

    def exit_codes(self) -> dict[str, int | None]:
        return {p.name: p.process.poll() for p in self.launcher.procs}

    def check_alive(self) -> None:
        """Fail at once, with the node's last output, if a node died (instead of waiting for a timeout)."""
        for node in self.launcher.procs:
            code = node.process.poll()
            if code not in (None, 0):
                raise AssertionError(f"{node.name} exited with code {code}:\n" + "\n".join(node.tail))


@contextlib.contextmanager
def running_graph(overrides: dict[str, dict[str, Any]] | None = None,
                  nodes: tuple[str, ...] = ("hopper_sim", "raibert_controller", "q_scheduler")
                  ) -> Iterator[tuple[Graph, Observer, Path]]:
    """Start the graph on a reserved domain and an observer on it; always clean up."""
    overrides = {node: dict(params) for node, params in (overrides or {}).items()}
    overrides.setdefault("hopper_sim", {}).setdefault("start_paused", True)  # the test calls start_sim()
    with reserved_domain() as domain, tempfile.TemporaryDirectory(prefix="hopper_graph_") as tmp:
        config = write_config(Path(tmp), overrides)
        graph_ref: list[Graph] = []
        observer = Observer(domain, alive=lambda: graph_ref and graph_ref[0].check_alive())
        graph = Graph(domain, config, nodes)
        graph_ref.append(graph)
        try:
            yield graph, observer, config
        except BaseException:
            print("\n".join(graph.output[-60:]))
            raise
        finally:
            observer.close()
            graph.stop()
            clean_shared_memory()


class NodeOutput:
    """A node process started by the test, its output lines collected by a thread."""

    def __init__(self, command: list[str], env: dict[str, str]) -> None:
        self.lines: list[str] = []
        self.process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, start_new_session=True, text=True, bufsize=1)
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def find(self, pattern: str) -> re.Match | None:
        return next((m for line in list(self.lines) if (m := re.search(pattern, line))), None)

    def stop(self, first: signal.Signals = signal.SIGINT) -> int:
        """``first`` (Ctrl-C by default) to the process group, SIGKILL if it lingers; returns the exit code."""
        for sig, wait in ((first, 10.0), (signal.SIGKILL, 5.0)):
            if self.process.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.process.pid, sig)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.process.wait(timeout=wait)
        self._reader.join(timeout=5)  # the last lines, still in the pipe when the process ended
        return self.process.returncode


def mapped_segments(pids: Iterable[int]) -> set[Path]:
    """The Fast DDS shared-memory segments these processes have mapped (their own and their peers'), without the
    per-port descriptors (``fastrtps_port*``) that Fast DDS keeps on purpose; one left after all exit is a leak."""
    found = set()
    for pid in pids:
        try:
            maps = Path(f"/proc/{pid}/maps").read_text()
        except OSError:
            continue
        for line in maps.splitlines():
            if "/dev/shm/fastrtps_" in line and "/dev/shm/fastrtps_port" not in line:
                found.add(Path(line[line.index("/dev/shm/"):].removesuffix(" (deleted)")))
    return found


def clean_shared_memory() -> None:
    """Remove Fast DDS shared-memory segments of processes that are gone."""
    tool = VENV_BIN / "fastdds"
    if tool.exists():
        subprocess.run([str(tool), "shm", "clean"], capture_output=True, timeout=30, check=False)


def processes_with(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (to prove nothing is left behind)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text in (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"):
                    pids.append(int(entry.name))
            except OSError:
                continue
    return [p for p in pids if p != os.getpid()]


HOPPER = str(VENV_BIN / "hopper")


def launch_env(domain: int, unset: Sequence[str] = ()) -> dict[str, str]:
    """The environment a test gives the graph: its reserved domain, DDS on this host, ``unset`` removed."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for name in unset:
        env.pop(name, None)
    return env


def reap(config: Path) -> None:
    """After a launch: wait for the nodes started with ``config`` to go, kill stragglers, clean shared memory."""
    with contextlib.suppress(AssertionError):
        wait_for(lambda: not processes_with(str(config)), 20, "the launched nodes to exit")
    for pid in processes_with(str(config)):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    clean_shared_memory()


@contextlib.contextmanager
def hopper_launch(directory: Path, overrides: dict[str, dict[str, Any]], *args: str, quiet: bool = False,
                  unset_env: Sequence[str] = ()) -> Iterator[tuple[subprocess.Popen, Path, int]]:
    """`hopper launch --config C ARGS` as a user runs it, on a reserved domain; yields (process, config, domain).

    On the way out a launcher still running is killed; its nodes follow it (PR_SET_PDEATHSIG), and any
    straggler is killed too, so nothing outlives the test.
    """
    with reserved_domain() as domain:
        config = write_config(directory, overrides)
        output = subprocess.DEVNULL if quiet else subprocess.PIPE
        launch = subprocess.Popen([HOPPER, "launch", "--config", str(config), *args], env=launch_env(domain, unset_env),
                                  stdout=output, stderr=subprocess.STDOUT, text=True)
        try:
            yield launch, config, domain
        finally:
            if launch.poll() is None:
                launch.kill()
                launch.wait(timeout=10)
            reap(config)
