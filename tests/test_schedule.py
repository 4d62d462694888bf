"""The kernel's schedule (assembly.skew, kernel.advance): lagged clusters and longer blocks
change the order of the work, never the arithmetic of a step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import solver
import solver.assembly as A

ROOT = Path(__file__).resolve().parents[1]


def test_chain_in_two_colours() -> None:
    # clusters 0 - 1 - 2 - 3 joined by shafts with look-aheads 9, 6, 12
    ends = np.array([[0, 1], [1, 2], [2, 3]])
    lag, block, order = A.skew(ends, np.array([9, 6, 12]), 4)
    assert list(order) == [0, 2, 1, 3]  # the first colour runs first ...
    assert list(lag) == [6, 0, 6, 0]  # ... the shortest look-ahead behind the second
    assert block == 12  # 2 x the shortest look-ahead
    # every shaft: delta = lag(first run) - lag(other) <= D and block <= D + delta
    pos = {c: k for k, c in enumerate(order)}
    for (a, b), dj in zip(ends, (9, 6, 12)):
        c, d = (a, b) if pos[a] < pos[b] else (b, a)
        assert lag[c] - lag[d] <= dj and block <= dj + lag[c] - lag[d]


def test_tree_and_even_loop_are_two_coloured() -> None:
    ends = np.array([[0, 1], [0, 2], [2, 3], [3, 4], [4, 1]])  # the loop 0-1-4-3-2-0
    lag, block, order = A.skew(ends, np.array([7] * 5), 5)
    assert block == 7  # the loop 0-1-4-3-2-0 has five shafts: odd, so everything in step
    ends = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [1, 4]])  # an even loop and a branch
    lag, block, order = A.skew(ends, np.array([7] * 5), 5)
    assert block == 14 and sorted(order) == [0, 1, 2, 3, 4]


def test_shaft_inside_a_cluster_keeps_every_cluster_in_step() -> None:
    ends = np.array([[0, 1], [1, 1]])  # the second shaft closes a loop inside cluster 1
    lag, block, order = A.skew(ends, np.array([9, 7]), 2)
    assert list(lag) == [0, 0] and block == 7 and list(order) == [0, 1]


@pytest.mark.parametrize("stem", ["chain10", "locomotive"])
def test_skewed_schedule_is_the_lockstep_run(stem: str, monkeypatch) -> None:
    """The same run with every cluster in step (zero lags, blocks of the shortest
    look-ahead): the per-step arithmetic is the same, so every signal is identical bit for
    bit; only the energy sums, added in another order, may differ in the last bits."""
    d = solver.load(ROOT / "assets" / f"{stem}.toml")
    skewed = solver.simulate(d, duration=0.05)
    assert skewed._run.asm.block > A.block_steps(skewed._run.asm.sh_back,
                                                 skewed._run.asm.sh_weights)
    monkeypatch.setattr(A, "skew", lambda ends, ahead, n: (np.zeros(n, np.int64),
                                                           int(min(A.MAX_BLOCK, ahead.min())),
                                                           np.arange(n)))
    lockstep = solver.simulate(d, duration=0.05)
    assert lockstep._run.asm.block < skewed._run.asm.block
    assert not lockstep._run.asm.cl_lag.any()
    for name in skewed.names():
        np.testing.assert_array_equal(skewed[name], lockstep[name], err_msg=name)
    for name, e in skewed.energy.items():
        # sums of ~10 terms of one sign pattern, reordered: a few ulps of the largest term
        scale = max(np.abs(e).max(), np.abs(skewed.energy["kinetic"]).max())
        np.testing.assert_allclose(e, lockstep.energy[name], rtol=0, atol=1e-13 * scale,
                                   err_msg=name)
