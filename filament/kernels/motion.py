"""The equation of motion at the interior nodes: drag, tension, bending, label advection.

Local slender-body theory (SPEC section 1) on the rescaled grid, divided by
``eta = 8 pi mu delta`` and written for the grid velocity ``X_t = x_t + w x_s``::

    X_t = u + M (tau x_s)_s - (E/eta) M x_ssss + w x_s,   M = (1+2d) I + (1-2d) s s

with ``tau = T/eta`` on the segments.  At node i, in the unknowns of t^(n+1)::

    c0 x_i - M_i (tau_i e_i - tau_(i-1) e_(i-1)) / h                tension, implicit in tau
           - (k_i (x_(i+1) - x_i) - k_(i-1) (x_i - x_(i-1))) / h^2  its stiffness, implicit in x
           - w*_i (x_(i+1) - x_(i-1)) / (2h)                      label advection
           + (E/eta) M_i D4 x_i                                   bending
      = history + u_i - (k_i e_i - k_(i-1) e_(i-1)) / h + (w_i(V) - w*_i) s_i

``e_j`` is the unit direction of segment j and ``s_i`` the unit tangent at node i,
both of the extrapolated shape; ``k_j = (1+2d) max(tau*_j, 0)`` the extrapolated
tension where it pulls.  ``T x_s`` is linearised as ``T^(n+1) e* + T* (x_s^(n+1) - e*)``:
the first term alone is second order, the second (which vanishes for the exact
solution to O(dt^2)) makes a taut thread's transverse stiffness implicit, and is
dropped where the thread is compressed, since implicit anti-diffusion would amplify
without bound; bending keeps compression stable at short wavelengths.  ``M`` turns with the
tangent: on the tension's tangential force ``F = s . (tau x_s)_s`` that adds the
sideways ``(1-2d) F (s^(n+1) - s*)``, implicit as ``(1-2d) F* P (x_(i+1) - x_(i-1)) / (2h)``
with ``P = I - s* s*`` (O(dt^2) for the exact solution, zero on a straight thread;
faded out as ``|F* h| / (|F* h| + E/(eta h^2))`` where bending holds the tangent, as
at a free end, :mod:`.ends`);
left to the frozen ``s*`` it is an explicit sideways advection at the speed
``(1-2d) F*``, unstable where ``dt F* / h`` is large (a taut thread's free tail
on a fine grid).  The
advection speed is frozen at the extrapolated peel speeds ``w*`` and corrected
explicitly by the unknown ones (each a right-hand-side column).
"""
from numba import njit

from .constraint import constraint_row



@njit(cache=True, error_model="numpy")
def bending_stencil(i, N, c4):
    """D4 at node i on offsets -2..2, with the ghost nodes of the end conditions.

    Every end has ``x_ss = 0``: ``x_-1 = 2 x_0 - x_1``; a free end also has
    ``x_sss = 0``: ``x_-2 = x_2 - 4 x_1 + 4 x_0`` (only the row of node 0 reaches
    it, and only a free end has a motion row there).  The head is mirrored.  Unit spacing; the caller scales by 1/h^4.
    """
    c4[0] = 1.0
    c4[1] = -4.0
    c4[2] = 6.0
    c4[3] = -4.0
    c4[4] = 1.0
    for t in range(5):
        j = i + t - 2
        if 0 <= j <= N - 1:
            continue
        cb = c4[t]
        c4[t] = 0.0
        if j == -1:
            c4[2 - i] += 2.0 * cb
            c4[3 - i] -= cb
        elif j == -2:
            c4[2 - i] += 4.0 * cb
            c4[3 - i] -= 4.0 * cb
            c4[4 - i] += cb
        elif j == N:
            o = N - 1 - i
            c4[2 + o] += 2.0 * cb
            c4[1 + o] -= cb
        else:
            o = N - 1 - i
            c4[2 + o] += 4.0 * cb
            c4[1 + o] -= 4.0 * cb
            c4[o] += cb


@njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
def _motion_row(i, d, seg, tang, stiff, wstar, sigma, hist, u3, blk, rhs, c0, q, iso, anis,
                ih, ih2, i2h, c4):
    """Row of node i (local rows 0 .. d-1 of its five blocks); ``q = E / (eta h^4)``.

    Inlined with a literal ``d`` so that the compiler unrolls the component loops."""
    km = stiff[i - 1]
    kp = stiff[i]
    w = wstar[i]
    cmm = -km * ih2 + w * i2h
    cm0 = c0 + (km + kp) * ih2
    cmp = -kp * ih2 - w * i2h
    sdp = 0.0
    sdm = 0.0
    for a in range(d):
        sdp += tang[i, a] * seg[i, a]
        sdm += tang[i, a] * seg[i - 1, a]
    # the tension force's tangential part F* = s . (k_i e_i - k_(i-1) e_(i-1)) / ((1+2d) h)
    # and the turn of the mobility with the tangent, (1-2d) F* P (x_(i+1) - x_(i-1)) / (2h)
    # (faded out where bending is stiffer at the grid scale, as at a free end: see ends.py)
    fh = (kp * sdp - km * sdm) / iso
    fr = anis * fh * ih * i2h * abs(fh) / (abs(fh) + q / ih2) if fh != 0.0 else 0.0
    B = blk[i]
    for t in range(5):
        cm = cmm if t == 1 else (cm0 if t == 2 else (cmp if t == 3 else 0.0))
        cb = q * c4[t]
        ca = cb * anis
        cd = cm + cb * iso
        cr = fr if t == 1 else (-fr if t == 3 else 0.0)
        for a in range(d):
            ta = ca * tang[i, a]
            for b in range(d):
                B[t, a, b] = (ta - cr * tang[i, a]) * tang[i, b]
            B[t, a, a] += cd + cr
            B[t, a, d] = 0.0
    R = rhs[i]
    sg = sigma[i]
    for a in range(d):
        ta = tang[i, a]
        mep = iso * seg[i, a] + anis * sdp * ta
        mem = iso * seg[i - 1, a] + anis * sdm * ta
        B[3, a, d] = -mep * ih    # tau_i lives in block i + 1
        B[2, a, d] = mem * ih     # tau_(i-1) in block i
        R[a, 0] = hist[i, a] + u3[i, a] - (kp * seg[i, a] - km * seg[i - 1, a]) * ih - w * ta
        R[a, 1] = -(1.0 - sg) * ta
        R[a, 2] = sg * ta


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def node_rows(seg, tang, stiff, wstar, sigma, hist, u3, blk, rhs, c0, Ebar, iso, anis, h,
              c4, h_c, h_t, h_h, skip_first=1, skip_last=0):
    """Rows of nodes 1 .. N-2 (their local rows 0 .. d-1 of every block, all written),
    and the constraint row of each of their blocks (row d), written while the block is
    in cache; ``h(V) = h_c + h_t V_tail + h_h V_head`` the new segment length.  The rows
    of nodes ``skip_first .. skip_last`` (none by default) are left out, for a solve
    that assembles them itself (:func:`.banded.coupled_solve_assembling`).

    Block i holds ``(x_i, tau_(i-1))`` (see :mod:`.constraint`)."""
    N, d = tang.shape
    ih = 1.0 / h
    ih2 = ih * ih
    i2h = 0.5 * ih
    q = Ebar * ih2 * ih2
    for i in range(1, N - 1):
        if skip_first <= i <= skip_last:
            continue
        bending_stencil(i, N, c4)
        if d == 2:
            _motion_row(i, 2, seg, tang, stiff, wstar, sigma, hist, u3, blk, rhs, c0, q, iso,
                        anis, ih, ih2, i2h, c4)
            constraint_row(i, 2, seg, blk, rhs, ih, h_c, h_t, h_h)
        else:
            _motion_row(i, 3, seg, tang, stiff, wstar, sigma, hist, u3, blk, rhs, c0, q, iso,
                        anis, ih, ih2, i2h, c4)
            constraint_row(i, 3, seg, blk, rhs, ih, h_c, h_t, h_h)
