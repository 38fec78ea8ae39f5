"""The one import of PyBullet in hopper_core (only the simulation uses it)."""

from __future__ import annotations

import os
import sys
from types import ModuleType


def _import_pybullet_quietly() -> ModuleType:
    """Import pybullet without the build-time banner it prints on stderr (noise in every log and table).

    Import errors still raise as usual once stderr is back.
    """
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet as module
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return module


pybullet = _import_pybullet_quietly()
