"""Derivatives and geometry of a known shape on the grid (SPEC section 1; grid.py).

Pure functions of arrays: the stencils of :mod:`filament.grid` applied to a
centreline, the unit directions of its segments and the unit tangents at its
nodes, and the checks a step makes on a shape (non-finite entries, segment lengths).
"""
import math

from numba import njit


@njit(cache=True, error_model="numpy")
def shape_derivatives(X, h, W, d1, d2, d3, d4, order=4):
    """x_s .. x_ssss of a known shape at every node (one-sided next to the ends).

    ``order = 2`` computes only x_s and x_ss (all a thread without bending needs).
    The interior stencils run over the flattened (C-ordered) arrays, where node
    i +- 1 is entry k +- d, through views shifted so that every index is the loop
    variable itself: an index like ``k - d`` or even ``k + d`` makes numba test for
    Python's negative wrap-around, which keeps the loop scalar (3x slower here).
    """
    N, d = X.shape
    n = (N - 4) * d        # entry j of a view starting at 2d is interior node j // d + 2
    x = X.reshape(-1)
    xm2 = x
    xm1 = x[d:]
    x0 = x[2 * d:]
    xp1 = x[3 * d:]
    xp2 = x[4 * d:]
    f1 = d1.reshape(-1)[2 * d:]
    f2 = d2.reshape(-1)[2 * d:]
    f3 = d3.reshape(-1)[2 * d:]
    f4 = d4.reshape(-1)[2 * d:]
    i2h = 0.5 / h
    ih2 = 1.0 / (h * h)
    i2h3 = 0.5 / (h * h * h)
    ih4 = 1.0 / (h * h * h * h)
    for j in range(n):
        f1[j] = (xp1[j] - xm1[j]) * i2h
        f2[j] = (xp1[j] - 2.0 * x0[j] + xm1[j]) * ih2
    if order > 2:
        for j in range(n):
            f3[j] = (xp2[j] - 2.0 * xp1[j] + 2.0 * xm1[j] - xm2[j]) * i2h3
            f4[j] = (xp2[j] - 4.0 * xp1[j] + 6.0 * x0[j] - 4.0 * xm1[j] + xm2[j]) * ih4
    for i in (0, 1, N - 2, N - 1):
        if i < 2:
            p = i
            sgn = 1.0
        else:
            p = N - 1 - i
            sgn = -1.0
        for a in range(d):
            acc1 = 0.0
            acc2 = 0.0
            acc3 = 0.0
            acc4 = 0.0
            for j in range(6):
                xj = X[j, a] if i < 2 else X[N - 1 - j, a]
                acc1 += W[p, 1, j] * xj
                acc2 += W[p, 2, j] * xj
                acc3 += W[p, 3, j] * xj
                acc4 += W[p, 4, j] * xj
            d1[i, a] = sgn * acc1 * (2.0 * i2h)
            d2[i, a] = acc2 * ih2
            d3[i, a] = sgn * acc3 * (2.0 * i2h3)
            d4[i, a] = acc4 * ih4


@njit(cache=True, error_model="numpy", inline="always")
def bdf_history(x, xp, idt, first, ha, hb):
    """The known part of the BDF derivative: x^n/dt (BDF1) or (ha x^n - hb x^(n-1))/dt
    (BDF2; equal steps: ha = 2, hb = 1/2).

    ``idt`` is 1/dt (a multiplication per entry instead of a division)."""
    return x * idt if first else (ha * x - hb * xp) * idt


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _nonfinite_sum(x):
    acc = 0.0
    for k in range(x.shape[0]):
        acc += x[k] * 0.0
    return acc


@njit(cache=True, error_model="numpy")
def first_nonfinite(X):
    """Index of the first node with a non-finite coordinate, or -1."""
    # x * 0 is 0 for every finite x and NaN otherwise: a branch-free sum finds out
    # whether to search (reassociating it cannot hide a NaN)
    if _nonfinite_sum(X.reshape(-1)) == 0.0:
        return -1
    for i in range(X.shape[0]):
        for a in range(X.shape[1]):
            if not math.isfinite(X[i, a]):
                return i
    return -1


@njit(cache=True, error_model="numpy")
def segment_extremes(X):
    """Smallest and largest squared segment length |x_(i+1) - x_i|^2 of a polyline."""
    N, d = X.shape
    nxt = X[1:]
    smax = 0.0
    smin = math.inf
    for i in range(N - 1):
        acc = 0.0
        for a in range(d):
            dx = nxt[i, a] - X[i, a]
            acc += dx * dx
        smax = max(smax, acc)
        smin = min(smin, acc)
    return smin, smax


@njit(cache=True, error_model="numpy")
def largest_turn(X):
    """The largest angle (rad) between neighbouring segments of a polyline, and the node
    where it turns by it (0 and 0 for fewer than three nodes).

    The node is found by the smallest cosine ``a.b / (|a| |b|)`` (one square root a
    node); the angle there is ``atan2(|a x b|, a.b)``, accurate also for small turns."""
    N, d = X.shape
    worst = 2.0
    node = 0
    for i in range(1, N - 1):
        dot = 0.0
        a2 = 0.0
        b2 = 0.0
        for k in range(d):
            a = X[i, k] - X[i - 1, k]
            b = X[i + 1, k] - X[i, k]
            dot += a * b
            a2 += a * a
            b2 += b * b
        c = dot / math.sqrt(a2 * b2) if a2 * b2 > 0.0 else -1.0
        if c < worst:
            worst = c
            node = i
    if node == 0:
        return 0.0, 0
    # at that node, with scalars only (no temporary arrays to compile or allocate)
    i = node
    a0 = X[i, 0] - X[i - 1, 0]
    a1 = X[i, 1] - X[i - 1, 1]
    b0 = X[i + 1, 0] - X[i, 0]
    b1 = X[i + 1, 1] - X[i, 1]
    if d == 2:
        dot = a0 * b0 + a1 * b1
        cross = abs(a0 * b1 - a1 * b0)
    else:
        az = X[i, 2] - X[i - 1, 2]
        bz = X[i + 1, 2] - X[i, 2]
        dot = a0 * b0 + a1 * b1 + az * bz
        c0 = a1 * bz - az * b1
        c1 = az * b0 - a0 * bz
        c2 = a0 * b1 - a1 * b0
        cross = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    return math.atan2(cross, dot), node


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _directions(X, seg, tang, inv, d):
    """:func:`directions_and_tangents` for a literal ``d``.  Each normalisation is three
    loops (squared lengths, their inverse square roots, the scaling) so that the middle
    one, the costly one, runs on packed vectors."""
    N = X.shape[0]
    for j in range(N - 1):
        acc = 0.0
        for a in range(d):
            v = X[j + 1, a] - X[j, a]
            seg[j, a] = v
            acc += v * v
        inv[j] = acc
    for j in range(N - 1):
        inv[j] = 1.0 / math.sqrt(inv[j])
    for j in range(N - 1):
        for a in range(d):
            seg[j, a] *= inv[j]
    # the bisector of two unit vectors is the normalised central difference of an evenly
    # spaced polyline to second order, and stays defined on a sharp kink
    for k in range(1, N - 1):
        acc = 0.0
        for a in range(d):
            v = seg[k - 1, a] + seg[k, a]
            tang[k, a] = v
            acc += v * v
        inv[k] = acc
    for k in range(1, N - 1):
        acc = inv[k]
        inv[k] = 1.0 / math.sqrt(acc) if acc > 0.0 else 0.0
    for k in range(1, N - 1):
        for a in range(d):
            tang[k, a] *= inv[k]
    for a in range(d):
        tang[0, a] = seg[0, a]
        tang[N - 1, a] = seg[N - 2, a]


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def directions_and_tangents(X, seg, tang, inv):
    """``seg[j]``: unit vector of segment j (nodes j -> j+1), j = 0 .. N-2; ``tang[i]``:
    unit tangent at node i, the bisector of its two segments (an end: its segment).
    ``inv`` (N,) is scratch."""
    if X.shape[1] == 2:
        _directions(X, seg, tang, inv, 2)
    else:
        _directions(X, seg, tang, inv, 3)
