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

import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)


@pytest.fixture(scope="session")
def sim():
    """The `solver` package with its simulate/loads entry points (skip if not built yet)."""
    import solver

    try:
        solver.simulate  # noqa: B018 - lazy import of solver.simulate
        solver.loads  # noqa: B018
    except (ImportError, AttributeError) as exc:  # the kernel is not written yet
        pytest.skip(f"solver.simulate not available yet: {exc!r}")
    return solver


@pytest.fixture(scope="session")
def assets_dir():
    return os.path.join(os.path.dirname(_HERE), "assets")
