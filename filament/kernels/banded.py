"""Banded linear solvers (numba): O(n) work, no allocation.

:func:`block_banded_solve` solves the coupled position-tension system of one time
step.  Its unknowns are interleaved node by node, block ``i = (x_i, tau_(i-1))``
with ``tau_j`` the tension of segment ``j`` (block 0's tension is a dummy), so
the matrix is block pentadiagonal (bending) or block tridiagonal (no bending) with
blocks of size ``b = d + 1``: ``blk[i, t]`` is the block at (i, i + t - 2).

It is block Gaussian elimination without pivoting between blocks, from the last row
up (the node rows are dominated by ``c0 I + E/(eta h^4) M``): each row's blocks right
of the diagonal are eliminated with the finished rows below it, then the row is
multiplied by the inverse of its diagonal block, which leaves ``[L2, L1, I | y]``;
a substitution from the first row down gives ``x_i = y_i - L2 x_(i-2) - L1 x_(i-1)``.
Each diagonal block is a saddle block (a constraint row has no tension entry of its
own, so its diagonal starts at zero), inverted through its motion part and the Schur
complement, which needs no pivoting.  Block elimination keeps the band (no fill
outside it), which a Schur complement onto the tensions would not: the position
operator's inverse is dense.

Upwards is the cheaper direction in this pairing.  A motion row reaches only positions
left of its diagonal, and a constraint row (segment i-1: x_(i-1), x_i) nothing to the
right, so an interior row's multipliers ``L2, L1`` have no tension column and its
constraint row is never updated; in the sweep from the first row down every multiplier
has a tension column and every row is updated.  A pinned head is the exception: its
block ``(x_(N-1), tau_(N-2))`` has no tension entry, and while the thread is straight
no block of rows from the head has one either (the tension's level is set by the other
end), so a system whose last row has no tension entry is swept from the first row down
(normalized rows ``[I, U1, U2 | y]``, back substitution from the last row), where that
entry comes from the elimination of the row before; so is one whose last row's tension
entry far outweighs its constraint's (:func:`sweep_from_tail`).

The rows 2 .. n-4 (3 .. n-4 from the tail down) of a band with the same width on either
side are all alike;
:mod:`.banded_rows` has their arithmetic written out for d = 2 and 3 and both
directions, one row of the block row at a time, so that few values are live at once
(the general path below updates the blocks through views of one array, so every store
may alias every later load), and without the products of their known zeros.  The
general rows are compiled once per block size (not inlined into every specialisation of
the solve: that multiplied its compile time by five).  The
step's own solve, :func:`coupled_solve_assembling`, runs the same elimination but
builds those rows inside the sweep (:mod:`.motion_rows`), so they are never stored.

:func:`tridiagonal_solve` (three right-hand sides) is kept for the scalar tension
problems of the benchmarks and tests.
"""
import math

from numba import njit

#: a Schur complement this small against those of the rows before it is rounding of an
#: exact zero: the system is singular (some 5000 units in the last place)
SINGULAR = 1e-12
#: a head row's tension coupling this many times its segment's constraint: swept from the
#: tail (see :func:`sweep_from_tail`)
STRONG_END = 20.0

from .banded_rows import (backsubstitute_rows_d2, backsubstitute_rows_d3, downward_rows_d2,
                          downward_rows_d3, eliminate_rows_d2, eliminate_rows_d3,
                          substitute_rows_d2, substitute_rows_d3)
from .motion_rows import (fused_downward_rows_d2, fused_downward_rows_d3, fused_rows_d2,
                          fused_rows_d3)

@njit(cache=True, error_model="numpy")
def sweep_from_tail(blk, n):
    """Whether the system is eliminated from the first row down: when the last row's
    motion rows have no tension entry (a pinned head's), or one more than
    :data:`STRONG_END` times its constraint row's ``e/h`` (a sphere far smaller than
    the segment's drag can balance, near depletion: its row then all but fixes the end
    tension, a small difference of the two segment tensions, which the substitution
    from the tail would leave to rounding; a free end's weight is 6 times, an interior
    row's at most 2).  Reads the last row only; small systems (n < 4) always."""
    if n < 4:
        return True
    d = blk.shape[2] - 1
    own = 0.0
    for c in range(d):
        own = max(own, abs(blk[n - 1, 2, d, c]))
    head = 0.0
    for t in range(3):
        for r in range(d):
            head = max(head, abs(blk[n - 1, t, r, d]))
    return head == 0.0 or head > STRONG_END * own


@njit(cache=True, error_model="numpy")
def interior_rows(blk, n):
    """The rows ``first, last`` that the written-out sweep eliminates, in either direction
    (empty when last < first); needs the last row assembled.  From the head up the
    rows 2 .. n-4 are alike: the head's end tension (two segments) is out of their reach,
    and the tail's row, which reaches two blocks to the right, is not read by any of them.
    From the tail down (:func:`sweep_from_tail`) row 2 is not: it is eliminated with that
    tail row."""
    return (3 if sweep_from_tail(blk, n) else 2), n - 4


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _normalize_row_body(blk, rhs, i, ncol, s0, s1, s2, b):
    """Replace the blocks in slots ``s0, s1, s2`` of row i (-1: none) and its right-hand
    side by ``C^-1`` times them, C the diagonal block.

    C is a saddle block ``[[A, g], [c, s]]`` (A the d x d motion part): its inverse
    comes from A^-1 and the Schur complement ``sigma = s - c A^-1 g``, which is
    nonzero for every block of the step's pairing (the zero on a constraint row's
    diagonal needs no pivoting this way).  Returns a relative measure of the smaller
    of det A and sigma (0: singular), and ``|sigma|``.
    """
    d = b - 1
    C = blk[i, 2]
    # A^-1 (d = 2 or 3, closed form)
    if d == 2:
        a00 = C[0, 0]
        a01 = C[0, 1]
        a10 = C[1, 0]
        a11 = C[1, 1]
        det = a00 * a11 - a01 * a10
        big = max(abs(a00), abs(a01), abs(a10), abs(a11))
        rel = abs(det) / (big * big) if big > 0.0 else 0.0
        if rel == 0.0 or not (rel == rel):
            return 0.0, 0.0
        idet = 1.0 / det
        i00 = a11 * idet
        i01 = -a01 * idet
        i10 = -a10 * idet
        i11 = a00 * idet
        i02 = i12 = i20 = i21 = i22 = 0.0
    else:
        a00 = C[0, 0]
        a01 = C[0, 1]
        a02 = C[0, 2]
        a10 = C[1, 0]
        a11 = C[1, 1]
        a12 = C[1, 2]
        a20 = C[2, 0]
        a21 = C[2, 1]
        a22 = C[2, 2]
        c00 = a11 * a22 - a12 * a21
        c01 = a02 * a21 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        det = a00 * c00 + a10 * c01 + a20 * c02
        big = max(abs(a00), abs(a11), abs(a22), abs(a01), abs(a02), abs(a10), abs(a12),
                  abs(a20), abs(a21))
        rel = abs(det) / (big * big * big) if big > 0.0 else 0.0
        if rel == 0.0 or not (rel == rel):
            return 0.0, 0.0
        idet = 1.0 / det
        i00 = c00 * idet
        i01 = c01 * idet
        i02 = c02 * idet
        i10 = (a12 * a20 - a10 * a22) * idet
        i11 = (a00 * a22 - a02 * a20) * idet
        i12 = (a02 * a10 - a00 * a12) * idet
        i20 = (a10 * a21 - a11 * a20) * idet
        i21 = (a01 * a20 - a00 * a21) * idet
        i22 = (a00 * a11 - a01 * a10) * idet
    g0 = C[0, d]
    g1 = C[1, d]
    g2 = C[2, d] if d == 3 else 0.0
    k0 = C[d, 0]
    k1 = C[d, 1]
    k2 = C[d, 2] if d == 3 else 0.0
    s = C[d, d]
    w0 = i00 * g0 + i01 * g1 + i02 * g2
    w1 = i10 * g0 + i11 * g1 + i12 * g2
    w2 = i20 * g0 + i21 * g1 + i22 * g2
    v0 = k0 * i00 + k1 * i10 + k2 * i20
    v1 = k0 * i01 + k1 * i11 + k2 * i21
    v2 = k0 * i02 + k1 * i12 + k2 * i22
    sigma = s - (k0 * w0 + k1 * w1 + k2 * w2)
    scale = abs(s) + abs(k0 * w0) + abs(k1 * w1) + abs(k2 * w2)
    srel = abs(sigma) / scale if scale > 0.0 else 0.0
    if srel == 0.0 or not (srel == srel):
        return 0.0, 0.0
    isg = 1.0 / sigma
    # Y = C^-1 X column by column: y_b = (x_b - v.x_t) / sigma, y_t = A^-1 x_t - w y_b
    for u in range(3):
        t = s0 if u == 0 else (s1 if u == 1 else s2)
        if t < 0:
            continue
        X = blk[i, t]
        for c in range(b):
            x0 = X[0, c]
            x1 = X[1, c]
            x2 = X[2, c] if d == 3 else 0.0
            yb = (X[d, c] - (v0 * x0 + v1 * x1 + v2 * x2)) * isg
            X[0, c] = i00 * x0 + i01 * x1 + i02 * x2 - w0 * yb
            X[1, c] = i10 * x0 + i11 * x1 + i12 * x2 - w1 * yb
            if d == 3:
                X[2, c] = i20 * x0 + i21 * x1 + i22 * x2 - w2 * yb
            X[d, c] = yb
    R = rhs[i]
    for c in range(ncol):
        x0 = R[0, c]
        x1 = R[1, c]
        x2 = R[2, c] if d == 3 else 0.0
        yb = (R[d, c] - (v0 * x0 + v1 * x1 + v2 * x2)) * isg
        R[0, c] = i00 * x0 + i01 * x1 + i02 * x2 - w0 * yb
        R[1, c] = i10 * x0 + i11 * x1 + i12 * x2 - w1 * yb
        if d == 3:
            R[2, c] = i20 * x0 + i21 * x1 + i22 * x2 - w2 * yb
        R[d, c] = yb
    return min(rel, srel), abs(sigma)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _normalize_row_b3(blk, rhs, i, ncol, s0, s1, s2):
    return _normalize_row_body(blk, rhs, i, ncol, s0, s1, s2, 3)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _normalize_row_b4(blk, rhs, i, ncol, s0, s1, s2):
    return _normalize_row_body(blk, rhs, i, ncol, s0, s1, s2, 4)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _normalize_row(blk, rhs, i, ncol, s0, s1, s2):
    """:func:`_normalize_row_body` for the block size of ``blk``: each size's is compiled
    once, with its loops unrolled."""
    if blk.shape[2] == 3:
        return _normalize_row_b3(blk, rhs, i, ncol, s0, s1, s2)
    return _normalize_row_b4(blk, rhs, i, ncol, s0, s1, s2)


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _subtract_body(blk, rhs, i, t, src, pairs, ncol, b):
    """Row i -= blk[i, t] x (the finished row ``src``), which zeroes block t of row i:
    ``pairs`` maps the slots of ``src`` to the slots of row i they land on, as
    ``(from, to)`` packed as ``10 * from + to`` (-1: none), three at most."""
    A = blk[i, t]
    for u in range(3):
        p = pairs[u]
        if p < 0:
            continue
        F = blk[src, p // 10]
        T = blk[i, p % 10]
        for r in range(b):
            for k in range(b):
                a = A[r, k]
                for c in range(b):
                    T[r, c] -= a * F[k, c]
    for r in range(b):
        for k in range(b):
            a = A[r, k]
            for q in range(ncol):
                rhs[i, r, q] -= a * rhs[src, k, q]


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _subtract_b3(blk, rhs, i, t, src, pairs, ncol):
    return _subtract_body(blk, rhs, i, t, src, pairs, ncol, 3)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _subtract_b4(blk, rhs, i, t, src, pairs, ncol):
    return _subtract_body(blk, rhs, i, t, src, pairs, ncol, 4)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _subtract(blk, rhs, i, t, src, pairs, ncol):
    """:func:`_subtract_body` for the block size of ``blk``: each size's is compiled
    once, with its loops unrolled."""
    if blk.shape[2] == 3:
        return _subtract_b3(blk, rhs, i, t, src, pairs, ncol)
    return _subtract_b4(blk, rhs, i, t, src, pairs, ncol)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _eliminate_row(blk, rhs, i, n, ncol, upper):
    """Eliminate row i's blocks right of the diagonal with the finished rows below it:
    row i + 2 (``[L2, L1]`` at columns i, i + 1) first, since that changes row i's
    block to the right, then row i + 1."""
    if upper == 2 and i + 2 < n:
        _subtract(blk, rhs, i, 4, i + 2, (2, 13, -1), ncol)
    if i + 1 < n:
        _subtract(blk, rhs, i, 3, i + 1, (1, 12, -1), ncol)


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _substitute_row_body(blk, rhs, i, ncol, b):
    """x_i = y_i - L1 x_(i-1) - L2 x_(i-2)."""
    for u in range(2):
        j = i - 1 - u
        if j < 0:
            break
        B = blk[i, 1 - u]
        for r in range(b):
            for q in range(ncol):
                acc = 0.0
                for c in range(b):
                    acc += B[r, c] * rhs[j, c, q]
                rhs[i, r, q] -= acc


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _substitute_row_b3(blk, rhs, i, ncol):
    return _substitute_row_body(blk, rhs, i, ncol, 3)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _substitute_row_b4(blk, rhs, i, ncol):
    return _substitute_row_body(blk, rhs, i, ncol, 4)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _substitute_row(blk, rhs, i, ncol):
    """:func:`_substitute_row_body` for the block size of ``blk``: each size's is compiled
    once, with its loops unrolled."""
    if blk.shape[2] == 3:
        return _substitute_row_b3(blk, rhs, i, ncol)
    return _substitute_row_b4(blk, rhs, i, ncol)


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _eliminate_down_body(blk, rhs, i, src, t_from, m, ncol, upper, b):
    """Row i -= blk[i, t_from] x (normalized row ``src``), which zeroes that block.

    The normalized row ``src`` is ``[I, U1, U2]`` at columns src, src+1, src+2; its
    U blocks land on row i's blocks t_from+1 .. t_from+upper.  Only the leading
    m x m part of the eliminated block may be nonzero (m = d for the block two to
    the left: motion rows on positions; elimination never fills it).
    """
    A = blk[i, t_from]
    for u in range(upper):
        t = t_from + 1 + u
        if t > 4:
            break
        T = blk[i, t]
        U = blk[src, 3 + u]
        # U2 (u = 1) has no tension column except in row 0 (the tail's end row
        # reaches the second segment): two blocks to the right is the tension of
        # a segment the row's node does not touch
        nc = b if (u == 0 or src == 0) else b - 1
        for r in range(m):
            for k in range(m):
                a = A[r, k]
                for c in range(nc):
                    T[r, c] -= a * U[k, c]
    for r in range(m):
        for k in range(m):
            a = A[r, k]
            for q in range(ncol):
                rhs[i, r, q] -= a * rhs[src, k, q]


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _eliminate_down_b3(blk, rhs, i, src, t_from, m, ncol, upper):
    return _eliminate_down_body(blk, rhs, i, src, t_from, m, ncol, upper, 3)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _eliminate_down_b4(blk, rhs, i, src, t_from, m, ncol, upper):
    return _eliminate_down_body(blk, rhs, i, src, t_from, m, ncol, upper, 4)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _eliminate_down(blk, rhs, i, src, t_from, m, ncol, upper):
    """:func:`_eliminate_down_body` for the block size of ``blk``: each size's is compiled
    once, with its loops unrolled."""
    if blk.shape[2] == 3:
        return _eliminate_down_b3(blk, rhs, i, src, t_from, m, ncol, upper)
    return _eliminate_down_b4(blk, rhs, i, src, t_from, m, ncol, upper)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _downward_row(blk, rhs, i, n, ncol, lower, upper):
    """The sweep from the first row down: eliminate row i's blocks left of the diagonal
    with the normalized rows above (``[I, U1, U2]``), then normalize it; returns the
    row's relative pivot (0: singular) and the size of its Schur complement."""
    b = blk.shape[2]
    if lower == 2 and i >= 2:
        _eliminate_down(blk, rhs, i, i - 2, 0, b - 1, ncol, upper)
    if i >= 1:
        _eliminate_down(blk, rhs, i, i - 1, 1, b, ncol, upper)
    return _normalize_row(blk, rhs, i, ncol, 3 if i + 1 < n else -1,
                          4 if (upper == 2 and i + 2 < n) else -1, -1)


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _backsubstitute_row_body(blk, rhs, i, n, ncol, upper, b):
    """x_i = y_i - U1 x_(i+1) - U2 x_(i+2)."""
    for u in range(upper):
        j = i + 1 + u
        if j >= n:
            break
        U = blk[i, 3 + u]
        for r in range(b):
            for q in range(ncol):
                acc = 0.0
                for c in range(b if (u == 0 or i == 0) else b - 1):
                    acc += U[r, c] * rhs[j, c, q]
                rhs[i, r, q] -= acc


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _backsubstitute_row_b3(blk, rhs, i, n, ncol, upper):
    return _backsubstitute_row_body(blk, rhs, i, n, ncol, upper, 3)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _backsubstitute_row_b4(blk, rhs, i, n, ncol, upper):
    return _backsubstitute_row_body(blk, rhs, i, n, ncol, upper, 4)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _backsubstitute_row(blk, rhs, i, n, ncol, upper):
    """:func:`_backsubstitute_row_body` for the block size of ``blk``: each size's is compiled
    once, with its loops unrolled."""
    if blk.shape[2] == 3:
        return _backsubstitute_row_b3(blk, rhs, i, n, ncol, upper)
    return _backsubstitute_row_b4(blk, rhs, i, n, ncol, upper)



@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _solve_sized(blk, rhs, n, ncol, lower, upper, b, rows, alike):
    """``rows``: None, or the arguments of :func:`.motion_rows.fused_rows_d2` / ``_d3``
    past the sweep's own, which then assemble the interior rows as they eliminate them.
    ``alike``: rows 3 .. n-4 reach ``lower`` blocks to either side."""
    d = b - 1
    if sweep_from_tail(blk, n):
        return _solve_downward(blk, rhs, n, ncol, lower, upper, b, rows, alike)
    smallest = math.inf
    # rows 2 .. n-4 of a band with the same width on either side are alike (the head's
    # end tension out of reach): their arithmetic is written out
    first, last = interior_rows(blk, n)
    interior = alike and last >= first
    bend = lower == 2
    sig_ref = 0.0
    i = n - 1
    while i >= 0:
        if interior and i == last:
            if rows is not None:
                if b == 3:
                    smallest = fused_rows_d2(blk, rhs, first, last, ncol, bend, smallest, *rows)
                else:
                    smallest = fused_rows_d3(blk, rhs, first, last, ncol, bend, smallest, *rows)
            elif b == 3:
                smallest = eliminate_rows_d2(blk, rhs, first, last, ncol, bend, smallest)
            else:
                smallest = eliminate_rows_d3(blk, rhs, first, last, ncol, bend, smallest)
            if smallest == 0.0:
                return 0.0
            # the written-out rows leave out the tension column of their normalized
            # blocks (zero) and, without bending, the block two to the left: the general
            # rows that read them see the zeros
            for k in range(first, first + 2):
                for r in range(b):
                    blk[k, 0, r, d] = 0.0
                    blk[k, 1, r, d] = 0.0
                    if not bend:
                        for c in range(d):
                            blk[k, 0, r, c] = 0.0
            i = first - 1
            continue
        _eliminate_row(blk, rhs, i, n, ncol, upper)
        p, sig = _normalize_row(blk, rhs, i, ncol, 0, 1, -1)
        if p == 0.0:
            return 0.0
        # a Schur complement that is rounding against those of the rows before it: the
        # system is singular (row 0's is the dummy tension's, 1; the head's has the
        # scale of its end condition, a small sphere's large mobility)
        if 0 < i < n - 1:
            if sig < SINGULAR * sig_ref:
                return 0.0
            sig_ref = max(sig_ref, sig)
        smallest = min(smallest, p)
        i -= 1
    i = 1
    while i < n:
        if interior and i == first:
            if b == 3:
                substitute_rows_d2(blk, rhs, first, last, ncol, bend)
            else:
                substitute_rows_d3(blk, rhs, first, last, ncol, bend)
            i = last + 1
            continue
        _substitute_row(blk, rhs, i, ncol)
        i += 1
    return smallest


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _solve_downward(blk, rhs, n, ncol, lower, upper, b, rows, alike):
    """:func:`_solve_sized` from the first row down: eliminate left of the diagonal,
    normalize to ``[I, U1, U2 | y]``, substitute back from the last row."""
    smallest = math.inf
    sig_ref = 0.0
    first, last = interior_rows(blk, n)
    interior = alike and last >= first
    i = 0
    while i < n:
        if interior and i == first:
            if rows is not None:
                if b == 3:
                    smallest = fused_downward_rows_d2(blk, rhs, first, last, ncol, lower,
                                                      smallest, *rows)
                else:
                    smallest = fused_downward_rows_d3(blk, rhs, first, last, ncol, lower,
                                                      smallest, *rows)
            elif b == 3:
                smallest = downward_rows_d2(blk, rhs, first, last, ncol, lower, smallest)
            else:
                smallest = downward_rows_d3(blk, rhs, first, last, ncol, lower, smallest)
            if smallest == 0.0:
                return 0.0
            i = last + 1
            continue
        p, sig = _downward_row(blk, rhs, i, n, ncol, lower, upper)
        if p == 0.0:
            return 0.0
        # a Schur complement that is rounding against those of the rows before it: the
        # system is singular (a straight thread whose ends fix its length leaves an exact
        # zero there, which fused multiply-adds turn into a residue of rounding)
        # (row 0's is the dummy tension's, 1)
        if sig < SINGULAR * sig_ref:
            return 0.0
        if i > 0:
            sig_ref = max(sig_ref, sig)
        smallest = min(smallest, p)
        i += 1
    i = n - 2
    while i >= 0:
        if interior and i == last:
            if b == 3:
                backsubstitute_rows_d2(blk, rhs, first, last, ncol)
            else:
                backsubstitute_rows_d3(blk, rhs, first, last, ncol)
            i = first - 1
            continue
        _backsubstitute_row(blk, rhs, i, n, ncol, upper)
        i -= 1
    return smallest


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def block_banded_solve(blk, rhs, n, ncol, lower, upper, aug):
    """Solve the block-banded system in place; the solution replaces ``rhs``.

    ``blk`` (n, 5, b, b) holds the blocks (destroyed), b = 3 or 4; ``rhs`` (n, b, 3)
    the right-hand sides, of which the first ``ncol`` (1, 2 or 3) are solved; ``lower`` /
    ``upper`` the bandwidths in blocks below and above the diagonal (1 or 2 each;
    elimination never widens the band); ``aug`` is unused scratch.  Returns a
    relative measure of the smallest pivot met (0.0: the system is singular and
    ``rhs`` is garbage).  The sizes are passed as literals to an inlined body, so
    the compiler unrolls the block loops.
    """
    return _solve_dispatch(blk, rhs, n, ncol, lower, upper, None, lower == upper)


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _solve_dispatch(blk, rhs, n, ncol, lower, upper, rows, alike):
    b = blk.shape[2]
    if b == 3:
        if ncol == 1:
            return _solve_sized(blk, rhs, n, 1, lower, upper, 3, rows, alike)
        if ncol == 2:
            return _solve_sized(blk, rhs, n, 2, lower, upper, 3, rows, alike)
        return _solve_sized(blk, rhs, n, 3, lower, upper, 3, rows, alike)
    if ncol == 1:
        return _solve_sized(blk, rhs, n, 1, lower, upper, 4, rows, alike)
    if ncol == 2:
        return _solve_sized(blk, rhs, n, 2, lower, upper, 4, rows, alike)
    return _solve_sized(blk, rhs, n, 3, lower, upper, 4, rows, alike)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def coupled_solve_assembling(blk, rhs, n, ncol, lower, rows):
    """:func:`block_banded_solve` of the step's system whose :func:`interior_rows` were
    not assembled: :func:`.motion_rows.fused_rows_d2` / ``_d3`` build each just before
    eliminating it, from ``rows`` (the nodes' geometry and coefficients; see
    :func:`filament.kernels.step.solve_coupled`).  Only the rows outside that range need
    be in ``blk`` / ``rhs``.  ``lower`` is 2 with bending, else 1: the interior rows'
    bandwidth on either side (the first row reaches two blocks to the right either way)."""
    return _solve_dispatch(blk, rhs, n, ncol, lower, 2, rows, True)


@njit(cache=True, error_model="numpy")
def tridiagonal_solve(lower, diag, upper, rhs, cprime):
    """Thomas algorithm for the columns of ``rhs`` (n, k); ``cprime`` scratch (n,).

    Row i: ``lower[i] x[i-1] + diag[i] x[i] + upper[i] x[i+1] = rhs[i]``.
    """
    n = diag.shape[0]
    ncol = rhs.shape[1]
    ib = 1.0 / diag[0]
    cprime[0] = upper[0] * ib
    for k in range(ncol):
        rhs[0, k] *= ib
    for i in range(1, n):
        ib = 1.0 / (diag[i] - lower[i] * cprime[i - 1])
        cprime[i] = upper[i] * ib
        for k in range(ncol):
            rhs[i, k] = (rhs[i, k] - lower[i] * rhs[i - 1, k]) * ib
    for i in range(n - 2, -1, -1):
        for k in range(ncol):
            rhs[i, k] -= cprime[i] * rhs[i + 1, k]
