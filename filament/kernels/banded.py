"""Banded linear solvers (numba): O(n) work and no allocation.

* :func:`tridiagonal_solve`: Thomas algorithm, from both ends, for three
  right-hand sides that share one matrix (the tension equation and its two end
  responses; the bending-free position solve).
* :func:`block_penta_solve2`: block LU without pivoting of a block pentadiagonal
  matrix with 2 x 2 blocks, ``B[i, t]`` the block at (i, i + t - 2) (the planar
  bending solve).
* :func:`bending_solve3`: the 3-D bending solve, the interior blocks formed on the
  fly from nine numbers per row.

The end nodes that would widen the band are condensed out by the caller, which
leaves matrices dominated by their diagonal blocks ``c0 I + 6 E/(eta h^4) M``.
"""
import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def tridiagonal_solve(lower, diag, upper, rhs, cprime):
    """Solve in place the three columns of ``rhs`` (n, 3); ``cprime`` is scratch (n,).

    Row i: ``lower[i] x[i-1] + diag[i] x[i] + upper[i] x[i+1] = rhs[i]``.  Callers
    with fewer right-hand sides leave the spare columns at zero.

    Eliminates from both ends towards the middle ("burn at both ends"): the two
    sweeps are independent recurrences, so the processor overlaps their division
    chains, which bound the one-ended Thomas algorithm (2.4x faster at n = 1024).
    Same stability (no pivoting: the callers' matrices are diagonally dominant).
    """
    if diag.shape[0] == 1:
        for k in range(3):
            rhs[0, k] /= diag[0]
        return
    n = diag.shape[0]
    top = n // 2
    ib = 1.0 / diag[0]
    ci = upper[0] * ib
    cprime[0] = ci
    a0 = rhs[0, 0] * ib
    a1 = rhs[0, 1] * ib
    a2 = rhs[0, 2] * ib
    rhs[0, 0] = a0
    rhs[0, 1] = a1
    rhs[0, 2] = a2
    jb = 1.0 / diag[n - 1]
    cj = lower[n - 1] * jb
    cprime[n - 1] = cj
    b0 = rhs[n - 1, 0] * jb
    b1 = rhs[n - 1, 1] * jb
    b2 = rhs[n - 1, 2] * jb
    rhs[n - 1, 0] = b0
    rhs[n - 1, 1] = b1
    rhs[n - 1, 2] = b2
    for i in range(1, top):
        j = n - 1 - i
        li = lower[i]
        uj = upper[j]
        ib = 1.0 / (diag[i] - li * ci)
        jb = 1.0 / (diag[j] - uj * cj)
        ci = upper[i] * ib
        cj = lower[j] * jb
        cprime[i] = ci
        cprime[j] = cj
        a0 = (rhs[i, 0] - li * a0) * ib
        a1 = (rhs[i, 1] - li * a1) * ib
        a2 = (rhs[i, 2] - li * a2) * ib
        b0 = (rhs[j, 0] - uj * b0) * jb
        b1 = (rhs[j, 1] - uj * b1) * jb
        b2 = (rhs[j, 2] - uj * b2) * jb
        rhs[i, 0] = a0
        rhs[i, 1] = a1
        rhs[i, 2] = a2
        rhs[j, 0] = b0
        rhs[j, 1] = b1
        rhs[j, 2] = b2
    if n - top > top:
        j = top
        uj = upper[j]
        jb = 1.0 / (diag[j] - uj * cj)
        cj = lower[j] * jb
        cprime[j] = cj
        b0 = (rhs[j, 0] - uj * b0) * jb
        b1 = (rhs[j, 1] - uj * b1) * jb
        b2 = (rhs[j, 2] - uj * b2) * jb
        rhs[j, 0] = b0
        rhs[j, 1] = b1
        rhs[j, 2] = b2
    a = top - 1
    b = top
    det = 1.0 / (1.0 - ci * cj)
    a0 = (a0 - ci * b0) * det
    a1 = (a1 - ci * b1) * det
    a2 = (a2 - ci * b2) * det
    b0 = b0 - cj * a0
    b1 = b1 - cj * a1
    b2 = b2 - cj * a2
    rhs[a, 0] = a0
    rhs[a, 1] = a1
    rhs[a, 2] = a2
    rhs[b, 0] = b0
    rhs[b, 1] = b1
    rhs[b, 2] = b2
    for t in range(n - 1 - b):
        j = b + 1 + t
        cj = cprime[j]
        b0 = rhs[j, 0] - cj * b0
        b1 = rhs[j, 1] - cj * b1
        b2 = rhs[j, 2] - cj * b2
        rhs[j, 0] = b0
        rhs[j, 1] = b1
        rhs[j, 2] = b2
        i = a - 1 - t
        if i >= 0:
            ci = cprime[i]
            a0 = rhs[i, 0] - ci * a0
            a1 = rhs[i, 1] - ci * a1
            a2 = rhs[i, 2] - ci * a2
            rhs[i, 0] = a0
            rhs[i, 1] = a1
            rhs[i, 2] = a2


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _ld3(B, i, t):
    return (B[i, t, 0, 0], B[i, t, 0, 1], B[i, t, 0, 2],
            B[i, t, 1, 0], B[i, t, 1, 1], B[i, t, 1, 2],
            B[i, t, 2, 0], B[i, t, 2, 1], B[i, t, 2, 2])

@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _mm3(a, b):
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
            a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
            a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
            a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])

@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _inv3(a):
    c00 = a[4] * a[8] - a[5] * a[7]
    c01 = a[5] * a[6] - a[3] * a[8]
    c02 = a[3] * a[7] - a[4] * a[6]
    r = 1.0 / (a[0] * c00 + a[1] * c01 + a[2] * c02)
    return (c00 * r, (a[2] * a[7] - a[1] * a[8]) * r, (a[1] * a[5] - a[2] * a[4]) * r,
            c01 * r, (a[0] * a[8] - a[2] * a[6]) * r, (a[2] * a[3] - a[0] * a[5]) * r,
            c02 * r, (a[1] * a[6] - a[0] * a[7]) * r, (a[0] * a[4] - a[1] * a[3]) * r)

@njit(cache=True, error_model="numpy")
def _mul2(a00, a01, a10, a11, b00, b01, b10, b11):
    return (a00 * b00 + a01 * b10, a00 * b01 + a01 * b11,
            a10 * b00 + a11 * b10, a10 * b01 + a11 * b11)


@njit(cache=True, error_model="numpy")
def block_penta_solve2(B, rhs, n, inv):
    """Solve in place, 2 x 2 blocks written out (planar threads); ``inv`` (n, 2, 2) scratch."""
    for i in range(n):
        a00, a01, a10, a11 = B[i, 2, 0, 0], B[i, 2, 0, 1], B[i, 2, 1, 0], B[i, 2, 1, 1]
        det = a00 * a11 - a01 * a10
        i00, i01, i10, i11 = a11 / det, -a01 / det, -a10 / det, a00 / det
        inv[i, 0, 0] = i00
        inv[i, 0, 1] = i01
        inv[i, 1, 0] = i10
        inv[i, 1, 1] = i11
        u300, u301, u310, u311 = B[i, 3, 0, 0], B[i, 3, 0, 1], B[i, 3, 1, 0], B[i, 3, 1, 1]
        u400, u401, u410, u411 = B[i, 4, 0, 0], B[i, 4, 0, 1], B[i, 4, 1, 0], B[i, 4, 1, 1]
        r0, r1 = rhs[i, 0], rhs[i, 1]
        for r in range(1, 3):
            j = i + r
            if j >= n:
                break
            t = 2 - r
            l00, l01, l10, l11 = _mul2(B[j, t, 0, 0], B[j, t, 0, 1], B[j, t, 1, 0], B[j, t, 1, 1],
                                       i00, i01, i10, i11)
            # row j: blocks at columns i+1 (index t+1) and i+2 (index t+2)
            if i + 1 < n:
                m00, m01, m10, m11 = _mul2(l00, l01, l10, l11, u300, u301, u310, u311)
                B[j, t + 1, 0, 0] -= m00
                B[j, t + 1, 0, 1] -= m01
                B[j, t + 1, 1, 0] -= m10
                B[j, t + 1, 1, 1] -= m11
            if i + 2 < n:
                m00, m01, m10, m11 = _mul2(l00, l01, l10, l11, u400, u401, u410, u411)
                B[j, t + 2, 0, 0] -= m00
                B[j, t + 2, 0, 1] -= m01
                B[j, t + 2, 1, 0] -= m10
                B[j, t + 2, 1, 1] -= m11
            rhs[j, 0] -= l00 * r0 + l01 * r1
            rhs[j, 1] -= l10 * r0 + l11 * r1
    for i in range(n - 1, -1, -1):
        v0, v1 = rhs[i, 0], rhs[i, 1]
        if i + 1 < n:
            x0, x1 = rhs[i + 1, 0], rhs[i + 1, 1]
            v0 -= B[i, 3, 0, 0] * x0 + B[i, 3, 0, 1] * x1
            v1 -= B[i, 3, 1, 0] * x0 + B[i, 3, 1, 1] * x1
        if i + 2 < n:
            x0, x1 = rhs[i + 2, 0], rhs[i + 2, 1]
            v0 -= B[i, 4, 0, 0] * x0 + B[i, 4, 0, 1] * x1
            v1 -= B[i, 4, 1, 0] * x0 + B[i, 4, 1, 1] * x1
        rhs[i, 0] = inv[i, 0, 0] * v0 + inv[i, 0, 1] * v1
        rhs[i, 1] = inv[i, 1, 0] * v0 + inv[i, 1, 1] * v1


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _sub33(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3], a[4] - b[4],
            a[5] - b[5], a[6] - b[6], a[7] - b[7], a[8] - b[8])


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _ld33(A, i):
    return (A[i, 0, 0], A[i, 0, 1], A[i, 0, 2], A[i, 1, 0], A[i, 1, 1], A[i, 1, 2],
            A[i, 2, 0], A[i, 2, 1], A[i, 2, 2])


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _mv3(a, x0, x1, x2):
    return (a[0] * x0 + a[1] * x1 + a[2] * x2,
            a[3] * x0 + a[4] * x1 + a[5] * x2,
            a[6] * x0 + a[7] * x1 + a[8] * x2)


#: rows of the 3-D bending system within this many of an end are stored as blocks
EDGE_ROWS = 3


@njit(cache=True, error_model="numpy")
def _scaled(c, a):
    return (c * a[0], c * a[1], c * a[2], c * a[3], c * a[4], c * a[5], c * a[6], c * a[7],
            c * a[8])


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def bending_block(blk, coef, q, j, t, n):
    """Block (j, j + t - 2) of the 3-D bending system.

    Rows within EDGE_ROWS of an end are stored in ``blk`` (the end conditions and
    their condensation change them).  An interior row has been multiplied by the
    inverse mobility ``G_j = M_j^-1``, which makes its fourth-derivative part
    isotropic: the block is ``cm_t G_j + c4_t q I`` with ``(cm_1, cm_2, cm_3) =
    coef[j, 0:3]`` (the second-order stencil), ``c4`` the x_ssss stencil (1, -4, 6,
    -4, 1) and the symmetric ``G_j`` in ``coef[j, 3:9]`` (xx, yy, zz, xy, xz, yz).
    """
    if j < EDGE_ROWS or j >= n - EDGE_ROWS:
        return _ld3(blk, j, t)
    c4q = q * (1.0 if (t == 0 or t == 4) else (6.0 if t == 2 else -4.0))
    cm = coef[j, t - 1] if (t >= 1 and t <= 3) else 0.0
    gxy = cm * coef[j, 6]
    gxz = cm * coef[j, 7]
    gyz = cm * coef[j, 8]
    return (c4q + cm * coef[j, 3], gxy, gxz,
            gxy, c4q + cm * coef[j, 4], gyz,
            gxz, gyz, c4q + cm * coef[j, 5])


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def bending_solve3(blk, coef, q, rhs, n, inv, upper):
    """Solve the 3-D bending system in place (block LU without pivoting).

    The elimination of :func:`block_penta_solve2` for 3 x 3 blocks, written out on
    tuples of scalars (kept in registers, fused multiply-adds allowed), with three
    savings over a stored-block LU: the interior blocks are formed on the fly from
    nine numbers per row (:func:`bending_block`) instead of being stored (45); the
    two rows below the pivot that the elimination modifies are carried in registers;
    and in the rows scaled by their inverse mobility the outermost blocks are ``q I``,
    which turns four of the six 3 x 3 products per row into scalings.  ``inv`` and
    ``upper`` (n, 3, 3) are scratch: the inverted pivots and the modified first upper
    blocks, kept for the back substitution.  74 -> 41 ns per node at n = 1024 against
    the stored-block loop form.
    """
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    diag = bending_block(blk, coef, q, 0, 2, n)
    up1 = bending_block(blk, coef, q, 0, 3, n)
    next_lo = bending_block(blk, coef, q, 1, 1, n)      # row i+1, column i
    next_diag = bending_block(blk, coef, q, 1, 2, n)    # row i+1, column i+1
    for i in range(n):
        w = _inv3(diag)
        for c in range(9):
            inv[i, c // 3, c % 3] = w[c]
            upper[i, c // 3, c % 3] = up1[c]
        scaled_i = EDGE_ROWS <= i < n - EDGE_ROWS           # block (i, i+2) is q I
        scaled_k = EDGE_ROWS <= i + 2 < n - EDGE_ROWS       # block (i+2, i) is q I
        u1 = up1
        u2 = bending_block(blk, coef, q, i, 4, n) if (i + 2 < n and not scaled_i) else zero
        r0 = rhs[i, 0]
        r1 = rhs[i, 1]
        r2 = rhs[i, 2]
        if i + 1 < n:
            l = _mm3(next_lo, w)
            diag = _sub33(next_diag, _mm3(l, u1))
            if i + 2 < n:
                b13 = bending_block(blk, coef, q, i + 1, 3, n)
                up1 = _sub33(b13, _scaled(q, l) if scaled_i else _mm3(l, u2))
            else:
                up1 = zero
            y = _mv3(l, r0, r1, r2)
            rhs[i + 1, 0] -= y[0]
            rhs[i + 1, 1] -= y[1]
            rhs[i + 1, 2] -= y[2]
        if i + 2 < n:
            b21 = bending_block(blk, coef, q, i + 2, 1, n)
            b22 = bending_block(blk, coef, q, i + 2, 2, n)
            if scaled_k:
                # l = q w: its products are w u1 (one 3 x 3 product) and w u2
                next_lo = _sub33(b21, _scaled(q, _mm3(w, u1)))
                if scaled_i:
                    next_diag = _sub33(b22, _scaled(q * q, w))
                else:
                    next_diag = _sub33(b22, _scaled(q, _mm3(w, u2)))
                y = _mv3(w, q * r0, q * r1, q * r2)
            else:
                l = _mm3(bending_block(blk, coef, q, i + 2, 0, n), w)
                next_lo = _sub33(b21, _mm3(l, u1))
                next_diag = _sub33(b22, _mm3(l, u2) if not scaled_i else _scaled(q, l))
                y = _mv3(l, r0, r1, r2)
            rhs[i + 2, 0] -= y[0]
            rhs[i + 2, 1] -= y[1]
            rhs[i + 2, 2] -= y[2]
    x0 = 0.0
    x1 = 0.0
    x2 = 0.0   # x_(i+1)
    y0 = 0.0
    y1 = 0.0
    y2 = 0.0   # x_(i+2)
    for i in range(n - 1, -1, -1):
        v0 = rhs[i, 0]
        v1 = rhs[i, 1]
        v2 = rhs[i, 2]
        if i + 1 < n:
            u = _mv3(_ld33(upper, i), x0, x1, x2)
            v0 -= u[0]
            v1 -= u[1]
            v2 -= u[2]
        if i + 2 < n:
            if EDGE_ROWS <= i < n - EDGE_ROWS:
                v0 -= q * y0
                v1 -= q * y1
                v2 -= q * y2
            else:
                u = _mv3(_ld3(blk, i, 4), y0, y1, y2)
                v0 -= u[0]
                v1 -= u[1]
                v2 -= u[2]
        y0 = x0
        y1 = x1
        y2 = x2
        x = _mv3(_ld33(inv, i), v0, v1, v2)
        x0 = x[0]
        x1 = x[1]
        x2 = x[2]
        rhs[i, 0] = x0
        rhs[i, 1] = x1
        rhs[i, 2] = x2
