"""The banded solvers of the step kernel against dense LU (numpy.linalg.solve).

Every matrix here is block diagonally dominant, as the engine's are (see
filament/kernels/banded.py), so no pivoting is needed and the solutions must agree
with the dense ones to a small multiple of the unit round-off: tolerance 1e-12
relative to the largest entry of the solution (the condition numbers are O(10)).
Sizes cover the smallest system the engine builds (8 nodes), odd and even sizes
(the two-ended tridiagonal sweep meets in the middle differently) and a large one.
"""
import numpy as np
import pytest

from filament.kernels.banded import EDGE_ROWS, bending_solve3, block_penta_solve2, tridiagonal_solve

SIZES = (1, 2, 3, 4, 5, 8, 9, 16, 33, 1024)
TOL = 1e-12


def rel_err(x, ref):
    return float(np.abs(x - ref).max() / np.abs(ref).max())


@pytest.mark.parametrize("n", SIZES)
def test_tridiagonal_solve_matches_dense(n):
    rng = np.random.default_rng(n)
    lower, upper = rng.normal(size=n), rng.normal(size=n)
    diag = 2.5 + np.abs(lower) + np.abs(upper) + rng.random(n)
    rhs = rng.normal(size=(n, 3))
    A = np.diag(diag) + np.diag(lower[1:], -1) + np.diag(upper[:-1], 1)
    ref = np.linalg.solve(A, rhs)
    x = rhs.copy()
    tridiagonal_solve(lower, diag, upper, x, np.zeros(n))
    assert rel_err(x, ref) < TOL


def dense(blocks):
    """The dense matrix of a block pentadiagonal one, ``blocks[i, t]`` at (i, i + t - 2)."""
    n, _, d, _ = blocks.shape
    A = np.zeros((n * d, n * d))
    for i in range(n):
        for t in range(5):
            j = i + t - 2
            if 0 <= j < n:
                A[i * d:(i + 1) * d, j * d:(j + 1) * d] = blocks[i, t]
    return A


def random_blocks(rng, n, d):
    B = 0.2 * rng.normal(size=(n, 5, d, d))
    B[:, 2] += 3.0 * np.eye(d)
    return B


@pytest.mark.parametrize("n", [s for s in SIZES if s >= 3])
def test_block_penta_solve2_matches_dense(n):
    rng = np.random.default_rng(n)
    B = random_blocks(rng, n, 2)
    rhs = rng.normal(size=(n, 2))
    ref = np.linalg.solve(dense(B), rhs.ravel()).reshape(n, 2)
    x = rhs.copy()
    block_penta_solve2(B.copy(), x, n, np.zeros((n, 2, 2)))
    assert rel_err(x, ref) < TOL


def bending_system(rng, n):
    """A 3-D bending system in the engine's mixed storage and as full blocks.

    Rows within EDGE_ROWS of an end: arbitrary stored blocks.  Interior rows: the
    scaled form ``cm_t G + c4_t q I`` with a random tangent in G = M^-1.
    """
    q = 2.0
    coef = np.zeros((n, 9))
    blk = random_blocks(rng, n, 3)
    full = blk.copy()
    c4 = (1.0, -4.0, 6.0, -4.0, 1.0)
    for j in range(EDGE_ROWS, n - EDGE_ROWS):
        s = rng.normal(size=3)
        delta = 0.05 + 0.1 * rng.random()
        G = (np.eye(3) - (1 - 2 * delta) / (2 * s @ s) * np.outer(s, s)) / (1 + 2 * delta)
        cm = (0.3 * rng.normal(), 1.0 + rng.random(), 0.3 * rng.normal())
        coef[j, :3] = cm
        coef[j, 3:] = G[0, 0], G[1, 1], G[2, 2], G[0, 1], G[0, 2], G[1, 2]
        for t in range(5):
            full[j, t] = (cm[t - 1] if 1 <= t <= 3 else 0.0) * G + c4[t] * q * np.eye(3)
        blk[j] = 0.0   # the solver must not read interior rows from the block store
    return blk, coef, q, full


@pytest.mark.parametrize("n", [8, 9, 10, 16, 33, 1024])
def test_bending_solve3_matches_dense(n):
    rng = np.random.default_rng(n)
    blk, coef, q, full = bending_system(rng, n)
    rhs = rng.normal(size=(n, 3))
    ref = np.linalg.solve(dense(full), rhs.ravel()).reshape(n, 3)
    x = rhs.copy()
    bending_solve3(blk, coef, q, x, n, np.zeros((n, 3, 3)), np.zeros((n, 3, 3)))
    assert rel_err(x, ref) < TOL
