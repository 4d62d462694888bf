"""Shared fixtures for the physics tests.

* the `tests/` directory is put on sys.path so that ``from reference import ...`` works
  whatever the rootdir / import mode;
* ``sim``: the solver module once ``solver.simulate`` and ``solver.loads`` exist. Until the
  wave kernel lands, tests using it are *skipped* with the import error as reason (they run,
  and can fail, as soon as it is importable).
"""

from __future__ import annotations

import os
import sys
import types

import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)


@pytest.fixture(scope="session")
def sim():
    """The solver's entry points (loads, load, simulate); skip if the kernel is not built yet.

    The functions are resolved once here: ``solver.simulate`` is loaded lazily and, once the
    submodule ``solver.simulate`` is imported, the package attribute of the same name can
    end up naming the module instead of the function (tested separately in
    test_physics_linear.py::test_public_entry_points_stay_callable).
    """
    import solver

    try:
        simulate = solver.simulate
        loads, load = solver.loads, solver.load
    except (ImportError, AttributeError) as exc:  # the kernel is not written yet
        pytest.skip(f"solver.simulate not available yet: {exc!r}")
    if not callable(simulate):
        from solver.runner import simulate
    return types.SimpleNamespace(simulate=simulate, loads=loads, load=load, solver=solver)


@pytest.fixture(scope="session")
def assets_dir():
    return os.path.join(os.path.dirname(_HERE), "assets")
