"""The one place that runs batches of jobs in parallel: a local process pool (the default) or Ray.

Why one place: every experiment's episodes are deterministic functions of their job description, so where
they run cannot change a number; choosing the engine here (``--backend local|ray``) moves every experiment to
a Ray cluster at once. Ray is optional: the local backend never imports it.

Jobs are ``fn(item)`` with ``fn`` a module-level function and ``item`` picklable; results come back in item
order. On Ray, jobs travel to the workers through Ray's object store and results come back the same way, so
workers need no shared file system; when connecting to a running cluster, the project's pure-Python packages
(``Backend.ship``) are sent to the workers with the job (``runtime_env`` ``py_modules``), so the workers need
only the third-party libraries (docs/distributed.md).
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import socket
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

T = TypeVar("T")
R = TypeVar("R")

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Backend:
    """Where batches run: ``local`` processes, or ``ray`` (``address`` of a running cluster, or None to start a
    local instance of ``num_cpus`` CPUs, 0 = one per core, for the length of :func:`using`)."""

    kind: Literal["local", "ray"] = "local"
    address: str | None = None
    num_cpus: int = 0
    ship: tuple[str, ...] = ("hopper_core",)  # packages sent to a running cluster's workers with the job

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise ValueError(f"unknown backend {self.kind!r}; the backends are {', '.join(BACKENDS)}")
        if self.address is not None and self.kind != "ray":
            raise ValueError("--ray-address needs --backend ray")


class BackendUnavailableError(RuntimeError):
    """The backend cannot run batches here: Ray is not installed, or the cluster does not answer."""


_current = Backend()


def current() -> Backend:
    """The backend batches run on now (local unless inside :func:`using`)."""
    return _current


@contextmanager
def using(backend: Backend) -> Iterator[Backend]:
    """Run every batch inside on ``backend``: connects to (or starts) Ray on entry, disconnects on exit."""
    global _current
    previous, started = _current, False
    if backend.kind == "ray":
        started = _connect_ray(backend)
    _current = backend
    try:
        yield backend
    finally:
        _current = previous
        if started:
            import ray

            ray.shutdown()


def width(workers: int = 0) -> int:
    """How many jobs run at once for ``workers`` (0 = every CPU: this machine's, or the Ray cluster's)."""
    if workers < 0:
        raise ValueError(f"workers must be >= 0 (0 = every CPU), got {workers}")
    if workers:
        return workers
    if _current.kind == "ray":
        import ray

        return max(1, int(ray.cluster_resources().get("CPU", 1)))
    return os.cpu_count() or 1


def parallel_map(fn: Callable[[T], R], items: Sequence[T], workers: int = 0, *, chunksize: int = 1,
                 start: Literal["fork", "spawn"] = "fork", progress: str | None = None) -> list[R]:
    """``[fn(x) for x in items]`` over ``workers`` at once (0 = every CPU of the backend), in item order.

    Locally, one worker (or one item) runs in this process, more in a pool of ``start`` processes (``spawn``
    where ``fn`` needs OpenMP after this process used it); on Ray every batch is Ray tasks of ``chunksize``
    items, one CPU each. With ``progress`` (a label) a progress bar goes to stderr.
    """
    items = list(items)
    workers = width(workers)
    bar = progress_bar(len(items), progress)
    try:
        if _current.kind == "ray":
            return _ray_map(fn, items, workers, chunksize, bar)
        if workers <= 1 or len(items) <= 1:
            out = []
            for item in items:
                out.append(fn(item))
                bar.update(1)
            return out
        context = multiprocessing.get_context(start)
        with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=context) as pool:
            out = []
            for result in pool.map(fn, items, chunksize=chunksize):
                out.append(result)
                bar.update(1)
            return out
    finally:
        bar.close()


def _connect_ray(backend: Backend) -> bool:
    """Connect to the cluster at ``backend.address`` or start a local one; True if this call started Ray."""
    if backend.address is not None:
        _check_reachable(backend.address)  # ray.init waits for an absent cluster without end
    try:
        import ray
    except ImportError as error:
        raise BackendUnavailableError("the ray backend needs Ray: pip install 'hopper_experiments[ray]'") from error
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if backend.address is None:  # a new local instance for this run (never one RAY_ADDRESS or `ray start` left)
        ray.init(address="local", num_cpus=backend.num_cpus or os.cpu_count(), include_dashboard=False,
                 log_to_driver=False)
    else:  # a running cluster: the project's packages travel with the job, no shared file system needed
        modules = [importlib.import_module(name) for name in backend.ship]
        try:
            ray.init(address=backend.address, log_to_driver=False, runtime_env={"py_modules": modules})
        except (ConnectionError, ValueError, RuntimeError, TimeoutError) as error:  # not a Ray head, or another
            # Ray version; ValueError: an address Ray cannot parse
            raise BackendUnavailableError(f"no Ray cluster answers at {backend.address!r}: {error}") from error
    return True


def _check_reachable(address: str, timeout_s: float = 10.0) -> None:
    """Raise :class:`BackendUnavailableError` unless ``host:port`` (or ``ray://host:port``) takes a connection."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise BackendUnavailableError(f"the Ray address {address!r} is not host:port or ray://host:port")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise BackendUnavailableError(f"no Ray cluster answers at {address!r}: {error}") from error


def _run_chunk(fn: Callable[[T], R], chunk: list[T]) -> list[R]:
    return [fn(item) for item in chunk]


def _ray_map(fn: Callable[[T], R], items: list[T], workers: int, chunksize: int, bar: Any) -> list[R]:
    """Ray tasks of ``chunksize`` items, at most ``workers`` in flight; the rest cancelled if one fails."""
    import ray

    remote_chunk = ray.remote(num_cpus=1)(_run_chunk)  # per batch: valid in this Ray session; retried if a worker
    # dies (jobs are pure)
    chunks = [items[i:i + chunksize] for i in range(0, len(items), chunksize)]
    results: list[list[R] | None] = [None] * len(chunks)
    pending: dict[Any, int] = {}
    fn_ref = ray.put(fn)  # pickled once per batch, not once per task
    submitted = 0
    try:
        while submitted < len(chunks) or pending:
            while submitted < len(chunks) and len(pending) < workers:
                pending[remote_chunk.remote(fn_ref, chunks[submitted])] = submitted
                submitted += 1
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                k = pending.pop(ref)
                results[k] = ray.get(ref)
                bar.update(len(chunks[k]))
    finally:  # a failed task or Ctrl-C: the batch's other tasks stop too, on a cluster this run did not start
        for ref in pending:
            ray.cancel(ref)
    return [r for chunk in results for r in chunk]  # type: ignore[union-attr]


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, label: str | None) -> Any:
    """A tqdm bar on stderr (off without a tty), or a stand-in without a label."""
    if label is None:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="ep", leave=False, mininterval=1.0, disable=None)
