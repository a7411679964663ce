"""The nonlocal slender-body operator in the step (``hydrodynamics.nonlocal``).

The full equation of motion (Tornberg & Shelley 2004) is
``8 pi mu (x_t - u) = -Lambda[f] - K[f]`` with ``f = E x_ssss - (T x_s)_s``, the force
per length the fluid exerts on the thread's elastic body (the thread's own elastic force,
negated).  The local part ``-Lambda[f]/(8 pi mu) = M ((T x_s)_s - E x_ssss) / eta`` is the
local drag the motion rows already solve implicitly (:mod:`.motion`); this module adds the
nonlocal part as an explicit velocity, ``-K_reg[f*] / (8 pi mu)``, to the flow the motion
rows see, with ``f*`` extrapolated like the shape: ``f* = (1 + w) f^n - w f^(n-1)`` (step
ratio ``w``), ``f^n`` on a backward-Euler step (the run's very first step: the force of
its first, local-drag-only solve, :func:`add_nonlocal_flow`).

* ``f^n`` comes from the committed state ``(X^n, tau^n)``: tension ``T = eta(L^n) tau``
  and bending by the motion rows' own stencils.  A node of the grid is not a material point when
  thread is released, but ``f`` and ``X`` are both extrapolated at a fixed grid label, so
  ``f*`` is the force density at the node's extrapolated position; no advection term enters.
* At the two end nodes ``f`` is the quadratic extrapolation of the three nearest interior
  nodes (:func:`thread_force`).  The velocity is added only to the nodes that have a
  motion row (interior nodes and free ends): a pinned end does not move and a sphere's
  force balance is its own (Stokes drag in the ambient flow, as without the effect).
* ``K_reg`` is the operator with the regularisation length ``P_NL_REG``
  (:func:`filament.kernels.nonlocal_sbt.nonlocal_operator`); why it is regularised and
  how that leaves the resolved modes alone: docs/hydrodynamics.md.
"""
import math

from numba import njit

from ..laws import slenderness, thread_drag
from .layout import END_FREE, E_KIND, P_E, P_L0, P_MU, P_NL_REG, P_R, P_STORED, S_STEPS
from .native import bending_stencil
from .nonlocal_sbt import nonlocal_operator, unit_tangents


@njit(cache=True, error_model="numpy")
def thread_force(X, tau, eta, E, h, c4, out):
    """``out[i] = E x_ssss - (T x_s)_s`` at every node (3 components, zero-padded), for the
    shape ``X`` with segment tensions ``T_j = eta tau_j``.

    The interior nodes by the motion rows' stencils (the bending ghosts of ``x_ss = 0``,
    which every end kind has); the two end nodes by quadratic extrapolation from the three
    nearest interior ones, whatever the end kind: ``f`` is smooth up to the end (it is
    ``T`` that jumps to zero at a free end), and the state's tensions need not match the
    end condition of this step (they do not on the step after a depletion)."""
    N, d = X.shape
    ih = 1.0 / h
    q = E * ih * ih * ih * ih
    for i in range(N):
        for a in range(3):
            out[i, a] = 0.0
    # tension: -(T_i e_i - T_(i-1) e_(i-1)) / h, with e the unit segment directions
    for j in range(N - 1):
        ln = 0.0
        for a in range(d):
            v = X[j + 1, a] - X[j, a]
            ln += v * v
        s = eta * tau[j] * ih / math.sqrt(ln)
        for a in range(d):
            v = s * (X[j + 1, a] - X[j, a])
            out[j, a] -= v
            out[j + 1, a] += v
    if E > 0.0:
        for i in range(1, N - 1):
            bending_stencil(i, N, c4)
            for t in range(5):
                j = i + t - 2
                if 0 <= j <= N - 1 and c4[t] != 0.0:
                    for a in range(d):
                        out[i, a] += q * c4[t] * X[j, a]
    for a in range(d):
        out[0, a] = 3.0 * out[1, a] - 3.0 * out[2, a] + out[3, a]
        out[N - 1, a] = 3.0 * out[N - 2, a] - 3.0 * out[N - 3, a] + out[N - 4, a]


@njit(cache=True, error_model="numpy")
def thread_length(par, lrem):
    return par[P_L0] + (par[P_STORED] - lrem[0]) + (par[P_STORED + 1] - lrem[1])


@njit(cache=True, error_model="numpy")
def extrapolated_force(par, st, stencil, one_level, ea, eb, out, scratch):
    """``out = f*``: the force density of the committed state at t^(n+1),
    ``ea f^n - eb f^(n-1)`` from ``(X^n, tau^n)`` and ``(X^(n-1), tau^(n-1))``, or ``f^n``
    with ``one_level``; ``scratch`` holds ``f^(n-1)``."""
    N = st.X.shape[0]
    mu = par[P_MU]
    r = par[P_R]
    E = par[P_E]
    L = thread_length(par, st.lrem)
    thread_force(st.X, st.tau, thread_drag(mu, slenderness(r, L)), E, L / (N - 1), stencil, out)
    if one_level:
        return
    Lp = thread_length(par, st.lremp)
    thread_force(st.Xp, st.taup, thread_drag(mu, slenderness(r, Lp)), E, Lp / (N - 1), stencil,
                 scratch)
    for i in range(N):
        for a in range(3):
            out[i, a] = ea * out[i, a] - eb * scratch[i, a]


@njit(cache=True, error_model="numpy")
def add_nonlocal_flow(model, st, wk, first, ea, eb, h_op, predictor):
    """``wk.u3 += -K_reg[f*] / (8 pi mu)`` on the extrapolated shape ``wk.Xs`` (spacing
    ``h_op``), at the nodes with a motion row (``wk.ends[E_KIND]`` says which ends).

    The run's first step has no force history, and its initial shape need not satisfy the
    end conditions (an arc with free ends has curvature where ``x_ss = 0`` is imposed), so
    its bending force is a grid-scale spike that the implicit local part relaxes within the
    step but an explicit operator would carry at full size: its first solve (``predictor``)
    is local drag alone, and its later passes take ``f*`` from the solution just found
    (kernels/step.py: FIRST_STEP_NONLOCAL_PASSES); the second step takes ``f* = f^n``.

    Why the tension needs consistent history: it is fixed by the constraint at each step,
    so with an explicit ``K`` an error in it decays by a factor per *step*,
    ``e^(n+1) = m (2 e^n - e^(n-1))`` (``-m`` an eigenvalue of ``Lambda^-1 K``), whatever
    dt is; an O(1) inconsistency in the history would cost an O(dt) error in the positions."""
    par = model.par
    N, d = st.X.shape
    mu = par[P_MU]
    r = par[P_R]
    E = par[P_E]
    kind0 = int(wk.ends[E_KIND])
    kind1 = int(wk.ends[E_KIND + 1])
    if st.sc[S_STEPS] == 0.0:
        if predictor:
            return
        L = h_op * (N - 1)
        thread_force(wk.Xnew, wk.tau_new, thread_drag(mu, slenderness(r, L)), E, h_op,
                     wk.stencil, wk.nl_f)
        first = True
    else:
        # the second step: the history's tension is the first solve's (local drag only),
        # off by O(K/Lambda), and extrapolating it would set the tension ringing (it
        # settles in a number of steps, not a time: an O(dt) error)
        extrapolated_force(par, st, wk.stencil, first or st.sc[S_STEPS] == 1.0, ea, eb,
                           wk.nl_f, wk.nl_fp)
    for i in range(N):
        for a in range(3):
            wk.nl_x[i, a] = wk.Xs[i, a] if a < d else 0.0
    wk.nl_h[0] = h_op
    unit_tangents(wk.nl_x, wk.nl_off, wk.nl_h, wk.nl_t)
    nonlocal_operator(wk.nl_x, wk.nl_t, wk.nl_f, wk.nl_off, wk.nl_h, par[P_NL_REG], wk.nl_v)
    scale = -1.0 / (8.0 * math.pi * mu)
    lo = 0 if kind0 == END_FREE else 1
    hi = N if kind1 == END_FREE else N - 1
    for i in range(lo, hi):
        for a in range(d):
            wk.u3[i, a] += scale * wk.nl_v[i, a]


@njit(cache=True, error_model="numpy")
def step_ratio_limit(par, length, nodes):
    """The largest step ratio ``w = dt / dt_prev`` at which the explicit operator stays
    stable, with a 5 % margin (``inf`` when every ratio is).

    On a mode where ``Lambda^-1 K`` has the eigenvalue ``-m`` (``0 < m < 1`` where
    ``Lambda + K`` is positive), the tension -- fixed by the constraint at each step, so the
    stiff limit of every mode -- obeys ``e^(n+1) = m ((1 + w) e^n - w e^(n-1))``, stable iff
    ``m w < 1`` (Jury).  The largest ``m`` is on the tangential modes, ``1 - floor / (2|c|)``
    with ``floor = 4 ln(reg / r) - 2`` the regularised operator's floor, or
    ``4 H_(N-1) / (2|c|)`` where the grid cannot carry the floor's modes (H the harmonic
    number).  Fixed steps (``w = 1``) are stable whenever ``Lambda + K`` is positive.
    """
    r = par[P_R]
    c = 1.0 / slenderness(r, length)         # |c| = -ln(eps^2 e)
    ratio = par[P_NL_REG] / r
    floor = 4.0 * math.log(ratio) - 2.0 if ratio > 0.0 else -math.inf
    n = nodes - 1
    harmonic = math.log(n) + 0.5772156649015329 + 0.5 / n
    m = min(4.0 * harmonic, 2.0 * c - max(floor, 0.0)) / (2.0 * c)
    if m <= 0.0:
        return math.inf
    return 0.95 / m
