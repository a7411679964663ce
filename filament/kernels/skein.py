"""Skeins: the peel root at each end, the stored thread and its depletion (SPEC section 1).

A skein releases thread at the peel speed ``V`` with ``T_end = alpha V^m``.  In the
coupled step the end tensions are affine in the two peel speeds (the speeds enter
the linear system only through its right-hand side), so the peel law leaves one
monotone scalar root per peeling end, or two coupled ones solved by Gauss-Seidel.
That holds while releasing thread lowers the end tension (``dT/dV < 0``); where the
linearised thread answers a release with a higher tension (a thread compressed and
buckled next to its skein), the end is held while the thread pushes on it at rest and
otherwise takes its peel speed explicitly from the peel law at the last step's tension
(:func:`non_monotone_speed`, :func:`explicit_peel_speed`).

Near depletion the stored thread ``l`` vanishes like ``(t_dep - t)^p``; the smooth
variable is ``q = l^(1/p)``, which falls linearly in time.
"""
import math

from numba import njit

from ..laws import peel_speed_scalar
from .bdf import bdf_update
from .layout import (E_DEPL, E_KIND, E_LNEXT, E_PRESCRIBED, E_TDEP, E_VFIX, END_FREE, END_SKEIN,
                     END_SKEIN_PINNED, P_M, P_ORDER1, P_STORED, S_FIRST, S_STEPS, S_T)

#: a threshold end (m = 0) stalls when its drive exceeds the threshold alpha by less
#: than this fraction of alpha, and a stalled one restarts only above twice that:
#: the end tension carries round-off of about 1e-12 relative, which would otherwise
#: switch the peel speed on and off at that level (complementarity up to round-off)
THRESHOLD_DEADBAND = 1e-10
#: a skein that never depletes (m <= 1/3, free) keeps at least this fraction of its
#: thread, so that its sphere (R >= 1e-5 R0) and drag stay representable
STORED_FLOOR = 1e-15
#: within this many steps of a depletion (judged in q) a whole step is backward Euler
NEAR_STEPS = 4.0


@njit(cache=True, error_model="numpy")
def is_skein(code):
    return code == END_SKEIN or code == END_SKEIN_PINNED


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
def extrapolate_stored(code, m, l_now, l_prev, w):
    """Stored thread at t^(n+1) extrapolated linearly in the smooth variable l^(1/p)
    (``w`` the step ratio dt / dt_prev).

    Linear extrapolation of l itself is badly off near depletion, where l ~ tau^3
    (m = 1/2): it makes the sphere too small and delays depletion by a few steps.
    """
    pw = depletion_power(code, m)
    if pw <= 1.0 or l_now <= 0.0:
        return (1.0 + w) * l_now - w * l_prev
    qn = l_now ** (1.0 / pw)
    qp = l_prev ** (1.0 / pw)
    q = (1.0 + w) * qn - w * qp
    return q ** pw if q > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def near_depletion(code, m, l_now, l_prev):
    """True within NEAR_STEPS steps of emptying, judged from q = l^(1/p)."""
    pw = depletion_power(code, m)
    if pw <= 0.0:
        return False
    qn = l_now ** (1.0 / pw)
    qp = l_prev ** (1.0 / pw)
    return qp > qn and qn <= NEAR_STEPS * (qp - qn)


@njit(cache=True, error_model="numpy")
def peel_root(alpha, m, a, b, was_peeling):
    """Peel speed V >= 0 with ``alpha V^m = a + b V`` (the end tension, affine in V).

    ``b < 0``: releasing faster lowers the tension.  Returns NaN otherwise.
    ``was_peeling``: the end released thread in the last step (the threshold's state).
    """
    if not (b < 0.0):
        return math.nan
    if m == 0.0 and a - alpha <= (1.0 if was_peeling else 2.0) * THRESHOLD_DEADBAND * alpha:
        return 0.0
    return peel_speed_scalar(alpha, m, -b, -a / b)


@njit(cache=True, error_model="numpy")
def explicit_peel_speed(alpha, m, T_last, V_last):
    """The peel speed from the peel law at the last step's end tension ``T_last``:
    ``V = (T_last / alpha)^(1/m)`` while the thread pulls, 0 while it pushes.

    The fallback of an end whose linearised tension does not fall with its peel speed
    (``T = a + b V`` with ``b >= 0``).  There ``alpha V^m = a + b V`` has no root, or
    two, or a root that belongs to a thread released into its own compression; the
    affine model of ``T(V)`` is not a trustworthy one, so the peel law is applied with
    the last known tension instead (one step's lag: first order in such steps, while
    the rest of the step is solved implicitly as usual).  It is continuous with the
    last step: after a step that obeyed its law, ``T_last = alpha V_last^m`` and the
    speed is kept; an end that was held by a pushing thread stays held.  A threshold
    law (m = 0) fixes the tension, not the speed, so its last speed is kept.
    """
    if m == 0.0 or alpha == 0.0:
        return V_last if V_last > 0.0 else 0.0
    if not (T_last > 0.0):
        return 0.0
    return (T_last / alpha) ** (1.0 / m)


@njit(cache=True, error_model="numpy")
def non_monotone_speed(a_rest, V_explicit):
    """The peel speed of an end whose linearised tension ``a_rest + b V`` does not fall
    with V (``b >= 0``): 0 while the thread pushes on the skein at rest
    (``a_rest <= 0``; V = 0 with T <= 0 is then a solution of the peel law's
    complementarity, the one of a skein that is not pulled), else the explicit speed
    (:func:`explicit_peel_speed`), as no root of the linearised law can be trusted."""
    return 0.0 if a_rest <= 0.0 else V_explicit


@njit(cache=True, error_model="numpy")
def follows_linearised_law(B_ee):
    """True where the end's linearised tension falls with its own peel speed, so that
    the implicit peel law has exactly one root (:func:`peel_root`); NaN counts as true,
    so that a non-finite solve still fails there."""
    return not (B_ee >= 0.0)


@njit(cache=True, error_model="numpy")
def end_speeds(peel, Vfix, A, B, alpha, m, Vlast, Vexpl, V):
    """Peel speeds of both ends; ``T_e = A[e] + B[e, 0] V_0 + B[e, 1] V_1``.

    ``peel[e]``: 1 when end e follows its peel law, else ``V_e = Vfix[e]``; ``Vlast``
    the speeds of the last step.  A peeling end with ``B[e, e] >= 0`` takes
    :func:`non_monotone_speed` (``Vexpl[e]``: :func:`explicit_peel_speed`) and the other
    end solves its law with it.
    Returns the number of Gauss-Seidel sweeps (two peeling ends), -1 on failure.
    """
    p0 = peel[0]
    p1 = peel[1]
    V[0] = Vfix[0]
    V[1] = Vfix[1]
    held0 = p0 == 1 and not follows_linearised_law(B[0, 0])
    held1 = p1 == 1 and not follows_linearised_law(B[1, 1])
    if held0:
        V[0] = non_monotone_speed(A[0] + B[0, 1] * (Vlast[1] if p1 == 1 else V[1]), Vexpl[0])
        p0 = 0
    if held1:
        V[1] = non_monotone_speed(A[1] + B[1, 0] * (Vlast[0] if peel[0] == 1 and not held0
                                                    else V[0]), Vexpl[1])
        p1 = 0
    n_peel = p0 + p1
    if n_peel == 0:
        return 0
    if n_peel == 1:
        e = 0 if p0 == 1 else 1
        o = 1 - e
        V[e] = peel_root(alpha[e], m[e], A[e] + B[e, o] * V[o], B[e, e], Vlast[e] > 0.0)
        return 0 if math.isfinite(V[e]) else -1
    V0 = V[0]
    V1 = V[1]
    for it in range(1, 2001):
        V0n = peel_root(alpha[0], m[0], A[0] + B[0, 1] * V1, B[0, 0], Vlast[0] > 0.0)
        V1n = peel_root(alpha[1], m[1], A[1] + B[1, 0] * V0n, B[1, 1], Vlast[1] > 0.0)
        if not (math.isfinite(V0n) and math.isfinite(V1n)):
            return -1
        change = abs(V0n - V0) + abs(V1n - V1)
        scale = abs(V0n) + abs(V1n) + 1e-300
        V0 = V0n
        V1 = V1n
        if change <= 1e-15 * scale:
            break
    V[0] = V0
    V[1] = V1
    return it


@njit(cache=True, error_model="numpy")
def _prescribe(es, e, V, lnext):
    es[E_PRESCRIBED + e] = 1.0
    es[E_VFIX + e] = V
    es[E_LNEXT + e] = lnext


@njit(cache=True, error_model="numpy", inline="always")
def stored_thread_update(par, st, es, V, first, dt, dt_prev, w):
    """The stored thread of each skein at t^(n+1) from its peel speed ``V``, and depletion.

    Fills ``es[E_LNEXT]``; an end that empties within this step, or is within a few
    steps of it (backward Euler in ``q = l^(1/p)``), is prescribed the speed that
    releases what is left (``es[E_PRESCRIBED]``, ``es[E_VFIX]``), with its depletion time
    ``es[E_TDEP]`` and ``es[E_DEPL]`` (1 depleted, 2 a never-depleting skein halved).
    Returns True when an end was prescribed (the step must then be backward Euler).
    """
    return _stored_thread_update(par, st.sc, st.code, st.lrem, st.lremp, es, V, first, dt,
                                 dt_prev, w)


@njit(cache=True, error_model="numpy")
def _stored_thread_update(par, sc, code, lrem, lremp, es, V, first, dt, dt_prev, w):
    idt = 1.0 / dt
    t_old = sc[S_T]
    pos_first = False
    for e in range(2):
        ce = code[e]
        if es[E_PRESCRIBED + e] > 0.0:
            continue
        es[E_LNEXT + e] = lrem[e]
        if not is_skein(ce):
            continue
        pw = depletion_power(ce, par[P_M + e])
        l_now = lrem[e]
        if first and pw > 0.0 and near_depletion(ce, par[P_M + e], l_now, lremp[e]):
            # forward step in q = l^(1/p): dq/dt = -V q^(1-p) / p is smooth through depletion
            qn = l_now ** (1.0 / pw)
            qnew = qn - dt * V[e] * qn ** (1.0 - pw) / pw if qn > 0.0 else 0.0
            if qnew <= 0.0:
                es[E_TDEP + e] = t_old + dt * qn / (qn - qnew) if qn > qnew else t_old
                lnew = 0.0
                es[E_DEPL + e] = 1.0
            else:
                lnew = qnew ** pw
            _prescribe(es, e, (l_now - lnew) * idt, lnew)
            pos_first = True
            continue
        lnew = bdf_update(l_now, lremp[e], -V[e], dt, first, w)
        if lnew <= 0.0 or es[E_KIND + e] == END_FREE:
            if pw > 0.0:
                # emptied within this step (a step too coarse to have seen it coming):
                # q = l^(1/p) falls linearly in t, extrapolate it to zero
                qn = l_now ** (1.0 / pw)
                qp = lremp[e] ** (1.0 / pw) if sc[S_STEPS] >= 1.0 else qn
                tdep = t_old + dt
                if qp > qn:
                    tdep = t_old + dt_prev * qn / (qp - qn)
                es[E_TDEP + e] = tdep
                lnew = 0.0
                es[E_DEPL + e] = 1.0
            else:
                # a free skein with m <= 1/3 never depletes in finite time (paper,
                # near-depletion analysis): a step that would empty it is too coarse
                lnew = 0.5 * l_now
                if lnew < STORED_FLOOR * par[P_STORED + e]:
                    lnew = l_now   # keep a finite sphere: the speed is zero then
                es[E_DEPL + e] = 2.0
            _prescribe(es, e, (l_now - lnew) * idt, lnew)
            pos_first = True
            continue
        es[E_LNEXT + e] = lnew
    return pos_first


@njit(cache=True, error_model="numpy", inline="always")
def backward_euler_step(par, st):
    """Whether this step is BDF1: the first after a start or an end-condition change,
    every step of the first-order integrator, and the steps next to a depletion."""
    return _backward_euler_step(par, st.sc, st.code, st.lrem, st.lremp)


@njit(cache=True, error_model="numpy")
def _backward_euler_step(par, sc, code, lrem, lremp):
    first = sc[S_FIRST] > 0.0 or par[P_ORDER1] > 0.0
    if not first:
        for e in range(2):
            if is_skein(code[e]) and near_depletion(code[e], par[P_M + e], lrem[e], lremp[e]):
                first = True
    return first
