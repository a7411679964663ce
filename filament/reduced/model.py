"""Scenes -> reduced cases, and the reduced model's run (SPEC sections 2-4).

:func:`check_scene` recognises which of the five reduced cases a scene is, or refuses it
with a :class:`~filament.scene.SceneError` naming the field; :func:`simulate` writes
``history.csv`` and returns the summary (the runner adds ``effects``, ``model`` and the
wall time).

How a scene maps to a case (``e`` = the thread's tail -> head direction, ``n`` = the
outward tangent at the skein end: ``e`` at the head, ``-e`` at the tail):

====  ==========================================================================
A     uniform flow along the thread; one skein, not pinned; other end pinned; ``U d.n > 0``
B     uniform flow along the thread; one skein, pinned; other end free; ``U d.n < 0``
C     extension along the thread (rate > 0), thread on the stretching axis; one free
      skein, other end free
Ct    as C, the thread at any angle to the stretching axis or off it (case C tilted,
      :mod:`.tilted`: the pair turns rigidly, peeling as C with ``lambda cos 2 theta(t)``)
Dt    as D, the thread at any angle, its midpoint anywhere (case D tilted, :mod:`.tilted`)
D     extension as C; two free skeins with equal radius, packing and peel law, the
      thread centred on the flow origin (``thread.length = 2 L1(0)``)
S     suction; one pinned skein, other end free, the thread on the mouth's axis
      reaching from the skein towards the mouth (``n = flow.direction``)
====  ==========================================================================

History rows (at every ``output.every`` of simulated time, plus a dense approach to
depletion): ``t, L, <end>_R, <end>_V, <end>_X_x, <end>_X_y[, <end>_X_z], L_bound`` for
each skein end (``tail_``/``head_``), the column names the full model uses.  ``L`` is
the whole thread (``2 L1`` for D), ``L_bound`` its kinematic bound.
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..scene import Scene, SceneError
from .cases import FreeSkeinThread, PinnedSkein, PinnedThread, ReducedCase, Suction, TwoSkeins
from .times import UnravelTimes, depletion_exponent, time_to_length, unravel_times

__all__ = ["ReducedScene", "reduced_case", "check_scene", "simulate", "trajectory",
           "CASE_NAMES"]

CASE_NAMES = {"A": "pinned_thread", "B": "pinned_skein", "C": "free_skein_thread",
              "D": "two_skeins", "S": "suction"}

_ALIGN = 1e-9        # tolerance on |cos| = 1 and on offsets (relative to L0)


@dataclass(frozen=True)
class ReducedScene:
    """A scene recognised as a reduced case, with the geometry to place its skeins."""
    case: ReducedCase
    skeins: tuple            # skein end names, e.g. ("head",) or ("tail", "head")
    normal: np.ndarray       # outward tangent at the (first) skein end, 3-vector
    anchor: np.ndarray       # A: pinned end; B/S: skein; C/D: flow origin (3-vector)
    dimensions: int

    def skein_positions(self, L, Q):
        """Skein centres ``{end: X}`` for case variable ``L`` and (case C) coordinate ``Q``."""
        k = self.case.key
        if k == "A":
            return {self.skeins[0]: self.anchor + L * self.normal}
        if k in ("B", "S"):
            return {self.skeins[0]: self.anchor.copy()}
        if k == "C":
            return {self.skeins[0]: self.anchor + Q * self.normal}
        # D: normal is the head's outward tangent e; the tail skein sits at -L1 e
        return {"head": self.anchor + L * self.normal, "tail": self.anchor - L * self.normal}


def _unit_angle(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def _offset(point, origin, axis) -> float:
    d = np.asarray(point, float) - np.asarray(origin, float)
    return float(np.linalg.norm(d - np.dot(d, axis) * axis))


def reduced_case(scene: Scene) -> ReducedScene:
    """The reduced case a scene describes; SceneError (field, reason) if it is none of them.

    With ``hydrodynamics.skein_flow`` only case B reduces exactly (a held skein with the
    thread downstream on the axis of a steady uniform stream, :mod:`.skein_flow`)."""
    hd = scene.hydrodynamics
    if hd.nonlocal_sbt:
        raise SceneError("hydrodynamics.nonlocal", "is not part of the reduced model (local drag)")
    rs = _local_case(scene)
    if not hd.skein_flow:
        return rs
    if rs.case.key != "B" or scene.flow.time is not None:
        raise SceneError("hydrodynamics.skein_flow", "has an exact reduced model only for a held skein "
                         "with the thread downstream on the axis of a steady uniform stream (case B); "
                         "use model = \"filament\"")
    from .skein_flow import with_skein_flow
    return ReducedScene(with_skein_flow(rs.case), rs.skeins, rs.normal, rs.anchor, rs.dimensions)


def _local_case(scene: Scene) -> ReducedScene:
    th = scene.thread
    if th.shape != "straight":
        raise SceneError("thread.shape", f"must be straight for the reduced model, got {th.shape!r}")
    if th.perturbation_amplitude > 0.0:
        raise SceneError("thread.perturbation", "cannot be used with the reduced model (the thread must stay straight)")
    for name, end in scene.ends().items():
        if end.kind == "bead":
            raise SceneError(f"{name}.kind", "bead has no reduced model (use skein, free or pinned)")
    skeins = scene.skein_ends()
    if not skeins:
        raise SceneError("head.kind", "the reduced model needs at least one skein end")
    flow = scene.flow
    if flow.kind not in ("uniform", "extension", "suction"):
        raise SceneError("flow.kind", f"{flow.kind} has no reduced model (uniform, extension or suction)")

    e = _unit_angle(th.angle)
    head_at = np.asarray(th.head_at, float)
    L0 = th.length
    tail_at = head_at - L0 * e
    at = {"head": head_at, "tail": tail_at}
    out = {"head": e, "tail": -e}
    s = skeins[0]
    sk = scene.ends()[s]
    other_name = "tail" if s == "head" else "head"
    other = scene.ends()[other_name]
    common = dict(alpha=sk.peel.coefficient, m=sk.peel.exponent, viscosity=scene.fluid.viscosity,
                  thread_radius=th.radius, skein_radius=sk.radius, packing=sk.packing)
    n = out[s]

    if flow.kind == "uniform":
        d = np.asarray(flow.direction, float)
        if flow.speed != 0.0 and abs(abs(float(np.dot(d, e))) - 1.0) > _ALIGN:
            raise SceneError("thread.angle", "must lie along flow.direction for the reduced model "
                             f"(thread direction {e[:2].round(6).tolist()}, flow {d[:2].round(6).tolist()})")
        if len(skeins) == 2:
            raise SceneError("tail.kind", "two skeins in a uniform flow have no reduced model")
        u_n = flow.speed * float(np.dot(d, n))
        if not sk.pinned and other.kind == "pinned":
            if u_n <= 0.0:
                raise SceneError("flow.direction", "pushes the skein towards the pinned end: the thread would re-spool")
            case = PinnedThread(initial_length=L0, speed=u_n, **common)
            return ReducedScene(case, (s,), n, at[other_name], scene.dimensions)
        if sk.pinned and other.kind == "free":
            if u_n >= 0.0:
                raise SceneError("flow.direction", "pushes the thread into the pinned skein: it would re-spool")
            case = PinnedSkein(initial_length=L0, speed=-u_n, **common)
            return ReducedScene(case, (s,), n, at[s], scene.dimensions)
        if not sk.pinned and other.kind == "free":
            raise SceneError(f"{s}.pinned", "is false with a free thread in a uniform flow: the pair is "
                             "carried along without unraveling (no reduced case; pin the skein or the thread)")
        raise SceneError(f"{other_name}.kind", f"{other.kind} with a {'pinned' if sk.pinned else 'free'} "
                         "skein has no reduced model")

    if flow.kind == "extension":
        a = _unit_angle(flow.axis)
        aligned = abs(abs(float(np.dot(a, e))) - 1.0) <= _ALIGN
        on_axis = _offset(head_at, flow.origin, a) <= _ALIGN * L0
        if flow.rate <= 0.0:
            raise SceneError("flow.rate", f"must be positive (stretching along the thread), got {flow.rate:g}: "
                             "the thread would re-spool")
        origin = np.asarray(flow.origin, float)
        if not (aligned and on_axis) and len(skeins) == 1 and not sk.pinned and other.kind == "free":
            # (two skeins: below, case D, which may be tilted too)
            # case C tilted (or off the axis): the pair turns rigidly, exact (.tilted)
            from .tilted import tilted_case
            tilt = math.acos(min(1.0, abs(float(np.dot(a, n)))))
            case = tilted_case(FreeSkeinThread(rate=flow.rate, initial_length=L0, **common), tilt)
            return ReducedScene(case, (s,), n, origin, scene.dimensions)
        if len(skeins) == 1 and not aligned:
            raise SceneError("thread.angle", f"must lie along the stretching axis flow.axis ({flow.axis:g} rad) "
                             "for the reduced model (only free skeins with free threads, cases C and D, may be tilted)")
        if len(skeins) == 1 and not on_axis:
            raise SceneError("thread.head_at", "must lie on the stretching axis through flow.origin for the reduced model")
        if len(skeins) == 2:
            t_, h_ = scene.tail, scene.head
            for key in ("radius", "packing", "pinned"):
                if getattr(t_, key) != getattr(h_, key):
                    raise SceneError(f"tail.{key}", f"must equal head.{key} for the symmetric two-skein case D")
            if t_.pinned:
                raise SceneError("head.pinned", "must be false for the two-skein case D")
            if (t_.peel.coefficient, t_.peel.exponent) != (h_.peel.coefficient, h_.peel.exponent):
                raise SceneError("tail.peel", "must equal head.peel for the symmetric two-skein case D")
            mid = head_at - 0.5 * L0 * e
            hp = h_.peel
            case = TwoSkeins(rate=flow.rate, initial_length=0.5 * L0,
                             **dict(common, alpha=hp.coefficient, m=hp.exponent, skein_radius=h_.radius,
                                    packing=h_.packing))
            if not aligned or np.linalg.norm(mid - origin) > _ALIGN * L0:
                # case D tilted (or off the origin): exact (.tilted)
                from .tilted import tilted_case
                tilt = math.acos(min(1.0, abs(float(np.dot(a, e)))))
                return ReducedScene(tilted_case(case, tilt), ("tail", "head"), e, origin, scene.dimensions)
            return ReducedScene(case, ("tail", "head"), e, origin, scene.dimensions)
        if sk.pinned:
            raise SceneError(f"{s}.pinned", "a pinned skein in extension has no reduced model")
        if other.kind != "free":
            raise SceneError(f"{other_name}.kind", f"must be free for the free skein-thread case C, got {other.kind}")
        case = FreeSkeinThread(rate=flow.rate, initial_length=L0, **common)
        return ReducedScene(case, (s,), n, origin, scene.dimensions)

    # suction
    d = np.asarray(flow.direction, float)
    if len(skeins) == 2:
        raise SceneError("tail.kind", "two skeins in suction flow have no reduced model")
    cos = float(np.dot(d, n))
    if abs(abs(cos) - 1.0) > _ALIGN:
        raise SceneError("thread.angle", "must lie along flow.direction for the reduced model")
    if cos < 0.0:
        raise SceneError("thread.angle", "points the thread from the skein away from the mouth: the suction "
                         "flow would re-spool it")
    if not sk.pinned or other.kind != "free":
        raise SceneError(f"{s}.pinned", "the suction case S needs a pinned skein and a free thread end")
    if _offset(at[s], flow.mouth, d) > _ALIGN * L0:
        raise SceneError("thread.head_at", "must lie on the mouth's axis (flow.mouth along flow.direction)")
    xi = float(np.dot(at[s] - np.asarray(flow.mouth, float), d))
    case = Suction(initial_length=L0, speed=flow.speed, gape=flow.gape, skein_distance=xi,
                   coefficients=tuple(flow.coefficients), x_max=flow.x_max, **common)
    return ReducedScene(case, (s,), n, at[s], scene.dimensions)


def check_scene(scene: Scene) -> ReducedScene:
    """Refuse (SceneError) a scene that is not one of the five reduced cases, or a
    tilted case with a time factor (the tilted rotation is solved for a steady flow)."""
    rs = reduced_case(scene)
    if scene.flow.time is not None and getattr(rs.case, "time_dependent", False):
        raise SceneError("flow.time", "cannot be combined with a tilted thread in the reduced model "
                                      "(cases C and D tilted are solved for a steady flow); align the "
                                      "thread with the stretching axis or use a steady flow")
    every, t_end = scene.output.every, scene.run.t_end
    if every > 0 and t_end / every > MAX_ROWS:
        t_stop = t_end
        if scene.run.stop == "depleted" and scene.flow.time is None and \
                not getattr(rs.case, "time_dependent", False):
            t_dep = unravel_times(rs.case).t_dep
            t_stop = t_end if t_dep is None else min(t_end, t_dep)
        if t_stop / every > MAX_ROWS:
            raise SceneError("output.every", f"must give at most {MAX_ROWS:.0e} rows of history.csv "
                                             f"to {t_stop:g} s (run.t_end {t_end:g} s), got {every:g} s: "
                                             f"{t_stop / every:.3g} rows; raise output.every or lower "
                                             "run.t_end")
    return rs


#: the most history rows a reduced run may write (run.t_end / output.every)
MAX_ROWS = 1e7


# --------------------------------------------------------------------------- trajectory
def _qdot(case: ReducedCase, L, Q, V):
    if isinstance(case, FreeSkeinThread):
        return float(case.skein_velocity(L, Q, V))
    return 0.0


def trajectory(case: ReducedCase, t_stop: float, every: float, times: UnravelTimes | None = None,
               Q0: float = 0.0, approach_rows: int = 40):
    """Rows ``(t, L, V, Q)`` of the case variable from 0 to ``t_stop``.

    Output times are multiples of ``every`` (all of ``[0, t_stop]`` if ``every <= 0``: 200
    rows).  If the case depletes by ``t_stop`` the last stretch (``rho < 0.2``) is
    integrated in the depletion variable ``w`` instead of ``t`` (``dt/dw`` bounded, see
    :mod:`.times`) and sampled geometrically in ``w``; the last row is ``(t_dep, Lmax)``.
    ``Q`` is the skein's coordinate along the thread (case C; constant otherwise).
    """
    times = times or unravel_times(case)
    depletes = times.t_dep is not None and times.t_dep <= t_stop * (1 + 1e-12)
    a = depletion_exponent(case)
    span = case.stored_length
    Lmax = case.max_length
    if depletes:
        rho_sw = 0.2
        L_sw = Lmax - span * rho_sw ** 3
        t_sw = time_to_length(case, L_sw, times.L_stall)
    else:
        t_sw = t_stop
    if every <= 0.0:
        every = t_stop / 200.0
    n_out = int(math.floor(t_sw / every * (1 + 1e-12)))
    t_out = every * np.arange(n_out + 1)
    t_out = t_out[t_out < t_sw]
    t_out = np.append(t_out, t_sw)

    def rhs(t, y):
        L = math.exp(y[0])
        V = float(case.peel_velocity(L))
        return [V / L, _qdot(case, L, y[1], V)]

    sol = solve_ivp(rhs, (0.0, t_sw), [math.log(case.initial_length), Q0], method="DOP853",
                    rtol=1e-11, atol=1e-13, t_eval=t_out, dense_output=False)
    Ls = np.exp(sol.y[0])
    if depletes:
        Ls[-1] = L_sw  # the quadrature's value at the switch, so both phases meet exactly
    rows = [(t, L, float(case.peel_velocity(L)), Q) for t, L, Q in zip(sol.t, Ls, sol.y[1])]
    if not depletes:
        return rows

    # the final approach, in w = rho^a: t(w) and Q(w)
    q = 3.0 / a
    w_sw = rho_sw ** a

    def rhs_w(w, y):
        w = max(w, 1e-14 * w_sw)
        rho = w ** (1.0 / a)
        L = Lmax - span * rho ** 3
        V = float(case.peel_velocity(L, rho))
        dtdw = -span * q * w ** (q - 1.0) / V
        return [dtdw, _qdot(case, L, y[1], V) * dtdw]

    w_out = w_sw * np.geomspace(1.0, 1e-5, approach_rows)[1:]
    solw = solve_ivp(rhs_w, (w_sw, 0.0), [t_sw, rows[-1][3]], method="DOP853", rtol=1e-11,
                     atol=1e-14, t_eval=np.append(w_out, 0.0))
    for w, t, Q in zip(solw.t[:-1], solw.y[0][:-1], solw.y[1][:-1]):
        if t >= times.t_dep * (1.0 - 1e-9):
            break  # closer to t_dep than the two integrations agree: the last row says it
        rho = w ** (1.0 / a)
        L = Lmax - span * rho ** 3
        rows.append((t, L, float(case.peel_velocity(L, rho)), Q))
    rows.append((times.t_dep, Lmax, 0.0, solw.y[1][-1]))
    return rows


# --------------------------------------------------------------------------- the run
def simulate(scene: Scene, run_dir, progress) -> dict:
    """Run the reduced model of ``scene``; write history.csv; return the summary."""
    rs = reduced_case(scene)
    if scene.flow.time is not None:
        return _simulate_timed(scene, rs, run_dir, progress)
    case = rs.case
    if getattr(case, "time_dependent", False):
        return _simulate_tilted(scene, rs, run_dir, progress)
    times = unravel_times(case)
    t_end = scene.run.t_end
    depleted = times.t_dep is not None and times.t_dep <= t_end
    t_stop = times.t_dep if depleted and scene.run.stop == "depleted" else t_end
    Q0 = 0.0
    if case.key == "C":
        Q0 = float(np.dot(_skein_start(scene, rs) - rs.anchor, rs.normal))
    rows = trajectory(case, t_stop, scene.output.every, times, Q0=Q0)
    # after depletion with stop = "t_end": L stays Lmax, the free thread is carried along
    if t_stop > rows[-1][0] * (1 + 1e-12) and depleted:
        t_dep, Q_dep = rows[-1][0], rows[-1][3]
        every = scene.output.every if scene.output.every > 0 else (t_end - t_dep) / 50
        for t in np.arange(math.ceil(t_dep / every) * every, t_end * (1 + 1e-12), every):
            if t <= t_dep:
                continue
            Q = Q_dep
            if case.key == "C":
                Q = 0.5 * case.max_length + (Q_dep - 0.5 * case.max_length) * math.exp(case.rate * (t - t_dep))
            rows.append((float(t), case.max_length, 0.0, Q))

    _write_history(run_dir, rs, case, ((t, L, V, Q, t) for t, L, V, Q in rows), progress)

    t_last, L_last = rows[-1][0], rows[-1][1]
    within = lambda v: v if (v is not None and v <= t_end) else None  # noqa: E731
    return {
        "t_dep": within(times.t_dep),
        "t50": within(times.t50),
        "L_final": float(case.total_length(L_last)),
        "Lmax": float(case.total_length(case.max_length)),
        "depleted": bool(depleted),
        "steps": len(rows),
        "max_length_error": 0.0,
        "case": case.key,
        "case_name": case.name,
        "t_bound": case.t_bound,
        "force_ratio": case.force_ratio,
        "exponent": case.m,
        "t_dep_model": times.t_dep,
        "t50_model": times.t50,
        "L_stall": None if times.L_stall is None else float(case.total_length(times.L_stall)),
        "t_last": t_last,
    }


def _skein_start(scene: Scene, rs: ReducedScene) -> np.ndarray:
    th = scene.thread
    e = _unit_angle(th.angle)
    head_at = np.asarray(th.head_at, float)
    return head_at if rs.skeins[0] == "head" else head_at - th.length * e


def output_times(t_stop: float, every: float) -> np.ndarray:
    """Multiples of ``every`` in ``[0, t_stop]`` (200 rows when ``every <= 0``), and t_stop."""
    if every <= 0.0:
        every = t_stop / 200.0
    n_out = int(math.floor(t_stop / every * (1 + 1e-12)))
    t_out = every * np.arange(n_out + 1)
    return np.append(t_out[t_out < t_stop], t_stop)


def _simulate_timed(scene: Scene, rs: ReducedScene, run_dir, progress) -> dict:
    """The reduced run of a flow with ``flow.time``: the peel ODE integrated in time
    (:func:`filament.reduced.timed.solve_in_time`); same columns and summary keys."""
    from ..flows import pack_time
    from .timed import solve_in_time

    case = rs.case
    t_end = scene.run.t_end
    Q0 = initial_skein_coordinate(scene, rs)
    sol = solve_in_time(case, pack_time(scene.flow.time), t_end, output_times(t_end, scene.output.every),
                        Q0=Q0, stop_at_depletion=scene.run.stop == "depleted")
    _write_history(run_dir, rs, case, zip(sol.t, sol.L, sol.V, sol.Q, sol.F), progress)
    return {
        "t_dep": sol.t_dep,
        "t50": sol.t50,
        "L_final": float(case.total_length(sol.L[-1])),
        "Lmax": float(case.total_length(case.max_length)),
        "depleted": sol.t_dep is not None,
        "steps": len(sol.t),
        "max_length_error": 0.0,
        "case": case.key,
        "case_name": case.name,
        "t_bound": case.t_bound,
        "force_ratio": case.force_ratio,
        "exponent": case.m,
        "t_dep_model": sol.t_dep,
        "t50_model": sol.t50,
        "L_stall": None,
        "t_last": float(sol.t[-1]),
        "time_factor": scene.flow.time.kind,
    }


def initial_skein_coordinate(scene: Scene, rs: ReducedScene) -> float:
    """Case C's Q at t = 0 (the skein's coordinate along the thread from the flow
    origin); 0 for the other cases, where it is not used."""
    if rs.case.key != "C":
        return 0.0
    return float(np.dot(_skein_start(scene, rs) - rs.anchor, rs.normal))


def _simulate_tilted(scene: Scene, rs: ReducedScene, run_dir, progress) -> dict:
    """The run of case C or D tilted (:mod:`.tilted`): ODE in t, rows with the skeins' paths."""
    from ..output.records import HistoryWriter
    from .tilted import tilted_trajectory

    case = rs.case
    times = unravel_times(case)
    t_end = scene.run.t_end
    depleted = times.t_dep is not None and times.t_dep <= t_end
    t_stop = times.t_dep if depleted and scene.run.stop == "depleted" else t_end
    two = case.key == "D"
    th = scene.thread
    e = _unit_angle(th.angle)
    X0 = np.asarray(th.head_at, float) - 0.5 * th.length * e if two else _skein_start(scene, rs)
    geometry = dict(axis=_unit_angle(scene.flow.axis), origin=rs.anchor, n0=rs.normal, X0=X0)
    rows = tilted_trajectory(case, geometry, t_stop, scene.output.every, times)
    lam, a_ax = case.rate, geometry["axis"]
    b_ax = np.array([-a_ax[1], a_ax[0], 0.0])
    na, nb = float(rs.normal @ a_ax), float(rs.normal @ b_ax)

    def direction(t):   # the thread's tail -> head direction at t (D only)
        q = math.exp(-2.0 * lam * t)
        v = na * a_ax + nb * q * b_ax
        return v / math.hypot(na, nb * q) if na != 0.0 else nb * b_ax

    dims = rs.dimensions
    comps = "xyz"[:dims]
    columns = ["t", "L"]
    for end in rs.skeins:
        columns += [f"{end}_R", f"{end}_V"] + [f"{end}_X_{c}" for c in comps]
    columns.append("L_bound")
    hist = HistoryWriter(run_dir.path / "history.csv", columns)
    try:
        for t, L, V, X in rows:
            R = float(case.radius(L)) if L < case.max_length else 0.0
            row = [t, float(case.total_length(L))]
            if two:
                n = direction(t)
                for end, sign in (("tail", -1.0), ("head", 1.0)):
                    row += [R, V] + list((X + sign * L * n)[:dims])
            else:
                row += [R, V] + list(X[:dims])
            hist.write(row + [float(case.total_length(case.bound(t)))])
            progress.update(t)
    finally:
        hist.close()
    within = lambda v: v if (v is not None and v <= t_end) else None  # noqa: E731
    return {
        "t_dep": within(times.t_dep),
        "t50": within(times.t50),
        "L_final": float(case.total_length(rows[-1][1])),
        "Lmax": float(case.total_length(case.max_length)),
        "depleted": bool(depleted),
        "steps": len(rows),
        "max_length_error": 0.0,
        "case": case.key,
        "case_name": case.name,
        "tilt_rad": case.tilt,
        "t_bound": case.t_bound,
        "force_ratio": case.force_ratio,
        "exponent": case.m,
        "t_dep_model": times.t_dep,
        "t50_model": times.t50,
        "L_stall": times.L_stall,
        "t_last": rows[-1][0],
    }


def _write_history(run_dir, rs, case, rows, progress) -> None:
    """history.csv of a reduced run from ``(t, L, V, Q, b)`` rows, ``b`` the time the
    kinematic bound is taken at (t itself, or the integral of a flow's time factor)."""
    from ..output.records import HistoryWriter, RunIOError

    dims = rs.dimensions
    columns = ["t", "L"]
    for end in rs.skeins:
        columns += [f"{end}_R", f"{end}_V"] + [f"{end}_X_{c}" for c in "xyz"[:dims]]
    columns.append("L_bound")
    t = 0.0
    try:
        hist = HistoryWriter(run_dir.path / "history.csv", columns)
    except OSError as exc:
        raise RunIOError(exc, t=t) from exc
    try:
        for t, L, V, Q, b in rows:
            row = [t, float(case.total_length(L))]
            X = rs.skein_positions(L, Q)
            R = float(case.radius(L)) if L < case.max_length else 0.0
            for end in rs.skeins:
                row += [R, V] + list(X[end][:dims])
            row.append(float(case.total_length(case.bound(b))))
            hist.write(row)
            progress.update(t)
        hist.close()
    except OSError as exc:
        raise RunIOError(exc, t=t) from exc
    finally:
        with contextlib.suppress(OSError):
            hist.close()
