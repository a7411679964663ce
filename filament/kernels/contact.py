"""Steric contact: threads that touch push each other apart instead of passing through.

A thread is a tube of radius r about its centreline; a sphere (skein or bead) a ball of
radius R about its centre, the end node, or with ``hydrodynamics.skein_flow``
``c = x_end + R n`` (the geometry of :mod:`filament.kernels.sphere_flow`).  Two bodies are in contact where the distance of
their centrelines (or of a centreline and a centre) falls to the contact distance
``D = r_a + r_b`` (or ``R + r``): the surfaces touch.  Contact is found between
*segments*, at their closest points, so a grid whose spacing is much larger than r still
sees every touch.

The contact force is solved with the step, implicitly (:func:`contact_pass`, called by
:func:`filament.kernels.threads.solve_all`).  Every step starts without contact forces;
after the step's solve, each pair of segments closer than ``D (1 + tol/2)`` (or than it
was at the step's start, if that was closer, but never within ``D (1 - 0.99 tol)``) gets a push
along the line of its closest points, an added velocity ``u_c`` of the segment's two nodes
(the contact point's share, split between the nodes in proportion to where it lies on the
segment) that would move the two contact points apart by the missing distance, half each
(a frozen thread and a sphere do not give way: the other body takes all of it).  The step
is solved again with those velocities, and again, accumulating, until every pair is at
least ``D (1 - tol)`` apart (``par[P_CONTACT_TOL]`` = ``contact.tolerance``).  The pushes
only add up, so the passes approach the contact from outside and stop there; a step that
does not get there within ``MAX_CONTACT_PASSES`` fails (BAD_CONTACT) and the controller
retries it shorter.

The added velocity enters the step where the flow does (the nodes that move with the
fluid), so the thread's inextensibility, bending and ends act on it as on any flow: the
push is the velocity a contact force density ``f_c = eta_perp u_c`` would give against
the local perpendicular drag.  Between two threads the pushes are equal and opposite, so
the pair's contact forces sum to zero and act along the line of centres (no net force and
no net torque: what a steric force conserves in Stokes flow).  So it is between a thread
and a free sphere; a held sphere is an obstacle whose reaction goes to its holder.

Within one thread, points closer along the thread than ``1.1 pi r`` are never in
contact: two points ``pi r`` apart along a centreline folded back at radius r already
face each other at 2 r, so nearer points are the same stretch of thread.  A thread's own spheres do not touch the
segments within ``2 (R + r)`` of their end (the thread leaves the sphere there).  Two
spheres touch at ``R_a + R_b``; a free sphere gives way through its end node, a held one
does not.
"""
import math

import numpy as np
from numba import njit

from .layout import (D_CONTACTS, D_MINGAP, E_C0, E_KIND, END_BEAD, END_FREE, END_SKEIN,
                     P_CONTACT_TOL, P_R, P_SKEIN_FLOW)
from .sphere_flow import end_offset, past_radius, sphere_radius_new

#: contact passes (solves) a step may take before it is refused
MAX_CONTACT_PASSES = 40
#: the largest factor the pushes of a pass are scaled up by
MAX_GAIN = 16.0
#: points of one thread closer than this times pi r along it do not touch
SELF_EXCLUSION = 1.1
#: pairs closer than D (1 + CONTACT_RANGE tol) count as contacts (records)
CONTACT_RANGE = 2.0


@njit(cache=True, error_model="numpy")
def clear_contact_velocities(works, running):
    for k in range(len(works)):
        if running[k] != 0:
            works[k].ct_u[:, :] = 0.0


@njit(cache=True, error_model="numpy")
def add_contact_velocity(model, st, wk):
    """``wk.u3 += wk.ct_u`` at the nodes that move with the fluid (as the other threads'
    flow: interior nodes, free ends, free spheres without ``skein_flow``)."""
    N = st.X.shape[0]
    u = wk.ct_u
    for i in range(1, N - 1):
        for a in range(3):
            wk.u3[i, a] += u[i, a]
    probed = model.par[P_SKEIN_FLOW] > 0.0
    for e in range(2):
        kind = int(wk.ends[E_KIND + e])
        if kind == END_FREE or ((kind == END_BEAD or kind == END_SKEIN) and not probed):
            i = 0 if e == 0 else N - 1
            for a in range(3):
                wk.u3[i, a] += u[i, a]


@njit(cache=True, error_model="numpy", inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, error_model="numpy")
def closest_points(p0, p1, q0, q1):
    """Parameters (s, t) in [0, 1] of the closest points of segments p0-p1 and q0-q1
    (the clamped solution of the 2 x 2 normal equations; parallel segments handled)."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    f = _dot(d2, r)
    tiny = 1e-300
    if a <= tiny and e <= tiny:
        return 0.0, 0.0
    if a <= tiny:
        return 0.0, min(max(f / e, 0.0), 1.0)
    c = _dot(d1, r)
    if e <= tiny:
        return min(max(-c / a, 0.0), 1.0), 0.0
    b = _dot(d1, d2)
    den = a * e - b * b
    s = min(max((b * f - c * e) / den, 0.0), 1.0) if den > 1e-12 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t = 1.0
        s = min(max((b - c) / a, 0.0), 1.0)
    return s, t


@njit(cache=True, error_model="numpy")
def _gather(models, states, works, running):
    """Every thread's nodes (3-D, zero z for a planar scene) in one array, from the
    solved shape of a running thread and the state of a frozen one; per node its thread
    and arclength, per thread its first node and its spheres (centre, radius)."""
    n = len(models)
    first = np.zeros(n + 1, np.int64)
    for k in range(n):
        first[k + 1] = first[k] + states[k].X.shape[0]
    M = first[n]
    P = np.zeros((M, 3))
    arc = np.zeros(M)
    owner = np.zeros(M, np.int64)
    sph_c = np.zeros((n, 2, 3))
    sph_r = np.zeros((n, 2))
    off = np.zeros(3)
    for k in range(n):
        X = works[k].Xnew if running[k] != 0 else states[k].X
        N, d = X.shape
        o = first[k]
        for i in range(N):
            owner[o + i] = k
            for a in range(d):
                P[o + i, a] = X[i, a]
            if i > 0:
                s = 0.0
                for a in range(3):
                    s += (P[o + i, a] - P[o + i - 1, a]) ** 2
                arc[o + i] = arc[o + i - 1] + math.sqrt(s)
        par = models[k].par
        st = states[k]
        for e in range(2):
            if running[k] != 0:
                R = sphere_radius_new(par, works[k].ends, st.code[e], e)
            else:
                R = past_radius(par, st.code[e], e, st.lrem[e])
            if R <= 0.0:
                continue
            if par[P_SKEIN_FLOW] > 0.0:
                end_offset(X, e, R, off)   # the thread leaves the sphere at its surface
            else:
                off[:] = 0.0               # the sphere is centred on the end node
            i = 0 if e == 0 else N - 1
            for a in range(3):
                sph_c[k, e, a] = P[o + i, a] + off[a]
            sph_r[k, e] = R
    return first, P, arc, owner, sph_c, sph_r


@njit(cache=True, error_model="numpy")
def _previous_points(states, first):
    """The nodes of every thread at the start of the step (for the side a pair was on)."""
    n = len(states)
    Q = np.zeros((first[n], 3))
    for k in range(n):
        X = states[k].X
        N, d = X.shape
        for i in range(N):
            for a in range(d):
                Q[first[k] + i, a] = X[i, a]
    return Q


@njit(cache=True, error_model="numpy")
def _previous_centres(models, states, first, Q, sph_r):
    """The spheres' centres at the start of the step (with this step's radii)."""
    n = len(states)
    out = np.zeros((n, 2, 3))
    off = np.zeros(3)
    for k in range(n):
        X = states[k].X
        N = X.shape[0]
        for e in range(2):
            R = sph_r[k, e]
            if R <= 0.0:
                continue
            if models[k].par[P_SKEIN_FLOW] > 0.0:
                end_offset(X, e, R, off)
            else:
                off[:] = 0.0
            i = first[k] if e == 0 else first[k] + N - 1
            for a in range(3):
                out[k, e, a] = Q[i, a] + off[a]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _goal(D, tol, before):
    """How far apart a pair's pushes aim to put it: half the tolerance beyond touching,
    but no further than it was at the step's start when that was closer (an overlap
    within the tolerance stays; undoing it in one step would take a push of any size
    at a short enough step, which error control could not resolve), and never within
    0.99 of the tolerance."""
    return max(min((1.0 + 0.5 * tol) * D, before), (1.0 - 0.99 * tol) * D)


@njit(cache=True, error_model="numpy", inline="always")
def _distance_at(Q, g, s, R, h, t):
    d2 = 0.0
    for a in range(3):
        d2 += ((Q[g, a] + s * (Q[g + 1, a] - Q[g, a])) - (R[h, a] + t * (R[h + 1, a] - R[h, a]))) ** 2
    return math.sqrt(d2)


@njit(cache=True, error_model="numpy", inline="always")
def _distance_to(Q, g, s, c):
    d2 = 0.0
    for a in range(3):
        d2 += (Q[g, a] + s * (Q[g + 1, a] - Q[g, a]) - c[a]) ** 2
    return math.sqrt(d2)


@njit(cache=True, error_model="numpy")
def _cell_keys(P, owner, first, cell, lo, dims):
    """The cell of every segment's midpoint (segments are numbered by their first node;
    a thread's last node starts none: key -1)."""
    M = P.shape[0]
    keys = np.full(M, -1, np.int64)
    for g in range(M - 1):
        if owner[g + 1] != owner[g]:
            continue
        ix = int((0.5 * (P[g, 0] + P[g + 1, 0]) - lo[0]) / cell)
        iy = int((0.5 * (P[g, 1] + P[g + 1, 1]) - lo[1]) / cell)
        iz = int((0.5 * (P[g, 2] + P[g + 1, 2]) - lo[2]) / cell)
        keys[g] = (ix * dims[1] + iy) * dims[2] + iz
    return keys


@njit(cache=True, error_model="numpy")
def _push(inc, cnt, g, s, normal, amount):
    """The nodes of segment g share a push ``amount`` of its point at s along ``normal``."""
    w = (1.0 - s) ** 2 + s * s
    for a in range(3):
        inc[g, a] += (1.0 - s) / w * amount * normal[a]
        inc[g + 1, a] += s / w * amount * normal[a]
    if s < 1.0:
        cnt[g] += 1.0
    if s > 0.0:
        cnt[g + 1] += 1.0


@njit(cache=True, error_model="numpy")
def contact_pass(models, states, works, running, gain):
    """One pass over the solved shapes of all threads: records each thread's contacts
    (``diag[D_CONTACTS]``, ``diag[D_MINGAP]``: its pairs within range and its smallest
    surface gap, centreline distance minus D, m) and adds to the contact velocities
    ``ct_u`` the pushes of every pair closer than ``D (1 + tol/2)``, times ``gain``.
    Returns the largest
    overlap, ``(D - distance) / D`` (negative when nothing touches), and the thread that
    has it (-1 when no pair is within range)."""
    n = len(models)
    tol = models[0].par[P_CONTACT_TOL]
    first, P, arc, owner, sph_c, sph_r = _gather(models, states, works, running)
    M = P.shape[0]
    r = np.zeros(n)
    rmax = 0.0
    for k in range(n):
        r[k] = models[k].par[P_R]
        rmax = max(rmax, r[k])
        states[k].diag[D_CONTACTS] = 0.0
        states[k].diag[D_MINGAP] = math.inf
    hmax = 0.0
    lo = np.full(3, math.inf)
    hi = np.full(3, -math.inf)
    for g in range(M):
        for a in range(3):
            lo[a] = min(lo[a], P[g, a])
            hi[a] = max(hi[a], P[g, a])
        if g + 1 < M and owner[g + 1] == owner[g]:
            hmax = max(hmax, arc[g + 1] - arc[g])
    reach = 2.0 * rmax * (1.0 + CONTACT_RANGE * tol)
    cell = hmax + reach
    dims = np.zeros(3, np.int64)
    while True:
        for a in range(3):
            dims[a] = int((hi[a] - lo[a]) / cell) + 1
        if float(dims[0]) * float(dims[1]) * float(dims[2]) < 1e18:
            break
        cell *= 2.0   # keys must fit an int64 (a sparse scene in a huge box)
    keys = _cell_keys(P, owner, first, cell, lo, dims)
    order = np.argsort(keys)
    sorted_keys = keys[order]
    inc = np.zeros((M, 3))
    cnt = np.zeros(M)
    Q = _previous_points(states, first)
    sph_q = _previous_centres(models, states, first, Q, sph_r)
    worst = -math.inf
    worst_k = -1
    nrm = np.zeros(3)
    p = np.zeros(3)
    q = np.zeros(3)
    for g in range(M - 1):
        if keys[g] < 0:
            continue
        kg = owner[g]
        ix = int((0.5 * (P[g, 0] + P[g + 1, 0]) - lo[0]) / cell)
        iy = int((0.5 * (P[g, 1] + P[g + 1, 1]) - lo[1]) / cell)
        iz = int((0.5 * (P[g, 2] + P[g + 1, 2]) - lo[2]) / cell)
        for jx in range(max(ix - 1, 0), min(ix + 2, dims[0])):
            for jy in range(max(iy - 1, 0), min(iy + 2, dims[1])):
                for jz in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                    key = (jx * dims[1] + jy) * dims[2] + jz
                    m = np.searchsorted(sorted_keys, key)
                    while m < M and sorted_keys[m] == key:
                        h = order[m]
                        m += 1
                        if h <= g:
                            continue    # each pair once
                        kh = owner[h]
                        s, t = closest_points(P[g], P[g + 1], P[h], P[h + 1])
                        if kh == kg:
                            along = abs(arc[g] + s * (arc[g + 1] - arc[g])
                                        - arc[h] - t * (arc[h + 1] - arc[h]))
                            if h == g + 1 or along < SELF_EXCLUSION * math.pi * r[kg]:
                                continue
                        D = r[kg] + r[kh]
                        dist2 = 0.0
                        for a in range(3):
                            p[a] = P[g, a] + s * (P[g + 1, a] - P[g, a])
                            q[a] = P[h, a] + t * (P[h + 1, a] - P[h, a])
                            nrm[a] = p[a] - q[a]
                            dist2 += nrm[a] * nrm[a]
                        if dist2 >= (D * (1.0 + CONTACT_RANGE * tol)) ** 2:
                            continue
                        dist = math.sqrt(dist2)
                        _record(states, kg, kh, dist - D)
                        over = (D - dist) / D
                        if over > worst:
                            worst = over
                            worst_k = kg
                        goal = _goal(D, tol, _distance_at(Q, g, s, Q, h, t))
                        if dist >= goal:
                            continue
                        _pair_normal(P, Q, g, h, s, t, nrm, dist)
                        share_g = 0.5 if running[kh] != 0 else 1.0
                        share_h = 0.5 if running[kg] != 0 else 1.0
                        if running[kg] != 0:
                            c0 = works[kg].ends[E_C0]
                            _push(inc, cnt, g, s, nrm, share_g * (goal - dist) * c0)
                        if running[kh] != 0:
                            c0 = works[kh].ends[E_C0]
                            for a in range(3):
                                nrm[a] = -nrm[a]
                            _push(inc, cnt, h, t, nrm, share_h * (goal - dist) * c0)
    # spheres against segments (a held sphere does not give way, a free one through its
    # end node)
    for k in range(n):
        for e in range(2):
            R = sph_r[k, e]
            if R <= 0.0:
                continue
            c = sph_c[k, e]
            for g in range(M - 1):
                if keys[g] < 0:
                    continue
                kg = owner[g]
                D = R + r[kg]
                if kg == k:
                    end_arc = arc[first[k]] if e == 0 else arc[first[k + 1] - 1]
                    if min(abs(arc[g] - end_arc), abs(arc[g + 1] - end_arc)) < 2.0 * D:
                        continue
                # quick reject: the segment's midpoint farther than D + half its length
                dm = 0.0
                for a in range(3):
                    dm += (0.5 * (P[g, a] + P[g + 1, a]) - c[a]) ** 2
                half = 0.5 * (arc[g + 1] - arc[g])
                reach_s = D * (1.0 + CONTACT_RANGE * tol) + half
                if dm >= reach_s * reach_s:
                    continue
                s, _ = closest_points(P[g], P[g + 1], c, c)
                dist2 = 0.0
                for a in range(3):
                    nrm[a] = P[g, a] + s * (P[g + 1, a] - P[g, a]) - c[a]
                    dist2 += nrm[a] * nrm[a]
                if dist2 >= (D * (1.0 + CONTACT_RANGE * tol)) ** 2:
                    continue
                dist = math.sqrt(dist2)
                _record(states, kg, k, dist - D)
                over = (D - dist) / D
                if over > worst:
                    worst = over
                    worst_k = kg
                goal = _goal(D, tol, _distance_to(Q, g, s, sph_q[k, e]))
                if dist >= goal or running[kg] == 0:
                    continue
                if dist > 1e-12 * D:
                    for a in range(3):
                        nrm[a] /= dist
                else:
                    _unit_from_previous(Q, g, s, c, nrm)
                gives = _sphere_gives_way(models[k], states[k], running[k], e)
                share = 0.5 if gives else 1.0
                _push(inc, cnt, g, s, nrm, share * (goal - dist) * works[kg].ends[E_C0])
                if gives:
                    for a in range(3):
                        nrm[a] = -nrm[a]
                    _push_end(inc, cnt, first, k, e, nrm, share * (goal - dist) * works[k].ends[E_C0])
    # spheres against spheres (a held one does not give way)
    for k in range(n):
        for e in range(2):
            R = sph_r[k, e]
            if R <= 0.0:
                continue
            for k2 in range(k, n):
                for e2 in range(2):
                    if (k2 == k and e2 <= e) or sph_r[k2, e2] <= 0.0:
                        continue
                    D = R + sph_r[k2, e2]
                    dist2 = 0.0
                    for a in range(3):
                        nrm[a] = sph_c[k, e, a] - sph_c[k2, e2, a]
                        dist2 += nrm[a] * nrm[a]
                    if dist2 >= (D * (1.0 + CONTACT_RANGE * tol)) ** 2:
                        continue
                    dist = math.sqrt(dist2)
                    _record(states, k, k2, dist - D)
                    over = (D - dist) / D
                    if over > worst:
                        worst = over
                        worst_k = k
                    back = 0.0
                    for a in range(3):
                        back += (sph_q[k, e, a] - sph_q[k2, e2, a]) ** 2
                    goal = _goal(D, tol, math.sqrt(back))
                    if dist >= goal:
                        continue
                    if dist > 1e-12 * D:
                        for a in range(3):
                            nrm[a] /= dist
                    else:
                        nrm[:] = 0.0
                        nrm[0] = 1.0
                    moves = _sphere_gives_way(models[k], states[k], running[k], e)
                    moves2 = _sphere_gives_way(models[k2], states[k2], running[k2], e2)
                    if not (moves or moves2):
                        continue
                    share = 0.5 if (moves and moves2) else 1.0
                    if moves:
                        _push_end(inc, cnt, first, k, e, nrm,
                                  share * (goal - dist) * works[k].ends[E_C0])
                    if moves2:
                        for a in range(3):
                            nrm[a] = -nrm[a]
                        _push_end(inc, cnt, first, k2, e2, nrm,
                                  share * (goal - dist) * works[k2].ends[E_C0])
    for k in range(n):
        if running[k] == 0:
            continue
        u = works[k].ct_u
        o = first[k]
        for i in range(u.shape[0]):
            c = cnt[o + i]
            if c > 0.0:
                for a in range(3):
                    u[i, a] += gain * inc[o + i, a] / c
    return worst, worst_k


@njit(cache=True, error_model="numpy")
def _sphere_gives_way(model, st, running, e):
    """A free sphere of a running thread moves by contact; a held one does not."""
    code = st.code[e]
    return running != 0 and (code == END_SKEIN or code == END_BEAD)


@njit(cache=True, error_model="numpy")
def _push_end(inc, cnt, first, k, e, normal, amount):
    """The end node of thread k at end e takes a push ``amount`` along ``normal``."""
    i = first[k] if e == 0 else first[k + 1] - 1
    for a in range(3):
        inc[i, a] += amount * normal[a]
    cnt[i] += 1.0


@njit(cache=True, error_model="numpy")
def _record(states, ka, kb, gap):
    for k in (ka, kb):
        dg = states[k].diag
        dg[D_CONTACTS] += 1.0
        dg[D_MINGAP] = min(dg[D_MINGAP], gap)


@njit(cache=True, error_model="numpy")
def _pair_normal(P, Q, g, h, s, t, nrm, dist):
    """The unit push direction of segment g away from segment h: along their closest
    points, unless those are nearly on top of each other or have changed sides within the
    step (a thread passing through the other), where the side at the step's start is the
    one kept."""
    side = 0.0
    back = np.zeros(3)
    for a in range(3):
        back[a] = (Q[g, a] + s * (Q[g + 1, a] - Q[g, a])) - (Q[h, a] + t * (Q[h + 1, a] - Q[h, a]))
        side += back[a] * nrm[a]
    if side > 0.0 and dist > 0.0:
        for a in range(3):
            nrm[a] /= dist
        return
    size = math.sqrt(_dot(back, back))
    if size > 0.0:
        for a in range(3):
            nrm[a] = back[a] / size
    elif dist > 0.0:
        for a in range(3):
            nrm[a] /= dist
    else:
        nrm[:] = 0.0


@njit(cache=True, error_model="numpy")
def _unit_from_previous(Q, g, s, c, nrm):
    size = 0.0
    for a in range(3):
        nrm[a] = Q[g, a] + s * (Q[g + 1, a] - Q[g, a]) - c[a]
        size += nrm[a] * nrm[a]
    size = math.sqrt(size)
    if size > 0.0:
        for a in range(3):
            nrm[a] /= size
