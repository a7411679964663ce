"""The full filament model (SPEC section 1): assembly from a scene, a stepper, a run.

:class:`Filament` is the stepper, usable by hand like SciPy's ``OdeSolver``::

    fil = Filament(load_scene("scenarios/paper/pinned_skein.toml"))
    while fil.status == "running" and fil.t < 0.1:
        fil.step()
    fil.positions, fil.tension, fil.length, fil.skein_radius("head")

Assembly builds only what the scene asks for (:meth:`Scene.effects`): the bending
operator only for ``E > 0`` (otherwise the position solve is a scalar tridiagonal
one), sphere rows only for skeins and beads, the peel root only for skeins, two
components for planar scenes.  The numerics are in :mod:`filament.kernels.step`.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .laws import slenderness
from .flows import FlowField
from .grid import boundary_weights, sigma_grid
from .kernels import layout as KL
from .kernels import control as KC
from .kernels import step as K
from .kernels.derivatives import shape_derivatives
from .kernels.nonlocal_sbt import REGULARISATION
from .laws import skein_radius
from . import regrid as RG
from .scene import Scene, SceneError

__all__ = ["Filament", "check_scene", "simulate", "initial_centreline"]

_END_CODES = {"free": KL.END_FREE, "pinned": KL.END_PINNED}
#: the smallest step of an error-controlled run without numerics.dt_min, in run.t_end (some
#: 100 units in the last place of t: a free skein's last moments before depletion took
#: steps below 3e-12 s of a 3 s run, so 1e-12 was too high)
DT_FLOOR = 1e-14

_QUANTITY = {KL.BAD_TENSION: "tension", KL.BAD_PEEL: "peel speed", KL.BAD_POSITION: "position"}
#: the largest length error of a run that may still be reported as done: above it the
#: run's status is ``unresolved``
MAX_RESOLVED_LENGTH_ERROR = 1e-3
#: a status of the stepper beyond the kernel's: the nodes no longer resolve the shape
ST_UNRESOLVED = -1
#: numerics.max_nodes when not given (or numerics.nodes, if more)
DEFAULT_MAX_NODES = 65536
#: the exit status of a run that stopped with each status (0 for the others)
EXIT_STATUS = {"blowup": 3, "ill-posed": 4, "singular": 3, "unresolved": 1}


def _end_code(end) -> int:
    if end.kind in _END_CODES:
        return _END_CODES[end.kind]
    if end.kind == "bead":
        return KL.END_PINNED if end.pinned else KL.END_BEAD
    return KL.END_SKEIN_PINNED if end.pinned else KL.END_SKEIN


# ----------------------------------------------------------------------------- shapes
def initial_centreline(scene: Scene, nodes: int, dims: int) -> np.ndarray:
    """The initial centreline on ``nodes`` points, tail first, head at ``head_at``.

    Straight and arc shapes (with the optional perturbation) are built from their
    tangent angle psi(s): each segment has exactly the length h = L0/(N-1) and the
    direction psi at its midpoint, so the discrete thread starts inextensible and
    second-order close to the curve.  The perturbation adds
    ``amplitude * mode * pi * sin(mode * pi * sigma)`` to psi: a transverse
    displacement of about ``amplitude * L0`` for small amplitudes.  ``points``
    are resampled smoothly (:func:`resample_points`).
    """
    th = scene.thread
    L0 = th.length
    sig = sigma_grid(nodes)
    if th.shape == "points":
        return np.ascontiguousarray(resample_points(np.asarray(th.points, float), nodes, L0)[:, :dims])
    mid = 0.5 * (sig[1:] + sig[:-1])
    psi = np.full_like(mid, th.angle)
    if th.shape == "arc":
        psi = psi + th.arc_angle * (mid - 0.5)
    if th.perturbation_amplitude > 0.0:
        k = th.perturbation_mode * math.pi
        psi = psi + th.perturbation_amplitude * k * np.sin(k * mid)
    h = L0 / (nodes - 1)
    X = np.zeros((nodes, 3))
    X[1:, 0] = np.cumsum(h * np.cos(psi))
    X[1:, 1] = np.cumsum(h * np.sin(psi))
    X += np.asarray(th.head_at) - X[-1]
    return np.ascontiguousarray(X[:, :dims])


def resample_points(points: np.ndarray, nodes: int, length: float) -> np.ndarray:
    """A polyline given by the user as ``nodes`` points of exact spacing ``length/(nodes-1)``.

    The points are interpolated by a cubic spline in their chord length
    (``scipy.interpolate.CubicSpline`` with natural ends): it passes through every
    given point, is C2 (so a coarse polyline leaves no kinks at its vertices for the
    bending operator to resolve), and has ``x_ss = 0`` at both ends, the condition
    every end kind imposes.  The spline is sampled densely, the nodes are placed at
    uniform arclength along it, and the polyline is rebuilt from the tail with each
    segment exactly ``h`` long along the chord directions, so the thread starts
    inextensible with its length unchanged.
    """
    from scipy.interpolate import CubicSpline

    pts = np.asarray(points, float)
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if len(pts) == 2:
        dense_u = np.linspace(0.0, chord[-1], 2)
        dense = pts
    else:
        spline = CubicSpline(chord, pts, bc_type="natural")
        dense_u = np.linspace(0.0, chord[-1], max(64 * nodes, 16 * len(pts)))
        dense = spline(dense_u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    target = np.linspace(0.0, arc[-1], nodes)
    on_curve = np.stack([np.interp(target, arc, dense[:, a]) for a in range(3)], axis=1)
    step = np.diff(on_curve, axis=0)
    step /= np.linalg.norm(step, axis=1)[:, None]
    h = length / (nodes - 1)
    X = np.zeros((nodes, 3))
    X[0] = pts[0]
    X[1:] = pts[0] + np.cumsum(h * step, axis=0)
    return X


def check_scene(scene: Scene) -> None:
    """Refusals specific to the full model for a scene of one thread, before any file is
    written (a scene of several: :func:`filament.simulation.check_scene`)."""
    if scene.thread.shape == "points" and len(scene.thread.points) < 2:
        raise SceneError("thread.points", "needs at least 2 points")
    n = scene.numerics.nodes
    if n < 8:
        raise SceneError("numerics.nodes", f"must be >= 8 for the filament model, got {n}")


# ----------------------------------------------------------------------------- stepper
class Filament:
    """The discretised thread with its ends; one :meth:`step` at a time."""

    def __init__(self, scene: Scene):
        if scene.threads:
            raise ValueError("a scene of several threads is stepped by filament.multi.ThreadSet "
                             "(or one thread of it: Filament(scene.thread_scene(i)))")
        self.scene = scene
        nm = scene.numerics
        self.nodes = N = nm.nodes
        self.dims = d = scene.dimensions
        self.dt = nm.dt
        self.effects = scene.effects()
        th = scene.thread
        ends = (scene.tail, scene.head)
        self.end_names = ("tail", "head")
        self.flow = FlowField(scene.flow)
        fam, fpar = self.flow.pack()

        par = np.zeros(KL.N_PAR)
        par[KL.P_MU] = scene.fluid.viscosity
        par[KL.P_R] = th.radius
        par[KL.P_E] = th.bending_modulus
        par[KL.P_L0] = th.length
        par[KL.P_DT] = nm.dt
        par[KL.P_DT_RUN] = nm.dt
        par[KL.P_NEGTOL] = 1e-6
        par[KL.P_ORDER1] = 1.0 if nm.integrator == "bdf1" else 0.0
        self.adaptive = nm.rtol is not None
        if self.adaptive:
            par[KL.P_ADAPTIVE] = 1.0
            par[KL.P_RTOL] = nm.rtol
            par[KL.P_ATOL] = nm.atol
            # without numerics.dt_min the controller still stops at a floor: below it the
            # step's 1/dt terms swamp the system (a fold at the grid scale drove a run to
            # dt = 2e-84 s and a singular solve)
            par[KL.P_DTMIN] = nm.dt_min if nm.dt_min > 0.0 else DT_FLOOR * scene.run.t_end
            par[KL.P_DTMAX] = nm.dt_max if nm.dt_max is not None else scene.run.t_end
        stored = np.zeros(2)
        for e, end in enumerate(ends):
            if end.kind == "skein":
                par[KL.P_ALPHA + e] = end.peel.coefficient
                par[KL.P_M + e] = end.peel.exponent
                stored[e] = scene.stored_length(self.end_names[e])
            if end.has_sphere:
                par[KL.P_R0 + e] = end.radius
            par[KL.P_STORED + e] = stored[e]
        par[KL.P_LMAX] = scene.max_length
        self.skein_flow = scene.hydrodynamics.skein_flow
        par[KL.P_SKEIN_FLOW] = 1.0 if self.skein_flow else 0.0
        self.nonlocal_sbt = scene.hydrodynamics.nonlocal_sbt
        if self.nonlocal_sbt:
            par[KL.P_NONLOCAL] = 1.0
            par[KL.P_NL_REG] = REGULARISATION * th.radius
        X = initial_centreline(scene, N, d)
        self.max_turn = nm.max_turn
        self.max_spacing = nm.max_spacing if nm.max_spacing is not None else RG.default_max_spacing(
            th.bending_modulus, scene.fluid.viscosity,
            self.flow.strain_rate_scale(np.pad(X, ((0, 0), (0, 3 - d))), scene.run.t_end))
        self.max_nodes = nm.max_nodes if nm.max_nodes is not None else max(DEFAULT_MAX_NODES, N)
        self.refine = nm.refine
        self.nodes_min = N
        self.others = False   # the other threads' scratch in the workspace (filament.multi)
        self.contact = False  # the contact velocities in the workspace (filament.multi)
        RG.set_limits(par, self.max_turn, self.max_spacing, N, self.refine, N, self.max_nodes)
        par[KL.P_MAX_DEFECT] = MAX_RESOLVED_LENGTH_ERROR
        par[KL.P_TEND] = scene.run.t_end
        self.par = par
        self.sigma = sigma_grid(N)
        self.model = KL.Model(par=par, fam=int(fam), fpar=np.ascontiguousarray(fpar, float),
                              tpar=np.ascontiguousarray(self.flow.time_params, float),
                              W=boundary_weights(), sigma=self.sigma)

        diag = np.zeros(KL.N_DIAG)
        diag[KL.D_MINT] = np.inf
        diag[KL.D_MAXT] = -np.inf
        diag[KL.D_MINGAP] = np.inf
        diag[KL.D_MINGAP_RUN] = np.inf
        diag[KL.D_T50] = np.nan
        diag[KL.D_TDEP0] = np.nan
        diag[KL.D_TDEP0 + 1] = np.nan
        diag[KL.D_NODES_MIN] = N
        diag[KL.D_NODES_MAX] = N
        diag[KL.D_TURN], diag[KL.D_TURNNODE] = RG.largest_turn(X, with_node=True)
        diag[KL.D_MAXTURN] = diag[KL.D_TURN]
        if scene.skein_ends() and th.length >= 0.5 * scene.max_length:
            diag[KL.D_T50] = 0.0   # half the thread is out from the start
        sc = np.zeros(KL.N_SC)
        sc[KL.S_FIRST] = 1.0
        sc[KL.S_DTNEXT] = nm.dt
        code = np.array([_end_code(e) for e in ends], np.int64)
        self.initial_code = code.copy()
        self.state = KL.State(
            X=X.copy(), Xp=X.copy(), Xpp=X.copy(), tau=np.zeros(N), taup=np.zeros(N),
            V=np.zeros(2), Vp=np.zeros(2), lrem=stored.copy(), lremp=stored.copy(),
            lrempp=stored.copy(),
            sends=np.array([0.0, th.length]), sendsp=np.array([0.0, th.length]), code=code,
            pin=np.ascontiguousarray(np.stack([X[0], X[-1]])), sc=sc, diag=diag)
        self._work = KL.allocate_work(N, d, nonlocal_sbt=self.nonlocal_sbt)
        self.status = "running"
        self.message = ""
        self.birth = [(0.0, 0.0, th.length)]  # (t, s_tail, s_head) for material age
        self._pending_regrid = bool(self.refine and RG.new_node_count(
            N, float(diag[KL.D_TURN]), th.length / (N - 1), self.max_turn, self.max_spacing,
            self.nodes_min, self.max_nodes) != N) or diag[KL.D_TURN] > self.max_turn

    # ---- the grid -------------------------------------------------------------------
    def regrid(self, nodes: int) -> None:
        """Move the thread to ``nodes`` nodes (:func:`filament.regrid.redraw`): the run
        goes on from the same state, its length kept to round-off."""
        nodes = int(nodes)
        if nodes == self.nodes:
            return
        self.state, self._work = RG.redraw(self.state, self._work, self.par, nodes,
                                           nonlocal_sbt=self.nonlocal_sbt, others=self.others,
                                           contact=self.contact)
        self._set_grid(nodes)
        diag = self.state.diag
        diag[KL.D_REGRIDS] += 1.0
        diag[KL.D_NODES_MIN] = min(diag[KL.D_NODES_MIN], nodes)
        diag[KL.D_NODES_MAX] = max(diag[KL.D_NODES_MAX], nodes)
        diag[KL.D_TURN], diag[KL.D_TURNNODE] = RG.largest_turn(self.state.X, with_node=True)
        if self.steps == 0:
            diag[KL.D_MAXTURN] = diag[KL.D_TURN]   # the starting shape, as the run draws it

    def resolution_problem(self) -> str:
        """Why the run so far is not resolved ('' when it is): a length error above
        MAX_RESOLVED_LENGTH_ERROR, or an accepted shape that turned by more than
        numerics.max_turn."""
        if self.status == "unresolved":
            return self.message
        err = self.max_length_error
        if err > MAX_RESOLVED_LENGTH_ERROR:
            return (f"the thread's length error reached {err:.3g} (at most "
                    f"{MAX_RESOLVED_LENGTH_ERROR:g} for a resolved run) by t = {self.t:.6g} s: "
                    "the steps are too long for the motion on this grid; a smaller numerics.dt "
                    "(or error control, numerics.rtol) keeps it")
        turn = float(self.diag[KL.D_MAXTURN])
        if turn > self.max_turn * (1.0 + 1e-9):
            return (f"a shape turned by {turn:.3g} rad between neighbouring segments, above "
                    f"numerics.max_turn = {self.max_turn:g}, by t = {self.t:.6g} s; "
                    + ("set numerics.refine = true" if not self.refine else
                       "raise numerics.max_nodes"))
        return ""

    @property
    def resolution_summary(self) -> dict:
        diag = self.diag
        return {"nodes_min": int(diag[KL.D_NODES_MIN]), "nodes_max": int(diag[KL.D_NODES_MAX]),
                "max_turn_angle": float(diag[KL.D_MAXTURN]), "regrids": int(diag[KL.D_REGRIDS]),
                "max_turn": self.max_turn,
                "max_spacing": self.max_spacing if self.max_spacing > 0.0 else None}

    def _set_grid(self, nodes: int) -> None:
        self.nodes = nodes
        self.sigma = sigma_grid(nodes)
        self.model = self.model._replace(sigma=self.sigma)
        RG.set_limits(self.par, self.max_turn, self.max_spacing, self.nodes_min, self.refine,
                      nodes, self.max_nodes)

    def _redraw_for(self, rejected: bool) -> bool:
        """The grid the monitor asked for (after the kernel's ST_REGRID, or before the
        first step); False when the shape needs more nodes than it may have (the status
        is then ``unresolved``, the state the last good one)."""
        self._pending_regrid = False
        diag = self.state.diag
        turn = float(diag[KL.D_BADVAL] if rejected else diag[KL.D_TURN])
        bad_node = int(diag[KL.D_BADNODE] if rejected else diag[KL.D_TURNNODE])
        diag[KL.D_BADVAL] = 0.0   # read: a later request is not taken for a refused step
        rejected = rejected or turn > self.max_turn
        new = self.nodes
        if self.refine:
            new = RG.new_node_count(self.nodes, turn, self.length / (self.nodes - 1),
                                    self.max_turn, self.max_spacing, self.nodes_min,
                                    self.max_nodes, rejected=rejected)
        if rejected and new <= self.nodes:
            self._unresolved(turn, bad_node)
            return False
        if rejected:
            # the refused shape turned too far for the old count, whatever the next shapes
            # do: the new grid is kept for a while
            diag[KL.D_COARSEN_AFTER] = self.steps + RG.HOLD_AFTER_REFUSAL
        self.regrid(new)
        return True

    def _unresolved(self, turn: float, node: int) -> None:
        self.status = "unresolved"
        where = f"node {node} of {self.nodes} (sigma = {node / (self.nodes - 1):.3f})"
        if not self.refine:
            fix = "set numerics.refine = true (or raise numerics.max_turn)"
        else:
            fix = (f"the thread has numerics.max_nodes = {self.max_nodes} nodes; raise "
                   "numerics.max_nodes")
        self.message = (f"the nodes no longer resolve the shape at t = {self.t:.6g} s: it turns "
                        f"by {turn:.3g} rad between neighbouring segments at {where}, above "
                        f"numerics.max_turn = {self.max_turn:g}; {fix}; last good state kept")

    def _drive(self, call, steps: int | None) -> int:
        """Run a kernel call ``call(max_steps) -> (status, taken)`` to its end, redrawing
        the grid whenever it asks (ST_REGRID) and going on; ``steps``: how many steps in
        all (None: the call's own stop).  Returns the last status, or ST_UNRESOLVED."""
        if self._pending_regrid and not self._redraw_for(rejected=False):
            return ST_UNRESOLVED
        left = steps
        while True:
            st, done = call(int(left) if left is not None else 1 << 62)
            if left is not None:
                left -= done
            if st != KL.ST_REGRID:
                return st
            if not self._redraw_for(rejected=self._step_refused()):
                return ST_UNRESOLVED
            if left is not None and left <= 0:
                return KL.ST_OK

    def _step_refused(self) -> bool:
        """Whether the kernel's ST_REGRID refused a step (its shape turned too far),
        rather than asked for a grid after an accepted one."""
        diag = self.state.diag
        return bool(diag[KL.D_BADVAL] > self.max_turn and diag[KL.D_BADVAL] != diag[KL.D_TURN])

    # ---- stepping -------------------------------------------------------------------
    def advance(self, steps: int) -> str:
        """Take up to ``steps`` steps; stop early at a depletion or a failure.

        Returns the status: ``running``, ``depleted`` (a skein ran out this step),
        ``blowup`` / ``ill-posed`` / ``singular`` (state left at the last good step).
        """
        if self.status not in ("running",):
            raise RuntimeError(f"cannot step a filament whose status is {self.status!r}")
        if self.adaptive:
            before = self.steps
            st = self._drive(lambda n: (self._start_adaptive(), 0), 0)
            taken = self.steps - before
            if st == KL.ST_OK and taken < steps:
                st = self._drive(lambda n: KC.advance_adaptive(np.inf, n, self.model, self.state,
                                                               self._work), int(steps) - taken)
        else:
            st = self._drive(lambda n: K.advance(np.inf, n, self.model, self.state, self._work),
                             int(steps))
        return self._after(st)

    def warm_up(self) -> None:
        """Compile the kernels this run calls, or load them from numba's cache: each entry
        point is called once with no step to take, on this run's own arrays (so with
        their types), and the derivatives the diagnostics read are computed once."""
        if self.adaptive:
            KC.advance_adaptive(-np.inf, 0, self.model, self.state, self._work)
        else:
            K.advance(-np.inf, 0, self.model, self.state, self._work)
        self.derivatives()

    def _start_adaptive(self) -> int:
        """The first two steps of an error-controlled run, with their step checked.

        They have no three-state history for the controller's estimate, so they are
        taken at the first step, and then judged by backward Euler's local error
        ``|x2 - 2 x1 + x0| / 2`` (``dt^2 x''/2``); when that is over the tolerance,
        the run restarts from t = 0 with the step that meets it.
        """
        if self.steps > 0:
            return KL.ST_OK
        saved = self.state_dict()
        st = KL.ST_OK
        for _ in range(16):
            st, done = KC.advance_adaptive(np.inf, 2, self.model, self.state, self._work)
            if st != KL.ST_OK or self.steps < 2:
                return st
            x0, x1, x2 = self.state.Xpp, self.state.Xp, self.state.X
            tol = self.par[KL.P_ATOL] + KC.local_tolerance(float(self.par[KL.P_RTOL])) * self.length
            err = 0.5 * float(np.abs(x2 - 2.0 * x1 + x0).max()) / tol
            dt = float(self.state.sc[KL.S_DTPREV])
            if err <= 1.0 or dt <= self.par[KL.P_DTMIN]:
                return st
            self.load_state_dict(saved)
            self.state.sc[KL.S_DTNEXT] = max(dt * max(0.05, 0.9 / math.sqrt(err)),
                                             self.par[KL.P_DTMIN])
        return st

    def advance_to(self, t_stop: float, max_steps: int = 1 << 62) -> str:
        """Step until ``t >= t_stop`` (error-controlled runs: the last step may pass it, but
        never ``run.t_end``, on which it lands;
        :meth:`at` gives the state at ``t_stop``), or an event; returns the status."""
        if self.status not in ("running",):
            raise RuntimeError(f"cannot step a filament whose status is {self.status!r}")
        if self.adaptive:
            st = self._drive(lambda n: (self._start_adaptive(), 0), 0)
            if st == KL.ST_OK and self.t < t_stop:
                st = self._drive(lambda n: KC.advance_adaptive(float(t_stop), n, self.model,
                                                               self.state, self._work), int(max_steps))
        else:
            st = self._drive(lambda n: K.advance(float(t_stop), n, self.model, self.state,
                                                 self._work), int(max_steps))
        return self._after(st)

    def at(self, t: float) -> "Filament":
        """The state at time ``t`` within the last step, by the method's dense output.

        A view for output (diagnostics, frames), not a stepper: positions and stored
        thread by the quadratic through the last three accepted states (BDF2's own
        interpolant), tensions, peel speeds and labels linearly over the last step.
        """
        import copy

        st = self.state
        sc = st.sc
        t1 = float(sc[KL.S_T])
        h1 = float(sc[KL.S_DTPREV])
        h2 = float(sc[KL.S_DTPREV2])
        if h1 <= 0.0 or abs(t - t1) <= 1e-15 * max(1.0, abs(t1)):
            return self
        t0 = t1 - h1
        tm = t0 - h2 if h2 > 0.0 else t0
        if h2 > 0.0:
            # Lagrange weights at t for nodes tm, t0, t1
            a = (t - t0) * (t - t1) / ((tm - t0) * (tm - t1))
            b = (t - tm) * (t - t1) / ((t0 - tm) * (t0 - t1))
            c = (t - tm) * (t - t0) / ((t1 - tm) * (t1 - t0))
        else:
            a, b, c = 0.0, (t1 - t) / h1, (t - t0) / h1
        lin = (t - t0) / h1
        new = {k: np.array(getattr(st, k), copy=True) for k in KL.STATE_FIELDS}
        new["X"] = a * st.Xpp + b * st.Xp + c * st.X
        new["lrem"] = np.maximum(a * st.lrempp + b * st.lremp + c * st.lrem, 0.0)
        new["tau"] = (1.0 - lin) * st.taup + lin * st.tau
        new["V"] = (1.0 - lin) * st.Vp + lin * st.V
        new["sends"] = (1.0 - lin) * st.sendsp + lin * st.sends
        new["sc"][KL.S_T] = t
        view = copy.copy(self)
        view.state = KL.State(**new)
        wk = self._work._replace(T_out=self._work.T_out.copy(), end_out=self._work.end_out.copy())
        view._work = wk
        eta = float(self._work.ends[KL.E_ETA])
        seg = new["tau"][:self.nodes - 1]
        T = wk.T_out
        T[1:-1] = 0.5 * eta * (seg[:-1] + seg[1:])
        for e, node in ((0, 0), (1, -1)):
            if self.end_tensions[e] != 0.0:
                j0, j1 = (0, 1) if e == 0 else (-1, -2)
                T[node] = eta * (1.5 * seg[j0] - 0.5 * seg[j1])
                wk.end_out[e] = T[node]
        wk.end_out[2:4] = new["V"]
        return view

    def _stop_if_length_lost(self) -> bool:
        """When the steps no longer keep the length (what follows would not be a result):
        status ``unresolved``, the message saying why; True then."""
        if self.max_length_error <= MAX_RESOLVED_LENGTH_ERROR:
            return False
        self.message = self.resolution_problem() + "; the state then kept"
        self.status = "unresolved"
        return True

    def _after(self, st: int) -> str:
        self._record_birth()
        if st in (KL.ST_OK, KL.ST_DEPLETED) and self._stop_if_length_lost():
            return self.status
        if st == KL.ST_OK:
            return "running"
        if st == KL.ST_DEPLETED:
            return "depleted"
        if st == ST_UNRESOLVED:
            return self.status
        self._fail(st)
        return self.status

    def step(self) -> str:
        return self.advance(1)

    def _record_birth(self):
        t = self.t
        if t > self.birth[-1][0]:
            self.birth.append((t, float(self.state.sends[0]), float(self.state.sends[1])))

    def _fail(self, st: int) -> None:
        t = self.t
        diag = self.state.diag
        node = int(diag[KL.D_BADNODE])
        where = f"node {node} of {self.nodes} (sigma = {node / (self.nodes - 1):.3f})"
        dt = float(self.par[KL.P_DT])
        if st == KL.ST_ILLPOSED:
            self.status = "ill-posed"
            self.message = (f"compression without bending at t = {t:.6g} s: tension "
                            f"{diag[KL.D_BADVAL]:.3g} N < 0 at {where}; with E = 0 a compressed "
                            "thread is ill-posed -- set thread.bending_modulus > 0")
        elif st == KL.ST_SINGULAR:
            self.status = "singular"
            held = [int(c) in (KL.END_PINNED, KL.END_SKEIN_PINNED) for c in self.state.code[:2]]
            x = self.positions
            seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
            r = x - x[0]
            chord = r[-1] / max(np.linalg.norm(r[-1]), 1e-300)
            off_chord = np.linalg.norm(r - np.outer(r @ chord, chord), axis=1)   # distance from the chord
            if all(held) and seg.min() > 0.5 * seg.mean() and off_chord.max() < 1e-9 * seg.sum():
                self.message = (f"the coupled position-tension system is singular at t = {t:.6g} s: "
                                "the thread is straight and held at both ends, so the ends fix its "
                                "length and its tension is undetermined; free one end, let its skein "
                                "move (pinned = false in [head] or [tail]), or start from a curved shape "
                                "(thread.shape = \"arc\"); last good state kept")
            else:
                self.message = (f"the coupled position-tension system became singular at t = {t:.6g} s "
                                f"(dt = {dt:.3g} s): the extrapolated shape has collapsed (coinciding "
                                "nodes), typically because the flow moved it much further than a "
                                "segment in one step; a smaller numerics.dt keeps it resolved; "
                                "last good state kept")
        elif self.adaptive and self.state.sc[KL.S_DTNEXT] <= self.par[KL.P_DTMIN] and st == KL.ST_BLOWUP \
                and diag[KL.D_BADQTY] == 0.0:
            what = {KC.LIMIT_POSITIONS: "the node positions",
                    KC.LIMIT_STORED: "the thread stored in a skein"}.get(self.state.sc[KL.S_LIMIT], "the state")
            self.status = "blowup"
            if self.scene.numerics.dt_min > 0.0:
                self.message = (f"the error tolerance numerics.rtol = {self.par[KL.P_RTOL]:g} needs a "
                                f"step below numerics.dt_min = {self.par[KL.P_DTMIN]:g} s at "
                                f"t = {t:.6g} s, forced by {what}; lower dt_min or loosen rtol; "
                                "last good state kept")
            else:
                rtol = float(self.par[KL.P_RTOL])
                grid = ("" if self.scene.numerics.refine else
                        "; with numerics.refine = false a thread folded at the node spacing does "
                        "this too, and more numerics.nodes carry it")
                self.message = (f"the error tolerance numerics.rtol = {rtol:g} needs a "
                                f"step below {self.par[KL.P_DTMIN]:.3g} s ({DT_FLOOR:g} of run.t_end, "
                                f"the floor without numerics.dt_min) at t = {t:.6g} s, forced by "
                                f"{what}: the step's error estimate stays above the tolerance however "
                                f"short the step (the tolerance per step, {KC.local_tolerance(rtol):.2g} "
                                f"of the length, against segments kept to "
                                f"{float(diag[KL.D_LENERR]):.2g} of theirs by the last step); a looser "
                                f"rtol carries it (e.g. numerics.rtol = {10.0 * rtol:g}){grid}; "
                                "last good state kept")
        elif diag[KL.D_BADQTY] == KL.BAD_INTERACTION:
            self.status = "blowup"
            self.message = (f"the threads' flows on each other did not settle within the step at "
                            f"t = {t:.6g} s (still changing by {diag[KL.D_BADVAL]:.2g} of their size "
                            "after the coupling's passes): threads this close act on each other as "
                            "strongly as the fluid's drag on each; start them further apart, or run "
                            "without [hydrodynamics]; last good state kept")
        elif diag[KL.D_BADQTY] == KL.BAD_CONTACT:
            self.status = "blowup"
            self.message = (f"the contact pushes did not separate the threads within the step at "
                            f"t = {t:.6g} s (dt = {dt:.3g} s; still {diag[KL.D_BADVAL]:.2g} of the "
                            "contact distance inside after the passes): the step moves them into "
                            "each other further than the pushes undo; a smaller numerics.dt (or "
                            "error control, numerics.rtol) carries it; last good state kept")
        elif diag[KL.D_BADQTY] == KL.BAD_STEP:
            defect = float(diag[KL.D_BADVAL])
            # the linearisation error grows like the square of the step's displacement: the
            # step that puts it at a quarter of the limit
            suggest = dt * math.sqrt(0.25 * MAX_RESOLVED_LENGTH_ERROR / defect)
            self.status = "unresolved"
            self.message = (f"the shape moved too far in one step at t = {t:.6g} s: segments "
                            f"{defect:.2g} off their length, above {MAX_RESOLVED_LENGTH_ERROR:g} "
                            f"(dt = {dt:.3g} s outruns the motion there, e.g. a buckling); "
                            f"numerics.dt <= {suggest:.2g} s would resolve it; last good state kept")
        else:
            qty = _QUANTITY.get(diag[KL.D_BADQTY], "state")
            self.status = "blowup"
            self.message = (f"non-finite {qty} at t = {t:.6g} s at {where} (dt = {dt:.3g} s); "
                            "last good state kept. A motion faster than the step is resolved "
                            "by a smaller numerics.dt; if it recurs at every dt, the scene "
                            "is outside what the model can represent")

    @property
    def bandwidth(self) -> tuple[int, int]:
        """Blocks below and above the diagonal of the coupled system (bending: 2 and 2)."""
        return (2, 2) if self.par[KL.P_E] > 0.0 else (1, 2)

    # ---- state ----------------------------------------------------------------------
    X = property(lambda self: self.state.X, doc="node positions (N, d), m")
    lrem = property(lambda self: self.state.lrem, doc="thread left in each skein (tail, head), m")
    sends = property(lambda self: self.state.sends, doc="material labels of the two ends, m")
    sc = property(lambda self: self.state.sc)
    diag = property(lambda self: self.state.diag)
    code = property(lambda self: self.state.code, doc="current end kinds (layout.END_*)")

    @property
    def t(self) -> float:
        return float(self.sc[KL.S_T])

    @property
    def steps(self) -> int:
        return int(self.sc[KL.S_STEPS])

    @property
    def positions(self) -> np.ndarray:
        return self.X

    @property
    def length(self) -> float:
        p = self.par
        return float(p[KL.P_L0] + (p[KL.P_STORED] - self.lrem[0]) + (p[KL.P_STORED + 1] - self.lrem[1]))

    @property
    def tension(self) -> np.ndarray:
        """Tension (N) at the nodes from the last good step (zero before the first)."""
        return self._work.T_out

    @property
    def grid_velocity(self) -> np.ndarray:
        return self._work.Xdot

    @property
    def peel_speeds(self) -> np.ndarray:
        """Peel speeds V (m/s) of the tail and head at the last good step."""
        return self._work.end_out[2:4]

    @property
    def end_tensions(self) -> np.ndarray:
        return self._work.end_out[0:2]

    def skein_radius(self, e: int | str) -> float:
        if isinstance(e, str):
            e = self.end_names.index(e)
        code = self.initial_code[e]
        if code in (KL.END_SKEIN, KL.END_SKEIN_PINNED):
            return float(skein_radius(self.par[KL.P_R0 + e], self.lrem[e], self.par[KL.P_STORED + e]))
        if code == KL.END_BEAD or (code == KL.END_PINNED and self.scene.ends()[self.end_names[e]].has_sphere):
            return float(self.par[KL.P_R0 + e])
        return 0.0

    def sphere_centre(self, e: int | str) -> np.ndarray:
        """Centre of the sphere at end ``e`` (3-vector): the end node, or with
        ``hydrodynamics.skein_flow`` the end node plus R along the end's outward tangent."""
        if isinstance(e, str):
            e = self.end_names.index(e)
        X = self.X
        node, inner = (0, 1) if e == 0 else (-1, -2)
        c = np.zeros(3)
        c[:self.dims] = X[node]
        if self.skein_flow:
            n = X[node] - X[inner]
            c[:self.dims] += self.skein_radius(e) * n / np.linalg.norm(n)
        return c

    def depleted(self, e: int) -> bool:
        return self.initial_code[e] in (KL.END_SKEIN, KL.END_SKEIN_PINNED) and self.lrem[e] <= 0.0

    @property
    def all_depleted(self) -> bool:
        sk = [e for e in range(2) if self.initial_code[e] in (KL.END_SKEIN, KL.END_SKEIN_PINNED)]
        return bool(sk) and all(self.lrem[e] <= 0.0 for e in sk)

    @property
    def t50(self):
        v = self.diag[KL.D_T50]
        return None if not math.isfinite(v) else float(v)

    @property
    def t_dep(self):
        sk = [e for e in range(2) if self.initial_code[e] in (KL.END_SKEIN, KL.END_SKEIN_PINNED)]
        if not sk or not all(math.isfinite(self.diag[KL.D_TDEP0 + e]) for e in sk):
            return None
        return float(max(self.diag[KL.D_TDEP0 + e] for e in sk))

    @property
    def max_length_error(self) -> float:
        return float(self.diag[KL.D_MAXLENERR])

    def derivatives(self):
        """x_s, x_ss, x_sss, x_ssss of the current shape (N, d) each."""
        N, d = self.X.shape
        out = [np.zeros((N, d)) for _ in range(4)]
        shape_derivatives(self.X, self.length / (N - 1), self.model.W, *out)
        return out

    def material_velocity(self) -> np.ndarray:
        """x_t at fixed label: grid velocity minus the label advection ``x_s ds/dt``."""
        xs, *_ = self.derivatives()
        return self.grid_velocity - self._work.wvel[:, None] * xs

    def force_density(self) -> np.ndarray:
        """f = -(T x_s)_s + E x_ssss: force of the thread on the fluid per length (N/m)."""
        xs, xss, _, xssss = self.derivatives()
        T = self.tension
        h = self.length / (self.nodes - 1)
        Ts = np.gradient(T, h, edge_order=2)
        f = -(Ts[:, None] * xs + T[:, None] * xss)
        if self.par[KL.P_E] > 0.0:
            f = f + self.par[KL.P_E] * xssss
        return f

    def material_age(self) -> np.ndarray:
        """Time since each node's material left its skein (initial thread: since t = 0)."""
        t = self.t
        s = self.sends[0] + self.sigma * (self.sends[1] - self.sends[0])
        bt = np.array([b[0] for b in self.birth])
        tail = np.array([b[1] for b in self.birth])
        head = np.array([b[2] for b in self.birth])
        born = np.zeros_like(s)
        hi = s > head[0]
        if hi.any():
            born[hi] = np.interp(s[hi], head, bt)
        lo = s < tail[0]
        if lo.any():
            born[lo] = np.interp(-s[lo], -tail, bt)
        return t - born

    def diagnostics(self) -> dict:
        """Scalars for history.csv (SPEC section 4), with the curved-thread diagnostics."""
        X = self.X
        xs, xss, _, _ = self.derivatives()
        curv = np.linalg.norm(xss, axis=1)
        h = self.length / (self.nodes - 1)
        e2e = X[-1] - X[0]
        bend = 0.5 * self.par[KL.P_E] * float(np.trapezoid(curv ** 2, dx=h))
        T = self.tension
        out = {
            "t": self.t, "dt": float(self.state.sc[KL.S_DTPREV]) or self.dt,
            "L": self.length, "length_error": float(self.diag[KL.D_LENERR]),
            "end_to_end_x": e2e[0], "end_to_end_y": e2e[1],
        }
        if self.dims == 3:
            out["end_to_end_z"] = e2e[2]
        out.update({
            "end_to_end": float(np.linalg.norm(e2e)),
            "orientation": float(math.atan2(e2e[1], e2e[0])),
            "max_curvature": float(curv.max()),
            "bending_energy": bend,
            "min_tension": float(T.min()), "max_tension": float(T.max()),
            "nodes": self.nodes, "max_turn_angle": float(self.diag[KL.D_TURN]),
        })
        for e, name in enumerate(self.end_names):
            node = 0 if e == 0 else -1
            out[f"{name}_R"] = self.skein_radius(e)
            out[f"{name}_V"] = float(self.peel_speeds[e])
            out[f"{name}_T"] = float(T[node])
            out[f"{name}_X_x"] = X[node, 0]
            out[f"{name}_X_y"] = X[node, 1]
            if self.dims == 3:
                out[f"{name}_X_z"] = X[node, 2]
        if self.contact:
            # this thread's pairs within range and smallest surface gap (m; inf: no pair)
            out["contacts"] = int(self.diag[KL.D_CONTACTS])
            out["min_gap"] = float(self.diag[KL.D_MINGAP])
        return out

    def contact_force_density(self) -> np.ndarray:
        """(N, 3) the contact force density of the last step, N/m: the push velocity of
        each node (kernels/contact.py) times the local perpendicular drag."""
        N = self.nodes
        u = self._work.ct_u
        if not self.contact or u.shape[0] != N:
            return np.zeros((N, 3))
        eta = float(self._work.ends[KL.E_ETA])
        delta = float(slenderness(self.par[KL.P_R], self.length))
        return u * (eta / (1.0 + 2.0 * delta))

    def frame(self) -> dict:
        """Everything a VTK frame holds (thread point data, skeins, field data)."""
        N, d = self.X.shape
        pts = np.zeros((N, 3))
        pts[:, :d] = self.X
        vel = np.zeros((N, 3))
        vel[:, :d] = self.material_velocity()
        drag = np.zeros((N, 3))
        drag[:, :d] = self.force_density()
        _, xss, _, _ = self.derivatives()
        point_data = {
            "arclength": self.sigma * self.length,
            "material_age": self.material_age(),
            "tension": self.tension.copy(),
            "curvature": np.linalg.norm(xss, axis=1),
            "velocity": vel,
            "drag": drag,
        }
        if self.contact:
            point_data["contact_force"] = self.contact_force_density()
        skeins = []
        field = {"t": self.t, "L": self.length}
        for e, name in enumerate(self.end_names):
            end = self.scene.ends()[name]
            if not end.has_sphere:
                continue
            node = 0 if e == 0 else N - 1
            R = self.skein_radius(e)
            field[f"{name}_R"] = R
            if R <= 0.0:
                continue
            skeins.append({"name": name, "center": self.sphere_centre(e), "radius": R,
                           "velocity": np.pad(self.grid_velocity[node], (0, 3 - d))})
        return {"t": self.t, "points": pts, "point_data": point_data, "skeins": skeins,
                "field_data": field}

    # ---- checkpoints ----------------------------------------------------------------
    _WORK_STATE = ("T_out", "end_out", "Xdot", "wvel")

    def state_dict(self) -> dict:
        out = {k: np.array(getattr(self.state, k), copy=True) for k in KL.STATE_FIELDS}
        for k in self._WORK_STATE:
            out["work_" + k] = getattr(self._work, k).copy()
        out["birth"] = np.array(self.birth)
        return out

    def load_state_dict(self, state: dict) -> None:
        nodes = int(np.asarray(state["X"]).shape[0])
        if nodes != self.nodes:
            # a state saved on another grid (a regridded run): arrays of its size
            N, d = np.asarray(state["X"]).shape
            self.state = KL.State(**{k: np.array(state[k], copy=True) for k in KL.STATE_FIELDS})
            self._work = KL.allocate_work(N, d, nonlocal_sbt=self.nonlocal_sbt, others=self.others,
                                           contact=self.contact)
            self._set_grid(nodes)
        for k in KL.STATE_FIELDS:
            getattr(self.state, k)[...] = np.asarray(state[k])
        for k in self._WORK_STATE:
            getattr(self._work, k)[...] = state["work_" + k]
        self._pending_regrid = False
        self.birth = [tuple(r) for r in np.asarray(state["birth"]).tolist()]
        self.status = "running"


# ----------------------------------------------------------------------------- a run
def history_columns(fil: Filament) -> list[str]:
    return list(fil.diagnostics().keys())


def simulate(scene: Scene, run_dir, progress) -> dict:
    """Run the full model on a scene of one thread (a scene of several:
    :func:`filament.simulation.simulate`) to the scene's stop condition; write history,
    frames, checkpoints.

    A failed write (disk full, ...) raises RunIOError with the simulated time and the
    summary values known then (the runner reports it and writes an io_error summary).
    """
    from .output.records import RunIOError

    fil = Filament(scene)
    try:
        return _simulate(fil, scene, run_dir, progress)
    except OSError as exc:
        raise RunIOError(exc, t=fil.t, partial={
            "t_dep": fil.t_dep, "t50": fil.t50, "L_final": fil.length, "depleted": fil.all_depleted,
            "steps": fil.steps, "max_length_error": fil.max_length_error, "effects": fil.effects,
            "t_final": fil.t}) from exc


def _simulate(fil: "Filament", scene: Scene, run_dir, progress) -> dict:
    from .output.checkpoint import load_checkpoint, save_checkpoint
    from .output.records import HistoryWriter, named_io

    dt = scene.numerics.dt
    n_end = int(math.ceil(scene.run.t_end / dt - 1e-9))

    def every_steps(interval: float, default: int) -> int:
        return max(1, int(round(interval / dt))) if interval > 0 else default

    frame_steps = every_steps(scene.output.every, 0) if scene.output.frames and scene.output.every > 0 else 0
    hist_steps = every_steps(scene.output.history_every, 0) if scene.output.history_every > 0 else (frame_steps or 1)
    ckpt_steps = every_steps(scene.numerics.checkpoint_every, 0) if scene.numerics.checkpoint_every > 0 else (10 * frame_steps or max(1, n_end // 20))
    resume_t = None
    wall_before = 0.0
    events = []   # the checkpoint carries the events up to its state
    if run_dir.resume:
        state, meta = load_checkpoint(run_dir.checkpoint_dir)
        fil.load_state_dict(state)
        resume_t = fil.t
        wall_before = float(meta.get("wall_time_s", 0.0))
        events = list(meta.get("events", []))
        if frame_steps and scene.output.format == "vtp":
            from .output.vtk import check_listed_frames

            check_listed_frames(run_dir.path, resume_t)   # refused before history.csv is cut back
    history = HistoryWriter(run_dir.path / "history.csv", history_columns(fil), resume_at=resume_t)
    frames = None
    if frame_steps:
        from .output.series import open_frame_series

        frames = open_frame_series(run_dir.path, scene.output.format, resume_at=resume_t, fsync=False)
        if scene.output.flow and resume_t is None:
            _write_flow(fil, run_dir)

    def write_frame():
        if frames is not None:
            history.flush()  # the rows so far reach the file before each frame
            fr = fil.frame()
            with named_io(getattr(frames, "frames_dir", run_dir.path)):
                frames.write(fr["t"], fr["points"], fr["point_data"], skeins=fr["skeins"],
                             field_data=fr["field_data"])

    def row():
        history.write(fil.diagnostics().values())

    def checkpoint_meta() -> dict:
        if frames is not None:
            frames.flush()   # the frames up to the checkpoint are in their files
        return {"wall_time_s": wall_before + time.perf_counter() - start, "events": events}

    compile_s = progress.warm_up(fil.warm_up)
    start = time.perf_counter()
    if resume_t is None:
        row()
        write_frame()
    status = "running"
    stop_reason = ""
    finished = resume_t is not None and (scene.run.stop == "depleted" and fil.all_depleted
                                         or fil.t >= scene.run.t_end * (1 - 1e-12))
    if fil.adaptive and not finished:
        status, stop_reason = _run_adaptive(fil, scene, run_dir, progress, history, frames,
                                            write_frame, row, events, checkpoint_meta)
        n_end = 0    # the fixed-step loop below does not run
    while fil.steps < n_end and not (scene.run.stop == "depleted" and fil.all_depleted):
        s = fil.steps
        nxt = [n_end]
        for k in (frame_steps, hist_steps, ckpt_steps):
            if k:
                nxt.append((s // k + 1) * k)
        target = min(nxt)
        status = fil.advance(target - s)
        s = fil.steps
        if status in ("blowup", "ill-posed", "singular", "unresolved"):
            stop_reason = fil.message
            row()
            write_frame()
            save_checkpoint(run_dir.checkpoint_dir, fil.state_dict(), checkpoint_meta())
            break
        stop_now = status == "depleted" and fil.all_depleted and scene.run.stop == "depleted"
        if status == "depleted":
            events.append({"t": fil.t, "event": "depleted"})
            fil.status = "running"
        on_hist = hist_steps and s % hist_steps == 0
        on_frame = frame_steps and s % frame_steps == 0
        if on_hist or stop_now or s >= n_end:
            row()
        if on_frame or stop_now or s >= n_end:
            write_frame()
        if progress.stopping or (ckpt_steps and s % ckpt_steps == 0) or stop_now or s >= n_end:
            history.flush(durable=True)
            save_checkpoint(run_dir.checkpoint_dir, fil.state_dict(), checkpoint_meta())
        progress.update(fil.t, f"L={fil.length:.4g} m N={fil.nodes}")
        if stop_now:
            stop_reason = "all skeins depleted"
            break
    history.close()
    if frames is not None:
        frames.close()
    exit_status = EXIT_STATUS.get(status, 0)
    if not stop_reason:
        # a resumed run that had already finished says why it stopped as it did
        stop_reason = "all skeins depleted" if scene.run.stop == "depleted" and fil.all_depleted \
            else "reached run.t_end"
    problem = fil.resolution_problem()
    if problem and not exit_status:
        # a run is reported as done only when it was resolved
        status, exit_status, stop_reason = "unresolved", EXIT_STATUS["unresolved"], problem
    return {
        **fil.resolution_summary, "resolved": not problem,
        "t_dep": fil.t_dep, "t50": fil.t50, "L_final": fil.length, "Lmax": scene.max_length,
        "depleted": fil.all_depleted, "steps": fil.steps,
        "max_length_error": fil.max_length_error, "effects": fil.effects,
        "wall_time_s": wall_before, "compile_time_s": compile_s,
        "t_final": fil.t, "exit_status": exit_status, "stop_reason": stop_reason,
        "status": status if exit_status else "completed",
        "t_dep_per_end": {n: (None if not math.isfinite(fil.diag[KL.D_TDEP0 + e]) else float(fil.diag[KL.D_TDEP0 + e]))
                          for e, n in enumerate(fil.end_names) if scene.ends()[n].kind == "skein"},
        "near_depletion_clamps": int(fil.diag[KL.D_CLAMPS]),
        "explicit_peel_steps": int(fil.diag[KL.D_EXPLICIT]),
        "max_constraint_defect": float(fil.diag[KL.D_DEFECT]),
        "min_tension": float(fil.diag[KL.D_MINT]) if math.isfinite(fil.diag[KL.D_MINT]) else None,
        "nodes": fil.nodes, "dt": dt, "integrator": scene.numerics.integrator,
        "dimensions": fil.dims, "events": events,
        "rtol": scene.numerics.rtol,
        "rejected_steps": int(fil.state.sc[KL.S_REJECTED]),
        "dt_min": float(fil.state.sc[KL.S_DTLO]) if fil.adaptive else dt,
        "dt_max": float(fil.state.sc[KL.S_DTHI]) if fil.adaptive else dt,
    }


def next_after(t: float, interval: float) -> float:
    """The first multiple of ``interval`` after ``t`` (round-off at a multiple counts as
    on it); infinity for no interval."""
    if interval <= 0:
        return math.inf
    return (math.floor(t / interval * (1 + 1e-12)) + 1) * interval


def _run_adaptive(fil, scene, run_dir, progress, history, frames, write_frame, row, events,
                  checkpoint_meta):
    """The run loop of error-controlled steps: rows and frames at their exact times by
    dense output (:meth:`Filament.at`); no step is shortened to land on them."""
    from .output.checkpoint import save_checkpoint

    t_end = scene.run.t_end
    frame_dt = scene.output.every if (frames is not None and scene.output.every > 0) else 0.0
    row_dt = scene.output.history_every if scene.output.history_every > 0 else frame_dt
    ckpt_dt = scene.numerics.checkpoint_every if scene.numerics.checkpoint_every > 0 else (
        10 * frame_dt if frame_dt else t_end / 20)
    t0 = fil.t


    t_row, t_frame, t_ckpt = next_after(t0, row_dt), next_after(t0, frame_dt), next_after(t0, ckpt_dt)
    status, reason = "running", ""
    real = fil

    def emit(t, kinds):
        view = real.at(t)
        if "row" in kinds:
            history.write(view.diagnostics().values())
        if "frame" in kinds:
            write_frame_view(view)

    def write_frame_view(view):
        from .output.records import named_io
        history.flush()
        fr = view.frame()
        with named_io(getattr(frames, "frames_dir", run_dir.path)):
            frames.write(fr["t"], fr["points"], fr["point_data"], skeins=fr["skeins"],
                         field_data=fr["field_data"])

    while True:
        target = min(t_end, t_row, t_frame, t_ckpt)
        status = real.advance_to(target)
        # every output time the last step passed, from the dense output
        while True:
            nxt = min(t_row, t_frame)
            if nxt > real.t or nxt > t_end:
                break
            kinds = set()
            if t_row <= nxt:
                kinds.add("row")
                t_row = next_after(t_row, row_dt)
            if t_frame <= nxt:
                kinds.add("frame")
                t_frame = next_after(t_frame, frame_dt)
            if row_dt <= 0 and "frame" not in kinds:
                kinds.add("row")
            emit(nxt, kinds)
        if row_dt <= 0:
            history.write(real.diagnostics().values())
        if status in ("blowup", "ill-posed", "singular", "unresolved"):
            reason = real.message
            history.write(real.diagnostics().values())
            if frames is not None:
                write_frame_view(real)
            save_checkpoint(run_dir.checkpoint_dir, real.state_dict(), checkpoint_meta())
            return status, reason
        stop_now = status == "depleted" and real.all_depleted and scene.run.stop == "depleted"
        if status == "depleted":
            events.append({"t": real.t, "event": "depleted"})
            real.status = "running"
        done = real.t >= t_end * (1 - 1e-12) or stop_now
        if done:
            history.write(real.diagnostics().values())
            if frames is not None:
                write_frame_view(real)
        if progress.stopping or real.t >= t_ckpt or done:
            t_ckpt = next_after(real.t, ckpt_dt)
            history.flush(durable=True)
            save_checkpoint(run_dir.checkpoint_dir, real.state_dict(), checkpoint_meta())
        progress.update(min(real.t, t_end), f"L={real.length:.4g} m N={real.nodes} "
                                            f"dt={real.state.sc[KL.S_DTPREV]:.2e} s")
        if stop_now:
            return "depleted", "all skeins depleted"
        if done:
            return "running", "reached run.t_end"


def _write_flow(fil: Filament, run_dir) -> None:
    try:
        from .output.vtk import write_flow_grid
    except ImportError:  # pragma: no cover - optional output
        return
    # a box around the initial thread, wide enough to show the flow's own length scale
    X = fil.X
    flow = fil.scene.flow
    margin = 2.0 * fil.scene.thread.length
    if flow.kind == "cellular":
        margin = max(margin, 2.0 * math.pi / flow.wavenumber)
    elif flow.kind == "suction":
        margin = max(margin, flow.gape)
    lo = X.min(axis=0) - margin
    hi = X.max(axis=0) + margin
    bounds = [v for a in range(fil.dims) for v in (lo[a], hi[a])]
    write_flow_grid(run_dir.path, fil.flow, bounds, (81, 81) if fil.dims == 2 else (33, 33, 33))
