"""RunCollector lays episodes one after another and gives each bound its gains; plot_run draws every picture."""

import numpy as np
import pytest

from hopper_bringup.run_data import RunCollector
from hopper_core.control.gains import HAND_TUNED, Gains
from hopper_experiments.plots import apex_heights, plot_run
from hopper_ros import interfaces as hi

G1, G2 = Gains(0.05, 20.0, 0.1), Gains(0.1, 40.0, 0.2)


def bound(episode, index, t, reward, gains, done=False, fallen=False):
    return hi.BoundMessage(episode=episode, bound=index, time_ns=int(t * 1e9), state=np.zeros(6), reward=reward,
                           steps=10, gains=gains, fallen=fallen, done=done)


def test_episodes_follow_each_other_and_every_bound_gets_the_gains_it_ran_with():
    c = RunCollector()
    # in the order the simulation publishes: a decision, then the states of its ticks; the end after the last
    # state. The message of a decision carries the closed bound's gains and reward.
    c.add_bound(bound(0, 0, 0.0, 0.0, HAND_TUNED))
    c.add_state(0, 0.0, 0.0, 0.7)
    c.add_state(400_000_000, 0.0, 0.0, 0.8)
    c.add_bound(bound(0, 1, 0.5, 40.0, G1))
    c.add_state(900_000_000, 0.0, 0.0, 0.6)
    c.add_bound(bound(0, 2, 1.0, 20.0, G2, done=True))
    c.add_bound(bound(1, 0, 0.0, 0.0, HAND_TUNED))  # sim time starts again at 0
    c.add_state(0, 0.0, 0.0, 0.75)
    c.add_state(400_000_000, 0.0, 0.0, 0.5)
    c.add_bound(bound(1, 1, 0.6, 10.0, G2, done=True, fallen=True))
    d = c.data()
    assert d.bound_time == pytest.approx([0.0, 0.5, 1.0])  # episode 1 starts where episode 0 ended
    assert np.array_equal(d.bound_gains, [G1.as_array(), G2.as_array(), G2.as_array()])
    assert d.episode_returns == pytest.approx([60.0, 10.0]) and d.episode_fallen.tolist() == [False, True]
    assert d.state_time == pytest.approx([0.0, 0.4, 0.9, 1.0, 1.4])  # episode 1 laid after episode 0
    apex_t, apex_z = apex_heights(d.state_time, d.height, d.bound_time)
    assert apex_t == pytest.approx([0.4, 0.9, 1.0]) and apex_z == pytest.approx([0.8, 0.6, 0.75])


def test_plot_run_writes_the_four_pictures(tmp_path):
    c = RunCollector()
    c.add_bound(bound(0, 0, 0.0, 0.0, HAND_TUNED))
    c.add_bound(bound(0, 1, 0.5, 40.0, G1))
    c.add_bound(bound(0, 2, 1.0, 20.0, G2, done=True))
    table = np.column_stack([np.tile(HAND_TUNED.as_array(), (4, 1)), [1.0, 3.0, 2.0, 0.5], [0, 1, 0, 0]])
    c.add_q_values(0, table)
    c.add_q_values(500_000_000, table)
    for i in range(10):
        c.add_state(i * 100_000_000, 0.01 * i, -0.01 * i, 0.6 + 0.01 * i)
    written = plot_run(c.data(), tmp_path)
    assert sorted(p.name for p in written) == ["attitude.png", "gains.png", "q_values.png", "returns.png"]
    assert c.data().decision_chosen.tolist() == [1, 1]
    assert all(p.stat().st_size > 10_000 for p in written)
