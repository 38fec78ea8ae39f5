"""Soak: one hour of simulated time of online learning through the real graph (lockstep, as fast as it runs).

Launches the three nodes with ``hopper launch`` (scheduler ``policy: learning``, training starts, 720 episodes
of 5 s), samples each node's resident memory (RSS) and open file descriptors from /proc every few seconds, and
reports: no deadlock (the run ends by itself), RSS growth of each node after warm-up (target < 10%), and any
growth of open file descriptors (target: none). Writes bench/results/soak.json. A benchmark, not a test.
Usage: .venv/bin/python bench/bench_soak.py [--episodes N] [--period S]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
from hopper_bringup.config import default_config_path  # noqa: E402
from tests.integration.graph_harness import HOPPER, clean_shared_memory, processes_with, reserved_domain  # noqa: E402

NODES = ("hopper_sim_node", "raibert_controller_node", "q_scheduler_node")


def sample(pid: int) -> tuple[int, int] | None:
    """(RSS in kB, open file descriptors) of a process, or None once it is gone."""
    try:
        rss = next(int(line.split()[1]) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                   if line.startswith("VmRSS:"))
        return rss, len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, StopIteration):
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=720, help="5 s episodes (720 = one simulated hour)")
    parser.add_argument("--period", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--warmup-fraction", type=float, default=0.2, help="share of the run counted as warm-up")
    args = parser.parse_args()
    config = yaml.safe_load(default_config_path().read_text())
    config["hopper_sim"]["ros__parameters"].update(conditions="train", episodes=args.episodes,
                                                   command_timeout_s=30.0, gains_timeout_s=30.0)
    config["q_scheduler"]["ros__parameters"].update(policy="learning")
    config["raibert_controller"]["ros__parameters"].update(gains_timeout_s=30.0)
    with tempfile.TemporaryDirectory() as tmp, reserved_domain() as domain:
        path = Path(tmp) / "soak.yaml"
        path.write_text(yaml.safe_dump(config))
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        start = time.monotonic()
        launch = subprocess.Popen([HOPPER, "launch", "--config", str(path)], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        pids: dict[str, int] = {}
        series: dict[str, list[tuple[float, int, int]]] = {n: [] for n in NODES}
        log_tail: list[str] = []
        try:
            os.set_blocking(launch.stdout.fileno(), False)  # type: ignore[union-attr]
            while launch.poll() is None:
                for line in iter(launch.stdout.readline, ""):  # type: ignore[union-attr]
                    log_tail = [*log_tail, line.rstrip()][-20:]
                for node in NODES:
                    if node not in pids:
                        found = [p for p in processes_with(f"{node} --ros-args --params-file {path}")]
                        if found:
                            pids[node] = found[0]
                    if node in pids and (s := sample(pids[node])) is not None:
                        series[node].append((time.monotonic() - start, *s))
                time.sleep(args.period)
        finally:
            if launch.poll() is None:
                launch.kill()
            clean_shared_memory()
        wall = time.monotonic() - start
    result: dict[str, object] = {"episodes": args.episodes, "sim_s": args.episodes * 5.0, "wall_s": round(wall, 1),
                                 "exit_code": launch.returncode, "log_tail": log_tail}
    for node, points in series.items():
        if len(points) < 4:
            result[node] = {"samples": len(points)}
            continue
        end = points[-1][0]  # the last 5% are left out: the nodes may be shutting down then
        after = [p for p in points if args.warmup_fraction * end <= p[0] <= 0.95 * end]
        rss0, rss1 = after[0][1], after[-1][1]
        result[node] = {"samples": len(points), "rss_kb_after_warmup": rss0, "rss_kb_end": rss1,
                        "rss_growth": round((rss1 - rss0) / rss0, 4), "rss_kb_max": max(p[1] for p in points),
                        "fds_after_warmup": after[0][2], "fds_end": after[-1][2], "fds_max": max(p[2] for p in points)}
    out = REPO / "bench" / "results" / "soak.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
