"""The assembled inextensibility rows of the coupled system (kernels/constraint.py).

The interior blocks' constraint rows are written by the motion rows' loop and the end
blocks' by ``constraint_rows``; every block must carry exactly the linearised
constraint of its segment, ``e*_j . (x_(j+1) - x_j) / h* = h(V) / h*`` (block j + 1),
and block 0 the dummy tension's row ``tau_(-1) = 0``, whatever the motion and end rows
wrote before or after.  Exact comparison: the entries are single products.
"""
import numpy as np
import pytest

from filament.benchmarks.speed import bench_scene
from filament.engine import Filament
from filament.kernels import layout as KL
from filament.kernels import step as S


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("bending", [False, True])
def test_every_block_carries_its_segments_constraint(dims, bending):
    f = Filament(bench_scene(16, bending=bending, skein=True, dims=dims))
    f.advance(3)
    m, st, wk = f.model, f.state, f._work
    N, d = st.X.shape
    S.geometry(wk)
    wk.blk[...] = np.nan   # whatever is not written shows
    wk.rhs[...] = np.nan
    h_op, h_c, h_t, h_h = 1.1e-5, 1.05e-5, 3e-4, 7e-4
    S.assemble(m, st, wk, 150.0, 1e-3, 1.2, 0.8, h_op, h_c, h_t, h_h)
    ih = 1.0 / h_op
    row0 = np.zeros((5, d + 1))
    row0[2, d] = 1.0
    assert np.array_equal(wk.blk[0, :, d, :], row0)
    assert np.array_equal(wk.rhs[0, d, :], np.zeros(3))
    for i in range(1, N):
        want = np.zeros((5, d + 1))
        want[1, :d] = -wk.seg[i - 1] * ih
        want[2, :d] = wk.seg[i - 1] * ih
        assert np.array_equal(wk.blk[i, :, d, :], want), i
        assert np.array_equal(wk.rhs[i, d, :], np.array([h_c, h_t, h_h]) * ih), i
    # and every motion and end row was written too
    assert np.isfinite(wk.blk).all() and np.isfinite(wk.rhs).all()


def test_written_out_motion_rows_are_their_generators_output():
    """filament/kernels/motion_rows.py is generated; an edit by hand would be lost."""
    from pathlib import Path

    from filament.kernels import motion_rows, motion_rows_gen
    assert Path(motion_rows.__file__).read_text() == motion_rows_gen.source()


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("bending", [False, True])
@pytest.mark.parametrize("skein", [False, True])
@pytest.mark.parametrize("pinned_head", [False, True])
def test_solve_assembling_the_interior_rows_matches_the_assembled_solve(dims, bending, skein,
                                                                        pinned_head):
    """The step's solve builds rows 2 .. N-4 inside the sweep from written-out
    expressions; against the same system assembled in full by the general rows
    (:func:`filament.kernels.motion.node_rows`) and solved by the general block solver
    (with the head's peel-speed column moved to slot 1, where the step solves it and
    leaves it), to 1e-10 relative as the block solver against dense LU
    (tests/test_banded.py).  The unsolved columns' stale entries
    must not leak into the solved ones.  A pinned head's system is swept from the tail
    down, with rows 3 .. N-4 built in the sweep."""
    from filament.kernels.banded import block_banded_solve

    f = Filament(bench_scene(24, bending=bending, skein=skein, dims=dims))
    f.advance(3)
    m, st, wk = f.model, f.state, f._work
    N = st.X.shape[0]
    S.geometry(wk)
    if pinned_head:
        wk.ends[KL.E_KIND + 1] = KL.END_PINNED
    args = (150.0, 1e-3, 1.2, 0.8, 1.1e-5, 1.05e-5, 3e-4, 7e-4)
    S.assemble(m, st, wk, *args)
    blk, rhs = wk.blk.copy(), wk.rhs.copy()
    ncol = 2 if skein else 1
    if skein:
        rhs[:, :, [1, 2]] = rhs[:, :, [2, 1]]
    assert block_banded_solve(blk, rhs, N, ncol, 2 if bending else 1, 2, wk.aug) > 0.0
    if skein:
        rhs[:, :, [1, 2]] = rhs[:, :, [2, 1]]
    wk.blk[...] = np.nan
    wk.rhs[...] = np.nan
    S.assemble(m, st, wk, *args, False)
    first = 3 if pinned_head else 2
    assert np.isnan(wk.blk[first:N - 3]).all()  # the interior rows are left to the solve
    assert not np.isnan(wk.blk[N - 3]).any() and not np.isnan(wk.blk[first - 1]).any()
    wk.rhs[first:N - 3] = 1e300                 # stale, but finite
    assert S.solve_coupled(m, wk, st.code, N, *args) > 0.0
    cols = [0, 2] if skein else [0]
    got_cols = [0, S.peel_columns(st.code)[1]] if skein else [0]
    got, want = wk.rhs[:, :, got_cols], rhs[:, :, cols]
    assert np.abs(got - want).max() <= 1e-10 * np.abs(want).max()
