"""`hopper topic|node|param|service` as a user types them: real subprocesses of .venv/bin/hopper, real DDS, each on a
reserved ROS domain, against no graph or a live one (the sim and the controller, no scheduler: gains a person
publishes stay in force).

What a user must get: one line on stderr naming the problem and a non-zero exit (2 for unusable input, 1 for what
the graph cannot do); a warning while a topic nobody publishes is waited for; Ctrl-C or SIGTERM ends any verb
quietly with exit code 0 (see the README: ros2cli itself exits 2 on Ctrl-C, which rosbag2 treated as a bug).
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import threading
from collections.abc import Iterator

import pytest
import yaml
from std_msgs.msg import Float64MultiArray

from hopper_bringup.config import load_config
from hopper_bringup.launcher import find_executable
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_ros import interfaces as hi

from .graph_harness import (
    HOPPER,
    Observer,
    clean_shared_memory,
    launch_env,
    mapped_segments,
    reserved_domain,
    running_graph,
    wait_for,
)

pytestmark = pytest.mark.integration

LONG = 60.0  # every wait has a deadline, generous: the two cores may be busy with other tests
AT_ONCE = 6  # `hopper` processes started together by one test


def gains_yaml(gains: Gains) -> str:
    """Untagged gains as a person types them (docs/interfaces.md: data_offset 0, labels k_foot, kp_att, kd_att)."""
    dims = ", ".join(f"{{label: {label}, size: 1, stride: 1}}" for label in ("k_foot", "kp_att", "kd_att"))
    return f"{{layout: {{dim: [{dims}], data_offset: 0}}, data: [{gains.k_foot}, {gains.kp_att}, {gains.kd_att}]}}"


class Hopper:
    """One `hopper ...` process with its stdout and stderr lines collected as they come."""

    def __init__(self, env: dict[str, str], *args: str) -> None:
        self.args = args
        self.out: list[str] = []
        self.err: list[str] = []
        self.process = subprocess.Popen([HOPPER, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        stdin=subprocess.DEVNULL, text=True, bufsize=1)
        self._readers = [threading.Thread(target=self._pump, args=(stream, lines), daemon=True)
                         for stream, lines in ((self.process.stdout, self.out), (self.process.stderr, self.err))]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _pump(stream: object, lines: list[str]) -> None:
        for line in stream:  # type: ignore[attr-defined]
            lines.append(line.rstrip("\n"))

    def wait(self, timeout: float = LONG) -> int:
        try:
            self.process.wait(timeout=timeout)
        finally:
            self.kill()
        for reader in self._readers:
            reader.join(timeout=5)
        return self.process.returncode

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)

    @property
    def stdout(self) -> str:
        return "\n".join(self.out)

    @property
    def stderr(self) -> str:
        return "\n".join(self.err)

    def problems(self) -> list[str]:
        """stderr without the warnings of a wait (what is left must be the one line naming the problem)."""
        return [line for line in self.err if not line.startswith("WARNING: ")]

    def __repr__(self) -> str:
        return (f"hopper {' '.join(self.args)} -> {self.process.returncode}\nstdout:\n{self.stdout}\n"
                f"stderr:\n{self.stderr}")


@contextlib.contextmanager
def empty_domain() -> Iterator[dict[str, str]]:
    """The environment of a reserved ROS domain on which nothing runs."""
    with reserved_domain() as domain:
        try:
            yield launch_env(domain)
        finally:
            clean_shared_memory()


def assert_one_line(run: Hopper, code: int, text: str) -> None:
    assert run.process.returncode == code, run
    assert "Traceback" not in run.stderr, run
    problems = run.problems()
    assert len(problems) == 1 and problems[0].startswith("hopper: ") and text in problems[0], run


# --- no graph: bad input, missing things, waits ---
NO_GRAPH_CASES = [  # (arguments, exit code, text of the one line on stderr)
    (["topic", "pub", "/x", "std_msgs/msg/Nope", "{}", "--once"], 2, "unknown message type 'std_msgs/msg/Nope'"),
    (["topic", "pub", "/x", "std_srvs/srv/Trigger", "-1"], 2, "'std_srvs/srv/Trigger' is not a message type"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "{dat: hi}", "-1"], 2,
     "std_msgs/msg/String has no field 'dat'; its fields: data"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "{data: [}", "-1"], 2, "not valid YAML"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "[1, 2]", "-1"], 2, "must be a YAML mapping"),
    (["topic", "pub", "/x", "std_msgs/msg/Float64MultiArray", "{data: [0.1, fast]}", "-1"], 2,
     "data[1]: expected a number (double), got 'fast'"),
    (["topic", "pub", "/x", "std_msgs/msg/Float64MultiArray", "{layout: {dim: [{label: k, size: -1}]}}", "-1"], 2,
     "layout.dim[0].size: The 'size' field must be an unsigned integer"),
    (["topic", "pub", "/x", "std_msgs/msg/Float64MultiArray", "{layout: {dim: [{lable: k}]}}", "-1"], 2,
     "layout.dim[0] (std_msgs/msg/MultiArrayDimension) has no field 'lable'"),
    (["topic", "pub", "not a topic", "std_msgs/msg/String", "{data: hi}", "-1"], 2, "is not a valid topic name"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "{data: hi}", "--once", "--max-wait-time-secs", "2"], 1,
     "no subscription to /x matched within 2 s"),
    (["topic", "echo", "not a topic"], 2, "is not a valid topic name"),
    (["topic", "echo", "/x", "std_msgs/msg/Nope"], 2, "unknown message type"),
    (["topic", "echo", "/nonexistent", "--once", "--timeout", "3"], 1, "no message on /nonexistent within 3 s"),
    (["topic", "hz", "not a topic"], 2, "is not a valid topic name"),
    (["service", "call", "/nope", "std_srvs/srv/Trigger", "--timeout", "2"], 1, "service /nope not available"),
    (["service", "call", "/nope", "std_srvs/srv/Nope"], 2, "unknown service type 'std_srvs/srv/Nope'"),
    (["service", "call", "/nope", "std_msgs/msg/String"], 2, "is not a service type"),
    (["service", "call", "/nope", "std_srvs/srv/SetBool", "{data: 1}"], 2, "data: expected true or false"),
    (["service", "call", "/nope", "std_srvs/srv/Trigger", "{data: 1}"], 2, "has no field 'data'; it has no fields"),
    (["param", "get", "/nobody", "k_foot"], 1, "node /nobody not found"),
    (["param", "list", "/nobody"], 1, "node /nobody not found"),
    (["param", "set", "/nobody", "k_foot", "0.1"], 1, "node /nobody not found"),
    (["param", "dump", "/nobody"], 1, "node /nobody not found"),
    (["param", "get", "no body!", "k_foot"], 2, "'no body!' is not a valid node name"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "{data: a}", "-r", "0"], 2, "argument -r/--rate: must be positive"),
    (["topic", "pub", "/x", "std_msgs/msg/String", "-1", "-t", "2"], 2, "not allowed with argument -1/--once"),
    (["node", "list", "/extra"], 2, "unrecognized arguments: /extra"),
    (["service", "call", "/nope"], 2, "the following arguments are required: service_type"),
]


def test_bad_input_and_missing_things_are_one_line_and_a_non_zero_exit_without_a_graph():
    runs: list[Hopper] = []
    with empty_domain() as env:
        for first in range(0, len(NO_GRAPH_CASES), AT_ONCE):  # a few at a time: most of them wait, but ~30
            # interpreters starting together on two busy cores could keep one from its deadline
            batch = [Hopper(env, *args) for args, _code, _text in NO_GRAPH_CASES[first:first + AT_ONCE]]
            for run in batch:
                run.wait()
            runs += batch
    for run, (_args, code, text) in zip(runs, NO_GRAPH_CASES, strict=True):
        assert_one_line(run, code, text)
    by_args = {run.args: run for run in runs}
    echo = by_args["topic", "echo", "/nonexistent", "--once", "--timeout", "3"]
    assert echo.err[0] == "WARNING: topic [/nonexistent] does not appear to be published yet", echo  # as ros2cli
    waiting = by_args["topic", "pub", "/x", "std_msgs/msg/String", "{data: hi}", "--once", "--max-wait-time-secs", "2"]
    assert waiting.out == ["Waiting for at least 1 matching subscription(s)..."], waiting  # as ros2cli


def test_an_echo_of_a_topic_nobody_publishes_says_so_and_keeps_waiting_until_it_is_published():
    with empty_domain() as env:
        echo = Hopper(env, "topic", "echo", "/later", "--once")
        try:
            wait_for(lambda: echo.err or echo.process.poll() is not None, LONG, "the warning")
            assert echo.err == ["WARNING: topic [/later] does not appear to be published yet"], echo
            assert echo.process.poll() is None  # still waiting
            pub = Hopper(env, "topic", "pub", "/later", "std_msgs/msg/String", "{data: at last}", "-r", "5")
            try:
                assert echo.wait() == 0, echo
            finally:
                pub.kill()
        finally:
            echo.kill()
    assert echo.out == ["data: 'at last'", "---"], echo


STOPPABLE = {  # verb -> (arguments, (stream, text) that shows it is in its wait, or None: its node in the graph)
    "echo": (["topic", "echo", "/nonexistent"], ("err", "does not appear to be published yet")),
    "echo --once": (["topic", "echo", "/nonexistent", "--once"], ("err", "does not appear to be published yet")),
    "hz": (["topic", "hz", "/nonexistent"], ("err", "does not appear to be published yet")),
    "pub -r": (["topic", "pub", "/hopper/x", "std_msgs/msg/String", "{data: a}", "-r", "5"], ("out", "publishing #1")),
    "pub --once": (["topic", "pub", "/x", "std_msgs/msg/String", "{data: a}", "--once"],
                   ("out", "Waiting for at least 1 matching subscription(s)...")),
    "service call": (["service", "call", "/nope", "std_srvs/srv/Trigger"],
                     ("out", "waiting for service to become available...")),
    "param get": (["param", "get", "/nobody", "k_foot"], None),
    "param dump": (["param", "dump", "/nobody"], None),
    "node list": (["node", "list"], None),
    "topic list": (["topic", "list"], None),
    "service list": (["service", "list"], None),
}


def stopped_at_work(env: dict[str, str], args: list[str], ready: tuple[str, str] | None,
                    stop: signal.Signals) -> Hopper:
    """Start `hopper ARGS`, wait until it is at work (``ready`` printed, or its DDS participant created), signal it."""
    run = Hopper(env, *args)
    try:
        if ready is None:  # no output while it works: its DDS shared memory shows its node exists (then it waits
            # at least 1.5 s for discovery to settle, or 5 s for a node's services)
            wait_for(lambda: mapped_segments([run.process.pid]) or run.process.poll() is not None, LONG,
                     f"{args}'s node")
        else:
            stream, text = ready
            wait_for(lambda: any(text in line for line in getattr(run, stream)) or run.process.poll() is not None,
                     LONG, f"{args} to wait")
        assert run.process.poll() is None, run  # signalled while it was still at work
        run.process.send_signal(stop)
        run.wait()
    finally:
        run.kill()
    return run


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_or_sigterm_ends_any_verb_quietly_with_exit_code_0(stop):
    with empty_domain() as env:
        for verb, (args, ready) in STOPPABLE.items():
            run = stopped_at_work(env, args, ready, stop)
            assert run.process.returncode == 0 and "Traceback" not in run.stderr, (verb, run)
            assert not run.problems(), (verb, run)  # nothing but the warnings of its wait


# --- the live graph ---
class LiveGraph:
    """The sim and the controller (no scheduler), hopping, with the test's observer collecting /hopper/bound."""

    def __init__(self, graph: object, observer: Observer) -> None:
        self.graph, self.observer = graph, observer
        self.env = launch_env(int(graph.launcher.env["ROS_DOMAIN_ID"]))  # type: ignore[attr-defined]
        self.bounds: list[hi.BoundMessage] = []
        observer.node.create_subscription(Float64MultiArray, hi.BOUND_TOPIC,
                                          lambda m: self.bounds.append(hi.BoundMessage.from_msg(m)), hi.BOUND_QOS)

    def cli(self, *args: str) -> Hopper:
        """`hopper ARGS` to its end, spinning the observer meanwhile (it must not fall behind /hopper/bound)."""
        run = Hopper(self.env, *args)
        try:
            self.observer.wait_for(lambda: run.process.poll() is not None, LONG, f"hopper {' '.join(args)}")
        finally:
            run.wait()
        return run

    def listing(self, args: tuple[str, ...], wanted: set[str]) -> list[Hopper]:
        """`hopper ARGS` until its output holds ``wanted``: discovery is eventually consistent (a busy node may
        show late), so a user asks again; every run is returned."""
        runs: list[Hopper] = []

        def listed() -> bool:
            runs.append(self.cli(*args))
            assert runs[-1].process.returncode == 0, runs[-1]
            return wanted <= set(runs[-1].out)

        wait_for(listed, LONG, f"hopper {' '.join(args)} to show {wanted}")
        return runs

    def more_bounds(self, count: int) -> None:
        start = len(self.bounds)
        self.observer.wait_for(lambda: len(self.bounds) >= start + count, LONG, f"{count} more bounds")


EPISODE_NS = 30 * 10**9  # long episodes: one ends within a test only if the test ends it


@pytest.fixture(scope="module")
def live() -> Iterator[LiveGraph]:
    overrides = {"hopper_sim": {"episodes": 0, "conditions": "fixed", "max_steps": EPISODE_NS // 10**7,
                                "wait_for_scheduler": False},
                 "raibert_controller": {"wait_for_gains": False}}
    with running_graph(overrides, nodes=("hopper_sim", "raibert_controller")) as (graph, observer, _):
        live = LiveGraph(graph, observer)
        observer.start_sim()
        live.more_bounds(2)
        yield live


def test_gains_published_with_topic_pub_once_are_in_force_at_a_later_bound(live):
    new = Gains(0.05, 25.0, 0.2)
    # the sim and the controller read /hopper/gains TRANSIENT_LOCAL: a default (volatile) publisher matches neither,
    # and the command says what to add instead of publishing into the void
    volatile = live.cli("topic", "pub", hi.GAINS_TOPIC, "std_msgs/msg/Float64MultiArray", gains_yaml(new), "--once",
                        "--max-wait-time-secs", "3")
    assert_one_line(volatile, 1, f"no subscription to {hi.GAINS_TOPIC} matched within 3 s")
    assert "its subscriptions need --qos-durability transient_local" in volatile.stderr, volatile
    assert any("incompatible DURABILITY QoS" in line for line in volatile.err), volatile
    before = len(live.bounds)
    published = live.cli("topic", "pub", hi.GAINS_TOPIC, "std_msgs/msg/Float64MultiArray", gains_yaml(new), "--once",
                         "--qos-durability", "transient_local")
    assert published.process.returncode == 0 and not published.stderr, published
    begun = published.out.index("publisher: beginning loop")  # after "Waiting for ..." if discovery took a while
    assert published.out[begun + 1].startswith("publishing #1: std_msgs.msg.Float64MultiArray("), published
    after = len(live.bounds)
    live.more_bounds(3)  # unstamped gains apply from the next bound; by the third they surely are in force
    assert all(b.gains == HAND_TUNED for b in live.bounds[1:before]), "the gains changed before they were published"
    assert live.bounds[-1].gains == new, (after, [b.gains for b in live.bounds[after:]])
    shown = live.cli("param", "get", "/raibert_controller", "kp_att")  # the controller took them as its parameters
    assert shown.stdout == f"Double value is: {new.kp_att}", shown


def test_service_call_resets_and_pauses_the_simulation(live):
    live.more_bounds(1)
    before = len(live.bounds)
    reset = live.cli("service", "call", hi.RESET_SERVICE, "std_srvs/srv/Trigger")
    assert reset.process.returncode == 0 and not reset.stderr, reset
    assert "requester: making request: std_srvs.srv.Trigger_Request()" in reset.out, reset
    response = reset.out.index("response:")
    assert reset.out[response + 1].startswith("std_srvs.srv.Trigger_Response(success=True"), reset

    def cut() -> hi.BoundMessage | None:  # an episode end that neither a fall nor the episode's length explains
        return next((b for b in live.bounds[before:] if b.done and not b.fallen and b.time_ns < EPISODE_NS), None)

    live.observer.wait_for(lambda: cut() is not None, LONG, "the episode the reset ends")
    ended = cut()
    assert ended is not None
    live.observer.wait_for(lambda: any(b.episode == ended.episode + 1 for b in live.bounds), LONG, "the next episode")
    first = next(b for b in live.bounds if b.episode == ended.episode + 1)
    assert first.bound == 0 and not first.done  # a new episode number, from the release

    for data in ("true", "false"):
        call = live.cli("service", "call", hi.PAUSE_SERVICE, "std_srvs/srv/SetBool", f"{{data: {data}}}")
        assert call.process.returncode == 0, call
        assert f"requester: making request: std_srvs.srv.SetBool_Request(data={data.title()})" in call.out, call
        assert call.out[call.out.index("response:") + 1].startswith("std_srvs.srv.SetBool_Response(success=True"), call
    live.more_bounds(2)  # resumed

    listed = live.listing(("service", "list", "-t"), {f"{hi.RESET_SERVICE} [std_srvs/srv/Trigger]",
                                                       f"{hi.PAUSE_SERVICE} [std_srvs/srv/SetBool]"})
    assert all(not any("_hopper_cli" in line for line in run.out) for run in listed)  # its own node is hidden
    live.listing(("service", "list"), {hi.RESET_SERVICE, hi.PAUSE_SERVICE})


LIVE_CASES = [  # (arguments, exit code, text of the one line on stderr)
    (["param", "get", "/raibert_controller", "nonexistent"], 1,
     "/raibert_controller has no parameter 'nonexistent' (hopper param list /raibert_controller)"),
    (["topic", "pub", hi.GAINS_TOPIC, "std_msgs/msg/String", "{data: x}", "--once"], 2,
     f"topic {hi.GAINS_TOPIC} has type std_msgs/msg/Float64MultiArray, not std_msgs/msg/String"),
    (["topic", "echo", hi.BOUND_TOPIC, "std_msgs/msg/String", "--once"], 2,
     f"topic {hi.BOUND_TOPIC} has type std_msgs/msg/Float64MultiArray, not std_msgs/msg/String"),
    (["service", "call", hi.PAUSE_SERVICE, "std_srvs/srv/Trigger"], 2,
     f"service {hi.PAUSE_SERVICE} has type std_srvs/srv/SetBool, not std_srvs/srv/Trigger"),
]


@pytest.mark.parametrize("args, code, text", LIVE_CASES, ids=[" ".join(c[0][:2]) + f" {i}" for i, c in
                                                               enumerate(LIVE_CASES)])
def test_wrong_names_and_types_on_the_live_graph_are_one_line_and_a_non_zero_exit(live, args, code, text):
    assert_one_line(live.cli(*args), code, text)


def test_param_set_of_an_undeclared_parameter_names_it(live):
    refused = live.cli("param", "set", "/raibert_controller", "nonexistent", "1.0")
    assert refused.process.returncode == 1 and "Traceback" not in refused.stderr, refused
    assert refused.stderr == ("Setting parameter failed: /raibert_controller has no parameter 'nonexistent' "
                              "(hopper param list /raibert_controller)"), refused


def test_param_dump_is_a_params_file_a_node_accepts_with_the_same_values(live, tmp_path):
    assert live.cli("param", "set", "/raibert_controller", "kp_flight", "21.5").process.returncode == 0
    dumped = live.cli("param", "dump", "/raibert_controller")
    assert dumped.process.returncode == 0 and not dumped.stderr, dumped
    params_file = tmp_path / "controller.yaml"
    params_file.write_text(dumped.stdout + "\n")
    values = yaml.safe_load(params_file.read_text())
    assert list(values) == ["/raibert_controller"] and list(values["/raibert_controller"]) == ["ros__parameters"]
    params = values["/raibert_controller"]["ros__parameters"]
    assert params["kp_flight"] == 21.5 and params["joints"] == ["hip_roll", "hip_pitch", "leg"]
    live_kp_att = live.cli("param", "get", "/raibert_controller", "kp_att")  # no scheduler here: the gains hold
    assert live_kp_att.out == [f"Double value is: {params['kp_att']}"] and params["use_sim_time"] is True, live_kp_att
    assert load_config(params_file)["raibert_controller"] == params  # also a config `hopper launch --config` takes
    # fed back: a new controller (alone, on a domain of its own) started from the file has exactly those values
    controller = str(find_executable("raibert_controller", "raibert_controller_node"))
    with empty_domain() as env:
        node = subprocess.Popen([controller, "--ros-args", "--params-file", str(params_file)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            again: list[Hopper] = []

            def dumped_again() -> bool:
                assert node.poll() is None, node.communicate()[1]  # the file was accepted: the node runs
                again.append(Hopper(env, "param", "dump", "/raibert_controller"))
                return again[-1].wait() == 0

            wait_for(dumped_again, LONG * 2, "a dump of the new controller")
        finally:
            node.send_signal(signal.SIGINT)
            try:
                node.wait(timeout=30)
            except subprocess.TimeoutExpired:
                node.kill()
    assert yaml.safe_load(again[-1].stdout) == values, (again[-1].stdout, dumped.stdout)


def test_echo_of_the_live_graph_and_topic_list_hide_the_cli_itself(live):
    echo = live.cli("topic", "echo", hi.BOUND_TOPIC, "--once")
    assert echo.process.returncode == 0 and echo.out[-1] == "---" and not echo.problems(), echo
    assert "  - label: 'episode'" in echo.out, echo
    nodes = live.listing(("node", "list"), {"/hopper_sim", "/raibert_controller"})
    assert all(not any("_hopper_cli" in line for line in n.out) for n in nodes)  # hidden, as ros2cli's own node
    live.listing(("topic", "list", "-t"), {f"{hi.BOUND_TOPIC} [std_msgs/msg/Float64MultiArray]"})


def test_pub_with_times_publishes_that_many_and_waits_for_them_to_be_acknowledged(live):
    """Seen from the test's own subscription: --times 3 at 20 Hz gives exactly three messages, all delivered."""
    from std_msgs.msg import String

    got: list[str] = []
    live.observer.node.create_subscription(String, "/hopper_cli_test", lambda m: got.append(m.data), 10)
    run = live.cli("topic", "pub", "/hopper_cli_test", "std_msgs/String", "data: three", "-t", "3", "-r", "20")
    assert run.process.returncode == 0 and [line for line in run.out if line.startswith("publishing #")] == [
        f"publishing #{i}: std_msgs.msg.String(data='three')" for i in (1, 2, 3)], run
    live.observer.wait_for(lambda: len(got) >= 3, LONG, "the three messages")
    assert got == ["three"] * 3
