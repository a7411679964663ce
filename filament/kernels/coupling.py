"""The threads' flows on each other solved by a Krylov method (GMRES) within the step.

Let ``u`` be every running thread's other-threads flow at its targets and its spheres'
probes (``Work.ot_u``, ``Work.ot_probe_u``), one vector.  Solving every thread's step with
``u`` and summing the flow of the solutions' sources gives ``G(u)``
(kernels/interactions.py); the step's coupling is the fixed point ``u = G(u)``.  Each
thread's own solve is its block of the coupled system solved exactly (its banded
inverse), so ``G`` is the block-Jacobi preconditioned operator, and the fixed point is
the root of ``F(u) = u - G(u)``.

Plain passes ``u <- G(u)`` contract by the coupling's largest eigenvalue ``m``, which
reaches 0.9 for millimetre threads a few radii apart (kernels/interactions.py), so they
need hundreds of passes there.  Here the root is found by Newton's method on F, each
Newton step solved by GMRES with the Jacobian's products taken as differences of G,
``J v = v - (G(u + s v) - G(u)) / s``: G is affine in u up to the solves' own discrete
choices (a second linearisation, a backward-Euler retry), so one Newton step usually
lands, and GMRES needs about as many solves as the coupling has modes that matter.
Every product is one solve of every thread: the iterations are solves.
"""
import math

import numpy as np
from numba import njit

from .interactions import exchange_flows
from .layout import PROBES, ST_DEPLETED, ST_OK
from .step import solve_step

#: Krylov vectors before GMRES restarts
KRYLOV_DIM = 24
#: Newton steps (each one GMRES solve) before the coupling is judged
NEWTON_STEPS = 4
#: the differences' step, relative to the flow's size: small enough that the perturbed
#: solves make the same discrete choices as the base one, large against round-off
DIFFERENCE_STEP = 1e-4


@njit(cache=True, error_model="numpy")
def coupling_size(works, running):
    n = 0
    for k in range(len(works)):
        if running[k] != 0:
            n += 3 * works[k].ot_u.shape[0] + 3 * 2 * PROBES
    return n


@njit(cache=True, error_model="numpy")
def pack_flows(works, running, out):
    """``out``: the running threads' other-threads flows, one vector."""
    m = 0
    for k in range(len(works)):
        if running[k] == 0:
            continue
        u = works[k].ot_u
        for i in range(u.shape[0]):
            for a in range(3):
                out[m] = u[i, a]
                m += 1
        pu = works[k].ot_probe_u
        for e in range(2):
            for i in range(PROBES):
                for a in range(3):
                    out[m] = pu[e, i, a]
                    m += 1


@njit(cache=True, error_model="numpy")
def unpack_flows(works, running, vec):
    """The running threads' other-threads flows set from one vector."""
    m = 0
    for k in range(len(works)):
        if running[k] == 0:
            continue
        u = works[k].ot_u
        for i in range(u.shape[0]):
            for a in range(3):
                u[i, a] = vec[m]
                m += 1
        pu = works[k].ot_probe_u
        for e in range(2):
            for i in range(PROBES):
                for a in range(3):
                    pu[e, i, a] = vec[m]
                    m += 1


@njit(cache=True, error_model="numpy")
def largest(v):
    out = 0.0
    for x in v:
        out = max(out, abs(x))
    return out


@njit(cache=True, error_model="numpy")
def _norm(v):
    s = 0.0
    for x in v:
        s += x * x
    return math.sqrt(s)


@njit(cache=True, error_model="numpy")
def solve_each(models, states, works, running, status):
    """Every running thread's step with its current other-threads flow; ``status[k]``
    its status.  Returns the first failing thread, or -1."""
    for k in range(len(models)):
        status[k] = ST_OK
        if running[k] == 0:
            continue
        s = solve_step(models[k], states[k], works[k])
        status[k] = s
        if s != ST_OK and s != ST_DEPLETED:
            return k
    return -1


@njit(cache=True, error_model="numpy")
def _solve_with(models, states, works, running, status, u, g):
    """G(u) into g: every thread solved with the other threads' flow u, then the flow of
    the solutions' sources.  Returns the first failing thread, or -1."""
    unpack_flows(works, running, u)
    failed = solve_each(models, states, works, running, status)
    if failed >= 0:
        return failed
    exchange_flows(models, states, works, running, True)
    pack_flows(works, running, g)
    return -1


@njit(cache=True, error_model="numpy")
def newton_krylov(models, states, works, running, status, u, tol, floor, counts):
    """The coupling's fixed point by Newton-GMRES, from the flows ``u`` (typically the
    last fixed-point pass's G).  On return every thread is solved with the returned flows and
    ``works[k].ot_u`` holds G of them; returns (failed thread or -1, the change
    ``max |G(u) - u| / max(max |G(u)|, floor)`` of the last solve; ``floor``: the speed
    below which a flow is round-off for these threads).  ``counts[0]`` gains the GMRES
    iterations (each one solve of every thread), ``counts[1]`` the solves."""
    n = u.shape[0]
    g = np.empty(n)
    r = np.empty(n)
    trial = np.empty(n)
    gt = np.empty(n)
    V = np.zeros((KRYLOV_DIM + 1, n))
    H = np.zeros((KRYLOV_DIM + 1, KRYLOV_DIM))
    cs = np.zeros(KRYLOV_DIM)
    sn = np.zeros(KRYLOV_DIM)
    beta_e = np.zeros(KRYLOV_DIM + 1)
    change = math.inf
    failed = _solve_with(models, states, works, running, status, u, g)
    counts[1] += 1.0
    if failed >= 0:
        return failed, change
    for newton in range(NEWTON_STEPS):
        size = max(largest(g), floor)
        for i in range(n):
            r[i] = g[i] - u[i]
        change = largest(r) / size if size > 0.0 else 0.0
        if change <= tol:
            return -1, change
        beta = _norm(r)
        s = max(DIFFERENCE_STEP * _norm(g), DIFFERENCE_STEP * floor, 1e-300)
        for i in range(n):
            V[0, i] = r[i] / beta
        beta_e[:] = 0.0
        beta_e[0] = beta
        used = 0
        for j in range(KRYLOV_DIM):
            # w = J v_j = v_j - (G(u + s v_j) - G(u)) / s
            for i in range(n):
                trial[i] = u[i] + s * V[j, i]
            failed = _solve_with(models, states, works, running, status, trial, gt)
            counts[0] += 1.0
            counts[1] += 1.0
            if failed >= 0:
                return failed, change
            w = V[j + 1]
            for i in range(n):
                w[i] = V[j, i] - (gt[i] - g[i]) / s
            for q in range(j + 1):   # modified Gram-Schmidt
                h = 0.0
                for i in range(n):
                    h += w[i] * V[q, i]
                H[q, j] = h
                for i in range(n):
                    w[i] -= h * V[q, i]
            hn = _norm(w)
            H[j + 1, j] = hn
            if hn > 0.0:
                for i in range(n):
                    w[i] /= hn
            for q in range(j):       # the earlier rotations, then this column's own
                a = cs[q] * H[q, j] + sn[q] * H[q + 1, j]
                H[q + 1, j] = -sn[q] * H[q, j] + cs[q] * H[q + 1, j]
                H[q, j] = a
            den = math.hypot(H[j, j], H[j + 1, j])
            cs[j] = H[j, j] / den if den > 0.0 else 1.0
            sn[j] = H[j + 1, j] / den if den > 0.0 else 0.0
            H[j, j] = den
            H[j + 1, j] = 0.0
            beta_e[j + 1] = -sn[j] * beta_e[j]
            beta_e[j] = cs[j] * beta_e[j]
            used = j + 1
            # the linear residual, in the 2-norm; a tenth of the tolerance per entry
            if abs(beta_e[j + 1]) <= 0.1 * tol * size or hn == 0.0:
                break
        y = np.zeros(used)
        for q in range(used - 1, -1, -1):
            acc = beta_e[q]
            for p in range(q + 1, used):
                acc -= H[q, p] * y[p]
            y[q] = acc / H[q, q] if H[q, q] != 0.0 else 0.0
        for q in range(used):
            for i in range(n):
                u[i] += y[q] * V[q, i]
        failed = _solve_with(models, states, works, running, status, u, g)
        counts[1] += 1.0
        if failed >= 0:
            return failed, change
    size = max(largest(g), floor)
    for i in range(n):
        r[i] = g[i] - u[i]
    change = largest(r) / size if size > 0.0 else 0.0
    return -1, change
