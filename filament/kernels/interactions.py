"""The threads of one scene acting on each other (``[[threads]]`` with ``[hydrodynamics]``).

With several threads, each thread's effects reach the others:

* ``hydrodynamics.nonlocal``: thread j's force density is a line of Stokeslets, so at a
  point x of another thread the fluid moves with
  ``-1/(8 pi mu) int_j (I/rho + R R^T/rho^3) f_j(s') ds'``, ``R = x - x_j(s')``,
  ``rho = sqrt(|R|^2 + reg^2)``: the cross-thread terms of the Tornberg-Shelley operator
  (kernels/nonlocal_sbt.py), regularised with the thread's own regularisation length (two
  threads of a planar scene can cross), over thread j's polyline with ``f`` linear on each
  segment: Simpson's rule on the segments far from the point, exact integrals on the near
  ones (:func:`add_line_stokeslets`), so that a thread closer to another than their node
  spacing feels the other's true near field;
* ``hydrodynamics.skein_flow``: every sphere of thread j adds its exact disturbance
  (kernels/disturbance.py) at the other threads' points.

Each thread's own effects are in its step as for a thread alone (kernels/nonlocal_flow.py,
kernels/sphere_flow.py).  Before every step, :func:`exchange_flows` puts the sources of
every running thread at t^(n+1) -- its points and force density extrapolated from its last
two states with the step's BDF weights, its spheres (centre, radius, slip, strain)
extrapolated from the records of its last two steps (:func:`record_spheres`) -- and sums
their flow at each other thread's points into ``Work.ot_u``; the step adds it to the flow
at the nodes that move with the fluid (interior nodes, free ends, and free spheres, whose
point is the sphere's centre).  A held end does not move.  With ``skein_flow`` the other
threads' flow is also sampled at each sphere's probes (its centre and six points PROBE_STEP R
from it), and the sphere is held or moves in the imposed flow plus that one, its gradient
by central differences (kernels/sphere_flow.py, ``add_probed_flow``): its disturbance then
cancels everything else's flow on its surface -- the first reflection; without it a
neighbour's flow would pass through the sphere to the thread in its wake.  The sphere's
velocity takes the other threads' flow at its centre with no Faxen correction, and its
force balance is otherwise the one without the effects.

The other threads' flow is then coupled within the step (kernels/threads.py,
``solve_all``): the step is solved with the extrapolated sources, then again with the
sources of that solution -- a few such fixed-point passes -- and, when they have not
settled, by Newton-GMRES on the fixed point (kernels/coupling.py), until the flow they
give changes by less than ``COUPLING_TOL`` of its size (a change below ``COUPLING_REFUSE``
is accepted where the solves' own discrete choices hold it there, and a step in which a
skein runs out is accepted as it is).  Converged, the coupling is implicit.  Why not the
extrapolation alone: two threads side by side
reduce each other's drag, a mode on which the explicit term has the eigenvalue ``-m``
(``m ~ 2 ln(L/d) / |c|`` for two parallel threads of length L at distance d,
``c = ln(eps^2 e)``), and SBDF2's extrapolation of such a term is stable only for
``m < 1/3`` (the recursion ``e^(n+1) = -m (2 e^n - e^(n-1))``), which parallel threads
pass once ``L/d`` exceeds a few tens; the passes converge for ``m < 1`` but slowly near it
(millimetre threads a few radii apart: m ~ 0.9), which GMRES does not mind.  A step whose coupling does not settle stops the run
(BAD_INTERACTION).

The run's first step has no history: its first solve has the threads' own effects only,
the iteration supplies the rest.  A thread frozen at its depletion (``running = 0``) no
longer acts on the others.
"""
import math

import numpy as np
from numba import njit

from ..laws import slenderness, thread_drag
from .bdf import bdf_coefficients
from .disturbance import add_sphere_disturbance, sphere_slip_and_strain
from .layout import (E_HNEW, E_KIND, END_BEAD, END_FREE, END_SKEIN, OT_C, OT_R, OT_SLIP,
                     OT_SLOTS, OT_STRAIN, P_DT, P_E, P_MU, P_NL_REG, P_NONLOCAL, P_R,
                     P_SKEIN_FLOW, PROBE_STEP, PROBES, S_DTPREV, S_STEPS, SPH_BEFORE, SPH_LATEST,
                     SPH_NOW)
from .nonlocal_flow import extrapolated_force, thread_force
from .skein import backward_euler_step
from .sphere_flow import sphere_radius_new, sphere_scratch

#: the other threads' flow at a thread's points has settled when a solve changes it by
#: less than this fraction of its largest value (kernels/coupling.py);
COUPLING_TOL = 1e-6
#: a step whose coupling still changes by more than this is refused (below it, the
#: solves' own discrete choices -- a second linearisation, a backward-Euler retry -- can
#: hold the change at a level set by the step: measured 4e-3 of the flow, a 2-cycle
#: between a step's backward-Euler retry and not, on two held skeins 100 um apart at
#: dt = 1e-4 s, in a version whose spheres did not take the other threads' flow)
COUPLING_REFUSE = 1e-2


@njit(cache=True, error_model="numpy")
def source_coefficients(model, st):
    """The BDF extrapolation weights ``(first, ea, eb)`` of this thread's next step, as its
    step chooses them."""
    par = model.par
    first = backward_euler_step(par, st)
    dt = par[P_DT]
    dt_prev = st.sc[S_DTPREV] if st.sc[S_DTPREV] > 0.0 else dt
    _, _, _, ea, eb = bdf_coefficients(dt, dt_prev, first)
    return first, ea, eb


@njit(cache=True, error_model="numpy")
def thread_sources(model, st, wk, from_solution):
    """This thread's points ``ot_x``, force density ``ot_f`` and spheres
    ``ot_sph[SPH_NOW]`` at t^(n+1); its targets ``ot_tgt`` (its points) and, with
    ``skein_flow``, its spheres' probes ``ot_probe``.

    ``from_solution``: from the step just solved (``Xnew``, ``tau_new``, the spheres of that
    solve), else extrapolated from the state and the sphere records."""
    par = model.par
    N, d = st.X.shape
    E = par[P_E]
    mu = par[P_MU]
    r = par[P_R]
    first, ea, eb = source_coefficients(model, st)
    steps = st.sc[S_STEPS]
    if from_solution:
        h = wk.ends[E_HNEW]
        for i in range(N):
            for a in range(3):
                wk.ot_x[i, a] = wk.Xnew[i, a] if a < d else 0.0
        if par[P_NONLOCAL] > 0.0:
            L = h * (N - 1)
            thread_force(wk.Xnew, wk.tau_new, thread_drag(mu, slenderness(r, L)), E, h,
                         wk.stencil, wk.ot_f)
        if par[P_SKEIN_FLOW] > 0.0:
            record_spheres(model, st, wk, SPH_NOW)
    else:
        one_level = first or steps < 2.0
        for i in range(N):
            for a in range(3):
                if a >= d:
                    wk.ot_x[i, a] = 0.0
                elif one_level:
                    wk.ot_x[i, a] = st.X[i, a]
                else:
                    wk.ot_x[i, a] = ea * st.X[i, a] - eb * st.Xp[i, a]
        if par[P_NONLOCAL] > 0.0:
            extrapolated_force(par, st, wk.stencil, one_level, ea, eb, wk.ot_f, wk.ot_fp)
        if par[P_SKEIN_FLOW] > 0.0:
            sph = wk.ot_sph
            for e in range(2):
                if st.code[e] == END_FREE:
                    # no sphere (any more: the record of the step that depleted it has one)
                    for k in range(OT_SLOTS):
                        sph[SPH_NOW, e, k] = 0.0
                    continue
                for k in range(OT_SLOTS):
                    if steps < 1.0:
                        sph[SPH_NOW, e, k] = 0.0    # no sphere record yet: no source
                    elif one_level:
                        sph[SPH_NOW, e, k] = sph[SPH_LATEST, e, k]
                    else:
                        sph[SPH_NOW, e, k] = ea * sph[SPH_LATEST, e, k] - eb * sph[SPH_BEFORE, e, k]
                if steps >= 2.0 and not one_level and (sph[SPH_LATEST, e, OT_R] <= 0.0
                                                       or sph[SPH_BEFORE, e, OT_R] <= 0.0):
                    sph[SPH_NOW, e, OT_R] = 0.0   # a sphere that ran out stays out
    for i in range(N):
        for a in range(3):
            wk.ot_tgt[i, a] = wk.ot_x[i, a]
    if par[P_SKEIN_FLOW] > 0.0:
        # each sphere's probes: its centre and +-PROBE_STEP R along each axis, where the
        # other threads' flow and its gradient join the flow the sphere is held or moves in
        for e in range(2):
            R = wk.ot_sph[SPH_NOW, e, OT_R]
            for p in range(PROBES):
                for a in range(3):
                    wk.ot_probe[e, p, a] = wk.ot_sph[SPH_NOW, e, OT_C + a]
            if R > 0.0:
                for b in range(3):
                    wk.ot_probe[e, 1 + 2 * b, b] += PROBE_STEP * R
                    wk.ot_probe[e, 2 + 2 * b, b] -= PROBE_STEP * R


@njit(cache=True, error_model="numpy")
def is_free_sphere(code):
    return code == END_SKEIN or code == END_BEAD


@njit(cache=True, error_model="numpy")
def record_spheres(model, st, wk, level):
    """``ot_sph[level]``: the centre, radius, slip and strain of this thread's spheres in the
    step just solved, from the spheres' scratch kernels/sphere_flow.py left in the end slots
    (its centres, the ambient flow and gradient there, the spheres' velocities); radius 0
    where there is no sphere."""
    par = model.par
    es = wk.ends
    c, cu, cJ, v, _ = sphere_scratch(es)
    out = wk.ot_sph[level]
    slip = np.empty(3)
    strain = np.empty((3, 3))
    for e in range(2):
        R = sphere_radius_new(par, es, st.code[e], e)
        for k in range(OT_SLOTS):
            out[e, k] = 0.0
        if R <= 0.0:
            continue
        sphere_slip_and_strain(cu[e], cJ[e], v[e], slip, strain)
        out[e, OT_R] = R
        for a in range(3):
            out[e, OT_C + a] = c[e, a]
            out[e, OT_SLIP + a] = slip[a]
            for b in range(3):
                out[e, OT_STRAIN + 3 * a + b] = strain[a, b]


@njit(cache=True, error_model="numpy")
def shift_sphere_records(wk):
    """The last step's record becomes the one before."""
    sph = wk.ot_sph
    for e in range(2):
        for k in range(OT_SLOTS):
            sph[SPH_BEFORE, e, k] = sph[SPH_LATEST, e, k]


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def add_line_stokeslets(targets, points, forces, reg, scale, weights, out):
    """``out[i] += scale * int (I/rho + R R^T/rho^3) f ds`` over the polyline ``points``
    with ``f`` linear on each segment between its node values, ``R = targets[i] - x(s)``,
    ``rho = sqrt(|R|^2 + reg^2)``; ``weights`` is scratch, one entry per point.

    A segment whose midpoint is more than NEAR_SEGMENTS of its lengths from the target
    is integrated by Simpson's rule (the node values shared by the segments either side:
    two kernel evaluations a segment); a nearer one exactly (:func:`_segment_integral`),
    so that a target closer to the line than its node spacing -- two threads side by side
    on a coarse grid -- gets the line's true near field instead of the nearest node's h/d.

    Accuracy: for a target at a distance d << h the integrand is ~1/|s| on the scale of
    the spacing itself, so the far segments' error does not fall with h: it is set by
    NEAR_SEGMENTS: 1.1-1.8e-6 of the near field, measured at d = 1e-3 and 1e-2 of a straight
    line's length for 17-513 nodes (tests/test_interactions.py; the trapezoidal rule there
    leaves 8e-4).  For targets farther from the line than a few
    spacings the sum is fourth order in the spacing; the polyline and the linear f make
    the coupling second order overall."""
    M = points.shape[0]
    reg2 = reg * reg
    for i in range(targets.shape[0]):
        x0, x1, x2 = targets[i, 0], targets[i, 1], targets[i, 2]
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for k in range(M):
            weights[k] = 0.0
        for m in range(M - 1):
            s0 = points[m + 1, 0] - points[m, 0]
            s1 = points[m + 1, 1] - points[m, 1]
            s2 = points[m + 1, 2] - points[m, 2]
            ell2 = s0 * s0 + s1 * s1 + s2 * s2
            m0 = x0 - 0.5 * (points[m, 0] + points[m + 1, 0])
            m1 = x1 - 0.5 * (points[m, 1] + points[m + 1, 1])
            m2 = x2 - 0.5 * (points[m, 2] + points[m + 1, 2])
            dm2 = m0 * m0 + m1 * m1 + m2 * m2
            if dm2 > NEAR_SEGMENTS * NEAR_SEGMENTS * ell2:
                # Simpson's rule: the ends (shared with the next segment) and the midpoint
                sixth = math.sqrt(ell2) / 6.0
                weights[m] += sixth
                weights[m + 1] += sixth
                f0 = 0.5 * (forces[m, 0] + forces[m + 1, 0])
                f1 = 0.5 * (forces[m, 1] + forces[m + 1, 1])
                f2 = 0.5 * (forces[m, 2] + forces[m + 1, 2])
                ir = 1.0 / math.sqrt(dm2 + reg2)
                rf = (m0 * f0 + m1 * f1 + m2 * f2) * ir * ir
                w = 4.0 * sixth * ir
                acc0 += w * (f0 + rf * m0)
                acc1 += w * (f1 + rf * m1)
                acc2 += w * (f2 + rf * m2)
            else:
                v0, v1, v2 = _segment_integral(x0, x1, x2, points, forces, m, math.sqrt(ell2),
                                               reg2)
                acc0 += v0
                acc1 += v1
                acc2 += v2
        for k in range(M):
            w = weights[k]
            if w == 0.0:
                continue
            r0 = x0 - points[k, 0]
            r1 = x1 - points[k, 1]
            r2 = x2 - points[k, 2]
            f0, f1, f2 = forces[k, 0], forces[k, 1], forces[k, 2]
            ir = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + reg2)
            rf = (r0 * f0 + r1 * f1 + r2 * f2) * ir * ir
            w *= ir
            acc0 += w * (f0 + rf * r0)
            acc1 += w * (f1 + rf * r1)
            acc2 += w * (f2 + rf * r2)
        out[i, 0] += scale * acc0
        out[i, 1] += scale * acc1
        out[i, 2] += scale * acc2


#: segments nearer than this many of their lengths are integrated exactly
NEAR_SEGMENTS = 4.0


@njit(cache=True, error_model="numpy")
def _segment_integral(x0, x1, x2, points, forces, m, ell, reg2):
    """``int_0^ell (I/rho + R R^T/rho^3) f(sig) dsig`` on segment m exactly: the segment is
    ``p + sig t``, ``f = fa + sig g`` linear between its end values, ``R = r - sig t`` with
    ``r = x - p``; with ``u = sig - b`` (``b = r.t``) ``rho^2 = u^2 + q^2``,
    ``q^2 = |r|^2 - b^2 + reg^2``, and the moments ``int sig^k / rho`` (k = 0, 1) and
    ``int sig^k / rho^3`` (k = 0..3) are elementary."""
    t0 = (points[m + 1, 0] - points[m, 0]) / ell
    t1 = (points[m + 1, 1] - points[m, 1]) / ell
    t2 = (points[m + 1, 2] - points[m, 2]) / ell
    r0 = x0 - points[m, 0]
    r1 = x1 - points[m, 1]
    r2 = x2 - points[m, 2]
    fa0, fa1, fa2 = forces[m, 0], forces[m, 1], forces[m, 2]
    g0 = (forces[m + 1, 0] - fa0) / ell
    g1 = (forces[m + 1, 1] - fa1) / ell
    g2 = (forces[m + 1, 2] - fa2) / ell
    b = r0 * t0 + r1 * t1 + r2 * t2
    rr = r0 * r0 + r1 * r1 + r2 * r2
    q2 = max(rr - b * b, 0.0) + reg2
    ua = -b
    ub = ell - b
    rho_a = math.sqrt(ua * ua + q2)
    rho_b = math.sqrt(ub * ub + q2)
    # antiderivatives in u, differenced between the ends
    q = math.sqrt(q2)
    asinh_d = math.asinh(ub / q) - math.asinh(ua / q)
    inv_d = 1.0 / rho_b - 1.0 / rho_a                        # [1/rho]
    urho_d = ub / rho_b - ua / rho_a                         # [u/rho]
    J0 = asinh_d                                             # int 1/rho
    J1 = (rho_b - rho_a) + b * J0                            # int sig/rho
    K0 = urho_d / q2                                         # int 1/rho^3
    Ku1 = -inv_d                                             # int u/rho^3
    Ku2 = J0 - urho_d                                        # int u^2/rho^3
    Ku3 = (rho_b - rho_a) - q2 * inv_d                       # int u^3/rho^3
    K1 = Ku1 + b * K0
    K2 = Ku2 + 2.0 * b * Ku1 + b * b * K0
    K3 = Ku3 + 3.0 * b * Ku2 + 3.0 * b * b * Ku1 + b * b * b * K0
    rfa = r0 * fa0 + r1 * fa1 + r2 * fa2
    rg = r0 * g0 + r1 * g1 + r2 * g2
    tfa = t0 * fa0 + t1 * fa1 + t2 * fa2
    tg = t0 * g0 + t1 * g1 + t2 * g2
    # R (R.f) = r (r.fa) + sig [r (r.g - t.fa) - t (r.fa)] + sig^2 [-r (t.g) - t (r.g - t.fa)]
    #           + sig^3 t (t.g)
    cr = rfa * K0 + (rg - tfa) * K1 - tg * K2
    ct = -rfa * K1 - (rg - tfa) * K2 + tg * K3
    v0 = J0 * fa0 + J1 * g0 + cr * r0 + ct * t0
    v1 = J0 * fa1 + J1 * g1 + cr * r1 + ct * t1
    v2 = J0 * fa2 + J1 * g2 + cr * r2 + ct * t2
    return v0, v1, v2


@njit(cache=True, error_model="numpy")
def add_source_flow(model_j, wk_j, targets, out, spin, slip, strain):
    """The flow of thread j's sources (``thread_sources``) at ``targets``, added to ``out``."""
    par = model_j.par
    if par[P_NONLOCAL] > 0.0:
        add_line_stokeslets(targets, wk_j.ot_x, wk_j.ot_f, par[P_NL_REG],
                            -1.0 / (8.0 * math.pi * par[P_MU]), wk_j.ot_w, out)
    if par[P_SKEIN_FLOW] > 0.0:
        sph = wk_j.ot_sph
        for e in range(2):
            R = sph[SPH_NOW, e, OT_R]
            if R <= 0.0:
                continue
            for a in range(3):
                slip[a] = sph[SPH_NOW, e, OT_SLIP + a]
                for b in range(3):
                    strain[a, b] = sph[SPH_NOW, e, OT_STRAIN + 3 * a + b]
            add_sphere_disturbance(targets, sph[SPH_NOW, e, OT_C:OT_C + 3], R, slip, strain, spin,
                                   out)


@njit(cache=True, error_model="numpy")
def exchange_flows(models, states, works, running, from_solution):
    """``works[k].ot_u`` (and its spheres' probes ``ot_probe_u``): the flow of every other
    running thread's sources at thread k's targets, for every running thread k (see the
    module docstring); the flow it replaces is kept in ``ot_prev`` / ``ot_probe_prev``.
    Returns how much the new flow differs from the last and its size: the largest
    difference and the largest value, over all threads."""
    n = len(models)
    for j in range(n):
        if running[j] != 0:
            thread_sources(models[j], states[j], works[j], from_solution)
    spin = np.zeros(3)
    slip = np.zeros(3)
    strain = np.zeros((3, 3))
    change = 0.0
    size = 0.0
    for k in range(n):
        if running[k] == 0:
            continue
        wk = works[k]
        u = wk.ot_u
        probe_u = wk.ot_probe_u.reshape((2 * PROBES, 3))
        _keep(u, wk.ot_prev)
        _keep(probe_u, wk.ot_probe_prev.reshape((2 * PROBES, 3)))
        sphere_probes = models[k].par[P_SKEIN_FLOW] > 0.0
        for j in range(n):
            if j == k or running[j] == 0:
                continue
            add_source_flow(models[j], works[j], wk.ot_tgt, u, spin, slip, strain)
            if sphere_probes:
                add_source_flow(models[j], works[j], wk.ot_probe.reshape((2 * PROBES, 3)),
                                probe_u, spin, slip, strain)
        c, m = _difference(u, wk.ot_prev)
        change = max(change, c)
        size = max(size, m)
        c, m = _difference(probe_u, wk.ot_probe_prev.reshape((2 * PROBES, 3)))
        change = max(change, c)
        size = max(size, m)
    return change, size


@njit(cache=True, error_model="numpy")
def _keep(u, prev):
    for i in range(u.shape[0]):
        for a in range(3):
            prev[i, a] = u[i, a]
            u[i, a] = 0.0


@njit(cache=True, error_model="numpy")
def _difference(u, prev):
    change = 0.0
    size = 0.0
    for i in range(u.shape[0]):
        for a in range(3):
            change = max(change, abs(u[i, a] - prev[i, a]))
            size = max(size, abs(u[i, a]))
    return change, size


@njit(cache=True, error_model="numpy")
def add_other_threads_flow(model, st, wk):
    """``wk.u3 += wk.ot_u`` at the nodes that move with the fluid: interior nodes, free
    ends, and free spheres without ``skein_flow`` (with it, a sphere's row takes the flow
    at its centre, the other threads' included:
    :func:`filament.kernels.sphere_flow.add_probed_flow`); a held end does
    not move."""
    N = st.X.shape[0]
    for i in range(1, N - 1):
        for a in range(3):
            wk.u3[i, a] += wk.ot_u[i, a]
    probed = model.par[P_SKEIN_FLOW] > 0.0
    for e in range(2):
        kind = int(wk.ends[E_KIND + e])
        if kind == END_FREE or (is_free_sphere(kind) and not probed):
            i = 0 if e == 0 else N - 1
            for a in range(3):
                wk.u3[i, a] += wk.ot_u[i, a]
