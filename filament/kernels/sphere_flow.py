"""The spheres' own flow on the thread (``hydrodynamics.skein_flow``), for the step kernel.

With the effect, a sphere (skein or bead) is a body beside the thread rather than a point
on it: the thread leaves it at its surface, so its centre is the end node plus ``R`` along
the end's outward tangent ``n``::

    c = x_end + R n,      n = -x_s at the tail, +x_s at the head.

The centre moves with the end node and with the offset ``o = R n``.  Each sphere's exact
Stokes disturbance in the ambient flow linearised at its centre (:mod:`.disturbance`: slip
Stokeslet + source dipole, strain stresslet + its R^3 companion) is added to the flow at
every node of the extrapolated shape, explicitly, before the rows are assembled.  The
coupling is one-way: a sphere's force balance is the one without the effect, the thread's
pull against Stokes drag in the imposed flow at its centre,

    zeta (dc/dt - u(c)) = +-(T_end e - E x_sss),   dc/dt = dx_end/dt + (dR/dt) n,

so the end row of a free sphere takes ``u(c) - (dR/dt) n`` in place of the flow at its
node (explicit).  A thread's spheres do not see each other's flow.  With several threads
acting on each other (kernels/interactions.py) the flow ``u(c)`` and gradient a sphere
is held or moves in include the other threads' flow at its centre
(:func:`add_probed_flow`), so its disturbance cancels that flow on its surface too.

The centre's velocity counts the offset's recession ``(dR/dt) n`` but not its turning
``R dn/dt``.  Taken explicitly, the turning closes a loop -- end tangent, sphere velocity,
flow at the next nodes, end tangent -- whose gain is about R/h, above 1 on every grid the
paper's scenes use, so it is unstable at any dt; taken implicitly it would couple the sphere
to every node.  For a thread on the axis of the flow (every reduced case) n is constant and
nothing is left out; while a curved thread's end turns, the sphere's slip misses ``R dn/dt``.

The slip ``dc/dt - u(c)`` is explicit: for a free sphere the right-hand side above with the
extrapolated tension and shape; for a held one (its end node pinned) ``(dR/dt) n``.  dR/dt is
the derivative at t^(n+1) of the quadratic through the last three states' radii.
"""
import math

import numpy as np
from numba import njit

from ..laws import skein_radius
from .disturbance import add_sphere_disturbance, add_sphere_disturbance_gradient, sphere_slip_and_strain
from .ends import end_tension_weights
from .flow import evaluate_flow_at
from .layout import (E_KIND, E_R, E_SPH, E_TCORR, E_ZETA, END_BEAD, END_FREE, END_PINNED, END_SKEIN,
                     END_SKEIN_PINNED, P_DT, P_E, P_OTHERS, P_R0, P_STORED, S_DTPREV, S_DTPREV2,
                     SPH_SLOTS)


#: nodes next to a sphere whose flow gradient gets the sphere's (see add_sphere_flows)
NEAR_NODES = 3


@njit(cache=True, error_model="numpy")
def is_held_sphere(code, R0):
    """A sphere whose end node is held: a held skein, or a held bead (END_PINNED with a radius)."""
    return code == END_SKEIN_PINNED or (code == END_PINNED and R0 > 0.0)


@njit(cache=True, error_model="numpy")
def past_radius(par, code, e, stored_now):
    """The sphere radius at end ``e`` for a state with ``stored_now`` thread in its skein."""
    if code == END_SKEIN or code == END_SKEIN_PINNED:
        return skein_radius(par[P_R0 + e], stored_now, par[P_STORED + e])
    if code == END_BEAD or (code == END_PINNED and par[P_R0 + e] > 0.0):
        return par[P_R0 + e]
    return 0.0


@njit(cache=True, error_model="numpy")
def end_offset(X, e, R, out):
    """``out = R n``: R along the outward unit tangent of polyline X (N, d) at end e."""
    N, d = X.shape
    i = 0 if e == 0 else N - 1
    k = 1 if e == 0 else N - 2
    acc = 0.0
    for a in range(d):
        acc += (X[i, a] - X[k, a]) ** 2
    s = R / math.sqrt(acc)
    for a in range(3):
        out[a] = (X[i, a] - X[k, a]) * s if a < d else 0.0


@njit(cache=True, error_model="numpy")
def radius_rate(par, st, e):
    """dR/dt at t^(n+1) from the last three states' radii (the derivative of their
    quadratic; their spacings ``S_DTPREV``, ``S_DTPREV2``, the step to come ``par[P_DT]``;
    linear after the first step, zero before it)."""
    h1 = st.sc[S_DTPREV]
    h2 = st.sc[S_DTPREV2]
    dt = par[P_DT]
    code = st.code[e]
    if h1 <= 0.0:
        return 0.0
    r0 = past_radius(par, code, e, st.lrem[e])
    r1 = past_radius(par, code, e, st.lremp[e])
    if h2 <= 0.0:
        return (r0 - r1) / h1
    r2 = past_radius(par, code, e, st.lrempp[e])
    # nodes 0, -h1, -h1 - h2 (t^n = 0); derivative at dt
    a1 = -h1
    a2 = -h1 - h2
    l0 = (2.0 * dt - a1 - a2) / (a1 * a2)
    l1 = (2.0 * dt - a2) / (a1 * (a1 - a2))
    l2 = (2.0 * dt - a1) / (a2 * (a2 - a1))
    return l0 * r0 + l1 * r1 + l2 * r2


@njit(cache=True, error_model="numpy")
def sphere_radius_new(par, es, code, e):
    """The radius at t^(n+1) the step uses (a skein's is extrapolated), 0 for no sphere."""
    if es[E_KIND + e] == END_FREE:
        return 0.0
    if code == END_SKEIN or code == END_SKEIN_PINNED:
        return es[E_R + e]
    if code == END_BEAD or (code == END_PINNED and par[P_R0 + e] > 0.0):
        return par[P_R0 + e]
    return 0.0


@njit(cache=True, error_model="numpy")
def sphere_scratch(es):
    """Views of the spheres' scratch in the end slots ``es``, per end: the centres (2, 3),
    the ambient flow (2, 3) and its gradient (2, 3, 3) there, the spheres' velocities
    (2, 3) and their offsets' velocities (2, 3)."""
    sph = es[E_SPH:E_SPH + SPH_SLOTS]
    return (sph[0:6].reshape((2, 3)), sph[6:12].reshape((2, 3)), sph[12:30].reshape((2, 3, 3)),
            sph[30:36].reshape((2, 3)), sph[36:42].reshape((2, 3)))


@njit(cache=True, error_model="numpy")
def add_probed_flow(wk, e, centre_flow, gradient):
    """The other threads' flow at sphere e's centre and its gradient (central differences
    over its probes, kernels/interactions.py), added to the imposed ``centre_flow`` (3,) and ``gradient`` (3, 3):
    the sphere is then held or moves in the flow of everything else, and its disturbance
    cancels that flow on its surface too (the first reflection)."""
    pu = wk.ot_probe_u[e]
    pr = wk.ot_probe[e]
    for a in range(3):
        centre_flow[a] += pu[0, a]
    for b in range(3):
        step = pr[1 + 2 * b, b] - pr[2 + 2 * b, b]
        if step <= 0.0:
            continue
        for a in range(3):
            gradient[a, b] += (pu[1 + 2 * b, a] - pu[2 + 2 * b, a]) / step


@njit(cache=True, error_model="numpy")
def add_sphere_flows(model, st, wk, t, first, ea, eb, eta, h):
    """Add every sphere's disturbance to ``wk.u3`` (and, without bending, its gradient to
    ``wk.J3`` at the NEAR_NODES nodes next to it: the ill-posedness check's scale is the
    largest entry) on the extrapolated shape ``wk.Xs``, and put
    ``u(c) - (dR/dt) n`` in the row of each free sphere's node.  ``h`` is the step's spacing,
    ``eta`` its thread drag; tensions extrapolated with ``ea``, ``eb`` (``first``: BDF1)."""
    par = model.par
    es = wk.ends
    code = st.code
    X = wk.Xs
    N, d = X.shape
    c, cu, cJ, v, o = sphere_scratch(es)
    R = np.zeros(2)
    for e in range(2):
        R[e] = sphere_radius_new(par, es, code[e], e)
        i = 0 if e == 0 else N - 1
        if R[e] <= 0.0:
            for a in range(3):
                c[e, a] = X[i, a] if a < d else 0.0
            continue
        end_offset(X, e, R[e], v[e])
        rate = radius_rate(par, st, e) / R[e]
        for a in range(3):
            c[e, a] = (X[i, a] if a < d else 0.0) + v[e, a]
            o[e, a] = rate * v[e, a]
    evaluate_flow_at(model.fam, model.fpar, model.tpar, t, c, cu, cJ)
    if par[P_OTHERS] > 0.0:
        for e in range(2):
            if R[e] > 0.0:
                add_probed_flow(wk, e, cu[e], cJ[e])
    w0, w1 = end_tension_weights()
    E = par[P_E]
    for e in range(2):
        if R[e] <= 0.0:
            continue
        if is_held_sphere(code[e], par[P_R0 + e]):
            for a in range(3):
                v[e, a] = o[e, a]
            continue
        # a free sphere: its slip is the thread's force over its drag (the end row's balance)
        sgn = 1.0 if e == 0 else -1.0
        i = 0 if e == 0 else N - 1
        j0 = 0 if e == 0 else N - 2
        j1 = 1 if e == 0 else N - 3
        i1 = 1 if e == 0 else N - 2
        i2 = 2 if e == 0 else N - 3
        tau = st.tau
        taup = st.taup
        t0 = tau[j0] if first else ea * tau[j0] - eb * taup[j0]
        t1 = tau[j1] if first else ea * tau[j1] - eb * taup[j1]
        zeta = es[E_ZETA + e]
        pull = sgn * eta * (w0 * t0 + w1 * t1 + es[E_TCORR + e]) / zeta
        bend = E / (zeta * h * h * h)
        for a in range(3):
            if a < d:
                v[e, a] = pull * wk.seg[j0, a] - bend * (X[i, a] - 2.0 * X[i1, a] + X[i2, a])
            else:
                v[e, a] = 0.0
            v[e, a] += cu[e, a]
    pts = wk.pts3 if d < 3 else wk.Xs
    slip = np.empty(3)
    strain = np.empty((3, 3))
    spin = np.zeros(3)
    for e in range(2):
        if R[e] <= 0.0:
            continue
        sphere_slip_and_strain(cu[e], cJ[e], v[e], slip, strain)
        add_sphere_disturbance(pts, c[e], R[e], slip, strain, spin, wk.u3)
        if E == 0.0:
            # the gradient enters only the ill-posedness check's scale, through its largest
            # entry: it is largest next to the sphere, so only the nearest nodes get it
            k0 = 0 if e == 0 else N - NEAR_NODES
            add_sphere_disturbance_gradient(pts[k0:k0 + NEAR_NODES], c[e], R[e], slip, strain, spin,
                                            wk.J3[k0:k0 + NEAR_NODES])
    for e in range(2):
        if R[e] <= 0.0 or is_held_sphere(code[e], par[P_R0 + e]):
            continue
        i = 0 if e == 0 else N - 1
        for a in range(3):
            wk.u3[i, a] = cu[e, a] - o[e, a]
