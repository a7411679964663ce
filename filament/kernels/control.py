"""Error-controlled time steps: local error estimate, PI controller, adaptive advance.

The step is variable-step SBDF2 (:func:`filament.kernels.bdf.bdf_coefficients`).
Its local error is estimated by Milne's device: the quadratic extrapolation ``y^P``
through the last three accepted states is a predictor of the same order, and for
BDF2 the local error is ``C (y^(n+1) - y^P)`` with ``C = 2/11`` at equal steps
(BDF2's error constant -2/9 against the predictor's 1).  With ``tol`` the local
tolerance of :func:`local_tolerance`, it is measured on

* the node positions, scaled by ``atol + tol L`` (L the thread length);
* the stored thread of every skein, ``l`` against ``atol + tol L`` (what the released
  length, t50 and t_dep are read from) and its variable ``q = l^(1/p)``
  (:func:`filament.kernels.skein.depletion_power`), which falls linearly in time
  through a depletion whose peel speed collapses with the sphere, against
  ``tol q_stored``: the larger of the two, or ``l``'s alone where the release speed is
  the steadier of the two rates over the step (a thread that keeps peeling at a finite
  speed to the end empties linearly in ``l``, where ``q`` has a singular slope), and
  neither once what is left empties within the step's time tolerance.

A step with error norm ``err <= 1`` is accepted and the next step is
``dt * 0.9 err^(-0.7/3) err_prev^(0.4/3)`` (a PI controller, Gustafsson 1991), the
ratio bounded to [0.2, 2] (BDF2 stays zero-stable for ratios below 1 + sqrt 2; with the
nonlocal operator, which is explicit, to :func:`filament.kernels.nonlocal_flow.step_ratio_limit`);
a rejected step is retried at ``dt * max(0.2, 0.9 err^(-1/3))``.  A step that fails
outright (non-finite, singular) is retried at a quarter.  The first two steps have
no three-state history: they are taken at the first step (``numerics.dt`` or the
automatic one) and judged afterwards by the engine
(:meth:`filament.engine.Filament._start_adaptive`).
"""
import math

from numba import njit

from .layout import (P_ATOL, P_DT, P_DTMAX, P_DTMIN, P_M, P_NONLOCAL, P_RTOL, P_STORED, P_TEND,
                     S_DTHI, S_DTLO,
                     S_DTNEXT, S_DTPREV, S_DTPREV2, S_ERRPREV, S_LIMIT, S_REJECTED, S_STEPS,
                     S_T, ST_BLOWUP, ST_DEPLETED, ST_OK, ST_REGRID)
from .skein import depletion_power, is_skein
from .layout import E_HNEW, E_LNEXT, E_V
from .nonlocal_flow import step_ratio_limit
from .step import commit_step, regrid_wanted, solve_step

#: the local tolerance per step is about rtol / GLOBAL_MARGIN (:func:`local_tolerance`):
#: local errors add up over the hundreds of steps of a run, and this margin keeps the
#: global errors of t50 and t_dep of the paper's cases within about rtol
#: (docs/accuracy-adaptive.md)
GLOBAL_MARGIN = 30.0
#: BDF2's local error against the quadratic predictor's difference (equal steps)
MILNE = 2.0 / 11.0
SAFETY = 0.9
GROW_MAX = 2.0
SHRINK_MIN = 0.2
#: the error norm's limiting quantity (S_LIMIT)
LIMIT_POSITIONS, LIMIT_STORED = 1.0, 2.0


@njit(cache=True, error_model="numpy")
def quadratic_weights(h2, h1, dt):
    """Weights of y^(n-2), y^(n-1), y^n in the quadratic through them, evaluated dt
    after y^n (h1 = t^n - t^(n-1), h2 = t^(n-1) - t^(n-2))."""
    # nodes at -h1 - h2, -h1, 0; evaluate at dt
    a = -h1 - h2
    b = -h1
    w0 = (dt - b) * dt / ((a - b) * a)
    w1 = (dt - a) * dt / ((b - a) * b)
    w2 = (dt - a) * (dt - b) / (a * b)
    return w0, w1, w2


@njit(cache=True, error_model="numpy")
def error_norm(model, st, wk, length):
    """Scaled local error of the step in the workspace (>= 0), and what limits it."""
    par = model.par
    sc = st.sc
    dt = par[P_DT]
    w0, w1, w2 = quadratic_weights(sc[S_DTPREV2], sc[S_DTPREV], dt)
    rtol = local_tolerance(par[P_RTOL])
    scale = par[P_ATOL] + rtol * length
    N, d = st.X.shape
    worst = 0.0
    for i in range(N):
        for a in range(d):
            pred = w0 * st.Xpp[i, a] + w1 * st.Xp[i, a] + w2 * st.X[i, a]
            worst = max(worst, abs(wk.Xnew[i, a] - pred))
    err = MILNE * worst / scale
    limit = LIMIT_POSITIONS
    es = wk.ends
    for e in range(2):
        if not is_skein(st.code[e]):
            continue
        pw = depletion_power(st.code[e], par[P_M + e])
        p = pw if pw > 0.0 else 1.0
        stored = par[P_STORED + e]
        lnew = es[E_LNEXT + e]
        q = lambda_q(lnew, p)
        qp = w0 * lambda_q(st.lrempp[e], p) + w1 * lambda_q(st.lremp[e], p) + w2 * lambda_q(st.lrem[e], p)
        eq = MILNE * abs(q - qp) / (rtol * lambda_q(stored, p) + 1e-300)
        # the released thread itself, against the thread's length: what t50 and t_dep
        # are read from (the smooth variable alone would allow errors of rtol times the
        # whole stored length while only a little is out)
        lp = w0 * st.lrempp[e] + w1 * st.lremp[e] + w2 * st.lrem[e]
        el = MILNE * abs(lnew - lp) / scale
        eq = max(eq, el)
        # the stored thread is judged in the variable whose rate is the steadier over the
        # step: near a depletion q, whose rate V q^(1-p) / p stays finite where the peel
        # speed collapses with the sphere (l ~ tau^p), and l itself where the thread keeps
        # peeling at a finite speed to the end (l ~ tau, where q has a singular slope);
        # away from one, q's rate changes by its extra factor q^(1-p) too, and l counts
        if steadier_in_length(st.V[e], es[E_V + e], q, lambda_q(st.lrem[e], p), p):
            eq = el
        if within_tolerance_of_depletion(lnew, es[E_V + e], p, rtol * st.sc[S_T]):
            # what is left empties within the time the step may be off: it is released
            # by the depletion step (kernels/skein.py), whatever its variables do
            eq = 0.0
        if eq > err:
            err = eq
            limit = LIMIT_STORED
    return err, limit


@njit(cache=True, error_model="numpy")
def within_tolerance_of_depletion(l, v, p, time_tol):
    """Whether the stored thread ``l``, released at ``v``, empties within ``time_tol``:
    ``p l / v`` bounds the time left both where the peel speed stays finite (``l / v``)
    and where it collapses as ``l^(1 - 1/p)`` (``p l / v``)."""
    return l > 0.0 and v > 0.0 and p * l <= v * time_tol


@njit(cache=True, error_model="numpy")
def steadier_in_length(v_now, v_new, q_new, q_now, p):
    """Whether the stored thread's rate of release, ``V``, changed less over the step
    (relatively) than the rate of its variable ``q``, ``V q^(1-p) / p``."""
    if q_new <= 0.0 or q_now <= 0.0:
        return False
    r_now = v_now * q_now ** (1.0 - p)
    r_new = v_new * q_new ** (1.0 - p)
    dv = abs(v_new - v_now) / max(abs(v_new), abs(v_now), 1e-300)
    dr = abs(r_new - r_now) / max(abs(r_new), abs(r_now), 1e-300)
    return dv < dr


@njit(cache=True, error_model="numpy")
def local_tolerance(rtol):
    """The tolerance one step may use for a run asked to deliver ``rtol``.

    Local errors of O(dt^3) controlled to a tolerance tol add up to a global error of
    O(tol^(2/3)) over the O(tol^(-1/3)) steps of a run, so the global error per unit
    tolerance grows like tol^(-1/3).  ``(rtol / GLOBAL_MARGIN) (rtol / 1e-4)^(1/3)``
    compensates that, so that the delivered error stays proportional to rtol
    (docs/accuracy-adaptive.md measures it over rtol = 1e-3 .. 1e-6).
    """
    return rtol / GLOBAL_MARGIN * (rtol / 1e-4) ** (1.0 / 3.0)


@njit(cache=True, error_model="numpy")
def lambda_q(l, p):
    """q = l^(1/p), the stored thread's smooth variable (0 for an empty skein)."""
    return l ** (1.0 / p) if l > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def rejected_step_factor(err):
    """The factor a rejected step is retried with (error norm ``err`` > 1)."""
    return max(SHRINK_MIN, SAFETY * err ** (-1.0 / 3.0))


@njit(cache=True, error_model="numpy")
def pi_step_factor(err, err_prev):
    """The PI controller's factor for the next step from this step's error norm and the
    last accepted one's, clipped to [SHRINK_MIN, GROW_MAX]."""
    e_now = max(err, 1e-10)
    e_prev = max(err_prev, 1e-10)
    fac = SAFETY * e_now ** (-0.7 / 3.0) * e_prev ** (0.4 / 3.0)
    return min(GROW_MAX, max(SHRINK_MIN, fac))


@njit(cache=True, error_model="numpy")
def landing_step(t, dt, t_end):
    """The step from ``t`` and whether it lands on ``t_end``: a step that would pass
    t_end (or stop short of it by less than a millionth of a step) is shortened or
    stretched to end there, so the run's last state is at t_end, not past it."""
    left = t_end - t
    if left > 0.0 and dt >= left * (1.0 - 1e-6):
        return left, True
    return dt, False


@njit(cache=True, error_model="numpy")
def advance_adaptive(t_stop, max_steps, model, st, wk):
    """Accepted steps until ``t >= t_stop`` (the last one may pass it: outputs come
    from dense output; it lands on ``run.t_end``, :func:`landing_step`), ``max_steps``
    steps, or an event.  Returns (status, steps);
    a step that would need ``dt < numerics.dt_min`` ends with ST_BLOWUP and
    ``S_LIMIT`` naming what forced it (``sc[S_DTNEXT]`` the step it asked for)."""
    par = model.par
    sc = st.sc
    done = 0
    while done < max_steps and sc[S_T] < t_stop:
        dt = sc[S_DTNEXT]
        dt = min(max(dt, par[P_DTMIN]), par[P_DTMAX])
        dt, landing = landing_step(sc[S_T], dt, par[P_TEND])
        par[P_DT] = dt
        status = solve_step(model, st, wk)
        if status == ST_REGRID:
            return status, done   # the nodes do not resolve the new shape: a new grid first
        if status != ST_OK and status != ST_DEPLETED:
            if dt <= par[P_DTMIN]:
                return status, done
            sc[S_REJECTED] += 1.0
            sc[S_DTNEXT] = max(0.25 * dt, par[P_DTMIN])
            continue
        length = wk.ends[E_HNEW] * (st.X.shape[0] - 1)
        if sc[S_STEPS] >= 2.0:
            err, limit = error_norm(model, st, wk, length)
        else:
            err, limit = 0.0, LIMIT_POSITIONS
        if err > 1.0 and not math.isnan(err) and dt > par[P_DTMIN]:
            sc[S_REJECTED] += 1.0
            sc[S_DTNEXT] = dt * rejected_step_factor(err)
            sc[S_LIMIT] = limit
            if sc[S_DTNEXT] < par[P_DTMIN] * (1.0 - 1e-12):
                sc[S_DTNEXT] = par[P_DTMIN]
            continue
        if err > 1.0 and dt <= par[P_DTMIN]:
            sc[S_LIMIT] = limit
            return ST_BLOWUP, done   # the tolerance needs a step below dt_min
        commit_step(model, st, wk, status)
        done += 1
        sc[S_DTLO] = min(sc[S_DTLO], dt) if sc[S_DTLO] > 0.0 else dt
        sc[S_DTHI] = max(sc[S_DTHI], dt)
        if sc[S_STEPS] <= 2.0:
            fac = 1.0    # the history is being built: keep the first step
        else:
            fac = pi_step_factor(err, sc[S_ERRPREV])
            if par[P_NONLOCAL] > 0.0:
                # the explicit nonlocal operator bounds the step ratio
                fac = min(fac, max(1.0, step_ratio_limit(par, length, st.X.shape[0])))
            sc[S_ERRPREV] = err
        sc[S_DTNEXT] = min(max(dt * fac, par[P_DTMIN]), par[P_DTMAX])
        if landing:
            sc[S_T] = par[P_TEND]   # on run.t_end to the last bit
        if status == ST_DEPLETED:
            return status, done
        if regrid_wanted(par, st):
            return ST_REGRID, done
    return ST_OK, done
