"""The step's block-banded solver (the compiled core) against dense LU (numpy.linalg.solve).

The coupled position-tension system is block banded with blocks of size d + 1 and
saddle-point diagonal blocks (a zero where a constraint row meets its own tension),
so the block solver pivots inside each block; agreement to 1e-10 relative.
"""
import numpy as np
import pytest

from filament.kernels.native import block_banded_solve, sweep_from_tail


def _dense(blk, n):
    b = blk.shape[2]
    A = np.zeros((n * b, n * b))
    for i in range(n):
        for t in range(5):
            j = i + t - 2
            if 0 <= j < n:
                A[i * b:(i + 1) * b, j * b:(j + 1) * b] = blk[i, t]
    return A


def _saddle_blocks(rng, n, b, lower, upper):
    """Random blocks shaped like the step's: dominant node rows, constraint rows with
    no entry on their own tension and none right of the diagonal, no tension entry left
    of the diagonal (but in the head's row, whose end tension reaches the segment before
    its own) or two blocks to the right (but in the tail's), the first block with no
    tension coupling at all."""
    blk = np.zeros((n, 5, b, b))
    d = b - 1
    for i in range(n):
        for t in range(2 - lower, 3 + upper):
            j = i + t - 2
            if 0 <= j < n:
                blk[i, t] = rng.normal(size=(b, b)) * 0.3
        blk[i, 2, :d, :d] += 4.0 * np.eye(d)
        blk[i, :, d, :] = 0.0              # constraint row: x_(i-1) and x_i only
        blk[i, 0, :, d] = 0.0              # two blocks left: positions only
        if i < n - 1:
            blk[i, 1, :, d] = 0.0          # one block left: positions only (but the head row)
        if i > 0:
            blk[i, 4, :, d] = 0.0          # two blocks right: positions only (but the tail row)
        if i > 0:
            e = rng.normal(size=d)
            e /= np.linalg.norm(e)
            blk[i, 1, d, :d] = -e
            blk[i, 2, d, :d] = e
            blk[i, 2, :d, d] = 2.0 * e + rng.normal(size=d) * 0.1
        else:
            blk[i, 2, d, d] = 1.0
            blk[i, 2, :d, d] = 0.0
    return blk


def _pin(blk, i):
    """Row i becomes a pinned end's: ``c0 x_i = c0 x_pin`` in its motion rows, which then
    have no tension entry at all (a pinned head's diagonal block is singular until the
    elimination of the row before it fills its tension column)."""
    d = blk.shape[2] - 1
    blk[i, :, :d, :] = 0.0
    blk[i, 2, :d, :d] = 3.0 * np.eye(d)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("lower, upper", [(2, 2), (1, 2), (1, 1), (2, 1)])
@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7, 8, 9, 33, 256])
@pytest.mark.parametrize("ncol", [1, 2, 3])
@pytest.mark.parametrize("pinned", ["", "tail", "head"])
def test_block_banded_solve_matches_dense(d, lower, upper, n, ncol, pinned):
    """Every specialisation (block size, number of right-hand sides) at both lower and
    upper bandwidths, down to the smallest systems, where the band's first and last
    rows overlap, with either end pinned."""
    rng = np.random.default_rng(n * 10 + d + lower)
    b = d + 1
    blk = _saddle_blocks(rng, n, b, lower, upper)
    if pinned == "tail":
        _pin(blk, 0)
    elif pinned == "head" and n > 1:
        _pin(blk, n - 1)
    A = _dense(blk, n)
    rhs = rng.normal(size=(n, b, 3))
    want = np.linalg.solve(A, rhs.reshape(n * b, 3)).reshape(n, b, 3)
    got = rhs.copy()
    piv = block_banded_solve(blk.copy(), got, n, ncol, lower, upper)
    assert piv > 0.0
    err = np.abs(got[:, :, :ncol] - want[:, :, :ncol]).max()
    assert err <= 1e-10 * np.abs(want[:, :, :ncol]).max()
    # the columns past ncol are not touched
    assert np.array_equal(got[:, :, ncol:], rhs[:, :, ncol:])


def test_block_banded_solve_reports_a_singular_system():
    n, d = 6, 2
    blk = _saddle_blocks(np.random.default_rng(1), n, d + 1, 2, 2)
    blk[3, :, :, :] = 0.0
    piv = block_banded_solve(blk, np.ones((n, d + 1, 3)), n, 3, 2, 2)
    assert piv == 0.0


@pytest.mark.parametrize("d", [2, 3])
def test_the_sweep_direction_follows_the_head_row(d):
    """From the tail down where the last row's motion rows have no tension entry (a pinned
    head) or one over 20 times its constraint row's; from the head up otherwise; small
    systems always from the tail."""
    n, b = 9, d + 1
    blk = _saddle_blocks(np.random.default_rng(5), n, b, 2, 2)
    assert not sweep_from_tail(blk, n)
    assert sweep_from_tail(blk, 3)
    strong = blk.copy()
    strong[n - 1, 2, :d, d] = 21.0 * np.abs(strong[n - 1, 2, d, :d]).max()
    assert sweep_from_tail(strong, n)
    pinned = blk.copy()
    _pin(pinned, n - 1)
    assert sweep_from_tail(pinned, n)
