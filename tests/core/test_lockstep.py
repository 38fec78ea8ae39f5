"""The tick protocol without ROS: the cases the graph's integration tests exercise over DDS, as state machines."""

import pytest

from hopper_core.robot.types import SAFE_COMMAND, JointCommand
from hopper_core.task.lockstep import REALTIME_SHARE, CommandWait, GainsWait, StatePairs, gains_wait_needed

GO = JointCommand(hip_roll_velocity=1.0, hip_pitch_velocity=-0.5, leg_thrust=20.0)
LATER = JointCommand(hip_roll_velocity=0.2, hip_pitch_velocity=0.0, leg_thrust=0.0)
TICK = 5_000_000  # ns


def test_lockstep_takes_the_command_of_the_tick_and_only_that_one():
    wait = CommandWait("lockstep", command_timeout_s=1.0)
    wait.expect(3 * TICK)
    assert not wait.offer(2 * TICK, LATER)  # a late answer to the tick before: dropped
    assert not wait.offer(4 * TICK, LATER)  # a stamp ahead of the tick (another episode's): dropped
    assert not wait.answered
    assert wait.offer(3 * TICK, GO) and wait.answered
    assert wait.finish(now=10.0) == (GO, "answered")


def test_lockstep_times_out_to_the_safe_command_and_waits_from_when_the_wait_begins():
    wait = CommandWait("lockstep", command_timeout_s=0.25)
    wait.expect(TICK)
    assert wait.deadline(now=7.0, tick_start=1.0, period_s=0.005) == 7.25  # not from the tick's start
    assert wait.finish(now=7.25) == (SAFE_COMMAND, "timeout")
    wait.expect(2 * TICK)  # the next tick: an answer now counts again
    wait.offer(2 * TICK, GO)
    assert wait.finish(now=7.3) == (GO, "answered")


def test_a_bad_command_answers_its_tick_with_the_safe_command():
    """The node offers a rejected command as the safe command when its stamp is readable: the tick goes on at
    once instead of waiting out its timeout."""
    wait = CommandWait("lockstep", command_timeout_s=30.0)
    wait.expect(TICK)
    wait.offer(TICK, SAFE_COMMAND)
    assert wait.finish(now=0.0) == (SAFE_COMMAND, "answered")


def test_realtime_reuses_a_late_tick_s_previous_command_then_goes_safe_once_the_controller_is_silent():
    wait = CommandWait("realtime", command_timeout_s=0.1)
    wait.not_silent_until(0.0)
    assert wait.deadline(now=0.001, tick_start=0.0, period_s=0.005) == REALTIME_SHARE * 0.005
    wait.expect(0)
    wait.offer(0, GO)
    assert wait.finish(now=0.004) == (GO, "answered")
    outcomes = []
    for i, now in enumerate((0.009, 0.05, 0.11, 0.2)):  # nothing more comes after the answer at 0.004
        wait.expect((i + 1) * TICK)
        outcomes.append(wait.finish(now))
    assert outcomes == [(GO, "late"), (GO, "late"), (SAFE_COMMAND, "timeout"), (SAFE_COMMAND, "timeout")]
    wait.expect(9 * TICK)  # a new controller answers: back to normal
    wait.offer(9 * TICK, LATER)
    assert wait.finish(now=0.21) == (LATER, "answered")


def test_a_new_episode_never_reuses_the_last_command_and_a_pause_is_not_silence():
    wait = CommandWait("realtime", command_timeout_s=0.1)
    wait.expect(0)
    wait.offer(0, GO)
    wait.finish(now=1.0)
    wait.new_episode()
    wait.expect(0)
    assert wait.finish(now=1.01) == (SAFE_COMMAND, "late")  # late, but not the old episode's command
    wait.not_silent_until(5.0)  # paused from 1.01 to 5.0
    wait.expect(TICK)
    assert wait.finish(now=5.01)[1] == "late"  # not a timeout: the pause was not the controller's silence
    with pytest.raises(ValueError, match="mode"):
        CommandWait("fast", 1.0)


def test_the_simulation_waits_for_gains_only_in_lockstep_when_asked_and_with_a_scheduler_there():
    assert gains_wait_needed("lockstep", True, True)
    assert not gains_wait_needed("lockstep", True, False)  # nobody to answer: keep the gains in force
    assert not gains_wait_needed("lockstep", False, True)
    assert not gains_wait_needed("realtime", True, True)


def test_state_halves_pair_by_stamp_in_order_and_unmatched_halves_are_bounded():
    pairs: StatePairs[str, str, str] = StatePairs(limit=3)
    pairs.add_joints(2, "j2")
    pairs.add_odom(1, "o1")
    assert list(pairs.ready()) == []
    pairs.add_joints(1, "j1")
    pairs.add_odom(2, "o2")
    assert list(pairs.ready()) == [(1, "j1", "o1", None), (2, "j2", "o2", None)]
    assert list(pairs.ready()) == []  # taken out as they were yielded
    for stamp in range(10, 16):  # odometry whose joint states never come
        pairs.add_odom(stamp, f"o{stamp}")
    pairs.add_joints(15, "j15")
    pairs.add_joints(10, "j10")  # its twin was dropped: only the newest 3 halves are kept
    assert list(pairs.ready()) == [(15, "j15", "o15", None)]


def test_a_bound_s_first_tick_is_held_until_its_gains_arrive_or_its_wait_times_out():
    wait: GainsWait[str] = GainsWait()
    assert wait.release(0.0, lambda ns: True) is None  # nothing held
    arrived: set[int] = set()
    wait.hold(TICK, "obs", now=1.0, timeout_s=0.5)
    assert wait.release(1.2, arrived.__contains__) is None
    arrived.add(TICK)
    assert wait.release(1.3, arrived.__contains__) == (TICK, "obs", True)
    assert wait.held is None
    wait.hold(2 * TICK, "obs2", now=2.0, timeout_s=0.5)
    assert wait.release(2.5, arrived.__contains__) == (2 * TICK, "obs2", False)  # timed out: current gains kept


def test_with_needs_command_a_tick_waits_for_the_speed_command_stamped_for_it():
    pairs: StatePairs[str, str, str] = StatePairs(needs_command=True)
    pairs.add_joints(1, "j1")
    pairs.add_odom(1, "o1")
    assert list(pairs.ready()) == []  # the state is in, its command not yet
    pairs.add_command(2, "c2")  # a command for a later tick does not answer this one
    assert list(pairs.ready()) == []
    pairs.add_command(1, "c1")
    pairs.add_joints(2, "j2")
    pairs.add_odom(2, "o2")
    assert list(pairs.ready()) == [(1, "j1", "o1", "c1"), (2, "j2", "o2", "c2")]
