"""Several threads in one compiled step: one time step for all, no Python per thread.

Each thread keeps its own :class:`~.layout.Model`, :class:`~.layout.State` and
:class:`~.layout.Work`, and the kernels here loop over numba typed Lists of them (a typed
List's type does not depend on its length, so the thread count never triggers a compile).

* :func:`advance_threads`, fixed steps of threads that do not interact: every running
  thread takes the same grid steps (:func:`filament.kernels.step.whole_step`, which
  sub-steps near that thread's own depletion and lands on the grid), so each thread's
  state is bit for bit that of its run alone; each takes the call's steps in turn.
* :func:`advance_adaptive_threads`, error-controlled steps: one dt for all threads,
  the error norm is the largest of the threads' norms
  (:func:`filament.kernels.control.error_norm`), a rejected step is retried by all.

With ``[hydrodynamics]`` the threads act on each other (:mod:`.interactions`):
:func:`advance_interacting_threads` takes fixed steps with every thread on the same step,
the other threads' flow exchanged before each (the last steps before a depletion are
sub-stepped for all threads at once), and :func:`advance_adaptive_threads` exchanges
it before each tried step.

``running[k] = 0`` freezes thread k (a thread whose skeins are all depleted, when the
run stops at depletion): it keeps its last state while the others go on.  Both kernels
report whether a skein ran out (the caller records the event from the thread's
diagnostics) and a failure, naming the thread; the adaptive one returns after such a
step.

The run's clock, ``clock`` (C_* slots), is shared: its time and grid steps, and for
error control the controller's memory (next step, last error, rejections, extremes).
"""
import math

import numpy as np
from numba import njit
from numba.typed import List

from .coupling import coupling_size, newton_krylov, pack_flows, solve_each
from .contact import MAX_CONTACT_PASSES, MAX_GAIN, clear_contact_velocities, contact_pass
from .control import LIMIT_POSITIONS, error_norm, landing_step, pi_step_factor, rejected_step_factor
from .interactions import (COUPLING_REFUSE, COUPLING_TOL, exchange_flows, record_spheres,
                           shift_sphere_records)
from .layout import (BAD_CONTACT, BAD_INTERACTION, D_BADQTY, D_BADVAL, D_CONTACTS, D_CONTACTS_MAX,
                     D_MINGAP, D_MINGAP_RUN, E_HNEW, END_SKEIN, END_SKEIN_PINNED,
                     P_CONTACT, P_CONTACT_TOL, P_DT, P_DTMAX, P_DTMIN, P_NONLOCAL, P_TEND,
                     P_SKEIN_FLOW, S_DTNEXT, S_FIRST, S_LIMIT, S_REJECTED, S_STEPS, S_SUB, S_T,
                     SPH_LATEST, ST_BLOWUP, ST_DEPLETED, ST_OK, ST_REGRID)
from .nonlocal_flow import step_ratio_limit
from .step import (SUBSTEPS, commit_step, nears_depletion, regrid_wanted, skein_left_to_deplete,
                   whole_step)

# slots of the shared clock (C_SUB: 1 while the interacting threads sub-step together;
# C_TRIES, C_SOLVES: the steps tried with the threads' flows exchanged so far, sub-steps
# and rejected steps included, and the solves they took, the coupling's passes included;
# C_CONTACTS, C_CONTACTS_MAX: the pairs in contact after the last accepted step, and the
# most at once so far; C_KRYLOV, C_KRYLOV_MAX: the GMRES iterations of the coupling so
# far, and the most in one tried step)
(C_T, C_STEPS, C_DTNEXT, C_ERRPREV, C_REJECTED, C_DTLO, C_DTHI, C_LIMIT, C_DTPREV, C_SUB,
 C_TRIES, C_SOLVES, C_CONTACTS, C_CONTACTS_MAX, C_KRYLOV, C_KRYLOV_MAX) = range(16)
N_CLOCK = 16

#: the other threads' flow is measured against its own size, or against this fraction of
#: the threads' own speeds where it is weaker (threads aligned with a shear see a flow of
#: round-off size, whose relative change says nothing): the coupling has settled when its
#: change is below COUPLING_TOL of the larger
WEAK_FLOW = 1e-3
#: fixed-point passes of the coupling (kernels/interactions.py) before Newton-GMRES takes
#: over: threads far apart settle within them
FIXED_POINT_PASSES = 3


@njit(cache=True, error_model="numpy")
def advance_threads(t_stop, max_steps, models, states, works, running, clock, freeze):
    """Grid steps of every running thread until ``t >= t_stop`` (within dt/2) or
    ``max_steps`` steps; ``freeze``: a thread whose skeins are all depleted stops there
    (``running[k] = 0``) while the others go on.

    The threads do not interact, so each takes its grid steps in turn, all of them before
    the next thread (its arrays stay in cache and are fetched from the Lists once per
    call); every thread ends on the same grid step.  Returns (status, steps, thread):
    ST_DEPLETED when some skein ran out in these steps, a failure status with the index
    of the failing thread (its state is its last good step; the others have taken the
    steps), else ST_OK and -1.
    """
    n = len(models)
    dt = models[0].par[P_DT]
    status = ST_OK
    failed = -1
    taken = 0
    t_new = clock[C_T]
    for k in range(n):
        if running[k] == 0:
            continue
        model = models[k]
        st = states[k]
        wk = works[k]
        sc = st.sc
        done = 0
        while done < max_steps and sc[S_T] < t_stop - 0.5 * dt:
            s = whole_step(model, st, wk)
            if s == ST_OK or s == ST_DEPLETED:
                done += 1
                if s == ST_OK and regrid_wanted(model.par, st):
                    s = ST_REGRID   # this thread's grid is redrawn before its next step
            if s == ST_DEPLETED:
                if status == ST_OK:
                    status = ST_DEPLETED
                if freeze != 0 and all_depleted(st):
                    running[k] = 0
                    break
            elif s != ST_OK:
                if failed < 0:
                    failed = k
                    status = s
                break
        if failed != k and done > 0:
            # the clock: the last grid step taken (a thread that stopped at its depletion
            # within these steps is behind the others)
            taken = max(taken, done)
            t_new = max(t_new, sc[S_T])
    clock[C_STEPS] += taken
    clock[C_T] = t_new
    return status, taken, failed


@njit(cache=True, error_model="numpy")
def all_depleted(st):
    """No skein left at either end (a depleted skein's end has become free)."""
    for e in range(2):
        if st.code[e] == END_SKEIN or st.code[e] == END_SKEIN_PINNED:
            return False
    return True


@njit(cache=True, error_model="numpy")
def _any_running(running):
    for k in range(running.shape[0]):
        if running[k] != 0:
            return True
    return False


@njit(cache=True, error_model="numpy")
def advance_adaptive_threads(t_stop, max_steps, models, states, works, running, clock, status,
                             interacting):
    """Accepted steps, one dt for all running threads, until ``t >= t_stop`` (the last
    one may pass it, but lands on ``run.t_end``), ``max_steps`` steps, a depletion or a
    failure.

    The controller is that of :func:`filament.kernels.control.advance_adaptive` on the
    largest error norm of the threads; ``status[k]`` holds each thread's status of the
    step being tried; ``interacting``: the threads' flows are exchanged before each try
    (:func:`solve_all`).  Returns (status, steps, thread) as :func:`advance_threads`; a
    step below ``numerics.dt_min`` ends with ST_BLOWUP naming the thread that forced it
    (its ``S_LIMIT`` says by what, its ``S_DTNEXT`` the step it asked for).
    """
    n = len(models)
    par0 = models[0].par
    dtmin = par0[P_DTMIN]
    dtmax = par0[P_DTMAX]
    done = 0
    if not _any_running(running):
        return ST_OK, done, -1
    while done < max_steps and clock[C_T] < t_stop:
        dt = min(max(clock[C_DTNEXT], dtmin), dtmax)
        dt, landing = landing_step(clock[C_T], dt, par0[P_TEND])
        for k in range(n):
            models[k].par[P_DT] = dt
        failed = solve_all(models, states, works, running, status, interacting, clock)
        if failed >= 0 and status[failed] == ST_REGRID:
            return ST_REGRID, done, failed   # a thread's nodes do not resolve its new shape
        if failed >= 0:
            if dt <= dtmin:
                return status[failed], done, failed
            clock[C_REJECTED] += 1.0
            clock[C_DTNEXT] = max(0.25 * dt, dtmin)
            continue
        err = 0.0
        limit = LIMIT_POSITIONS
        worst = -1
        if clock[C_STEPS] >= 2.0:
            for k in range(n):
                if running[k] == 0:
                    continue
                st = states[k]
                wk = works[k]
                length = wk.ends[E_HNEW] * (st.X.shape[0] - 1)
                e, lim = error_norm(models[k], st, wk, length)
                if math.isnan(e) or e > err:
                    err = e
                    limit = lim
                    worst = k
                    if math.isnan(e):
                        break
        if err > 1.0 and not math.isnan(err) and dt > dtmin:
            clock[C_REJECTED] += 1.0
            clock[C_DTNEXT] = dt * rejected_step_factor(err)
            clock[C_LIMIT] = limit
            if clock[C_DTNEXT] < dtmin * (1.0 - 1e-12):
                clock[C_DTNEXT] = dtmin
            continue
        if err > 1.0 and dt <= dtmin:
            clock[C_LIMIT] = limit
            st = states[worst]
            st.sc[S_LIMIT] = limit
            st.sc[S_DTNEXT] = clock[C_DTNEXT]
            return ST_BLOWUP, done, worst   # the tolerance needs a step below dt_min
        event = commit_all(models, states, works, running, status, interacting, clock)
        t_new = clock[C_T]
        for k in range(n):
            if running[k] != 0:
                states[k].sc[S_REJECTED] = clock[C_REJECTED]
                t_new = states[k].sc[S_T]
        done += 1
        clock[C_STEPS] += 1.0
        if landing:
            t_new = par0[P_TEND]   # on run.t_end to the last bit
            for k in range(n):
                if running[k] != 0:
                    states[k].sc[S_T] = t_new
        clock[C_T] = t_new
        clock[C_DTPREV] = dt
        clock[C_DTLO] = min(clock[C_DTLO], dt) if clock[C_DTLO] > 0.0 else dt
        clock[C_DTHI] = max(clock[C_DTHI], dt)
        if clock[C_STEPS] <= 2.0:
            fac = 1.0    # the history is being built: keep the first step
        else:
            fac = pi_step_factor(err, clock[C_ERRPREV])
            if par0[P_NONLOCAL] > 0.0:
                # the explicit nonlocal operator bounds the step ratio (as for one thread)
                fac = min(fac, max(1.0, _step_ratio_limit(models, states, works, running)))
            clock[C_ERRPREV] = err
        clock[C_DTNEXT] = min(max(dt * fac, dtmin), dtmax)
        if event:
            return ST_DEPLETED, done, -1
        k = _regrid_wanted_by(models, states, running)
        if k >= 0:
            return ST_REGRID, done, k
    return ST_OK, done, -1


@njit(cache=True, error_model="numpy")
def _regrid_wanted_by(models, states, running):
    """The first running thread whose monitor asks for other nodes, or -1."""
    for k in range(len(models)):
        if running[k] != 0 and regrid_wanted(models[k].par, states[k]):
            return k
    return -1


@njit(cache=True, error_model="numpy")
def _step_ratio_limit(models, states, works, running):
    lim = math.inf
    for k in range(len(models)):
        if running[k] != 0:
            N = states[k].X.shape[0]
            lim = min(lim, step_ratio_limit(models[k].par, works[k].ends[E_HNEW] * (N - 1), N))
    return lim


@njit(cache=True, error_model="numpy")
def _any_depleted(status):
    for k in range(status.shape[0]):
        if status[k] == ST_DEPLETED:
            return True
    return False


@njit(cache=True, error_model="numpy")
def solve_all(models, states, works, running, status, interacting, clock):
    """The step of every running thread, into their workspaces (their states unchanged);
    ``status[k]`` each thread's status; ``clock[C_TRIES]`` and ``clock[C_SOLVES]`` count
    the interacting steps and their solves.  Returns the
    first failing thread, or -1.

    ``interacting``: the other threads' flow is exchanged first, from the extrapolated
    sources, then iterated to convergence with the sources of each solution
    (kernels/interactions.py); a coupling that does not settle fails the step
    (ST_BLOWUP, BAD_INTERACTION, on the thread whose flow changed most).  With contact
    (``par[P_CONTACT]``) the step is then solved again with the contact pushes until no
    pair overlaps by more than the tolerance (kernels/contact.py); a step that does not
    get there fails (ST_BLOWUP, BAD_CONTACT, on the thread that overlaps most)."""
    contact = models[0].par[P_CONTACT] > 0.0
    if contact:
        clear_contact_velocities(works, running)
    failed = _solve_coupled_flows(models, states, works, running, status, interacting, clock)
    if failed >= 0 or not contact:
        return failed
    return _solve_contacts(models, states, works, running, status, interacting, clock)


@njit(cache=True, error_model="numpy")
def _solve_contacts(models, states, works, running, status, interacting, clock):
    """The contact passes of :func:`solve_all` after its first solve."""
    event = _any_depleted(status)
    over = 0.0
    worst = -1
    gain = 1.0
    last = math.inf
    for p in range(MAX_CONTACT_PASSES + 1):
        over, worst = contact_pass(models, states, works, running, gain)
        if over <= models[0].par[P_CONTACT_TOL]:
            return -1
        if over > last:
            gain = max(0.5 * gain, 1.0)        # overdone: the pushes fight each other
        elif over > 0.5 * last:
            gain = min(2.0 * gain, MAX_GAIN)   # the threads give way less than the pushes ask
        last = over
        if p == MAX_CONTACT_PASSES:
            break
        if interacting:
            exchange_flows(models, states, works, running, True)
        failed = solve_each(models, states, works, running, status)
        clock[C_SOLVES] += 1.0
        if failed >= 0:
            return failed
        event = event or _any_depleted(status)
    if event:
        # as for the flows: a step in which a skein runs out is backward Euler and accepted
        return -1
    if worst < 0 or running[worst] == 0:
        worst = 0
        while running[worst] == 0:
            worst += 1
    diag = states[worst].diag
    diag[D_BADQTY] = BAD_CONTACT
    diag[D_BADVAL] = over
    status[worst] = ST_BLOWUP
    return worst


@njit(cache=True, error_model="numpy")
def _largest_speed(models, states, works, running):
    """The fastest node of the threads' solved step (its displacement over dt), m/s."""
    v = 0.0
    for k in range(len(states)):
        if running[k] == 0:
            continue
        X = states[k].X
        Xn = works[k].Xnew
        for i in range(X.shape[0]):
            d2 = 0.0
            for a in range(X.shape[1]):
                d2 += (Xn[i, a] - X[i, a]) ** 2
            v = max(v, math.sqrt(d2) / models[k].par[P_DT])
    return v


@njit(cache=True, error_model="numpy")
def _solve_coupled_flows(models, states, works, running, status, interacting, clock):
    """The step of every running thread with the other threads' flows: fixed-point passes
    while they contract fast, then Newton-GMRES (kernels/coupling.py) from where they
    are."""
    if interacting:
        exchange_flows(models, states, works, running, False)
    failed = solve_each(models, states, works, running, status)
    if failed >= 0 or not interacting:
        return failed
    clock[C_TRIES] += 1.0
    clock[C_SOLVES] += 1.0
    change = 0.0
    event = _any_depleted(status)
    floor = WEAK_FLOW * _largest_speed(models, states, works, running)
    for p in range(FIXED_POINT_PASSES):
        change, size = exchange_flows(models, states, works, running, True)
        change = change / max(size, floor) if change > 0.0 else 0.0
        if change <= COUPLING_TOL:
            return -1
        if p == FIXED_POINT_PASSES - 1:
            break
        failed = solve_each(models, states, works, running, status)
        clock[C_SOLVES] += 1.0
        if failed >= 0:
            return failed
        event = event or _any_depleted(status)
    # the passes do not contract fast enough: the coupling's fixed point by Newton-GMRES
    u = np.empty(coupling_size(works, running))
    pack_flows(works, running, u)
    counts = np.zeros(2)
    failed, change = newton_krylov(models, states, works, running, status, u, COUPLING_TOL,
                                   floor, counts)
    clock[C_SOLVES] += counts[1]
    clock[C_KRYLOV] += counts[0]
    clock[C_KRYLOV_MAX] = max(clock[C_KRYLOV_MAX], counts[0])
    if failed >= 0:
        return failed
    event = event or _any_depleted(status)
    if change <= COUPLING_REFUSE or event:
        # within what the solves' own discrete choices allow (kernels/interactions.py), or
        # a step in which a skein runs out in some solve: the depletion switches the end
        # condition, so the solves need not agree on it (the step is backward Euler)
        return -1
    for k in range(len(models)):
        if running[k] != 0:
            diag = states[k].diag
            diag[D_BADQTY] = BAD_INTERACTION
            diag[D_BADVAL] = change
            status[k] = ST_BLOWUP
            return k
    return -1


@njit(cache=True, error_model="numpy")
def commit_all(models, states, works, running, status, interacting, clock):
    """Commit every running thread's solved step (with the other threads' flows: its
    spheres' record first); True when a skein ran out."""
    event = False
    for k in range(len(models)):
        if running[k] == 0:
            continue
        if interacting and models[k].par[P_SKEIN_FLOW] > 0.0:
            shift_sphere_records(works[k])
            record_spheres(models[k], states[k], works[k], SPH_LATEST)
        commit_step(models[k], states[k], works[k], status[k])
        if status[k] == ST_DEPLETED:
            event = True
    if models[0].par[P_CONTACT] > 0.0:
        pairs = 0.0
        for k in range(len(models)):
            diag = states[k].diag
            diag[D_CONTACTS_MAX] = max(diag[D_CONTACTS_MAX], diag[D_CONTACTS])
            diag[D_MINGAP_RUN] = min(diag[D_MINGAP_RUN], diag[D_MINGAP])
            pairs += diag[D_CONTACTS]
        clock[C_CONTACTS] = 0.5 * pairs   # each pair counted by both its threads
        clock[C_CONTACTS_MAX] = max(clock[C_CONTACTS_MAX], clock[C_CONTACTS])
    return event


@njit(cache=True, error_model="numpy")
def _shared_substeps(models, states, running, clock):
    """Whether the next grid step is sub-stepped for every thread: some thread is within
    SUB_TRIGGER steps of a depletion (:func:`filament.kernels.step.nears_depletion`,
    on steps of dt/SUBSTEPS once sub-stepping) or still sub-steps towards one.  Entering,
    every thread's next step is BDF1 (the history's spacing changes)."""
    scale = SUBSTEPS if clock[C_SUB] > 0.0 else 1.0
    wanted = False
    for k in range(len(models)):
        if running[k] == 0:
            continue
        st = states[k]
        par = models[k].par
        sc = st.sc
        if sc[S_SUB] == 0.0 and sc[S_STEPS] >= 2.0 and nears_depletion(par, st, scale):
            sc[S_SUB] = 1.0
        if sc[S_SUB] > 0.0:
            wanted = True
    if wanted and clock[C_SUB] == 0.0:
        clock[C_SUB] = 1.0
        for k in range(len(models)):
            if running[k] != 0:
                states[k].sc[S_FIRST] = 1.0
    return wanted


@njit(cache=True, error_model="numpy")
def _leave_substeps(models, states, running, clock):
    """A thread with no skein left to deplete stops asking for sub-steps; when none asks,
    whole steps again (each thread's next step BDF1)."""
    still = False
    for k in range(len(models)):
        st = states[k]
        if st.sc[S_SUB] == 0.0:
            continue
        if skein_left_to_deplete(models[k].par, st) and running[k] != 0:
            still = True
        else:
            st.sc[S_SUB] = 0.0
    if clock[C_SUB] > 0.0 and not still:
        clock[C_SUB] = 0.0
        for k in range(len(models)):
            if running[k] != 0:
                states[k].sc[S_FIRST] = 1.0


@njit(cache=True, error_model="numpy")
def advance_interacting_threads(t_stop, max_steps, models, states, works, running, clock, freeze,
                                status, interacting):
    """Grid steps of the running threads, all on the same step (``interacting``: with the
    other threads' flows exchanged before each; with contact: their contacts), until ``t >= t_stop`` (within dt/2), ``max_steps`` steps,
    a depletion or a failure.

    Near a depletion every thread takes the grid step as SUBSTEPS steps together
    (:func:`_shared_substeps`).  A failure leaves every thread at its last good step (or
    sub-step).  ``freeze``: a thread whose skeins are all depleted stops there.  Returns
    (status, steps, thread) as :func:`advance_threads`; ST_DEPLETED after the grid step
    in which a skein ran out."""
    n = len(models)
    dt = models[0].par[P_DT]
    done = 0
    while done < max_steps and clock[C_T] < t_stop - 0.5 * dt and _any_running(running):
        substeps = SUBSTEPS if _shared_substeps(models, states, running, clock) else 1
        for k in range(n):
            models[k].par[P_DT] = dt / substeps
        t0 = clock[C_T]
        n0 = clock[C_STEPS]
        depleted = False
        failed = -1
        for _ in range(substeps):
            failed = solve_all(models, states, works, running, status, interacting, clock)
            if failed >= 0:
                break
            if commit_all(models, states, works, running, status, interacting, clock):
                depleted = True
                if freeze != 0:
                    # a thread stops at its depletion, within the grid step: it no longer
                    # acts on the others (its time is that of the sub-step)
                    for k in range(n):
                        if running[k] != 0 and all_depleted(states[k]):
                            running[k] = 0
                            states[k].sc[S_STEPS] = n0 + 1.0
            if not _any_running(running):
                break
        for k in range(n):
            models[k].par[P_DT] = dt
            if running[k] != 0:
                if failed >= 0:
                    states[k].sc[S_STEPS] = n0   # the last whole step; S_T the last good one
                else:
                    states[k].sc[S_T] = t0 + dt
                    states[k].sc[S_STEPS] = n0 + 1.0
        if failed >= 0:
            return status[failed], done, failed
        _leave_substeps(models, states, running, clock)
        done += 1
        clock[C_STEPS] = n0 + 1.0
        clock[C_T] = t0 + dt
        if depleted:
            if freeze != 0:
                for k in range(n):
                    if running[k] != 0 and all_depleted(states[k]):
                        running[k] = 0
            return ST_DEPLETED, done, -1
        k = _regrid_wanted_by(models, states, running)
        if k >= 0:
            return ST_REGRID, done, k
    return ST_OK, done, -1


@njit(cache=True)
def new_thread_lists(model, state, work):
    """Typed Lists of one thread's Model, State and Work (built compiled, so that the
    List's methods come from the cache instead of compiling at every start)."""
    models = List()
    states = List()
    works = List()
    models.append(model)
    states.append(state)
    works.append(work)
    return models, states, works


@njit(cache=True)
def append_thread(models, states, works, model, state, work):
    """One more thread (its arrays are shared with the caller's, not copied)."""
    models.append(model)
    states.append(state)
    works.append(work)


@njit(cache=True)
def replace_thread(models, states, works, k, model, state, work):
    """Thread k's arrays replaced by others (a redrawn grid: another node count)."""
    models[k] = model
    states[k] = state
    works[k] = work
