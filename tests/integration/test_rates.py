"""Topic rates on the live graph: in realtime mode the simulation publishes at the configured control rate.

Realtime ticks are paced by the wall clock (docs/interfaces.md, "Time and lockstep"): tick k starts no earlier
than k / control_rate_hz after the episode's start, and a tick that falls behind is caught up. So over 10 s the
rate of /joint_states is the control rate, and the simulation is never ahead of the wall clock.

The wall time of each message is its DDS source timestamp (when the simulation wrote it), so the figures do not
depend on how quickly this test process, competing for the same two cores, gets to read them. Measured here
(2-core machine, other tests running beside; then with two and four extra busy loops `python -c 'while 1: pass'`):
199.97 - 200.12 Hz over 10 s without the loops, 199.96 - 200.22 Hz with them; the first tick up to 11 ms late;
single stalls up to 120 ms, caught up (per-second counts 177 - 224); never more than 0.17 ms ahead of the most
punctual tick of the first second. Tolerances: a rate within [0.8, 1.05] x the control rate (a machine too
loaded to keep up runs slower, never faster) and never more than two ticks (10 ms) ahead of the wall clock.
"""

from __future__ import annotations

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hopper_ros import interfaces as hi

from .graph_harness import running_graph

pytestmark = pytest.mark.integration

SECONDS = 10.0  # simulated seconds measured
RATE_TOLERANCE = (0.8, 1.05)  # measured rate / control rate
# a reader deep enough to keep every tick of the run even if this process falls seconds behind
EVERY_TICK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)


def test_realtime_joint_states_come_at_the_control_rate_and_never_ahead_of_the_wall_clock():
    overrides = {"hopper_sim": {"mode": "realtime", "episodes": 1, "max_steps": int(SECONDS * 100) + 50,
                                "conditions": "fixed"},  # one 10.5 s episode hopping in place: no fall ends it
                 "raibert_controller": {"wait_for_gains": False}}  # as `hopper launch --mode realtime` sets it
    ticks: list[tuple[int, int]] = []  # (simulated stamp, wall time the simulation published it), ns
    with running_graph(overrides) as (_graph, observer, config):
        params = yaml.safe_load(config.read_text())["hopper_sim"]["ros__parameters"]
        assert params["mode"] == "realtime"
        rate = float(params["control_rate_hz"])
        period_ns = round(1e9 / rate)
        observer.node.create_subscription(
            JointState, hi.JOINT_STATES_TOPIC,
            lambda m, info: ticks.append((hi.ns_of(m.header.stamp), info["source_timestamp"])), EVERY_TICK_QOS)
        observer.start_sim()
        observer.wait_for(lambda: ticks and ticks[-1][0] >= SECONDS * 1e9, 60 + 2 * SECONDS,
                          f"{SECONDS} s of simulated time in realtime mode")
    ticks = [t for t in ticks if t[0] <= SECONDS * 1e9]
    stamps = [s for s, _ in ticks]
    # every tick, in order, one control period of simulated time apart (nothing lost on the way)
    assert stamps == [i * period_ns for i in range(len(stamps))], "ticks missing or out of order"
    assert all(wall > 0 for _, wall in ticks), "no DDS source timestamps"
    (_, first), (_, last) = ticks[0], ticks[-1]
    measured = (len(ticks) - 1) / ((last - first) * 1e-9)
    low, high = RATE_TOLERANCE
    assert low * rate <= measured <= high * rate, \
        f"/joint_states at {measured:.2f} Hz over {SECONDS} s; configured {rate} Hz, allowed [{low}, {high}] x"
    # never ahead of the wall clock: against the most punctual tick of the first second, no later tick was
    # published earlier than its simulated time says (a pace even 1% fast is 100 ms ahead after 10 s)
    punctual = min(ticks[: int(rate)], key=lambda t: t[1] - t[0])
    ahead_ms = max(((s - punctual[0]) - (wall - punctual[1])) * 1e-6 for s, wall in ticks)
    first_late_ms = ((first - ticks[0][0]) - (punctual[1] - punctual[0])) * 1e-6
    print(f"/joint_states: {measured:.2f} Hz over {SECONDS} s (control rate {rate} Hz); first tick "
          f"{first_late_ms:.2f} ms late, at most {ahead_ms:.2f} ms ahead")
    assert ahead_ms <= 2 * period_ns * 1e-6, f"the simulation ran {ahead_ms:.1f} ms ahead of the wall clock"
