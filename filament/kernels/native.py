"""The compiled core (C, :file:`filament/kernels/core/`), bound for numba.

The core is the extension module ``filament.kernels._core``, built by the package's
install (``pip install .`` or ``-e .``).  Its functions are registered with LLVM by
name, so the kernels that call them are cached by numba like any other: the cached
code refers to the symbol, which is bound again here at every start.

:func:`step_solve` builds the interior nodes' rows and every inextensibility row of one
step's system and solves it (:file:`core/rows.h` holds those equations,
:file:`core/block_solve.c` the solve and its algorithm); :func:`block_banded_solve`
solves an assembled system; :func:`step_rows` writes the rows without solving (tests,
profiles); :func:`bending_stencil` is the rows' fourth-derivative stencil, for the
nonlocal operator's force.  Integer arguments are C ``long`` (64 bits on Linux and
macOS), arrays C-contiguous float64 (refused at compile time otherwise).
"""
import llvmlite.binding as llvm
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

try:
    from . import _core
except ImportError as exc:  # pragma: no cover - a source tree that was never installed
    raise ImportError(
        "filament's compiled core (filament.kernels._core) is missing: install the package "
        "with 'pip install -e .' (or 'pip install .') from its source folder, which builds it "
        f"({exc})") from None

for _name, _address in _core.addresses.items():
    llvm.add_symbol(_name, _address)

_f64p = types.CPointer(types.float64)
_L = types.long_
_F = types.float64
_block_solve = types.ExternalFunction(
    "filament_block_solve", types.float64(_f64p, _f64p, _L, _L, _L, _L, _L, _L))
_sweep_from_tail = types.ExternalFunction(
    "filament_sweep_from_tail", types.intc(_f64p, _L, _L))
_step_solve = types.ExternalFunction(
    "filament_step_solve",
    types.float64(_f64p, _f64p, _L, _L, _L, _f64p, _f64p, _f64p, _f64p, _f64p, _f64p, _f64p,
                  _F, _F, _F, _F, _F, _F, _F, _F, _L))
_step_rows = types.ExternalFunction(
    "filament_step_rows",
    types.void(_f64p, _f64p, _L, _L, _f64p, _f64p, _f64p, _f64p, _f64p, _f64p, _f64p,
               _F, _F, _F, _F, _F, _F, _F, _F, _L))
_bending_stencil = types.ExternalFunction(
    "filament_bending_stencil_at", types.void(_L, _L, _f64p))


@intrinsic
def _data(typingctx, arr):
    """The data pointer of a C-contiguous float64 array (refused at compile time otherwise)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.float64 and arr.layout == "C"):
        return None
    sig = _f64p(arr)

    def codegen(context, builder, signature, args):
        ary = cgutils.create_struct_proxy(arr)(context, builder, value=args[0])
        return ary.data

    return sig, codegen


@njit(cache=True)
def block_banded_solve(blk, rhs, n, ncol, lower, upper, step_rows=False):
    """Solve the block-banded system in place; the solution replaces ``rhs``.

    ``blk`` (n, 5, b, b) holds the blocks (destroyed), b = 3 or 4, ``blk[i, t]`` the block
    at (i, i + t - 2); ``rhs`` (n, b, 3) the right-hand sides, of which the first ``ncol``
    (1, 2 or 3) are solved; ``lower`` / ``upper`` the bandwidths in blocks below and above
    the diagonal (1 or 2 each).  ``step_rows``: the system is the step's, whose interior
    rows reach ``lower`` blocks to either side (its first row alone two to the right);
    otherwise that is assumed only where ``lower == upper``.  Returns a relative measure of
    the smallest pivot met (0.0: the system is singular and ``rhs`` is garbage)."""
    alike = 1 if (step_rows or lower == upper) else 0
    return _block_solve(_data(blk), _data(rhs), n, blk.shape[2], ncol, lower, upper, alike)


@njit(cache=True)
def sweep_from_tail(blk, n):
    """Whether :func:`block_banded_solve` eliminates this system from the first row down
    (a pinned head, or a head row whose tension weight far outweighs its constraint's)."""
    return _sweep_from_tail(_data(blk), n, blk.shape[2]) != 0


@njit(cache=True)
def step_solve(blk, rhs, ncol, seg, tang, stiff, wstar, sigma, hist, u3, c0, q, iso, anis, h,
               h_c, h_t, h_h, swap):
    """Build and solve one step's system in place; the solution replaces ``rhs``.

    ``blk`` / ``rhs`` hold the end rows (the motion rows of nodes 0 and N-1); the interior
    nodes' motion rows and every block's inextensibility row are built from the
    extrapolated geometry (``seg``, ``tang`` (N, d), ``stiff``, ``wstar``, ``sigma`` (N),
    ``hist`` (N, d), ``u3`` (N, 3)) and the coefficients (``c0``; ``q = E / (eta h^4)``;
    the mobility ``iso``, ``anis``; the segment length ``h`` and the new one
    ``h_c + h_t V_tail + h_h V_head``), each just before the elimination reaches it.
    ``swap``: the head's peel-speed column is built and solved in slot 1.  Returns the
    smallest relative pivot (0.0: singular)."""
    n, d = seg.shape
    return _step_solve(_data(blk), _data(rhs), n, d, ncol, _data(seg), _data(tang), _data(stiff),
                       _data(wstar), _data(sigma), _data(hist), _data(u3), c0, q, iso, anis, h,
                       h_c, h_t, h_h, 1 if swap else 0)


@njit(cache=True)
def step_rows(blk, rhs, seg, tang, stiff, wstar, sigma, hist, u3, c0, q, iso, anis, h, h_c, h_t,
              h_h, swap):
    """The rows :func:`step_solve` builds (every row but the end nodes' motion rows), written
    into ``blk`` / ``rhs`` without solving: the assembled system, for tests and profiles."""
    n, d = seg.shape
    _step_rows(_data(blk), _data(rhs), n, d, _data(seg), _data(tang), _data(stiff), _data(wstar),
               _data(sigma), _data(hist), _data(u3), c0, q, iso, anis, h, h_c, h_t, h_h,
               1 if swap else 0)


@njit(cache=True)
def bending_stencil(i, n, c4):
    """``c4[0:5]``: D4 at node i of n on offsets -2..2, with the ghost nodes of the end
    conditions (``x_ss = 0`` at every end, ``x_sss = 0`` at a free one); unit spacing."""
    _bending_stencil(i, n, _data(c4))
