"""A Ctrl-C that Python dropped (raised inside a weakref callback, where it only prints "Exception ignored")
still stops a graph verb, quietly."""

import signal
import time
import types

import pytest

from hopper_bringup import cli


@pytest.fixture
def stop_handler():
    old = signal.signal(signal.SIGINT, cli._stop_quietly)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        cli.STOP_ASKED.clear()


def test_a_dropped_stop_is_asked_again_and_nothing_is_printed(stop_handler, capsys):
    cli.STOP_ASKED.set()  # the handler ran once, and its KeyboardInterrupt was swallowed
    with pytest.raises(KeyboardInterrupt):
        cli._stop_again(types.SimpleNamespace(exc_value=KeyboardInterrupt(), exc_type=KeyboardInterrupt))
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # the main thread takes the signal at its next check
            time.sleep(0.001)
    assert capsys.readouterr().err == ""


def test_any_other_unraisable_error_is_reported_as_python_would(stop_handler, monkeypatch):
    seen = []
    monkeypatch.setattr(cli.sys, "__unraisablehook__", seen.append)
    for unraisable in (types.SimpleNamespace(exc_value=ValueError("x")),  # not a stop
                       types.SimpleNamespace(exc_value=KeyboardInterrupt())):  # a Ctrl-C nobody asked of a verb
        cli._stop_again(unraisable)
    assert [type(u.exc_value) for u in seen] == [ValueError, KeyboardInterrupt]
