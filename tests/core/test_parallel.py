"""hopper_core.task.parallel: the one place batches run. Local pool behaviour and bad backends (Ray itself is
tested end to end in tests/experiments/test_ray_backend.py)."""

from __future__ import annotations

import os

import pytest

from hopper_core.task.parallel import Backend, BackendUnavailableError, current, parallel_map, using


def pid_and_square(x: int) -> tuple[int, int]:
    return os.getpid(), x * x


def test_results_come_back_in_item_order_from_a_pool_of_other_processes():
    out = parallel_map(pid_and_square, list(range(20)), workers=2, chunksize=3)
    assert [sq for _, sq in out] == [x * x for x in range(20)]
    assert os.getpid() not in {pid for pid, _ in out}


def test_one_worker_runs_in_this_process():
    out = parallel_map(pid_and_square, [1, 2, 3], workers=1)
    assert out == [(os.getpid(), 1), (os.getpid(), 4), (os.getpid(), 9)]


def test_a_spawned_pool_gives_the_same_results():
    assert parallel_map(pid_and_square, [4, 5], workers=2, start="spawn")[1][1] == 25


@pytest.mark.parametrize(("kwargs", "problem"), [
    ({"kind": "dask"}, "unknown backend 'dask'"), ({"kind": "local", "address": "h:1"}, "--ray-address needs")])
def test_a_bad_backend_is_refused_with_its_reason(kwargs, problem):
    with pytest.raises(ValueError, match=problem):
        Backend(**kwargs)


@pytest.mark.parametrize("address", ["nonsense", "host:port", "ray://:10001"])
def test_an_address_that_is_not_host_port_is_refused_before_any_connection(address):
    with using(Backend(num_cpus=3)):
        with pytest.raises(BackendUnavailableError, match="not host:port"), using(Backend("ray", address)):
            pass
        assert current() == Backend(num_cpus=3)  # the enclosing backend, untouched


def test_the_backend_is_restored_when_the_body_fails():
    with pytest.raises(RuntimeError, match="boom"), using(Backend(num_cpus=3)):
        assert current() == Backend(num_cpus=3)
        raise RuntimeError("boom")
    assert current() == Backend()


def test_a_negative_worker_count_is_refused():
    with pytest.raises(ValueError, match="workers must be >= 0"):
        parallel_map(pid_and_square, [1], workers=-1)
