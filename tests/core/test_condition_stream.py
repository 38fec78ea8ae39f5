"""The training conditions one episode at a time: the same conditions as the list, one draw per episode."""

import pytest

from hopper_core.robot.initial_conditions import (
    ConditionStream,
    sample_initial_conditions,
    training_set,
    training_stream,
)


def test_the_stream_gives_the_training_list_and_draws_each_condition_once():
    stream = training_stream()
    expected = training_set(300)
    assert [stream[i] for i in range(300)] == expected
    assert stream.draws == 300  # constant per episode: not 1 + 2 + ... + 300
    assert stream[299] == expected[299] and stream.draws == 300  # the same index again costs nothing


def test_a_start_further_on_and_a_step_back_give_the_same_conditions():
    stream = ConditionStream([7, 1], speed_sd=0.5)
    drawn = sample_initial_conditions(41, [7, 1], speed_sd=0.5)
    assert stream[40] == drawn[40] and stream.draws == 41
    assert stream[3] == drawn[3] and stream.draws == 41 + 4  # behind the last one: drawn again from the start
    with pytest.raises(IndexError):
        stream[-1]
