"""Phase detection on synthetic leg signals: events in order, bounds counted, chatter ignored."""

import numpy as np

from hopper_core.robot.phase import APEX, BOTTOM, LIFTOFF, TOUCHDOWN, Phase, PhaseConfig, PhaseDetector

DT = 0.005  # 200 Hz control ticks


def hop_signal(n_hops: int, flight: float = 0.3, stance: float = 0.2, depth: float = 0.1):
    """Leg compression, its rate and body vertical velocity for a train of ideal hops starting in flight."""
    t = np.arange(0.0, n_hops * (flight + stance) + flight, DT)  # ends in flight after the last liftoff
    phase_t = t % (flight + stance)
    in_stance = phase_t >= flight
    s = np.where(in_stance, (phase_t - flight) / stance, 0.0)
    compression = np.where(in_stance, depth * np.sin(np.pi * s), 0.0)
    rate = np.where(in_stance, depth * np.pi / stance * np.cos(np.pi * s), 0.0)
    vz = np.where(in_stance, -np.cos(np.pi * s), 9.81 * (flight / 2 - phase_t))  # apex mid-flight
    return t, compression, rate, vz


def run(detector, t, compression, rate, vz):
    log = []
    for ti, c, r, v in zip(t, compression, rate, vz, strict=True):
        for event in sorted(detector.update(ti, c, r, v)):
            log.append((round(ti, 4), event))
    return log


def test_each_hop_gives_apex_touchdown_bottom_liftoff_in_order():
    detector = PhaseDetector()
    log = run(detector, *hop_signal(4))
    events = [e for _, e in log]
    assert events[:4] == [APEX, TOUCHDOWN, BOTTOM, LIFTOFF]
    assert events.count(TOUCHDOWN) == 4 and events.count(LIFTOFF) == 4 and events.count(BOTTOM) == 4
    assert detector.bounds == 4
    assert detector.last_stance_duration is not None
    assert abs(detector.last_stance_duration - 0.2) <= 2 * DT


def test_chatter_after_liftoff_and_at_touchdown_is_ignored():
    t, compression, rate, vz = hop_signal(3)
    noisy = compression.copy()
    rng = np.random.default_rng(1)
    # the rod rattles on its stop for 20 ms after each liftoff and the foot skips for 10 ms at touchdown
    for hop in range(3):
        liftoff = round(((hop + 1) * 0.5) / DT)
        touchdown = round((hop * 0.5 + 0.3) / DT)
        noisy[liftoff:liftoff + 4] = rng.uniform(0.0, 0.01, size=len(noisy[liftoff:liftoff + 4]))
        noisy[touchdown + 1:touchdown + 3] = 0.0
    detector = PhaseDetector()
    log = run(detector, t, noisy, rate, vz)
    assert [e for _, e in log].count(TOUCHDOWN) == 3
    assert detector.bounds == 3


def test_without_debounce_the_same_chatter_would_count_extra_bounds():
    # guards the test above: the chatter it injects is real chatter for a detector without a minimum phase time
    t, compression, rate, vz = hop_signal(3)
    noisy = compression.copy()
    for hop in range(3):
        liftoff = round(((hop + 1) * 0.5) / DT)
        noisy[liftoff + 1] = 0.01
    detector = PhaseDetector(PhaseConfig(min_phase_time=0.0))
    run(detector, t, noisy, rate, vz)
    assert detector.bounds > 3


def test_reset_returns_to_flight_with_no_bounds():
    detector = PhaseDetector()
    run(detector, *hop_signal(2))
    detector.reset(10.0)
    assert detector.phase is Phase.FLIGHT and detector.bounds == 0 and detector.phase_start == 10.0
