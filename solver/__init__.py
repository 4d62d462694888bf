"""Wavetrain solver: driveline files -> validated model -> wave-method kernel -> results.

Public API (see docs/api.md)::

    d = solver.load("assets/locomotive.toml")
    r = solver.simulate(d.with_changes({"mesh2.backlash": 0.0}))
    r["mesh2.torque"], r.twist("motor_shaft", 1.0)
    m = solver.modes(d)

This package never imports the explorer, viser or plotly.
"""

from __future__ import annotations

import importlib
import threading
from typing import Any

from .errors import Cancelled as Cancelled
from .errors import DrivelineError as DrivelineError
from .errors import SimulationError as SimulationError
from .model import Driveline as Driveline

# Heavier parts load on first use, so `import solver` stays cheap (no numba import).
_LAZY = {
    "load": "fileformat",
    "loads": "fileformat",
    "dumps": "fileformat",
    "simulate": "runner",
    "Run": "runner",
    "Result": "result",
    "spectrum": "spectral",
    "spectrogram": "spectral",
    "modes": "modal",
    "Modes": "modal",
    "campbell": "campbell_diagram",
}


_import_lock = threading.RLock()


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        # one lock: two threads touching solver.modes and solver.spectrum at once (the
        # explorer does) must not see a partially initialised submodule
        with _import_lock:
            module = importlib.import_module(f".{_LAZY[name]}", __name__)
            value = getattr(module, name)
            globals()[name] = value  # later lookups skip __getattr__
        return value
    raise AttributeError(f"module 'solver' has no attribute {name!r}")


__all__ = ["Cancelled", "Driveline", "DrivelineError", "SimulationError", *_LAZY]
