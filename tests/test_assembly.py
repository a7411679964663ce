"""The rows of the coupled system and the step's solve of them.

The end rows are the numba kernels' (kernels/ends.py); the interior nodes' motion rows
and every block's inextensibility row are built by the compiled core (core/rows.h),
inside the solve's sweep.  Checked here: every block carries exactly the linearised
constraint of its segment, ``e*_j . (x_(j+1) - x_j) / h* = h(V) / h*`` (block j + 1),
and block 0 the dummy tension's row ``tau_(-1) = 0`` (exact: the entries are single
products); the head's peel-speed column, where the step solves it in slot 1, is built
there; and the step's solve agrees with dense LU of the system it builds.
"""
import numpy as np
import pytest

from filament.benchmarks.speed import bench_scene
from filament.engine import Filament
from filament.kernels import layout as KL
from filament.kernels import step as S
from filament.kernels.native import step_rows
from test_banded import _dense  # noqa: E402  (the same block layout as a dense matrix)

ARGS = (150.0, 1e-3, 1.2, 0.8, 1.1e-5, 1.05e-5, 3e-4, 7e-4)   # c0 eta iso anis h_op h_c h_t h_h


def state(dims, bending, skein, nodes=16):
    f = Filament(bench_scene(nodes, bending=bending, skein=skein, dims=dims))
    f.advance(3)
    S.geometry(f._work)
    return f


def built_rows(f, swap=False):
    """The whole system of this state, as the step builds it: end rows, then the core's."""
    m, st, wk = f.model, f.state, f._work
    c0, eta, iso, anis, h_op, h_c, h_t, h_h = ARGS
    wk.blk[...] = np.nan   # whatever is not written shows
    wk.rhs[...] = np.nan
    S.assemble(m, st, wk, *ARGS)
    if swap:
        S._swap_end_columns(wk.rhs)
    ih2 = 1.0 / h_op ** 2
    q = m.par[KL.P_E] / eta * ih2 * ih2
    step_rows(wk.blk, wk.rhs, wk.seg, wk.tang, wk.stiff, wk.wstar, m.sigma, wk.hist, wk.u3, c0, q,
              iso, anis, h_op, h_c, h_t, h_h, swap)
    return wk.blk.copy(), wk.rhs.copy()


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("bending", [False, True])
def test_every_block_carries_its_segments_constraint(dims, bending):
    f = state(dims, bending, True)
    N, d = f.state.X.shape
    blk, rhs = built_rows(f)
    h_op, h_c, h_t, h_h = ARGS[4:]
    ih = 1.0 / h_op
    row0 = np.zeros((5, d + 1))
    row0[2, d] = 1.0
    assert np.array_equal(blk[0, :, d, :], row0)
    assert np.array_equal(rhs[0, d, :], np.zeros(3))
    for i in range(1, N):
        want = np.zeros((5, d + 1))
        want[1, :d] = -f._work.seg[i - 1] * ih
        want[2, :d] = f._work.seg[i - 1] * ih
        assert np.array_equal(blk[i, :, d, :], want), i
        assert np.array_equal(rhs[i, d, :], np.array([h_c, h_t, h_h]) * ih), i
    # and every motion and end row was written too
    assert np.isfinite(blk).all() and np.isfinite(rhs).all()


@pytest.mark.parametrize("dims", [2, 3])
def test_the_swapped_rows_hold_the_heads_column_in_slot_1(dims):
    f = state(dims, True, True)
    blk, rhs = built_rows(f)
    blk_s, rhs_s = built_rows(f, swap=True)
    assert np.array_equal(blk, blk_s)
    assert np.array_equal(rhs_s[:, :, [0, 2, 1]], rhs)


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("bending", [False, True])
@pytest.mark.parametrize("skein", [False, True])
@pytest.mark.parametrize("pinned_head", [False, True])
def test_the_steps_solve_matches_dense_lu_of_the_system_it_builds(dims, bending, skein,
                                                                  pinned_head):
    """The step's solve (rows built inside the sweep) against dense LU of the same system
    built in full, to 1e-10 relative as the block solver against dense LU
    (tests/test_banded.py); the head's peel-speed column is read where the step leaves it
    (:func:`filament.kernels.step.peel_columns`).  A pinned head's system is swept from the
    tail down."""
    f = state(dims, bending, skein, nodes=24)
    m, st, wk = f.model, f.state, f._work
    N, d = st.X.shape
    b = d + 1
    if pinned_head:
        wk.ends[KL.E_KIND + 1] = KL.END_PINNED
    blk, rhs = built_rows(f)
    A = _dense(blk, N)
    want = np.linalg.solve(A, rhs.reshape(N * b, 3)).reshape(N, b, 3)
    wk.blk[...] = np.nan
    wk.rhs[...] = np.nan
    S.assemble(m, st, wk, *ARGS)
    assert S.solve_coupled(m, wk, st.code, *ARGS) > 0.0
    cols = [0, 2] if skein else [0]
    got_cols = [0, S.peel_columns(st.code)[1]] if skein else [0]
    got, want = wk.rhs[:, :, got_cols], want[:, :, cols]
    assert np.abs(got - want).max() <= 1e-10 * np.abs(want).max()
