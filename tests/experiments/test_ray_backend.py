"""The Ray backend gives the same numbers as the local pool: small experiment runs on both, summaries compared.

A real Ray head is started by the test (``ray start --head``, 2 CPUs, its own temporary folder, its own process
group) and stopped at the end, failure or not; the experiments connect to it by address, so the project's packages
travel to the workers with the job as they would to a cluster without a shared file system.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head():
    """The address of a 2-CPU Ray head started for these tests (loopback address; on Linux Ray advertises the
    machine's own address for its processes, see docs/distributed.md)."""
    port = free_port()
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    # Ray (2.59 on) starts a head with token authentication, and refuses to without a token: a machine that never
    # ran Ray has none in ~/.ray. The head and every client of these tests share one of their own.
    token = temp / "auth_token"
    token.write_text(secrets.token_hex(32))
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}
    before = {k: os.environ.get(k) for k in auth}
    os.environ.update(auth)
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    start = subprocess.Popen([str(BIN / "ray"), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                              f"--dashboard-agent-listen-port={free_port()}",  # (a client server needs ray[client])
                              "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
                              f"--temp-dir={temp}"], env=env, start_new_session=True,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = start.communicate(timeout=120)
        assert start.returncode == 0, f"ray start failed:\n{out}"
        yield f"127.0.0.1:{port}", start.pid
    finally:
        _stop_group(start.pid)
        shutil.rmtree(temp, ignore_errors=True)
        for key, value in before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _stop_group(pgid: int) -> None:
    """Stop every process of the head's group (gcs_server, raylet, workers, agents): TERM, then KILL."""
    for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.2)


def without_timings(value):
    """The summary without its wall-clock fields, which are the only part allowed to differ."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k != "wall_s"}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def run_cli(*args: str, timeout: float = 400) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "hopper"), *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})


GROUPS_ON_RAY = """
import json, os, sys
from hopper_core.task.parallel import Backend, parallel_map, using
from hopper_experiments.experiment_cli import SHIPPED
with using(Backend("ray", sys.argv[1], ship=SHIPPED)):
    print(json.dumps({"driver": os.getsid(0), "tasks": parallel_map(os.getsid, [0, 0, 0, 0], workers=2)}))
"""


def test_a_batch_on_the_ray_backend_runs_in_the_heads_processes(ray_head):
    address, head_session = ray_head  # a process of its own: this one keeps forking local pools after
    done = subprocess.run([sys.executable, "-c", GROUPS_ON_RAY, address], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"})
    assert done.returncode == 0, done.stderr[-3000:]
    groups = json.loads(done.stdout.strip().splitlines()[-1])
    assert set(groups["tasks"]) == {head_session} != {groups["driver"]}  # in the session of the head this test started


@pytest.mark.timeout(1200)  # two runs of the command, the first test also waits for the head
@pytest.mark.parametrize(("verb", "summary", "extra"), [
    ("reproduce", "summary.json", ("--no-cache",)),
    ("adapt", "summary.json", ("--no-cache",)),
    ("headroom", "headroom.json", ()),
    ("wear", "summary.json", ()),  # its online learners fit K-means (OpenMP) in the workers
])
def test_a_small_run_gives_the_same_summary_on_ray_as_on_the_local_pool(ray_head, tmp_path, verb, summary, extra):
    outs = {}
    for backend, options in (("local", ()), ("ray", ("--backend", "ray", "--ray-address", ray_head[0]))):
        out = tmp_path / backend
        cache = () if extra else ("--cache", str(tmp_path / f"cache-{backend}"))  # a cold cache each
        done = run_cli(verb, "--quick", "--workers", "2", "--out", str(out), *extra, *cache, *options)
        assert done.returncode == 0, f"{verb} on {backend} failed:\n{done.stderr[-3000:]}"
        outs[backend] = json.loads((out / summary).read_text())
    assert without_timings(outs["ray"]) == without_timings(outs["local"])


def test_the_ray_address_without_the_ray_backend_is_a_usage_error(tmp_path):
    done = run_cli("adapt", "--quick", "--out", str(tmp_path), "--ray-address", "127.0.0.1:6379", timeout=60)
    assert done.returncode == 2 and "--ray-address needs --backend ray" in done.stderr


def test_an_address_where_no_cluster_answers_is_a_clear_error_not_a_hang(tmp_path):
    port = free_port()  # nothing listens there
    done = run_cli("adapt", "--quick", "--out", str(tmp_path), "--backend", "ray", "--ray-address",
                   f"127.0.0.1:{port}", timeout=60)
    assert done.returncode == 2 and f"no Ray cluster answers at '127.0.0.1:{port}'" in done.stderr
    assert not (tmp_path / "summary.json").exists()
