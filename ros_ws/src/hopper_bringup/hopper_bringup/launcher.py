"""Start the three nodes as separate OS processes, prefix their output, stop them cleanly.

What ``ros2 launch`` would do, for machines without the launch packages: each node runs its real
executable (``<prefix>/lib/<package>/<executable>``, where ``ros2 run`` looks) with
``--ros-args --params-file CONFIG``. Ctrl-C or SIGTERM is forwarded to every node as SIGINT; a node still
running after a grace period gets SIGTERM, then SIGKILL. A node that dies (non-zero exit or a signal) is
reported with its exit code and its last output; by default the graph then stops, with ``respawn`` the node is
started again (after ``RESPAWN_DELAY_S``; a node that keeps dying within ``QUICK_DEATH_S`` of its start
``MAX_QUICK_DEATHS`` times in a row, e.g. on a bad config, is given up and the graph stops).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from hopper_bringup.config import NODES
from hopper_ros.node_tools import LAUNCHER_PID_ENV

RESPAWN_DELAY_S = 1.0
QUICK_DEATH_S = 10.0
MAX_QUICK_DEATHS = 3


def find_executable(package: str, executable: str) -> Path:
    """``<prefix>/lib/<package>/<executable>`` for the running environment or an AMENT_PREFIX_PATH entry."""
    prefixes = [sys.prefix, *filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep))]
    for prefix in prefixes:
        candidate = Path(prefix) / "lib" / package / executable
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise FileNotFoundError(f"executable {executable} of package {package} not found under "
                            f"{', '.join(str(Path(p) / 'lib' / package) for p in prefixes)}")


def graph_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """A copy of the environment for the nodes: DDS kept on this host unless the user said otherwise."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def keep_dds_on_this_host() -> None:
    """This process (a recorder, a plot, the demo's table) joins the graph as its nodes do (graph_environment)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", graph_environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"])


@dataclass
class NodeProcess:
    name: str
    command: list[str]
    process: subprocess.Popen
    tail: deque = field(default_factory=lambda: deque(maxlen=20))
    started: float = field(default_factory=time.monotonic)
    respawns: int = 0  # how many times this node was started again after dying
    quick_deaths: int = 0  # deaths in a row within QUICK_DEATH_S of the start
    reader: threading.Thread | None = None  # copies the node's output lines

    def drain(self, timeout_s: float = 2.0) -> None:
        """Wait for the output still in the pipe of a node that has exited (its last lines say why)."""
        if self.reader is not None:
            self.reader.join(timeout_s)


class Launcher:
    """The running graph. ``show(line)`` decides which output lines are printed (all, by default)."""

    def __init__(self, config: Path, node_args: dict[str, Sequence[str]] | None = None,
                 nodes: Sequence[str] = tuple(NODES), env: dict[str, str] | None = None,
                 show: Callable[[str, str], bool] = lambda _node, _line: True, respawn: bool = False) -> None:
        self.config, self.node_args, self.nodes = config, node_args or {}, list(nodes)
        self.respawn = respawn
        self.env = graph_environment(env)
        self.show = show
        self.procs: list[NodeProcess] = []
        self._lock = threading.Lock()
        self._width = max(len(n) for n in self.nodes)

    def start(self) -> None:
        for name in self.nodes:
            package, executable, _ = NODES[name]
            command = [str(find_executable(package, executable)), "--ros-args", "--params-file", str(self.config),
                       *self.node_args.get(name, ())]
            self.procs.append(self._spawn(name, command))

    def _spawn(self, name: str, command: list[str]) -> NodeProcess:
        # each node follows this process (hopper_ros.node_tools.follow_launcher): it asks for SIGTERM when the
        # launcher dies, itself, after exec (a preexec_fn is unsafe in a threaded process). The kernel ties that
        # request to the thread that started the node, so call this from a thread that lives as long as the graph.
        env = dict(self.env, **{LAUNCHER_PID_ENV: str(os.getpid())})
        process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL, start_new_session=True, text=True, bufsize=1)
        node = NodeProcess(name, command, process)
        node.reader = threading.Thread(target=self._pump, args=(node,), daemon=True)
        node.reader.start()
        return node

    def _restart(self, dead: NodeProcess) -> None:
        """Start ``dead``'s command again in its place (its counters carried over)."""
        quick = dead.quick_deaths + 1 if time.monotonic() - dead.started < QUICK_DEATH_S else 0
        node = self._spawn(dead.name, dead.command)
        node.respawns, node.quick_deaths = dead.respawns + 1, quick
        self.procs[self.procs.index(dead)] = node

    def _pump(self, node: NodeProcess) -> None:
        assert node.process.stdout is not None
        for line in node.process.stdout:
            line = line.rstrip("\n")
            node.tail.append(line)
            if self.show(node.name, line):
                with self._lock:
                    print(f"[{node.name:<{self._width}}] {line}", flush=True)

    def poll(self) -> NodeProcess | None:
        """The first node that has exited, if any."""
        return next((p for p in self.procs if p.process.poll() is not None), None)

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGINT to every node still running, then SIGTERM and SIGKILL for those that linger."""
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            alive = [p for p in self.procs if p.process.poll() is None]
            if not alive:
                break
            for p in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.process.pid, sig)
            deadline = time.monotonic() + wait
            for p in alive:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.process.wait(timeout=max(0.0, deadline - time.monotonic()))
        for p in self.procs:  # print the nodes' last lines (a checkpoint saved, a reason to fail) before returning
            if p.process.poll() is not None:
                p.drain()

    def run(self, until: Callable[[], bool] = lambda: False) -> int:
        """Start, then supervise until Ctrl-C/SIGTERM, ``until()``, or a node exits; returns the exit code.

        0 on a requested stop or when the simulation finished its episodes; otherwise the failing node's code.
        """
        stop_requested = threading.Event()

        def request_stop(_sig: int, _frame: object) -> None:
            stop_requested.set()

        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            code = 0
            while not stop_requested.is_set() and not until():
                exited = self.poll()
                if exited is not None and self._should_respawn(exited):
                    self._report_exit(exited, respawning=True)
                    if stop_requested.wait(RESPAWN_DELAY_S):
                        break
                    self._restart(exited)
                    continue
                if exited is not None:
                    code = self._report_exit(exited)
                    break
                stop_requested.wait(0.05)
            return code
        finally:
            self.stop()
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _should_respawn(self, node: NodeProcess) -> bool:
        """With respawn: a node that died (not one that finished), unless it keeps dying right after its start."""
        if not self.respawn or node.process.returncode == 0:
            return False
        quick = time.monotonic() - node.started < QUICK_DEATH_S
        return not (quick and node.quick_deaths + 1 >= MAX_QUICK_DEATHS)

    def _report_exit(self, node: NodeProcess, respawning: bool = False) -> int:
        node.drain()
        code = node.process.returncode
        if code == 0:
            print(f"[launch] {node.name} finished; stopping the graph", flush=True)
            return 0
        reason = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
        if respawning:
            action = f"restarting it in {RESPAWN_DELAY_S:g} s (respawn {node.respawns + 1})"
        elif self.respawn:
            action = (f"it died {MAX_QUICK_DEATHS} times in a row within {QUICK_DEATH_S:g} s of its start; "
                      "stopping the graph")
        else:
            action = "stopping the graph"
        print(f"[launch] {node.name} died ({reason}); {action}. Its last output:", file=sys.stderr)
        for line in node.tail:
            print(f"[launch]   {line}", file=sys.stderr)
        sys.stderr.flush()
        return code if code > 0 else 1
