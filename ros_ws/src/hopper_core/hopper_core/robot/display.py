"""Whether a window can open: the one check before the PyBullet GUI or a live plot starts.

PyBullet's GUI ends the whole process, with no message a user can act on, when DISPLAY names an X server
that is not there; connecting to the server's socket first turns that into one clear line.
"""

from __future__ import annotations

import os
import re
import socket


def display_problem(needs: str, otherwise: str, display: str | None = None) -> str | None:
    """Why no window can open for ``needs`` (e.g. "the PyBullet GUI"), ending with ``otherwise`` (what to do
    instead); None if one can (or the form of DISPLAY is one this check does not know: then let it try).
    ``display`` defaults to the environment's DISPLAY."""
    display = os.environ.get("DISPLAY") if display is None else display
    if not display:
        return f"{needs} needs a display, and DISPLAY is not set ({otherwise})"
    match = re.fullmatch(r"(?P<host>[^:]*):(?P<number>\d+)(\.\d+)?", display)
    if match is None:
        return None  # e.g. a launchd path
    host, number = match["host"], int(match["number"])
    try:
        if host in ("", "unix"):
            path = f"/tmp/.X11-unix/X{number}"
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
                sock.settimeout(2.0)
                try:
                    sock.connect(path)
                except OSError:
                    sock.connect("\0" + path)  # Linux X servers also listen on an abstract socket
        else:
            socket.create_connection((host, 6000 + number), timeout=2.0).close()
    except OSError as exc:
        return f"cannot reach the X display DISPLAY={display} ({exc.strerror or exc}); {otherwise}"
    return None
