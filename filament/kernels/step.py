"""One time step of the full filament model (SPEC section 1), compiled.

Method (documented in docs/theory.md): linearly implicit BDF2 ("SBDF2",
Tornberg & Shelley 2004 style) on the rescaled grid.

1. Extrapolate the shape ``X* = 2X^n - X^(n-1)`` and the stored thread.
2. Tension from the line-tension equation on ``X*`` (tridiagonal, second order),
   with the penalty ``x_s.x_st = gamma/dt (1 - |x_s|^2)`` that keeps the length.
   The end values follow from the end conditions: T = 0 at a free end, zero
   tangential velocity at a pinned end or bead, and at a skein the peel law
   ``T = alpha V^m`` with ``V`` tied to the end tension by the kinematic
   condition -- a monotone scalar root (the reduced models' peel root).
3. Positions from one linear solve at ``t^(n+1)`` in which every derivative term
   is implicit with frozen coefficients: tension ``(1+2d) T x_ss + 2 T_s x_s``,
   label advection ``x_s ds/dt``, and bending ``E M x_ssss`` with
   ``M = (1+2d) I + (1-2d) s s``.  The flow is explicit (extrapolated).  A sphere's
   bending force enters its row implicitly, so a shrinking skein (mobility
   ``1/(6 pi mu R)`` growing without bound) stays stable.
4. Stored thread and labels by the same BDF2 formula with the extrapolated peel
   speeds, so ``L = L0 + released`` holds to round-off.

The first step after a start or an end-condition change is BDF1 (backward Euler).
"""
import math

import numpy as np
from numba import njit

from ..reduced.peel import peel_speed_scalar
from .banded import EDGE_ROWS, bending_solve3, block_penta_solve2, tridiagonal_solve
from .flow import evaluate_flow

END_FREE = 0
END_PINNED = 1
END_BEAD = 2
END_SKEIN = 3
END_SKEIN_PINNED = 4

# --- indices into the parameter vector ``par``
P_MU, P_R, P_E, P_L0, P_DT, P_GAMMA, P_NEGTOL = 0, 1, 2, 3, 4, 5, 6
P_ALPHA, P_M, P_R0, P_STORED = 7, 9, 11, 13   # each two entries: tail, head
P_LMAX = 15
P_ORDER1 = 16   # 1: backward Euler every step (the first-order integrator)
P_PROJTOL = 17  # project onto |segment| = h when the length error exceeds this (0: never)
P_CORRECTOR = 18  # 1: a second pass with the tension of the predicted shape
P_DT_RUN = 19     # the run's step, numerics.dt (P_DT is smaller while sub-stepping)
P_SAWTOOTH = 20   # numerics.sawtooth_damping (0: off; threads without bending only)
N_PAR = 21

# --- indices into the state scalars ``sc``
S_T, S_STEPS, S_FIRST, S_SUB = 0, 1, 2, 3   # S_SUB: 1 once sub-stepping to depletion
N_SC = 4

# --- indices into the diagnostics ``diag``
D_MAXLENERR, D_MINT, D_MAXT, D_T50, D_TDEP0, D_TDEP1, D_CLAMPS, D_LENERR = 0, 1, 2, 3, 4, 5, 6, 7
D_ITER, D_BADNODE, D_BADQTY, D_DEFECT, D_BADVAL = 8, 9, 10, 11, 12
N_DIAG = 13
#: a step whose segments change length by more than this (before the projection)
#: is refused as a blow-up: the shape moved too far in one step
MAX_DEFECT = 0.25

# --- step status
ST_OK, ST_DEPLETED, ST_BLOWUP, ST_ILLPOSED, ST_SINGULAR = 0, 1, 2, 3, 4

# quantities named in a blow-up diagnostic (D_BADQTY)
BAD_TENSION, BAD_PEEL, BAD_POSITION, BAD_STEP = 1.0, 2.0, 3.0, 4.0


@njit(cache=True, error_model="numpy")
def slenderness(r, L):
    """delta = -1 / log(eps^2 e), eps = r / L (eq:delta)."""
    eps = r / L
    return -1.0 / (2.0 * math.log(eps) + 1.0)


NEAR_STEPS = 4.0
#: sub-step the whole steps that come within SUB_TRIGGER steps of a depletion ...
SUB_TRIGGER = 32.0
#: ... into this many
SUBSTEPS = 32


@njit(cache=True, error_model="numpy")
def depletion_power(code, m):
    """p in l ~ (t_dep - t)^p near depletion, or 0 when a skein never depletes.

    A held skein keeps releasing at a finite speed (p = 1); a free one is slowed by
    its vanishing sphere, V ~ R^(1/m), so p = 3m/(3m - 1), finite only for m > 1/3.
    """
    if code == END_SKEIN_PINNED:
        return 1.0
    if code == END_SKEIN and m > 1.0 / 3.0:
        return 3.0 * m / (3.0 * m - 1.0)
    return 0.0


@njit(cache=True, error_model="numpy")
def extrapolate_stored(code, m, l_now, l_prev):
    """Stored thread at t^(n+1) extrapolated linearly in the smooth variable l^(1/p).

    Linear extrapolation of l itself is badly off near depletion, where l ~ tau^3
    (m = 1/2): it made the sphere too small and delayed depletion by a few steps.
    """
    pw = depletion_power(code, m)
    if pw <= 1.0 or l_now <= 0.0:
        return 2.0 * l_now - l_prev
    qn = l_now ** (1.0 / pw)
    qp = l_prev ** (1.0 / pw)
    q = 2.0 * qn - qp
    return q ** pw if q > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def skein_radius(R0, remaining, stored):
    """R = R0 (l_remaining / l_stored)^(1/3) (eq:RfromL with eq:Lmax)."""
    if remaining <= 0.0:
        return 0.0
    return R0 * (remaining / stored) ** (1.0 / 3.0)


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
def bdf_history(x, xp, idt, first):
    """The known part of the BDF derivative: x^n/dt (BDF1) or (2x^n - x^(n-1)/2)/dt (BDF2).

    ``idt`` is 1/dt (a multiplication per entry instead of a division)."""
    return x * idt if first else (2.0 * x - 0.5 * xp) * idt


@njit(cache=True, error_model="numpy", inline="always")
def row_norm(A, i, d):
    """|A[i, :d]| (the length of x_s at a node, to make its unit tangent)."""
    acc = 0.0
    for a in range(d):
        acc += A[i, a] * A[i, a]
    return math.sqrt(acc)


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
def _end_peel(alpha, m, W, B):
    """Peel speed and end tension from ``V = W - B T`` and ``T = alpha V^m`` (V >= 0)."""
    V = peel_speed_scalar(alpha, m, 1.0 / B, W)
    return V, (W - V) / B


@njit(cache=True, error_model="numpy")
def solve_end_tensions(kind, A, K, Vtarget, alpha, m, Tguess, Tend, Vend):
    """End tensions and peel speeds from the end conditions.

    ``kind[e]``: 0 = tension fixed at 0 (free), 1 = prescribed speed
    ``V_e = Vtarget[e]`` (0 for a pinned end or a bead), 2 = peel law, 3 = free
    (T = 0) but releasing at ``Vtarget[e]`` (a skein whose sphere has vanished).
    The end velocity is ``V_e = A_e + K[e, 0] T_0 + K[e, 1] T_1``.  Returns the
    number of Gauss-Seidel sweeps used (two peeling ends only).
    """
    n_peel = int(kind[0] == 2) + int(kind[1] == 2)
    Vend[0] = Vtarget[0] if (kind[0] == 1 or kind[0] == 3) else 0.0
    Vend[1] = Vtarget[1] if (kind[1] == 1 or kind[1] == 3) else 0.0
    if n_peel == 0:
        # rows: free -> T_e = 0; prescribed -> A_e + K_e0 T0 + K_e1 T1 = Vtarget_e
        a00, a01, b0 = 1.0, 0.0, 0.0
        a10, a11, b1 = 0.0, 1.0, 0.0
        if kind[0] == 1:
            a00, a01, b0 = K[0, 0], K[0, 1], Vtarget[0] - A[0]
        if kind[1] == 1:
            a10, a11, b1 = K[1, 0], K[1, 1], Vtarget[1] - A[1]
        det = a00 * a11 - a01 * a10
        Tend[0] = (b0 * a11 - a01 * b1) / det
        Tend[1] = (a00 * b1 - a10 * b0) / det
        return 0
    if n_peel == 1:
        e = 0 if kind[0] == 2 else 1
        o = 1 - e
        p = 0.0
        q = 0.0
        if kind[o] == 1:
            p = (Vtarget[o] - A[o]) / K[o, o]
            q = -K[o, e] / K[o, o]
        W = A[e] + K[e, o] * p
        B = -(K[e, e] + K[e, o] * q)
        V, T = _end_peel(alpha[e], m[e], W, B)
        Tend[e] = T
        Vend[e] = V
        Tend[o] = p + q * T
        return 0
    # two skeins: Gauss-Seidel on the two scalar peel roots (each monotone)
    T0 = Tguess[0]
    T1 = Tguess[1]
    it = 0
    for it in range(1, 2001):
        V0, T0n = _end_peel(alpha[0], m[0], A[0] + K[0, 1] * T1, -K[0, 0])
        V1, T1n = _end_peel(alpha[1], m[1], A[1] + K[1, 0] * T0n, -K[1, 1])
        change = abs(T0n - T0) + abs(T1n - T1)
        scale = abs(T0n) + abs(T1n) + 1e-300
        T0 = T0n
        T1 = T1n
        Vend[0] = V0
        Vend[1] = V1
        if change <= 1e-15 * scale:
            break
    Tend[0] = T0
    Tend[1] = T1
    return it


@njit(cache=True, error_model="numpy")
def sawtooth_correction(X, h, rate, rhs, work):
    """Add to ``rhs`` the velocity that relaxes the sawtooth part of the segment lengths.

    Node tensions cannot act on an odd-even pattern of segment lengths: the tangential
    velocity uses the wide central T_s and the penalty sees the two segments at a node
    together, so without bending an error fed in at a held end grows unchecked
    (docs/stability.md).  With ``c_j = (|e_j|^2/h^2 - 1)/2`` (the relative length
    error of segment j to first order), its high-pass part ``(2 c_j - c_(j-1) -
    c_(j+1))/4`` -- a pure odd-even pattern passes whole, a smooth error only at O(h^2)
    -- shortens or lengthens segment j at ``rate`` (1/s) by moving its two nodes along
    it, equally and oppositely (no net motion).
    """
    N, d = X.shape
    nxt = X[1:]
    ihh = 1.0 / (h * h)
    for j in range(N - 1):
        acc = 0.0
        for a in range(d):
            dx = nxt[j, a] - X[j, a]
            acc += dx * dx
        work[j] = 0.5 * (acc * ihh - 1.0)
    for j in range(N - 1):
        cm = work[j - 1] if j > 0 else work[j]
        cp = work[j + 1] if j < N - 2 else work[j]
        f = 0.125 * rate * (2.0 * work[j] - cm - cp)
        for a in range(d):
            v = f * (nxt[j, a] - X[j, a])
            rhs[j, a] += v
            rhs[j + 1, a] -= v


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def tension_rows(Xs, d1, d2, d3, d4, J3, tri_l, tri_d, tri_u, tri_rhs, eta, gam, E, delta, h):
    """Rows 1 .. N-2 of the line-tension equation (SPEC section 1, step 2).

    ``2 T_ss - (1+2d)|x_ss|^2 T = -eta x_s.(grad u) x_s - E((7+2d) x_ss.x_ssss
    + 6 |x_sss|^2) + eta gamma (1 - |segments|^2 / h^2)`` in the unknowns T_1 ..
    T_(N-2); the three right-hand-side columns are the particular solution and the
    responses to unit end tensions (set by the caller).  Shifted views keep every
    index the loop variable (see shape_derivatives); the 3-D loop is written out.
    """
    N, d = Xs.shape
    n_in = N - 2
    bend = E > 0.0
    off = 2.0 / (h * h)
    ihh = 1.0 / (h * h)
    bend7 = E * (7.0 + 2.0 * delta)
    bend6 = E * 6.0
    iso = 1.0 + 2.0 * delta
    # interior node i = k + 1
    xsm = Xs
    xs0 = Xs[1:]
    xsp = Xs[2:]
    s1 = d1[1:]
    s2 = d2[1:]
    s3 = d3[1:]
    s4 = d4[1:]
    jac = J3[1:]
    if d == 3:
        for k in range(n_in):
            sx = s1[k, 0]
            sy = s1[k, 1]
            sz = s1[k, 2]
            xs_us = (sx * (jac[k, 0, 0] * sx + jac[k, 0, 1] * sy + jac[k, 0, 2] * sz)
                     + sy * (jac[k, 1, 0] * sx + jac[k, 1, 1] * sy + jac[k, 1, 2] * sz)
                     + sz * (jac[k, 2, 0] * sx + jac[k, 2, 1] * sy + jac[k, 2, 2] * sz))
            seg2 = 0.0
            for a in range(3):
                dp = xsp[k, a] - xs0[k, a]
                dm = xs0[k, a] - xsm[k, a]
                seg2 += dp * dp + dm * dm
            curv2 = s2[k, 0] * s2[k, 0] + s2[k, 1] * s2[k, 1] + s2[k, 2] * s2[k, 2]
            c24 = 0.0
            c33 = 0.0
            if bend:
                c24 = s2[k, 0] * s4[k, 0] + s2[k, 1] * s4[k, 1] + s2[k, 2] * s4[k, 2]
                c33 = s3[k, 0] * s3[k, 0] + s3[k, 1] * s3[k, 1] + s3[k, 2] * s3[k, 2]
            tri_rhs[k, 0] = (-eta * xs_us + eta * gam * (1.0 - 0.5 * seg2 * ihh)
                             - (bend7 * c24 + bend6 * c33))
            tri_d[k] = -2.0 * off - iso * curv2
    else:
        for k in range(n_in):
            xs_us = 0.0
            seg2 = 0.0
            curv2 = 0.0
            c24 = 0.0
            c33 = 0.0
            for a in range(d):
                acc = 0.0
                for b in range(d):
                    acc += jac[k, a, b] * s1[k, b]
                xs_us += s1[k, a] * acc
                # penalty on the squared lengths of the two segments at node i: zero
                # for an exactly inextensible polyline, whatever its curvature
                dp = xsp[k, a] - xs0[k, a]
                dm = xs0[k, a] - xsm[k, a]
                seg2 += dp * dp + dm * dm
                curv2 += s2[k, a] * s2[k, a]
                if bend:
                    c24 += s2[k, a] * s4[k, a]
                    c33 += s3[k, a] * s3[k, a]
            tri_rhs[k, 0] = (-eta * xs_us + eta * gam * (1.0 - 0.5 * seg2 * ihh)
                             - (bend7 * c24 + bend6 * c33))
            tri_d[k] = -2.0 * off - iso * curv2
    for k in range(n_in):
        tri_l[k] = off
        tri_u[k] = off
        tri_rhs[k, 1] = 0.0
        tri_rhs[k, 2] = 0.0


@njit(cache=True, error_model="numpy")
def tension_profile(tri_rhs, Tt, Th, h, T, Ts):
    """T = particular + Tt * response(tail) + Th * response(head); T_s second order."""
    N = T.shape[0]
    T[0] = Tt
    T[N - 1] = Th
    Tin = T[1:]
    for k in range(N - 2):
        Tin[k] = tri_rhs[k, 0] + Tt * tri_rhs[k, 1] + Th * tri_rhs[k, 2]
    i2h = 0.5 / h
    Tp = T[2:]
    Tsin = Ts[1:]
    for k in range(N - 2):
        Tsin[k] = (Tp[k] - T[k]) * i2h
    Ts[0] = (-3.0 * T[0] + 4.0 * T[1] - T[2]) / (2.0 * h)
    Ts[N - 1] = (3.0 * T[N - 1] - 4.0 * T[N - 2] + T[N - 3]) / (2.0 * h)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def interior_bending_blocks(Xs, d1, T, Ts, wvel, blk, coef, brhs, c0, ke, E, delta, h):
    """The five blocks of every interior row (nodes 2 .. N-3) of the bending solve.

    Row i: ``c0 x_i - k2 x_ss - k1 x_s + (E/eta) M_i x_ssss`` with frozen
    coefficients, ``k2 = (1+2d) T/eta`` where the tension pulls (the compressive part
    goes to the right-hand side, explicit), ``k1 = 2 T_s/eta + w`` (tension gradient
    and label advection), ``M = (1+2d) I + (1-2d) s s``.  Shifted views keep every
    index the loop variable (see shape_derivatives); 2 x 2 and 3 x 3 written out.
    In 3-D only the rows next to the ends are stored as blocks; the others are
    multiplied by the inverse mobility and stored as the nine numbers that define
    them (``coef``, see :func:`bending_block`), their right-hand sides scaled alike.
    Returns ``q = E / (eta h^4)``.
    """
    N, d = Xs.shape
    ih2 = 1.0 / (h * h)
    i2h = 0.5 / h
    q = E * ke * ih2 * ih2
    iso = 1.0 + 2.0 * delta
    anis = 1.0 - 2.0 * delta
    qiso = q * iso
    xm = Xs[1:]
    x0 = Xs[2:]
    xp = Xs[3:]
    s1 = d1[2:]
    Ti = T[2:]
    Tsi = Ts[2:]
    wv = wvel[2:]
    B = blk[2:]
    cf = coef[2:]
    r = brhs[2:]
    for k in range(N - 4):
        k2full = iso * Ti[k] * ke
        k2 = max(k2full, 0.0)
        k2c = k2full - k2
        if k2c != 0.0:
            for a in range(d):
                r[k, a] += k2c * (xp[k, a] - 2.0 * x0[k, a] + xm[k, a]) * ih2
        k1 = 2.0 * Tsi[k] * ke + wv[k]
        lo = -k2 * ih2 + k1 * i2h
        dg = c0 + 2.0 * k2 * ih2
        up = -k2 * ih2 - k1 * i2h
        if d == 2:
            s0 = s1[k, 0]
            t1 = s1[k, 1]
            qa = q * anis / (s0 * s0 + t1 * t1)
            m00 = qiso + qa * s0 * s0
            m01 = qa * s0 * t1
            m11 = qiso + qa * t1 * t1
            B[k, 0, 0, 0] = m00
            B[k, 0, 0, 1] = m01
            B[k, 0, 1, 0] = m01
            B[k, 0, 1, 1] = m11
            B[k, 1, 0, 0] = lo - 4.0 * m00
            B[k, 1, 0, 1] = -4.0 * m01
            B[k, 1, 1, 0] = -4.0 * m01
            B[k, 1, 1, 1] = lo - 4.0 * m11
            B[k, 2, 0, 0] = dg + 6.0 * m00
            B[k, 2, 0, 1] = 6.0 * m01
            B[k, 2, 1, 0] = 6.0 * m01
            B[k, 2, 1, 1] = dg + 6.0 * m11
            B[k, 3, 0, 0] = up - 4.0 * m00
            B[k, 3, 0, 1] = -4.0 * m01
            B[k, 3, 1, 0] = -4.0 * m01
            B[k, 3, 1, 1] = up - 4.0 * m11
            B[k, 4, 0, 0] = m00
            B[k, 4, 0, 1] = m01
            B[k, 4, 1, 0] = m01
            B[k, 4, 1, 1] = m11
        else:
            sx = s1[k, 0]
            sy = s1[k, 1]
            sz = s1[k, 2]
            nrm2 = sx * sx + sy * sy + sz * sz
            if k + 2 < EDGE_ROWS or k + 2 >= N - EDGE_ROWS:
                # a row next to an end: stored as blocks (the end conditions change it)
                qa = q * anis / nrm2
                mxx = qiso + qa * sx * sx
                myy = qiso + qa * sy * sy
                mzz = qiso + qa * sz * sz
                mxy = qa * sx * sy
                mxz = qa * sx * sz
                myz = qa * sy * sz
                for t in range(5):
                    c4 = 1.0 if (t == 0 or t == 4) else (6.0 if t == 2 else -4.0)
                    cm = lo if t == 1 else (dg if t == 2 else (up if t == 3 else 0.0))
                    B[k, t, 0, 0] = cm + c4 * mxx
                    B[k, t, 0, 1] = c4 * mxy
                    B[k, t, 0, 2] = c4 * mxz
                    B[k, t, 1, 0] = c4 * mxy
                    B[k, t, 1, 1] = cm + c4 * myy
                    B[k, t, 1, 2] = c4 * myz
                    B[k, t, 2, 0] = c4 * mxz
                    B[k, t, 2, 1] = c4 * myz
                    B[k, t, 2, 2] = cm + c4 * mzz
                continue
            # an interior row times the inverse mobility M^-1 = (I - g s s) / (1+2d),
            # g = (1-2d) / (2 |s|^2): Sherman-Morrison, with (1+2d) + (1-2d) = 2 the
            # tangential eigenvalue of M
            g = anis / (2.0 * nrm2)
            ig = 1.0 / iso
            gxx = ig * (1.0 - g * sx * sx)
            gyy = ig * (1.0 - g * sy * sy)
            gzz = ig * (1.0 - g * sz * sz)
            gxy = -ig * g * sx * sy
            gxz = -ig * g * sx * sz
            gyz = -ig * g * sy * sz
            cf[k, 0] = lo
            cf[k, 1] = dg
            cf[k, 2] = up
            cf[k, 3] = gxx
            cf[k, 4] = gyy
            cf[k, 5] = gzz
            cf[k, 6] = gxy
            cf[k, 7] = gxz
            cf[k, 8] = gyz
            r0 = r[k, 0]
            r1 = r[k, 1]
            r2 = r[k, 2]
            r[k, 0] = gxx * r0 + gxy * r1 + gxz * r2
            r[k, 1] = gxy * r0 + gyy * r1 + gyz * r2
            r[k, 2] = gxz * r0 + gyz * r1 + gzz * r2
    return q


@njit(cache=True, error_model="numpy")
def step(X, Xp, lrem, lremp, sends, sendsp, code, pin, par, sc, diag,
         fam, fpar, W, sphere_d3, sigma,
         Xs, Xnew, Xdot, d1, d2, d3, d4, pts3, u3, J3,
         T, Ts, tri_l, tri_d, tri_u, tri_rhs, tri_c, wvel,
         blk, binv, bcoef, bupper, brhs, Tend, Vend, Rend, scratch, kinds, T_out, end_out):
    """Advance the state by one step in place; returns a status code (ST_*).

    On any status but ST_OK / ST_DEPLETED the state (X, stored thread, labels,
    time) and the reported tension ``T_out`` / ``end_out`` are those of the last
    good step.
    """
    N, d = X.shape
    bad = first_nonfinite(X)
    if bad >= 0:
        diag[D_BADNODE] = bad
        diag[D_BADQTY] = BAD_POSITION
        return ST_BLOWUP
    mu = par[P_MU]
    r = par[P_R]
    E = par[P_E]
    L0 = par[P_L0]
    dt = par[P_DT]
    first = sc[S_FIRST] > 0.0 or par[P_ORDER1] > 0.0
    # Close to depletion (a few steps left, judged from q = l^(1/p), which falls
    # linearly in t there) the whole step is backward Euler and the stored thread is
    # advanced in q: l itself has a singular derivative at depletion, q does not.
    near = False
    if not first:
        for e in range(2):
            if depletion_power(code[e], par[P_M + e]) > 0.0:
                pw = depletion_power(code[e], par[P_M + e])
                qn = lrem[e] ** (1.0 / pw)
                qp = lremp[e] ** (1.0 / pw)
                if qp > qn and qn <= NEAR_STEPS * (qp - qn):
                    near = True
    if near:
        first = True
    # ---- 1. extrapolation
    xf = X.reshape(-1)
    xpf = Xp.reshape(-1)
    xsf = Xs.reshape(-1)
    if first:
        c0 = 1.0 / dt
        for k in range(N * d):
            xsf[k] = xf[k]
    else:
        c0 = 1.5 / dt
        for k in range(N * d):
            xsf[k] = 2.0 * xf[k] - xpf[k]
    # the extrapolated length matches the extrapolated shape, so it is linear in l
    # (it may pass Lmax by a hair in the last step) ...
    if first:
        L = L0 + (par[P_STORED] - lrem[0]) + (par[P_STORED + 1] - lrem[1])
        lstar0 = lrem[0]
        lstar1 = lrem[1]
    else:
        L = L0 + (par[P_STORED] - (2.0 * lrem[0] - lremp[0])) + (par[P_STORED + 1] - (2.0 * lrem[1] - lremp[1]))
        # ... while the sphere radius comes from the smooth variable l^(1/p)
        lstar0 = max(extrapolate_stored(code[0], par[P_M], lrem[0], lremp[0]), 0.0)
        lstar1 = max(extrapolate_stored(code[1], par[P_M + 1], lrem[1], lremp[1]), 0.0)
    h = L / (N - 1)
    delta = slenderness(r, L)
    eta = 8.0 * math.pi * mu * delta
    zeta0 = 0.0
    zeta1 = 0.0
    for e in range(2):
        ce = code[e]
        R = 0.0
        if ce == END_SKEIN or ce == END_SKEIN_PINNED:
            R = skein_radius(par[P_R0 + e], lstar0 if e == 0 else lstar1, par[P_STORED + e])
        elif ce == END_BEAD:
            R = par[P_R0 + e]
        Rend[e] = R
        if e == 0:
            zeta0 = 6.0 * math.pi * mu * R
        else:
            zeta1 = 6.0 * math.pi * mu * R
    # a free sphere whose radius reached zero acts as a free end for this step
    eff0 = code[0]
    eff1 = code[1]
    if (eff0 == END_SKEIN or eff0 == END_BEAD) and zeta0 <= 0.0:
        eff0 = END_FREE
    if (eff1 == END_SKEIN or eff1 == END_BEAD) and zeta1 <= 0.0:
        eff1 = END_FREE

    # one pass, or two with the tension corrector: the second pass recomputes the
    # tension (and the flow) on the predicted shape at t^(n+1), so that tension and
    # the implicit bending act on the same shape
    npass = 2 if par[P_CORRECTOR] > 0.0 else 1
    bend = E > 0.0
    for corr in range(npass):
        if corr > 0:
            for i in range(N):
                for a in range(d):
                    Xs[i, a] = Xnew[i, a]
        shape_derivatives(Xs, h, W, d1, d2, d3, d4, 4 if E > 0.0 else 2)
        if d == 3:
            evaluate_flow(fam, fpar, Xs, u3, J3)
        else:
            for i in range(N):
                for a in range(3):
                    pts3[i, a] = Xs[i, a] if a < d else 0.0
            evaluate_flow(fam, fpar, pts3, u3, J3)

        # ---- 2. tension: 2 T_ss - (1+2d)|x_ss|^2 T = rhs, interior nodes 1..N-2
        # the penalty relaxes at a fixed rate, length_penalty / numerics.dt: sub-steps
        # must not stiffen it (it acts through the explicit tension)
        gam = par[P_GAMMA] / par[P_DT_RUN]
        n_in = N - 2
        off = 2.0 / (h * h)
        tension_rows(Xs, d1, d2, d3, d4, J3, tri_l, tri_d, tri_u, tri_rhs, eta, gam, E, delta, h)
        tri_rhs[0, 1] -= off          # response to T_tail = 1
        tri_rhs[n_in - 1, 2] -= off   # response to T_head = 1
        tridiagonal_solve(tri_l[:n_in], tri_d[:n_in], tri_u[:n_in], tri_rhs[:n_in], tri_c)
        # T_s at the ends, affine in the end tensions (one-sided, second order)
        a_t = (4.0 * tri_rhs[0, 0] - tri_rhs[1, 0]) / (2.0 * h)
        b_tt = (-3.0 + 4.0 * tri_rhs[0, 1] - tri_rhs[1, 1]) / (2.0 * h)
        b_th = (4.0 * tri_rhs[0, 2] - tri_rhs[1, 2]) / (2.0 * h)
        a_h = (-4.0 * tri_rhs[n_in - 1, 0] + tri_rhs[n_in - 2, 0]) / (2.0 * h)
        b_hh = (3.0 - 4.0 * tri_rhs[n_in - 1, 2] + tri_rhs[n_in - 2, 2]) / (2.0 * h)
        b_ht = (-4.0 * tri_rhs[n_in - 1, 1] + tri_rhs[n_in - 2, 1]) / (2.0 * h)

        # end relations V_e = A_e + K_e0 T_0 + K_e1 T_1 (nu = +1 tail, -1 head)
        # small per-step arrays are views into the preallocated scratch (no allocation)
        for k in range(scratch.shape[0]):
            scratch[k] = 0.0
        snext = scratch[0:2]
        lnext = scratch[2:4]
        tdep_new = scratch[4:6]
        Vtarget = scratch[6:8]
        Aend = scratch[8:10]
        Kend = scratch[10:14].reshape((2, 2))
        alpha = scratch[14:16]
        mexp = scratch[16:18]
        cm1 = scratch[18:23]
        c4 = scratch[23:28]
        tang = scratch[28:31]
        scoef = scratch[31:39].reshape((2, 4))
        xend = scratch[39:45].reshape((2, 3))
        kind = kinds[0:2]
        depl = kinds[2:4]
        for k in range(4):
            kinds[k] = 0
        for e in range(2):
            ce = eff0 if e == 0 else eff1
            nu = 1.0 if e == 0 else -1.0
            node = 0 if e == 0 else N - 1
            a_e = a_t if e == 0 else a_h
            b_self = b_tt if e == 0 else b_hh
            b_other = b_th if e == 0 else b_ht
            sn = row_norm(d1, node, d)
            s_u = 0.0
            for a in range(d):
                s_u += d1[node, a] / sn * u3[node, a]
            zeta = zeta0 if e == 0 else zeta1
            alpha[e] = par[P_ALPHA + e]
            mexp[e] = par[P_M + e]
            if ce == END_FREE:
                kind[e] = 0
                continue
            pinned = ce == END_PINNED or ce == END_SKEIN_PINNED
            Aend[e] = nu * (2.0 / eta) * a_e + (nu * s_u if pinned else 0.0)
            Kend[e, e] = nu * (2.0 / eta) * b_self - (0.0 if pinned else 1.0 / zeta)
            Kend[e, 1 - e] = nu * (2.0 / eta) * b_other
            kind[e] = 2 if (ce == END_SKEIN or ce == END_SKEIN_PINNED) else 1
        its = solve_end_tensions(kind, Aend, Kend, Vtarget, alpha, mexp, Tend, Tend, Vend)
        diag[D_ITER] = its
        tension_profile(tri_rhs, Tend[0], Tend[1], h, T, Ts)

        tmin = T[0]
        tmax = T[0]
        tabs = 0.0
        for i in range(N):
            if not math.isfinite(T[i]):
                diag[D_BADNODE] = i
                diag[D_BADQTY] = BAD_TENSION
                return ST_BLOWUP
            tmin = min(tmin, T[i])
            tmax = max(tmax, T[i])
            tabs = max(tabs, abs(T[i]))
        if not (math.isfinite(Vend[0]) and math.isfinite(Vend[1])):
            diag[D_BADQTY] = BAD_PEEL
            return ST_BLOWUP
        if E == 0.0:
            # without bending, compression makes the problem ill-posed
            jmax = 0.0
            umax = 0.0
            for i in range(N):
                for a in range(d):
                    umax = max(umax, abs(u3[i, a]))
                    for b in range(d):
                        jmax = max(jmax, abs(J3[i, a, b]))
            tphys = eta * L * (L * jmax + umax) + tabs
            if tmin < -par[P_NEGTOL] * tphys and tphys > 0.0:
                for i in range(N):
                    if T[i] == tmin:
                        diag[D_BADNODE] = i
                diag[D_BADVAL] = tmin
                return ST_ILLPOSED
        diag[D_MINT] = min(diag[D_MINT], tmin)
        diag[D_MAXT] = max(diag[D_MAXT], tmax)

        # ---- 3. stored thread and labels at t^(n+1) (BDF with the extrapolated peel speeds);
        # the implicit operator uses the new node spacing so that a straight thread's
        # node spacing grows exactly as the released length does
        status = ST_OK
        t_old = sc[S_T]
        L_old = L0 + (par[P_STORED] - lrem[0]) + (par[P_STORED + 1] - lrem[1])
        pos_first = False
        for e in range(2):
            lnext[e] = lrem[e]
            depl[e] = 0
            ce = code[e]
            if ce == END_SKEIN or ce == END_SKEIN_PINNED:
                m = par[P_M + e]
                pw = depletion_power(ce, m)
                if near and pw > 0.0:
                    # forward step in q: dq/dt = -V q^(1-p) / p is smooth through depletion
                    qn = lrem[e] ** (1.0 / pw)
                    qnew = qn - dt * Vend[e] * qn ** (1.0 - pw) / pw if qn > 0.0 else 0.0
                    if qnew <= 0.0:
                        tdep_new[e] = t_old + dt * qn / (qn - qnew) if qn > qnew else t_old
                        lnew = 0.0
                        depl[e] = 1
                        status = ST_DEPLETED
                    else:
                        lnew = qnew ** pw
                    pos_first = True
                    kind[e] = 3 if kind[e] == 0 else 1
                    Vtarget[e] = (lrem[e] - lnew) / dt
                    lnext[e] = lnew
                    continue
                if first:
                    lnew = lrem[e] - dt * Vend[e]
                else:
                    lnew = (4.0 * lrem[e] - lremp[e] - 2.0 * dt * Vend[e]) / 3.0
                # kind 0 here: the extrapolated sphere has vanished, so the skein empties now
                if lnew <= 0.0 or kind[e] == 0:
                    if pw > 0.0:
                        # emptied within this step (a step too coarse to have seen it
                        # coming): q = l^(1/p) falls linearly in t, extrapolate it to zero
                        qn = lrem[e] ** (1.0 / pw)
                        qp = lremp[e] ** (1.0 / pw) if sc[S_STEPS] >= 1.0 else qn
                        tdep = t_old + dt
                        if qp > qn:
                            tdep = t_old + dt * qn / (qp - qn)
                        tdep_new[e] = tdep
                        lnew = 0.0
                        depl[e] = 1
                        status = ST_DEPLETED
                    else:
                        # a free skein with m <= 1/3 never depletes in finite time (paper,
                        # near-depletion analysis): a step that would empty it is too coarse
                        lnew = 0.5 * lrem[e]
                        depl[e] = 2
                    # this step is backward Euler for the whole state, with the peel speed
                    # that releases exactly that much; the end tension follows
                    pos_first = True
                    kind[e] = 3 if kind[e] == 0 else 1
                    Vtarget[e] = (lrem[e] - lnew) / dt
                lnext[e] = lnew
        if pos_first:
            first = True
            c0 = 1.0 / dt
            solve_end_tensions(kind, Aend, Kend, Vtarget, alpha, mexp, Tend, Tend, Vend)
            tension_profile(tri_rhs, Tend[0], Tend[1], h, T, Ts)
            for e in range(2):
                if depl[e] == 0 and (code[e] == END_SKEIN or code[e] == END_SKEIN_PINNED):
                    lnext[e] = max(lrem[e] - dt * Vend[e], 0.0)
        for e in range(2):
            V = Vend[e]
            if first:
                snext[e] = sends[e] + (-V if e == 0 else V) * dt
            else:
                snext[e] = (4.0 * sends[e] - sendsp[e] + 2.0 * dt * (-V if e == 0 else V)) / 3.0
        L_new = L0 + (par[P_STORED] - lnext[0]) + (par[P_STORED + 1] - lnext[1])
        h = L_new / (N - 1)

        # ---- 4. implicit position solve
        Vt = Vend[0]
        Vh = Vend[1]
        for i in range(N):
            wvel[i] = -Vt * (1.0 - sigma[i]) + Vh * sigma[i]
        h2 = h * h
        h3 = h2 * h
        h4 = h3 * h
        # right-hand side: BDF history + explicit flow (+ tension pull on a sphere)
        idt = 1.0 / dt
        brf = brhs.reshape(-1)
        if d == 3:
            u3f = u3.reshape(-1)
            for k in range(N * 3):
                brf[k] = bdf_history(xf[k], xpf[k], idt, first) + u3f[k]
        else:
            for i in range(N):
                for a in range(d):
                    brhs[i, a] = bdf_history(X[i, a], Xp[i, a], idt, first) + u3[i, a]
        if par[P_SAWTOOTH] > 0.0:
            # segment j closes at 2 rate c~_j: rate = damping / (2 dt) removes a pure sawtooth
            # in one backward-Euler step at damping 1 (and lets BDF2 keep 0.58 of it per
            # step); the run's dt, so that sub-steps do not stiffen it
            sawtooth_correction(X, L_old / (N - 1), 0.5 * par[P_SAWTOOTH] / par[P_DT_RUN], brhs,
                                tri_c)
        for e in range(2):
            ce = eff0 if e == 0 else eff1
            node = 0 if e == 0 else N - 1
            if ce == END_PINNED or ce == END_SKEIN_PINNED:
                for a in range(d):
                    brhs[node, a] = pin[e, a]
            elif ce == END_SKEIN or ce == END_BEAD:
                zeta = zeta0 if e == 0 else zeta1
                nu = 1.0 if e == 0 else -1.0
                sn = row_norm(d1, node, d)
                for a in range(d):
                    brhs[node, a] += nu * Tend[e] * d1[node, a] / sn / zeta
        if bend:
            # PDE rows assign all five blocks below; only the end rows need clearing
            for i in (0, N - 1):
                for t in range(5):
                    for a in range(d):
                        for b in range(d):
                            blk[i, t, a, b] = 0.0
        ke = 1.0 / eta
        if bend:
            qbend = interior_bending_blocks(Xs, d1, T, Ts, wvel, blk, bcoef, brhs, c0, ke, E, delta,
                                            h)
        for i in range(N):
            if bend and 2 <= i <= N - 3:
                continue   # assigned above
            is_pde = True
            if i == 0 and eff0 != END_FREE:
                is_pde = False
            if i == N - 1 and eff1 != END_FREE:
                is_pde = False
            if not is_pde:
                ce = eff0 if i == 0 else eff1
                if bend:
                    for a in range(d):
                        blk[i, 2, a, a] = 1.0   # condensed below
                else:
                    tri_l[i] = 0.0
                    tri_u[i] = 0.0
                    tri_d[i] = 1.0 if (ce == END_PINNED or ce == END_SKEIN_PINNED) else c0
                continue
            # tension: implicit where it pulls (diffusion, stiff for a short thread under
            # load), explicit where it compresses -- implicit anti-diffusion amplifies
            # without bound once dt exceeds the growth time; bending (implicit) keeps
            # the explicit compression stable at short wavelengths
            k2full = (1.0 + 2.0 * delta) * T[i] * ke
            k2 = max(k2full, 0.0)
            k2c = k2full - k2
            if k2c != 0.0 and 0 < i < N - 1:
                for a in range(d):
                    brhs[i, a] += k2c * (Xs[i + 1, a] - 2.0 * Xs[i, a] + Xs[i - 1, a]) / (h * h)
            k1 = 2.0 * Ts[i] * ke + wvel[i]
            # scalar stencils on offsets -2..2 (index 0..4): cm1 for c0 - k2 D2 - k1 D1,
            # c4 for D4; then ghost nodes from the end conditions are substituted
            for t in range(5):
                cm1[t] = 0.0
                c4[t] = 0.0
            cm1[1] = -k2 / h2 + k1 / (2.0 * h)
            cm1[2] = c0 + 2.0 * k2 / h2
            cm1[3] = -k2 / h2 - k1 / (2.0 * h)
            if bend:
                c4[0] = 1.0 / h4
                c4[1] = -4.0 / h4
                c4[2] = 6.0 / h4
                c4[3] = -4.0 / h4
                c4[4] = 1.0 / h4
            # tail: x_-1 = 2x0 - x1 (x_ss = 0), x_-2 = x2 - 4x1 + 4x0 (and x_sss = 0,
            # free ends only: only node 0 of a free end reaches x_-2); head mirrored
            for t in range(5 if (i < 2 or i > N - 3) else 0):
                j = i + t - 2
                if j >= 0 and j <= N - 1:
                    continue   # interior nodes: no ghosts
                cs = cm1[t]
                cb = c4[t]
                cm1[t] = 0.0
                c4[t] = 0.0
                if j == -1:
                    cm1[2 - i] += 2.0 * cs
                    cm1[3 - i] -= cs
                    c4[2 - i] += 2.0 * cb
                    c4[3 - i] -= cb
                elif j == -2:
                    c4[2 - i] += 4.0 * cb
                    c4[3 - i] -= 4.0 * cb
                    c4[4 - i] += cb
                elif j == N:
                    o = N - 1 - i
                    cm1[2 + o] += 2.0 * cs
                    cm1[1 + o] -= cs
                    c4[2 + o] += 2.0 * cb
                    c4[1 + o] -= cb
                else:
                    o = N - 1 - i
                    c4[2 + o] += 4.0 * cb
                    c4[1 + o] -= 4.0 * cb
                    c4[o] += cb
            if bend:
                sn = row_norm(d1, i, d)
                for a in range(d):
                    tang[a] = d1[i, a] / sn
                # block (i, j) = cm1 I + (E/eta) c4 M_i,  M = (1+2d) I + (1-2d) s s
                for t in range(5):
                    cb = E * ke * c4[t]
                    for a in range(d):
                        for b in range(d):
                            v = cb * (1.0 - 2.0 * delta) * tang[a] * tang[b]
                            if a == b:
                                v += cm1[t] + cb * (1.0 + 2.0 * delta)
                            blk[i, t, a, b] = v
            else:
                tri_l[i] = cm1[1]
                tri_d[i] = cm1[2]
                tri_u[i] = cm1[3]
        if bend:
            # condense the end nodes that are not PDE rows out of the neighbours' rows,
            # which keeps the system block pentadiagonal: a pinned node is known, a
            # sphere node obeys S0 x0 + sum_k S_k x_k = r0 (k = 1..3)
            for e in range(2):
                ce = eff0 if e == 0 else eff1
                if ce == END_FREE:
                    continue
                node = 0 if e == 0 else N - 1
                sphere = ce == END_SKEIN or ce == END_BEAD
                zeta = zeta0 if e == 0 else zeta1
                if sphere:
                    for k in range(4):
                        scoef[e, k] = E / zeta * sphere_d3[k] / h3
                    scoef[e, 0] += c0
                for r in (1, 2):
                    i = node + r if e == 0 else node - r
                    off = 2 + node - i
                    for a in range(d):
                        acc = 0.0
                        for b in range(d):
                            acc += blk[i, off, a, b] * brhs[node, b]
                        brhs[i, a] -= acc / (scoef[e, 0] if sphere else 1.0)
                    if sphere:
                        for k in range(1, 4):
                            j = node + k if e == 0 else node - k
                            offj = 2 + j - i
                            f = scoef[e, k] / scoef[e, 0]
                            for a in range(d):
                                for b in range(d):
                                    blk[i, offj, a, b] -= blk[i, off, a, b] * f
                    for a in range(d):
                        for b in range(d):
                            blk[i, off, a, b] = 0.0
                for a in range(d):
                    xend[e, a] = brhs[node, a]
                    if sphere:
                        brhs[node, a] = 0.0
            if d == 2:
                block_penta_solve2(blk, brhs, N, binv)
            else:
                bending_solve3(blk, bcoef, qbend, brhs, N, binv, bupper)
            for e in range(2):
                ce = eff0 if e == 0 else eff1
                node = 0 if e == 0 else N - 1
                if ce == END_PINNED or ce == END_SKEIN_PINNED:
                    for a in range(d):
                        brhs[node, a] = xend[e, a]
                elif ce == END_SKEIN or ce == END_BEAD:
                    for a in range(d):
                        acc = xend[e, a]
                        for k in range(1, 4):
                            j = node + k if e == 0 else node - k
                            acc -= scoef[e, k] * brhs[j, a]
                        brhs[node, a] = acc / scoef[e, 0]
            xnf = Xnew.reshape(-1)
            for k in range(N * d):
                xnf[k] = brf[k]
        else:
            for i in range(N):
                for a in range(3):
                    tri_rhs[i, a] = brhs[i, a] if a < d else 0.0
            tridiagonal_solve(tri_l[:N], tri_d[:N], tri_u[:N], tri_rhs[:N], tri_c)
            for i in range(N):
                for a in range(d):
                    Xnew[i, a] = tri_rhs[i, a]
        bad = first_nonfinite(Xnew)
        if bad >= 0:
            diag[D_BADNODE] = bad
            diag[D_BADQTY] = BAD_POSITION
            return ST_BLOWUP

    # ---- 5. projection onto the length constraint (fast projection, Goldenthal et
    # al. 2007): the linearised constraint of the implicit step leaves an error of
    # second order in the rotation per step; large steps of stiff bending make that
    # visible.  Minimal-norm correction, pinned nodes held, Newton on
    # C_i = |e_i|^2/h^2 - 1 with the tridiagonal grad C grad C^T.
    tol = par[P_PROJTOL]
    smin, smax = segment_extremes(Xnew)
    defect = max(math.sqrt(smax) / h - 1.0, 1.0 - math.sqrt(smin) / h)
    diag[D_DEFECT] = max(diag[D_DEFECT], defect)
    if defect > MAX_DEFECT:
        # the linearised step moved the shape too far to be trusted
        diag[D_BADQTY] = BAD_STEP
        return ST_BLOWUP
    if tol > 0.0:
        w0 = 0.0 if (eff0 == END_PINNED or eff0 == END_SKEIN_PINNED) else 1.0
        w1 = 0.0 if (eff1 == END_PINNED or eff1 == END_SKEIN_PINNED) else 1.0
        hh = h * h
        for it in range(6):
            cmax = 0.0
            for i in range(N - 1):
                acc = 0.0
                for a in range(d):
                    dx = Xnew[i + 1, a] - Xnew[i, a]
                    acc += dx * dx
                tri_c[i] = acc / hh - 1.0
                cmax = max(cmax, abs(tri_c[i]))
            if cmax <= tol:
                break
            for i in range(N - 1):
                wi = w0 if i == 0 else 1.0
                wj = w1 if i + 1 == N - 1 else 1.0
                ee = 0.0
                en = 0.0
                for a in range(d):
                    ea = Xnew[i + 1, a] - Xnew[i, a]
                    ee += ea * ea
                    if i + 2 <= N - 1:
                        en += ea * (Xnew[i + 2, a] - Xnew[i + 1, a])
                tri_d[i] = 4.0 * ee / (hh * hh) * (wi + wj)
                tri_u[i] = -4.0 * en / (hh * hh) * wj if i + 2 <= N - 1 else 0.0
                tri_rhs[i, 0] = -tri_c[i]
                tri_rhs[i, 1] = 0.0
                tri_rhs[i, 2] = 0.0
            for i in range(N - 1):
                tri_l[i] = tri_u[i - 1] if i > 0 else 0.0
            tridiagonal_solve(tri_l[:N - 1], tri_d[:N - 1], tri_u[:N - 1], tri_rhs[:N - 1], tri_c)
            # dX_j = w_j (mu_{j-1} 2 e_{j-1} - mu_j 2 e_j) / h^2, with the old e
            for a in range(d):
                prev = 0.0
                for j in range(N):
                    e_next = (Xnew[j + 1, a] - Xnew[j, a]) if j < N - 1 else 0.0
                    wj = (w0 if j == 0 else (w1 if j == N - 1 else 1.0))
                    mu_prev = tri_rhs[j - 1, 0] if j > 0 else 0.0
                    mu_here = tri_rhs[j, 0] if j < N - 1 else 0.0
                    dxj = wj * 2.0 * (mu_prev * prev - mu_here * e_next) / hh
                    prev = e_next
                    Xnew[j, a] += dxj
        bad = first_nonfinite(Xnew)
        if bad >= 0:
            diag[D_BADNODE] = bad
            diag[D_BADQTY] = BAD_POSITION
            return ST_BLOWUP

        smin, smax = segment_extremes(Xnew)

    # ---- 6. commit
    for e in range(2):
        sendsp[e] = sends[e]
        sends[e] = snext[e]
        lremp[e] = lrem[e]
        lrem[e] = lnext[e]
        if depl[e] == 1:
            diag[D_TDEP0 + e] = tdep_new[e]
            code[e] = END_FREE  # SPEC: a depleted skein's end becomes free
        elif depl[e] == 2:
            diag[D_CLAMPS] += 1.0
    xnf = Xnew.reshape(-1)
    xdf = Xdot.reshape(-1)
    for k in range(N * d):
        xdf[k] = c0 * xnf[k] - bdf_history(xf[k], xpf[k], idt, first)
        xpf[k] = xf[k]
        xf[k] = xnf[k]
    half = 0.5 * par[P_LMAX]
    if L_old < half <= L_new and not math.isfinite(diag[D_T50]):
        diag[D_T50] = t_old + dt * (half - L_old) / (L_new - L_old)
    sc[S_T] = t_old + dt
    sc[S_STEPS] += 1.0
    sc[S_FIRST] = 1.0 if status == ST_DEPLETED else 0.0
    # length error of the committed shape (the segments measured above, or after the
    # projection)
    hn = L_new / (N - 1)
    err = max(math.sqrt(smax) / hn - 1.0, 1.0 - math.sqrt(smin) / hn)
    diag[D_LENERR] = err
    for i in range(N):
        T_out[i] = T[i]
    end_out[0] = Tend[0]
    end_out[1] = Tend[1]
    end_out[2] = Vend[0]
    end_out[3] = Vend[1]
    diag[D_MAXLENERR] = max(diag[D_MAXLENERR], err)
    return status


@njit(cache=True, error_model="numpy")
def advance(t_stop, max_steps, X, Xp, lrem, lremp, sends, sendsp, code, pin, par, sc, diag,
            fam, fpar, W, sphere_d3, sigma,
            Xs, Xnew, Xdot, d1, d2, d3, d4, pts3, u3, J3,
            T, Ts, tri_l, tri_d, tri_u, tri_rhs, tri_c, wvel,
            blk, binv, bcoef, bupper, brhs, Tend, Vend, Rend, scratch, kinds, T_out, end_out):
    """Step until ``t >= t_stop`` (within dt/2), ``max_steps`` steps, or an event.

    The last steps before a skein depletes are each taken as SUBSTEPS steps of
    dt/SUBSTEPS (the peel speed of a free skein collapses within a fraction of a
    millisecond once the sphere is small, which a fixed dt does not resolve); the
    state still lands on the grid t = n dt, so outputs and checkpoints are unchanged.
    """
    dt = par[P_DT]
    done = 0
    while done < max_steps and sc[S_T] < t_stop - 0.5 * dt:
        sub = sc[S_SUB] > 0.0
        if not sub and sc[S_STEPS] >= 2.0:
            for e in range(2):
                pw = depletion_power(code[e], par[P_M + e])
                if pw > 0.0 and lrem[e] > 0.0:
                    qn = lrem[e] ** (1.0 / pw)
                    qp = lremp[e] ** (1.0 / pw)
                    if qp > qn and qn <= SUB_TRIGGER * (qp - qn):
                        sub = True
        if not sub:
            st = step(X, Xp, lrem, lremp, sends, sendsp, code, pin, par, sc, diag,
                      fam, fpar, W, sphere_d3, sigma,
                      Xs, Xnew, Xdot, d1, d2, d3, d4, pts3, u3, J3,
                      T, Ts, tri_l, tri_d, tri_u, tri_rhs, tri_c, wvel,
                      blk, binv, bcoef, bupper, brhs, Tend, Vend, Rend, scratch, kinds, T_out, end_out)
            if st == ST_OK or st == ST_DEPLETED:
                done += 1
            if st != ST_OK:
                return st, done
            continue
        if sc[S_SUB] == 0.0:
            sc[S_FIRST] = 1.0  # entering: the history's spacing changes
        sc[S_SUB] = 1.0
        t0 = sc[S_T]
        n0 = sc[S_STEPS]
        par[P_DT] = dt / SUBSTEPS
        depleted = False
        for j in range(SUBSTEPS):
            st = step(X, Xp, lrem, lremp, sends, sendsp, code, pin, par, sc, diag,
                      fam, fpar, W, sphere_d3, sigma,
                      Xs, Xnew, Xdot, d1, d2, d3, d4, pts3, u3, J3,
                      T, Ts, tri_l, tri_d, tri_u, tri_rhs, tri_c, wvel,
                      blk, binv, bcoef, bupper, brhs, Tend, Vend, Rend, scratch, kinds, T_out, end_out)
            if st == ST_DEPLETED:
                depleted = True
            elif st != ST_OK:
                par[P_DT] = dt
                sc[S_STEPS] = n0   # the last whole step; S_T is the last good sub-step
                return st, done
        par[P_DT] = dt
        sc[S_T] = t0 + dt
        sc[S_STEPS] = n0 + 1.0
        left = False
        for e in range(2):
            if depletion_power(code[e], par[P_M + e]) > 0.0 and lrem[e] > 0.0:
                left = True
        if not left:
            sc[S_SUB] = 0.0
            sc[S_FIRST] = 1.0  # leaving: whole steps again
        done += 1
        if depleted:
            return ST_DEPLETED, done
    return ST_OK, done


def _drop_stale_caches():
    import sys

    from ..reduced import peel
    from . import banded, flow
    from .cache import drop_stale_caches
    drop_stale_caches([sys.modules[__name__], banded, flow, peel])


_drop_stale_caches()
