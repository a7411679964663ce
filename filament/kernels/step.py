"""One time step of the full filament model (SPEC section 1), compiled.

Positions on the N nodes and tensions on the N-1 segments are solved together at
t^(n+1), in one banded linear system per step (linearly implicit BDF2, "SBDF2"):

1. the point of linearisation: the shape, the segment tensions, the peel speeds and
   the stored thread extrapolated to t^(n+1) (:func:`extrapolate_with_history`,
   :func:`extrapolate_ends`), the drag there (:func:`drag_coefficients`);
2. the geometry of the extrapolated shape (segment directions, node tangents), the
   flow there, the BDF history, the frozen coefficients (:func:`geometry`,
   :func:`flow_at_shape`, :func:`history`, :func:`frozen_coefficients`);
3. the end rows (:mod:`.ends`, :func:`assemble`); the interior nodes' motion rows and
   the inextensibility rows, built and solved by the compiled core (:mod:`.native`,
   :func:`solve_coupled`) for three right-hand sides: the solution is affine in the two
   peel speeds;
4. the peel speeds from the peel laws (:func:`peel_speeds`), the stored thread and
   depletion (:mod:`.skein`);
5. the new shape (:func:`combine`), and a second solve where the linearisation was
   too far off (:func:`coefficients_missed`, :func:`relinearise`);
6. the checks (:func:`check_new_state`), then, by the caller, :func:`commit`.

Bending, tension and the constraint are implicit; the flow and the coefficients
(mobility, directions, advection speed, the tension's transverse stiffness) are
extrapolated.  The first step after a start or an end-condition change, and the
steps that reach a depletion, are BDF1 (backward Euler).

Each phase takes the model, state and workspace tuples and is a thin wrapper, compiled
into the step (``inline="always"``), over a function on the arrays it uses: a function
with branches that takes the tuples costs 0.1-0.4 us a call (the reference counts of
some 60 arrays), inlined or not, which made several microseconds a step at N = 64.
:func:`whole_step` and :func:`commit_step` are compiled into their callers; the step
is one call, :func:`solve_step`, shared by every caller (it is the large one).
"""
import math

from numba import njit

from ..laws import skein_radius, slenderness, sphere_drag, thread_drag
from .bdf import bdf_coefficients, bdf_update
from .derivatives import (bdf_history, directions_and_tangents, first_nonfinite,
                          largest_turn, segment_extremes)
from .ends import (end_row, end_tension_correction, end_tension_weights, free_end_stiffness,
                   is_sphere)
from .flow import evaluate_flow_on
from .layout import (BAD_PEEL, BAD_POSITION, BAD_STEP, BAD_TENSION, D_BADNODE, D_BADQTY,
                     D_BADVAL, D_CLAMPS, D_DEFECT, D_EXPLICIT, D_LENERR, D_MAXLENERR, D_MAXT,
                     D_MAXTURN, D_TURN, D_TURNNODE, D_COARSEN_AFTER, E_TURN, E_TURNNODE, P_MAX_TURN,
                     P_REFINE_TURN, P_COARSEN_TURN, P_REFINE_SPACING, P_COARSEN_SPACING,
                     P_NODES_MIN, P_MAX_DEFECT, ST_REGRID,
                     D_MINT, D_PIVOT, D_T50, D_TDEP0, END_BEAD, END_FREE, P_ALPHA, P_DT, P_E,
                     P_L0, P_LMAX, P_M, P_MU, P_NEGTOL, P_NONLOCAL, P_ORDER1, P_OTHERS, P_R, P_R0,
                     P_SKEIN_FLOW, P_STORED, S_DTPREV, S_DTPREV2, S_FIRST, S_STEPS, S_SUB, S_T,
                     ST_BLOWUP, ST_DEPLETED, ST_ILLPOSED, ST_OK, ST_SINGULAR, E_A, E_ALPHA, E_B,
                     E_C0, E_DEPL, E_ETA, E_FIRST, E_HA, E_HB, E_HNEW, E_KFREE, E_KIND, E_LNEXT,
                     E_MEXP, E_NEXPL, E_PEEL, E_PRESCRIBED, E_R, E_SEGMAX, E_SEGMIN, E_TCORR,
                     E_TDEP, E_V, E_VEXPL, E_VFIX, E_VSTAR, E_W, E_ZETA, N_ENDS, E_PREDICT, P_CONTACT)
from .native import step_solve
from .contact import add_contact_velocity
from .interactions import add_other_threads_flow
from .nonlocal_flow import add_nonlocal_flow, thread_length
from .sphere_flow import add_sphere_flows
from .skein import (backward_euler_step, depletion_power, end_speeds, explicit_peel_speed, extrapolate_stored,
                    follows_linearised_law, is_skein, near_depletion, stored_thread_update)

#: a step whose segments come out longer or shorter than h by more than par[P_MAX_DEFECT]
#: (filament.engine.MAX_RESOLVED_LENGTH_ERROR) is refused: the linearisation about the
#: extrapolated shape no longer holds
#: linearise the constraint again about the new shape when a step leaves segments
#: off their length by more than this (relative), at most MAX_GEOMETRY_PASSES times;
#: above STIFF_DEFECT the step is taken again as backward Euler first
RELINEARISE_DEFECT = 1e-4
STIFF_DEFECT = 1e-2
MAX_GEOMETRY_PASSES = 6
#: solve again with the new peel speeds when the segment length they give differs
#: from the extrapolated one by more than this (relative)
COEFFICIENT_TOL = 1e-2
#: solves of the run's first step with the nonlocal operator, each with the force of
#: the one before (kernels/nonlocal_flow.py)
FIRST_STEP_NONLOCAL_PASSES = 4
#: sub-step the whole steps that come within SUB_TRIGGER steps of a depletion ...
SUB_TRIGGER = 32.0
#: ... into this many
SUBSTEPS = 32



@njit(cache=True, error_model="numpy", inline="always")
def extrapolate_with_history(st, wk, first, ea, eb, idt, ha, hb):
    """The shape ``X* = ea X^n - eb X^(n-1)`` at t^(n+1) (BDF1: ``X^n``) and
    :func:`history`, in one pass over ``X^n`` and ``X^(n-1)``."""
    _extrapolate_with_history(st.X, st.Xp, wk.Xs, wk.hist, first, ea, eb, idt, ha, hb)


@njit(cache=True, error_model="numpy")
def _extrapolate_with_history(X, Xp, Xs, hist, first, ea, eb, idt, ha, hb):
    xf = X.reshape(-1)
    xpf = Xp.reshape(-1)
    xsf = Xs.reshape(-1)
    hf = hist.reshape(-1)
    if first:
        for k in range(xf.shape[0]):
            x = xf[k]
            xsf[k] = x
            hf[k] = bdf_history(x, xpf[k], idt, True, ha, hb)
    else:
        for k in range(xf.shape[0]):
            x = xf[k]
            xp = xpf[k]
            xsf[k] = ea * x - eb * xp
            hf[k] = bdf_history(x, xp, idt, False, ha, hb)


@njit(cache=True, error_model="numpy", inline="always")
def stiffness(tau, taup, first, ea, eb, iso, stiff):
    """k_j = (1+2d) max(tau*_j, 0): the tension's transverse stiffness where it pulls."""
    n = stiff.shape[0]
    for j in range(n - 1):
        t = tau[j] if first else ea * tau[j] - eb * taup[j]
        stiff[j] = iso * t if t > 0.0 else 0.0
    stiff[n - 1] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def history(st, wk, idt, first, ha, hb):
    """The BDF history ``wk.hist`` of the positions (:func:`.derivatives.bdf_history`)."""
    _history(st.X, st.Xp, wk.hist, idt, first, ha, hb)


@njit(cache=True, error_model="numpy")
def _history(X, Xp, hist, idt, first, ha, hb):
    xf = X.reshape(-1)
    xpf = Xp.reshape(-1)
    hf = hist.reshape(-1)
    for k in range(xf.shape[0]):
        hf[k] = bdf_history(xf[k], xpf[k], idt, first, ha, hb)


@njit(cache=True, error_model="numpy", inline="always")
def flow_at_shape(model, wk, t):
    """u on the extrapolated shape at t^(n+1) (steady flows: ``tpar = [0]``), and grad u
    where a step reads it: without bending (the ill-posedness check's scale).  A planar
    thread's points in 3-D (``wk.pts3``) are written only for the spheres' own flow."""
    _flow_at_shape(model.par, model.fam, model.fpar, model.tpar, wk.Xs, wk.pts3, wk.u3,
                   wk.J3, t)


@njit(cache=True, error_model="numpy")
def _flow_at_shape(par, fam, fpar, tpar, Xs, pts3, u3, J3, t):
    N, d = Xs.shape
    if d == 2 and par[P_SKEIN_FLOW] > 0.0:
        for i in range(N):
            for a in range(3):
                pts3[i, a] = Xs[i, a] if a < d else 0.0
    evaluate_flow_on(fam, fpar, tpar, t, Xs, u3, J3, par[P_E] == 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _swap_end_columns(rhs):
    """Exchange the tail's and the head's peel-speed columns of the end rows (the motion
    rows of nodes 0 and N-1; the solve builds the others with them exchanged)."""
    n, b, _ = rhs.shape
    for i in (0, n - 1):
        for r in range(b - 1):
            tmp = rhs[i, r, 1]
            rhs[i, r, 1] = rhs[i, r, 2]
            rhs[i, r, 2] = tmp


@njit(cache=True, error_model="numpy", inline="always")
def peel_columns(code):
    """The right-hand-side columns that hold the tail's and the head's peel-speed parts
    of the solution: (1, 2), or (2, 1) where the head alone peels (:func:`solve_coupled`
    solves its column in slot 1, and leaves it there)."""
    return (2, 1) if is_skein(code[1]) and not is_skein(code[0]) else (1, 2)


@njit(cache=True, error_model="numpy", inline="always")
def combine(wk, code, V0, V1):
    """x and tau at t^(n+1) for the peel speeds V0 (tail) and V1 (head), into ``wk.Xnew``
    and ``wk.tau_new``.

    A column whose speed is zero is left out: it may not have been solved (an end that
    does not peel), and its entries are then whatever the rows left there."""
    tail, head = peel_columns(code)
    _combine(wk.rhs, wk.Xnew, wk.tau_new, tail, head, V0, V1)


@njit(cache=True, error_model="numpy")
def _combine(rhs, Xnew, tau_new, tail, head, V0, V1):
    N, d = Xnew.shape
    for i in range(N):
        for a in range(d):
            x = rhs[i, a, 0]
            if V0 != 0.0:
                x = x + V0 * rhs[i, a, tail]
            if V1 != 0.0:
                x = x + V1 * rhs[i, a, head]
            Xnew[i, a] = x
    for j in range(N - 1):   # tau_j is the tension slot of block j + 1
        x = rhs[j + 1, d, 0]
        if V0 != 0.0:
            x = x + V0 * rhs[j + 1, d, tail]
        if V1 != 0.0:
            x = x + V1 * rhs[j + 1, d, head]
        tau_new[j] = x
    tau_new[N - 1] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def end_tension_affine(rhs, e, kind, eta, correction, tail, head):
    """T at end e as ``A + B0 V_tail + B1 V_head`` from the solution's columns 0, ``tail``
    and ``head`` (:func:`peel_columns`)."""
    if kind == END_FREE:
        return 0.0, 0.0, 0.0
    N = rhs.shape[0]
    d = rhs.shape[1] - 1
    j0 = 0 if e == 0 else N - 2
    j1 = 1 if e == 0 else N - 3
    w0, w1 = end_tension_weights()
    r = rhs
    out0 = eta * (w0 * r[j0 + 1, d, 0] + w1 * r[j1 + 1, d, 0] + correction)
    out1 = eta * (w0 * r[j0 + 1, d, tail] + w1 * r[j1 + 1, d, tail])
    out2 = eta * (w0 * r[j0 + 1, d, head] + w1 * r[j1 + 1, d, head])
    return out0, out1, out2


@njit(cache=True, error_model="numpy")
def step(model, st, wk):
    """Advance the state by one step in place; returns a status code (ST_*).

    On any status but ST_OK / ST_DEPLETED the state (and the reported tension
    ``T_out`` / ``end_out``) is that of the last good step.
    """
    status = solve_step(model, st, wk)
    if status == ST_OK or status == ST_DEPLETED:
        commit_step(model, st, wk, status)
    return status


@njit(cache=True, error_model="numpy", inline="always")
def commit_step(model, st, wk, status):
    """Commit what :func:`solve_step` left in the workspace."""
    es = wk.ends
    commit(model, st, wk, es[E_FIRST] > 0.0, es[E_ETA], es[E_HNEW], status, es[E_C0],
           es[E_HA], es[E_HB], es[E_W])


@njit(cache=True, error_model="numpy")
def solve_step(model, st, wk):
    """One step's new state, into the workspace (``Xnew``, ``tau_new``, the end slots);
    the state itself is not changed, so a step can be rejected by the caller.

    The coupled system is linearised about an extrapolated shape with frozen
    coefficients; the loop solves it again when the step shows that the point of
    linearisation was too far off (see :func:`coefficients_missed` and
    :func:`relinearise`).
    """
    par = model.par
    N, d = st.X.shape
    bad = first_nonfinite(st.X)
    if bad >= 0:
        return blowup(st.diag, BAD_POSITION, bad)
    dt = par[P_DT]
    dt_prev = st.sc[S_DTPREV] if st.sc[S_DTPREV] > 0.0 else dt
    first = backward_euler_step(par, st)
    # the step after the run's first, backward-Euler one is linearised about a
    # backward-Euler prediction of its shape, not the linear extrapolation: that first
    # step may relax stiff modes in one go, and a linear extrapolation through the jump
    # overshoots (a relaxed wave comes out inverted); frozen into this step, such a
    # shape moves the slow modes by O(dt).  The prediction is L-stable and as accurate
    # as the extrapolation on a smooth motion (O(dt^2)).  While the prediction and the
    # extrapolation disagree by more than half the step's motion, the next step is
    # predicted as well (a stiff start can take several steps to settle).
    predicting = st.sc[S_FIRST] < 0.0 and not first
    wk.ends[E_PREDICT] = 0.0
    if predicting:
        first = True
    es = wk.ends
    clear_ends(es)
    predictor = st.sc[S_STEPS] == 0.0
    vstar_given = False
    xstar_given = False
    coefficient_passes = 0
    geometry_passes = 0
    nonlocal_passes = 0
    defect = 0.0
    seg_min = 0.0
    seg_max = 0.0
    eta = 0.0
    h_new = 0.0
    for attempt in range(16):
        c0dt, ha, hb, ea, eb = bdf_coefficients(dt, dt_prev, first)
        w = eb    # the step ratio dt / dt_prev (0 for backward Euler)
        c0 = 1.0 / dt if first else c0dt * (1.0 / dt)
        # ---- 1. the point of linearisation at t^(n+1): shape, ends, segment length
        if xstar_given:
            history(st, wk, 1.0 / dt, first, ha, hb)
        else:
            extrapolate_with_history(st, wk, first, ea, eb, 1.0 / dt, ha, hb)
        h_c, h_t, h_h = extrapolate_ends(par, st, es, first, dt, w, ea, eb, vstar_given)
        h_op = segment_length(h_c, h_t, h_h, es[E_VSTAR], es[E_VSTAR + 1])
        eta, iso, anis = drag_coefficients(par, st.code, es, h_op, N)
        # ---- 2. geometry and flow there, the history, the frozen coefficients
        geometry(wk)
        flow_at_shape(model, wk, st.sc[S_T] + dt)
        frozen_coefficients(model, st, wk, first, ea, eb, iso, predictor)
        if par[P_NONLOCAL] > 0.0:
            # the thread's own flow, explicit: -K[f*] / (8 pi mu) (kernels/nonlocal_flow.py)
            add_nonlocal_flow(model, st, wk, first, ea, eb, h_op, predictor)
        if par[P_SKEIN_FLOW] > 0.0:
            # the spheres' own flow, added to the flow at the nodes (explicit); after the
            # thread's, since a free sphere's row takes the imposed flow at its centre only
            add_sphere_flows(model, st, wk, st.sc[S_T] + dt, first, ea, eb, eta, h_op)
        if par[P_OTHERS] > 0.0:
            # the other threads' flow at this thread's nodes, explicit (kernels/interactions.py)
            add_other_threads_flow(model, st, wk)
        if par[P_CONTACT] > 0.0:
            # the contact pushes found so far in this step (kernels/contact.py)
            add_contact_velocity(model, st, wk)
        # ---- 3. the coupled system, solved for the peel speeds' three columns
        assemble(model, st, wk, c0, eta, iso, anis, h_op, h_c, h_t, h_h)
        smallest = solve_coupled(model, wk, st.code, c0, eta, iso, anis, h_op, h_c, h_t, h_h)
        st.diag[D_PIVOT] = smallest
        if smallest == 0.0:
            return ST_SINGULAR
        # ---- 4. peel speeds, stored thread, depletion
        if not peel_speeds(par, st, wk, es, eta):
            return blowup(st.diag, BAD_PEEL, -1)
        V = es[E_V:E_V + 2]
        h_try = segment_length(h_c, h_t, h_h, V[0], V[1])
        if predictor or coefficients_missed(h_try, h_op, coefficient_passes):
            if predictor:
                seed_history(st, wk, V)
                predictor = False
            else:
                coefficient_passes += 1
            refreeze_peel_speeds(es, V)
            vstar_given = True
            continue
        if stored_thread_update(par, st, es, V, first, dt, dt_prev, w):
            if not first:
                # the step that reaches a depletion is backward Euler for the whole state;
                # the prescribed ends keep their speed, stored thread and depletion time
                first = True
                continue
            if not prescribed_speeds(st, es, dt):
                return blowup(st.diag, BAD_PEEL, -1)
        # ---- 5. the new shape, and whether to linearise again about it
        h_new = segment_length(h_c, h_t, h_h, V[0], V[1])
        combine(wk, st.code, V[0], V[1])
        seg_min, seg_max = segment_extremes(wk.Xnew)
        defect = relative_length_error(seg_min, seg_max, h_new)
        if predicting:
            predicting = False
            first = False
            if extrapolation_misses(st.X, st.Xp, wk.Xnew, dt, dt_prev):
                es[E_PREDICT] = 1.0
            predict_shape(wk, es)
            xstar_given = True
            continue
        if (defect > RELINEARISE_DEFECT and geometry_passes < MAX_GEOMETRY_PASSES
                and math.isfinite(defect)):
            geometry_passes += 1
            first, xstar_given = relinearise(wk, es, first, defect)
            continue
        if (par[P_NONLOCAL] > 0.0 and st.sc[S_STEPS] == 0.0
                and nonlocal_passes < FIRST_STEP_NONLOCAL_PASSES):
            # the run's first step has no force history: solve again with f* taken from
            # this solution (the smooth modes' error shrinks ~4x per pass)
            nonlocal_passes += 1
            continue
        break
    # ---- 6. checks, and what commit_step needs
    status = check_new_state(par, st, wk, eta, h_new, defect)
    if status == ST_OK or status == ST_DEPLETED:
        turn, node = largest_turn(wk.Xnew)
        if turn > par[P_MAX_TURN] and st.sc[S_SUB] == 0.0:
            # the nodes no longer resolve the new shape: not accepted, the grid is redrawn
            # from the last good state (sub-steps towards a depletion are taken; their
            # shapes are still monitored by commit)
            st.diag[D_BADVAL] = turn
            st.diag[D_BADNODE] = node
            return ST_REGRID
        hand_to_commit(es, first, eta, h_new, c0, ha, hb, w)
        es[E_SEGMIN] = seg_min
        es[E_SEGMAX] = seg_max
        es[E_TURN] = turn
        es[E_TURNNODE] = node
    return status


@njit(cache=True, error_model="numpy", inline="always")
def blowup(diag, quantity, node):
    """Record a blow-up of ``quantity`` (BAD_*) at ``node`` (-1: none) and return ST_BLOWUP."""
    if node >= 0:
        diag[D_BADNODE] = node
    diag[D_BADQTY] = quantity
    return ST_BLOWUP


@njit(cache=True, error_model="numpy", inline="always")
def clear_ends(es):
    for k in range(N_ENDS):   # the spheres' scratch beyond is written where it is used
        es[k] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def extrapolate_ends(par, st, es, first, dt, w, ea, eb, vstar_given):
    """The ends at t^(n+1): peel speeds ``V*`` (unless given) and sphere radii from the
    extrapolated stored thread, into ``es``.  Returns ``(h_c, h_t, h_h)``: the new
    segment length ``h(V) = h_c + h_t V_tail + h_h V_head`` of the step's BDF applied
    to the stored thread, affine in the peel speeds."""
    return _extrapolate_ends(par, st.code, st.X.shape[0], st.lrem, st.lremp, st.V, st.Vp, es,
                             first, dt, w, ea, eb, vstar_given)


@njit(cache=True, error_model="numpy")
def _extrapolate_ends(par, code, N, lrem, lremp, V, Vp, es, first, dt, w, ea, eb,
                      vstar_given):
    h_c = par[P_L0]
    h_t = 0.0
    h_h = 0.0
    for e in range(2):
        ce = code[e]
        l_now = lrem[e]
        gam = 0.0
        beta = l_now
        if is_skein(ce):
            gam = dt if first else (1.0 + w) * dt / (1.0 + 2.0 * w)
            beta = (l_now if first else ((1.0 + w) * (1.0 + w) * l_now - w * w * lremp[e])
                    / (1.0 + 2.0 * w))
            if not vstar_given:
                vs = V[e] if first else ea * V[e] - eb * Vp[e]
                es[E_VSTAR + e] = max(vs, 0.0)
            lstar = l_now if first else max(extrapolate_stored(ce, par[P_M + e], l_now,
                                                               lremp[e], w), 0.0)
            es[E_R + e] = skein_radius(par[P_R0 + e], lstar, par[P_STORED + e])
        elif ce == END_BEAD:
            es[E_R + e] = par[P_R0 + e]
        h_c += par[P_STORED + e] - beta
        if e == 0:
            h_t = gam
        else:
            h_h = gam
    inv_n = 1.0 / (N - 1)
    h_c *= inv_n
    h_t *= inv_n
    h_h *= inv_n
    return h_c, h_t, h_h


@njit(cache=True, error_model="numpy", inline="always")
def segment_length(h_c, h_t, h_h, V_tail, V_head):
    """The segment length ``h_c + h_t V_tail + h_h V_head`` at peel speeds V."""
    return h_c + h_t * V_tail + h_h * V_head


@njit(cache=True, error_model="numpy", inline="always")
def drag_coefficients(par, code, es, h_op, N):
    """The thread's drag ``eta`` and mobility ``(1 + 2 delta, 1 - 2 delta)`` at the
    length ``h_op (N - 1)``; each end's sphere drag and the kind of row it takes."""
    delta = slenderness(par[P_R], h_op * (N - 1))
    eta = thread_drag(par[P_MU], delta)
    iso = 1.0 + 2.0 * delta
    anis = 1.0 - 2.0 * delta
    for e in range(2):
        es[E_ZETA + e] = sphere_drag(par[P_MU], es[E_R + e])
        kind = code[e]
        # a free sphere whose radius reached zero acts as a free end for this step
        if is_sphere(kind) and es[E_ZETA + e] <= 0.0:
            kind = END_FREE
        es[E_KIND + e] = kind
    return eta, iso, anis


@njit(cache=True, error_model="numpy", inline="always")
def geometry(wk):
    """Unit segment directions and node tangents of the extrapolated shape."""
    directions_and_tangents(wk.Xs, wk.seg, wk.tang, wk.inv)


@njit(cache=True, error_model="numpy", inline="always")
def frozen_coefficients(model, st, wk, first, ea, eb, iso, predictor):
    """The extrapolated coefficients of the rows: the tension's transverse stiffness
    (none on the very first step, which has no tension yet), the label advection
    speed at ``V*``, the end tensions' curvature corrections and the free ends'
    transverse stiffness."""
    _frozen_coefficients(model.sigma, st.tau, st.taup, wk.stiff, wk.wstar, wk.ends, first, ea,
                         eb, iso, predictor)


@njit(cache=True, error_model="numpy")
def _frozen_coefficients(sigma, tau, taup, stiff, wstar, es, first, ea, eb, iso, predictor):
    N = sigma.shape[0]
    if predictor:
        for j in range(N):
            stiff[j] = 0.0
    else:
        stiffness(tau, taup, first, ea, eb, iso, stiff)
    for i in range(N):
        wstar[i] = -es[E_VSTAR] * (1.0 - sigma[i]) + es[E_VSTAR + 1] * sigma[i]
    for e in range(2):
        es[E_TCORR + e] = end_tension_correction(tau, taup, first, ea, eb, e)
        es[E_KFREE + e] = 0.0 if predictor else free_end_stiffness(tau, taup, first, ea, eb, e)


@njit(cache=True, error_model="numpy", inline="always")
def assemble(model, st, wk, c0, eta, iso, anis, h_op, h_c, h_t, h_h):
    """The end rows of the coupled system (the motion rows of nodes 0 and N-1) into
    ``wk.blk`` / ``wk.rhs``; the interior nodes' rows and the inextensibility rows are
    built by the solve (:func:`solve_coupled`)."""
    _assemble(st.pin, wk.seg, wk.tang, wk.hist, wk.u3, wk.blk, wk.rhs, wk.ends, model.par[P_E],
              c0, eta, iso, anis, h_op)


@njit(cache=True, error_model="numpy")
def _assemble(pin, seg, tang, hist, u3, blk, rhs, es, E, c0, eta, iso, anis, h_op):
    Ebar = E / eta
    for e in range(2):
        end_row(e, int(es[E_KIND + e]), seg, tang, hist, u3, pin, blk, rhs, c0, Ebar, iso, anis,
                h_op, eta, es[E_ZETA + e], es[E_TCORR + e], es[E_KFREE + e])


@njit(cache=True, error_model="numpy", inline="always")
def solve_coupled(model, wk, code, c0, eta, iso, anis, h_op, h_c, h_t, h_h):
    """Build the interior rows and the inextensibility rows and solve the system in place
    (:func:`.native.step_solve`), one right-hand-side column per peeling end besides the
    particular one; the arguments are :func:`assemble`'s.  Returns the smallest relative
    pivot (0: singular).  Where the head alone peels its column is solved, and left, in
    slot 1 (:func:`peel_columns`)."""
    return _solve_coupled(model.par, model.sigma, wk.seg, wk.tang, wk.stiff, wk.wstar, wk.hist,
                          wk.u3, wk.blk, wk.rhs, code, c0, eta, iso, anis, h_op, h_c, h_t, h_h)


@njit(cache=True, error_model="numpy")
def _solve_coupled(par, sigma, seg, tang, stiff, wstar, hist, u3, blk, rhs, code, c0, eta, iso,
                   anis, h_op, h_c, h_t, h_h):
    ncol = 1 + int(is_skein(code[0])) + int(is_skein(code[1]))
    # one skein, at the head (the usual case): its column is solved in slot 1
    swap = peel_columns(code)[1] == 1
    if swap:
        _swap_end_columns(rhs)
    ih = 1.0 / h_op
    ih2 = ih * ih
    q = par[P_E] / eta * ih2 * ih2
    return step_solve(blk, rhs, ncol, seg, tang, stiff, wstar, sigma, hist, u3, c0, q, iso, anis,
                      h_op, h_c, h_t, h_h, swap)


@njit(cache=True, error_model="numpy", inline="always")
def mark_peeling_ends(code, es):
    """``es[E_PEEL + e]``: 1 where end e follows its peel law this step."""
    for e in range(2):
        es[E_PEEL + e] = 1.0 if (is_skein(code[e]) and es[E_KIND + e] != END_FREE
                                 and es[E_PRESCRIBED + e] == 0.0) else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def peel_speeds(par, st, wk, es, eta):
    """The peel speeds ``es[E_V]`` from the peel laws, with the end tensions affine in
    them from the solution's columns.  False when a peel root fails."""
    return _peel_speeds(par, st.code, st.V, wk.rhs, wk.end_out, es, eta)


@njit(cache=True, error_model="numpy")
def _peel_speeds(par, code, Vlast, rhs, end_out, es, eta):
    Bm = es[E_B:E_B + 4].reshape((2, 2))
    tail, head = peel_columns(code)
    for e in range(2):
        a0, b0, b1 = end_tension_affine(rhs, e, int(es[E_KIND + e]), eta, es[E_TCORR + e],
                                        tail, head)
        es[E_A + e] = a0
        Bm[e, 0] = b0
        Bm[e, 1] = b1
        es[E_ALPHA + e] = par[P_ALPHA + e]
        es[E_MEXP + e] = par[P_M + e]
        es[E_VEXPL + e] = explicit_peel_speed(par[P_ALPHA + e], par[P_M + e], end_out[e],
                                              Vlast[e])
    mark_peeling_ends(code, es)
    n_explicit = 0.0
    for e in range(2):
        if es[E_PEEL + e] == 1.0 and not follows_linearised_law(Bm[e, e]):
            n_explicit += 1.0
    es[E_NEXPL] = n_explicit
    return _speeds(es, es[E_PEEL:E_PEEL + 2], Bm, Vlast, es[E_V:E_V + 2]) >= 0


@njit(cache=True, error_model="numpy", inline="always")
def coefficients_missed(h_try, h_op, passes):
    """The coefficients were frozen at a segment length this step does not reach: a step
    that releases much more thread than extrapolated, so solve again with its own."""
    return abs(h_try - h_op) > COEFFICIENT_TOL * h_op and passes < 2


@njit(cache=True, error_model="numpy", inline="always")
def seed_history(st, wk, V):
    """The very first step, which has no tension or peel-speed history: the tensions and
    peel speeds of a first solve become the extrapolation's history for a second."""
    N = st.X.shape[0]
    combine(wk, st.code, V[0], V[1])
    for j in range(N):
        st.tau[j] = wk.tau_new[j]
        st.taup[j] = wk.tau_new[j]
    for e in range(2):
        st.V[e] = max(V[e], 0.0)
        st.Vp[e] = max(V[e], 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def refreeze_peel_speeds(es, V):
    es[E_VSTAR] = max(V[0], 0.0)
    es[E_VSTAR + 1] = max(V[1], 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def prescribed_speeds(st, es, dt):
    """A backward-Euler step that reaches a depletion: the peel speeds of the ends that
    still follow their law, and their stored thread.  False when a peel root fails."""
    code = st.code
    Bm = es[E_B:E_B + 4].reshape((2, 2))
    V = es[E_V:E_V + 2]
    mark_peeling_ends(code, es)
    if _speeds(es, es[E_PEEL:E_PEEL + 2], Bm, st.V, V) < 0:
        return False
    for e in range(2):
        if es[E_PRESCRIBED + e] == 0.0 and is_skein(code[e]):
            es[E_LNEXT + e] = max(st.lrem[e] - dt * V[e], 0.0)
    return True


@njit(cache=True, error_model="numpy")
def extrapolation_misses(X, Xp, Xpred, dt, dt_prev):
    """Whether the linear extrapolation of ``X`` (from ``Xp``) to the step's end is
    farther from the prediction ``Xpred`` than half the predicted motion: the miss is
    O(dt^2) against the motion's O(dt) on a smooth path, and as large as the motion
    after a stiff jump."""
    _, _, _, ea, eb = bdf_coefficients(dt, dt_prev, False)
    miss = 0.0
    move = 0.0
    xf = X.reshape(-1)
    xpf = Xp.reshape(-1)
    yf = Xpred.reshape(-1)
    for k in range(xf.shape[0]):
        miss = max(miss, abs(yf[k] - (ea * xf[k] - eb * xpf[k])))
        move = max(move, abs(yf[k] - xf[k]))
    return miss > 0.5 * move


@njit(cache=True, error_model="numpy", inline="always")
def predict_shape(wk, es):
    """The shape just solved becomes the point of linearisation of the step's next solve;
    the ends' depletion events of the solve are cleared."""
    N, d = wk.Xnew.shape
    for i in range(N):
        for a in range(d):
            wk.Xs[i, a] = wk.Xnew[i, a]
    for e in range(2):
        es[E_PRESCRIBED + e] = 0.0
        es[E_DEPL + e] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def relative_length_error(smin, smax, h):
    """The largest relative deviation from the length h of segments whose squared
    lengths lie in [smin, smax]."""
    return max(math.sqrt(smax) / h - 1.0, 1.0 - math.sqrt(smin) / h)


@njit(cache=True, error_model="numpy", inline="always")
def length_defect(X, h):
    """The largest relative deviation of a segment of ``X`` from the length h."""
    smin, smax = segment_extremes(X)
    return relative_length_error(smin, smax, h)


@njit(cache=True, error_model="numpy", inline="always")
def relinearise(wk, es, first, defect):
    """The extrapolated shape was too far from the new one for the linearised constraint:
    a step much longer than the shape's own time scale, after which the two-step history
    overshoots.  Take this step as backward Euler (one step, L-stable: a stiff gradient
    flow only loses energy), then, if still needed, linearise about the shape just found.
    Returns the new ``(first, xstar_given)``; clears the ends' depletion events."""
    N, d = wk.Xnew.shape
    if not first and defect > STIFF_DEFECT:
        first = True
        xstar_given = False
    else:
        for i in range(N):
            for a in range(d):
                wk.Xs[i, a] = wk.Xnew[i, a]
        xstar_given = True
    for e in range(2):
        es[E_PRESCRIBED + e] = 0.0
        es[E_DEPL + e] = 0.0
    return first, xstar_given


@njit(cache=True, error_model="numpy", inline="always")
def check_new_state(par, st, wk, eta, h_new, defect):
    """The step's status: ST_DEPLETED when an end emptied, else ST_OK, unless the new
    state is not finite (ST_BLOWUP), a thread without bending is compressed beyond
    round-off (ST_ILLPOSED), or the segments are off their length by more than
    ``par[P_MAX_DEFECT]`` (ST_BLOWUP).  Updates the run's tension and defect diagnostics."""
    return _check_new_state(par, st.diag, wk.ends, wk.Xnew, wk.tau_new, wk.u3, wk.J3, eta,
                            h_new, defect)


@njit(cache=True, error_model="numpy")
def _check_new_state(par, diag, es, Xnew, tau_new, u3, J3, eta, h_new, defect):
    N, d = Xnew.shape
    status = ST_OK
    for e in range(2):
        if es[E_DEPL + e] == 1.0:
            status = ST_DEPLETED
    V = es[E_V:E_V + 2]
    bad = first_nonfinite(Xnew)
    if bad >= 0:
        return blowup(diag, BAD_POSITION, bad)
    if not (math.isfinite(V[0]) and math.isfinite(V[1])):
        return blowup(diag, BAD_PEEL, -1)
    tmin = math.inf
    tmax = -math.inf
    tabs = 0.0
    for j in range(N - 1):
        T = eta * tau_new[j]
        if not math.isfinite(T):
            return blowup(diag, BAD_TENSION, j)
        tmin = min(tmin, T)
        tmax = max(tmax, T)
        tabs = max(tabs, abs(T))
    if par[P_E] == 0.0:
        # without bending, compression makes the problem ill-posed
        jmax = 0.0
        umax = 0.0
        for i in range(N):
            for a in range(d):
                umax = max(umax, abs(u3[i, a]))
                for b in range(d):
                    jmax = max(jmax, abs(J3[i, a, b]))
        L = h_new * (N - 1)
        tphys = eta * L * (L * jmax + umax) + tabs
        if tmin < -par[P_NEGTOL] * tphys and tphys > 0.0:
            for j in range(N - 1):
                if eta * tau_new[j] == tmin:
                    diag[D_BADNODE] = j
            diag[D_BADVAL] = tmin
            return ST_ILLPOSED
    diag[D_DEFECT] = max(diag[D_DEFECT], defect)
    if defect > par[P_MAX_DEFECT]:
        diag[D_BADQTY] = BAD_STEP
        diag[D_BADVAL] = defect
        return ST_BLOWUP
    diag[D_MINT] = min(diag[D_MINT], tmin)
    diag[D_MAXT] = max(diag[D_MAXT], tmax)
    return status


@njit(cache=True, error_model="numpy", inline="always")
def hand_to_commit(es, first, eta, h_new, c0, ha, hb, w):
    """What :func:`commit_step` needs of the step, into the end slots."""
    es[E_FIRST] = 1.0 if first else 0.0
    es[E_ETA] = eta
    es[E_HNEW] = h_new
    es[E_C0] = c0
    es[E_HA] = ha
    es[E_HB] = hb
    es[E_W] = w


@njit(cache=True, error_model="numpy", inline="always")
def _speeds(es, peel, Bm, Vlast, V):
    peel_i = (int(peel[0]), int(peel[1]))
    return end_speeds(peel_i, es[E_VFIX:E_VFIX + 2], es[E_A:E_A + 2], Bm,
                      es[E_ALPHA:E_ALPHA + 2], es[E_MEXP:E_MEXP + 2], Vlast,
                      es[E_VEXPL:E_VEXPL + 2], V)


@njit(cache=True, error_model="numpy", inline="always")
def commit(model, st, wk, first, eta, h_new, status, c0, ha, hb, w):
    """Move the new state in, shift the history, record events and diagnostics."""
    _commit(model.par, model.sigma, st.X, st.Xp, st.Xpp, st.tau, st.taup, st.V, st.Vp, st.lrem,
            st.lremp, st.lrempp, st.sends, st.sendsp, st.code, st.sc, st.diag, wk.ends, wk.Xnew,
            wk.Xdot, wk.tau_new, wk.T_out, wk.end_out, wk.wvel, first, eta, h_new, status, c0, ha,
            hb, w)


@njit(cache=True, error_model="numpy")
def _commit(par, sigma, X, Xp, Xpp, tau, taup, V_state, Vp, lrem, lremp, lrempp, sends, sendsp,
            code, sc, diag, es, Xnew, Xdot, tau_new, T_out, end_out, wvel, first, eta, h_new,
            status, c0, ha, hb, w):
    N, d = X.shape
    dt = par[P_DT]
    idt = 1.0 / dt
    L_old = par[P_L0] + (par[P_STORED] - lrem[0]) + (par[P_STORED + 1] - lrem[1])
    t_old = sc[S_T]
    for e in range(2):
        V = es[E_V + e]
        v_label = -V if e == 0 else V
        snext = bdf_update(sends[e], sendsp[e], v_label, dt, first, w)
        sendsp[e] = sends[e]
        sends[e] = snext
        lrempp[e] = lremp[e]
        lremp[e] = lrem[e]
        lrem[e] = es[E_LNEXT + e] if is_skein(code[e]) else lrem[e]
        Vp[e] = V_state[e]
        V_state[e] = V
        if es[E_DEPL + e] == 1.0:
            diag[D_TDEP0 + e] = es[E_TDEP + e]
            code[e] = END_FREE  # SPEC: a depleted skein's end becomes free
        elif es[E_DEPL + e] == 2.0:
            diag[D_CLAMPS] += 1.0
    if es[E_NEXPL] > 0.0:
        diag[D_EXPLICIT] += 1.0
    xf = X.reshape(-1)
    xpf = Xp.reshape(-1)
    xnf = Xnew.reshape(-1)
    xdf = Xdot.reshape(-1)
    xppf = Xpp.reshape(-1)
    for k in range(N * d):
        xdf[k] = c0 * xnf[k] - bdf_history(xf[k], xpf[k], idt, first, ha, hb)
        xppf[k] = xpf[k]
        xpf[k] = xf[k]
        xf[k] = xnf[k]
    for j in range(N):
        taup[j] = tau[j]
        tau[j] = tau_new[j] if j < N - 1 else 0.0
    for i in range(1, N - 1):
        T_out[i] = 0.5 * eta * (tau[i - 1] + tau[i])
    w0, w1 = end_tension_weights()
    for e in range(2):
        i = 0 if e == 0 else N - 1
        j0 = 0 if e == 0 else N - 2
        j1 = 1 if e == 0 else N - 3
        T_end = 0.0 if es[E_KIND + e] == END_FREE else eta * (w0 * tau[j0] + w1 * tau[j1]
                                                              + es[E_TCORR + e])
        T_out[i] = T_end
        end_out[e] = T_end
        end_out[2 + e] = es[E_V + e]
    for i in range(N):
        wvel[i] = -es[E_V] * (1.0 - sigma[i]) + es[E_V + 1] * sigma[i]
    L_new = par[P_L0] + (par[P_STORED] - lrem[0]) + (par[P_STORED + 1] - lrem[1])
    half = 0.5 * par[P_LMAX]
    if L_old < half <= L_new and not math.isfinite(diag[D_T50]):
        diag[D_T50] = t_old + dt * (half - L_old) / (L_new - L_old)
    sc[S_T] = t_old + dt
    sc[S_DTPREV2] = sc[S_DTPREV]
    sc[S_DTPREV] = dt
    sc[S_STEPS] += 1.0
    # -1: the next step's shape is predicted by backward Euler (solve_step): after the
    # run's first step, backward Euler, and after a prediction that found a stiff jump
    predict = (first and sc[S_STEPS] == 1.0) or es[E_PREDICT] > 0.0
    sc[S_FIRST] = 1.0 if status == ST_DEPLETED else (-1.0 if predict else 0.0)
    # the new shape's segment extremes, as solve_step found them (X is that shape now)
    err = relative_length_error(es[E_SEGMIN], es[E_SEGMAX], L_new / (N - 1))
    diag[D_LENERR] = err
    diag[D_MAXLENERR] = max(diag[D_MAXLENERR], err)
    diag[D_TURN] = es[E_TURN]
    diag[D_TURNNODE] = es[E_TURNNODE]
    diag[D_MAXTURN] = max(diag[D_MAXTURN], es[E_TURN])


@njit(cache=True, error_model="numpy")
def regrid_wanted(par, st):
    """After an accepted step: whether the monitor asks for other nodes -- the shape
    turns by more than P_REFINE_TURN or the spacing exceeds P_REFINE_SPACING (more nodes),
    or both are far inside their limits with more than P_NODES_MIN nodes (fewer)."""
    N = st.X.shape[0]
    h = thread_length(par, st.lrem) / (N - 1)
    turn = st.diag[D_TURN]
    if turn > par[P_REFINE_TURN] or h > par[P_REFINE_SPACING]:
        return True
    return (N > par[P_NODES_MIN] and turn < par[P_COARSEN_TURN] and h < par[P_COARSEN_SPACING]
            and st.sc[S_STEPS] >= st.diag[D_COARSEN_AFTER])


@njit(cache=True, error_model="numpy")
def nears_depletion(par, st, scale):
    """A skein within SUB_TRIGGER steps of its depletion, from the last two stored
    lengths (in the depletion's own variable ``q = l^(1/p)``); ``scale``: how many of the
    last step make a step of the rule (SUBSTEPS while sub-stepping)."""
    return _nears_depletion(par, st.code, st.lrem, st.lremp, scale)


@njit(cache=True, error_model="numpy")
def _nears_depletion(par, code, lrem, lremp, scale):
    for e in range(2):
        pw = depletion_power(code[e], par[P_M + e])
        if pw > 0.0 and lrem[e] > 0.0:
            qn = lrem[e] ** (1.0 / pw)
            qp = lremp[e] ** (1.0 / pw)
            if qp > qn and qn <= SUB_TRIGGER * scale * (qp - qn):
                return True
    return False


@njit(cache=True, error_model="numpy")
def skein_left_to_deplete(par, st):
    """Some skein still holds thread and will run out (its depletion has a power)."""
    return _skein_left_to_deplete(par, st.code, st.lrem)


@njit(cache=True, error_model="numpy")
def _skein_left_to_deplete(par, code, lrem):
    for e in range(2):
        if depletion_power(code[e], par[P_M + e]) > 0.0 and lrem[e] > 0.0:
            return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def whole_step(model, st, wk):
    """One step of the run's grid, t -> t + dt; returns a status code (ST_*).

    The last steps before a skein depletes are each taken as SUBSTEPS steps of
    dt/SUBSTEPS (the peel speed of a free skein collapses within a fraction of a
    millisecond once the sphere is small, which a fixed dt does not resolve); the
    state still lands on the grid t = n dt, so outputs and checkpoints are unchanged.
    ST_DEPLETED: a skein ran out within this step.

    Compiled into its callers, with :func:`commit_step`: a call that hands over the
    model, state and workspace (some 60 arrays) costs 0.1-0.4 us; one call a step,
    :func:`solve_step`'s, is left.
    """
    par = model.par
    sc = st.sc
    dt = par[P_DT]
    sub = sc[S_SUB] > 0.0 or (sc[S_STEPS] >= 2.0 and nears_depletion(par, st, 1.0))
    if sub:
        if sc[S_SUB] == 0.0:
            sc[S_FIRST] = 1.0  # entering: the history's spacing changes
        sc[S_SUB] = 1.0
        par[P_DT] = dt / SUBSTEPS
    t0 = sc[S_T]
    n0 = sc[S_STEPS]
    depleted = False
    status = ST_OK
    for j in range(SUBSTEPS if sub else 1):
        status = solve_step(model, st, wk)
        if status == ST_OK or status == ST_DEPLETED:
            commit_step(model, st, wk, status)
        if status == ST_DEPLETED:
            depleted = True
        elif status != ST_OK:
            if sub:
                par[P_DT] = dt
                sc[S_STEPS] = n0   # the last whole step; S_T is the last good sub-step
            return status
    if not sub:
        return status
    par[P_DT] = dt
    sc[S_T] = t0 + dt
    sc[S_STEPS] = n0 + 1.0
    if not skein_left_to_deplete(par, st):
        sc[S_SUB] = 0.0
        sc[S_FIRST] = 1.0  # leaving: whole steps again
    return ST_DEPLETED if depleted else ST_OK


@njit(cache=True, error_model="numpy")
def advance(t_stop, max_steps, model, st, wk):
    """Step until ``t >= t_stop`` (within dt/2), ``max_steps`` steps, or an event.

    Each step is :func:`whole_step`: sub-stepped near a depletion, landing on the
    grid t = n dt.  Returns (status, steps taken); ST_REGRID when the grid is to be
    redrawn before the next step (:func:`regrid_wanted`, or a step not accepted).
    """
    sc = st.sc
    dt = model.par[P_DT]
    done = 0
    while done < max_steps and sc[S_T] < t_stop - 0.5 * dt:
        s = whole_step(model, st, wk)
        if s == ST_OK or s == ST_DEPLETED:
            done += 1
        if s != ST_OK:
            return s, done
        if regrid_wanted(model.par, st):
            return ST_REGRID, done
    return ST_OK, done
