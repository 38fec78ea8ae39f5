"""The command line shared by the seeded batch experiments (``hopper reproduce``, ``hopper wear``).

Why: both run an experiment config into a run folder with a data cache, a ``--quick`` variant, a seed count
and worker processes; one place keeps those options spelled, checked and reported alike.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol, Self, TypeVar

from hopper_core.task.parallel import BACKENDS, Backend, BackendUnavailableError, using

SHIPPED = ("hopper_core", "hopper_experiments")
"""The pure-Python packages a Ray cluster's workers receive with the job (the ROS packages never go)."""


class ExperimentConfig(Protocol):
    """A frozen dataclass of an experiment's settings with a ``seeds`` field and a small ``quick()`` variant."""

    seeds: tuple[int, ...]

    @classmethod
    def quick(cls) -> Self: ...


C = TypeVar("C", bound=ExperimentConfig)


def experiment_parser(prog: str, description: str, out: Path, *, out_help: str | None = None,
                      cache_help: str, seeds_help: str, workers_help: str | None = None) -> argparse.ArgumentParser:
    """A parser with ``--out``, ``--cache``, ``--seeds``, ``--quick`` and ``--workers``; add the rest after."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--out", type=Path, default=out, help=out_help)
    parser.add_argument("--cache", type=Path, default=Path("results/cache"), help=cache_help)
    parser.add_argument("--seeds", type=int, default=None, help=seeds_help)
    parser.add_argument("--quick", action="store_true", help="a tiny run to check the pipeline")
    parser.add_argument("--workers", type=int, default=0, help=workers_help)
    add_backend_options(parser)
    return parser


def add_backend_options(parser: argparse.ArgumentParser) -> None:
    """``--backend local|ray`` and ``--ray-address``: where the experiment's episodes run."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="where the episodes run: local worker processes (default) or Ray; the numbers are the "
                             "same on both")
    parser.add_argument("--ray-address", metavar="ADDR",
                        help="a running Ray cluster (host:port of its head, or ray://host:10001); default with "
                             "--backend ray: start a local Ray instance of --workers CPUs for this run")


@contextmanager
def on_backend(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Iterator[Backend]:
    """Run the body on the backend the options name; a missing Ray or an unreachable cluster is a usage error."""
    if args.workers < 0:
        parser.error("--workers must be >= 0 (0 = every CPU)")
    try:
        backend = Backend(args.backend, args.ray_address, num_cpus=args.workers, ship=SHIPPED)
    except ValueError as error:
        parser.error(str(error))
    try:
        with using(backend):
            yield backend
    except BackendUnavailableError as error:
        parser.exit(2, f"{parser.prog}: {error}\n")


def at_least_one(parser: argparse.ArgumentParser, option: str, value: int | None) -> int | None:
    """``value`` unless it is below 1, which exits with a usage error (code 2) naming ``option``."""
    if value is not None and value < 1:
        parser.error(f"{option} must be >= 1")
    return value


def known_names(parser: argparse.ArgumentParser, text: str, known: Iterable[str], what: str) -> tuple[str, ...]:
    """The comma-separated names of ``text``; the first one not ``known`` exits with a usage error (code 2) naming
    it and the ``what`` there are."""
    names, known = tuple(text.split(",")), tuple(known)
    unknown = [name for name in names if name not in known]
    if unknown:
        parser.error(f"unknown {what} {unknown[0]!r}; choose from {', '.join(known)}")
    return names


def experiment_config(parser: argparse.ArgumentParser, args: argparse.Namespace, config_cls: type[C]) -> C:
    """The default or ``--quick`` config, its seeds 0 .. N-1 with ``--seeds N``."""
    config = config_cls.quick() if args.quick else config_cls()
    if at_least_one(parser, "--seeds", args.seeds) is not None:
        config = replace(config, seeds=tuple(range(args.seeds)))
    return config


def run_and_show(parser: argparse.ArgumentParser, run: Callable[[C, Path, Path | None, int], dict[str, Any]],
                 config: C, args: argparse.Namespace, cache: Path | None) -> dict[str, Any]:
    """Run the experiment into ``--out`` and print its ``results.md``; returns the run's summary."""
    with on_backend(parser, args):
        summary = run(config, args.out, cache, args.workers)
    print((args.out / "results.md").read_text())
    return summary
