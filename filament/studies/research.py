"""``filament research``: curved-thread studies against the aligned reduced model.

::

    filament research angle SCENE --angles-deg 0,15,30,45,60,75,90 --out DIR [--jobs 2] [--force]
    filament research forceratio SCENE --P 0.1:100:8 --out DIR [--jobs 2] [--force]

``angle`` runs the full filament model with the thread starting at each angle and puts
next to it the reduced model of the same scene turned to angle 0 (SPEC section 2), when
the scene maps to one of the reduced cases.  ``--angles-deg`` are degrees (the CSV column
is ``angle_deg``), while a scene's ``thread.angle`` (and ``--set thread.angle=...``) is in
radians; an option without the unit in its name (``--angles``) is refused.  The angles
are measured from the scene's alignment axis
(:func:`alignment_axis`): the flow direction (uniform, suction), the stretching axis
(extension), or, in flows without a fixed stretching axis (shear, linear, profile,
cellular), the principal stretching direction of the strain rate at the pivot; there
``t_align`` is measured against the principal stretching direction at the thread's
midpoint at that moment (undirected: within 0.1 rad of either sense).  A scene whose
flow does not stretch at the pivot is refused (exit 2).  ``forceratio`` runs the full model at the
scene's own angle for each force ratio ``P`` (every skein's ``peel.force_ratio``) next to
the aligned reduced model at the same ``P``.  Each writes ``DIR/<study>.csv`` and
``DIR/<study>.png`` (not written when no point reached t50, t_dep or t_align: an empty
figure is never written); the points run in ``--jobs`` local processes with a progress
line.  An existing, non-empty ``DIR`` is refused unless ``--force``, which clears it first.

Turning the thread keeps one point fixed (``--pivot``): the skein for a one-skein scene
(so a pinned skein stays where it is and a free skein stays on the stretching axis), the
midpoint for two skeins (case D needs the midpoint at the stagnation point), the head
otherwise.  The runs write no files: each point is a :class:`filament.engine.Filament`
stepped to the scene's stop condition, recording ``t50``, ``t_dep``, the time to turn
within 0.1 rad of the aligned orientation (``t_align``) and the extreme curvature and
compression on the way.
"""
from __future__ import annotations

import csv
import io
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from ..scene import Scene, SceneError, load_scene, one_thread, with_settings

__all__ = ["flow_axis", "alignment_axis", "stretching_direction", "turned", "run_full",
           "run_reduced", "angle_study", "forceratio_study", "add_arguments", "main"]

ALIGN_TOL = 0.1  # rad: "aligned" for t_align
#: flows whose aligned orientation is one fixed direction (flow_axis)
FIXED_AXIS_FLOWS = ("uniform", "suction", "extension")


# --------------------------------------------------------------------------- geometry
def flow_axis(scene: Scene) -> float:
    """The thread angle (rad) that the aligned reduced model of this scene uses.

    uniform/suction: the thread points from its free end to the skein against the flow,
    i.e. ``angle = atan2(-d)`` for a skein at the head (``atan2(d)`` for a skein at the tail);
    extension: the stretching axis; any other flow: the scene's own angle (no reduced model).
    """
    f = scene.flow
    if f.kind in ("uniform", "suction"):
        d = np.asarray(f.direction, float)
        if f.kind == "suction":
            d = -d  # suction flows along -direction, into the mouth
        head_is_skein = scene.head.kind == "skein"
        v = -d if head_is_skein else d
        if scene.tail.kind == "pinned":  # case A: thread from the pin downstream to the skein
            v = d
        return math.atan2(v[1], v[0])
    if f.kind == "extension":
        return f.axis
    return scene.thread.angle


def stretching_direction(flow, point) -> float | None:
    """Angle (rad, in (-pi/2, pi/2]) of the principal stretching direction of the strain
    rate E = (grad u + grad u^T) / 2 in the x-y plane at ``point``; None where E = 0."""
    from ..flows import FlowField

    field = flow if isinstance(flow, FlowField) else FlowField(flow)
    J = field.gradient(np.asarray(point, float)[None, :3])[0][:2, :2]
    E = 0.5 * (J + J.T)
    w, v = np.linalg.eigh(E)
    if not w[-1] > 1e-12 * max(1.0, float(np.abs(J).max())):
        return None
    e = v[:, -1]
    a = math.atan2(e[1], e[0])
    return a - math.pi if a > math.pi / 2 else (a + math.pi if a <= -math.pi / 2 else a)


def _pivot_point(scene: Scene, pivot: str) -> np.ndarray:
    th = scene.thread
    head = np.asarray(th.head_at, float)
    e = np.array([math.cos(th.angle), math.sin(th.angle), 0.0])
    return {"head": head, "tail": head - th.length * e, "mid": head - 0.5 * th.length * e}[_pivot(scene, pivot)]


def alignment_axis(scene: Scene, pivot: str = "auto") -> float:
    """The direction (rad) the angles of an angle study are measured from.

    uniform, suction, extension: :func:`flow_axis`; other flows: the principal stretching
    direction at the pivot (SceneError when the flow does not stretch there)."""
    if scene.flow.kind in FIXED_AXIS_FLOWS:
        return flow_axis(scene)
    p = _pivot(scene, pivot)
    a = stretching_direction(scene.flow, _pivot_point(scene, pivot))
    if a is None:
        raise SceneError("flow.kind", f"{scene.flow.kind!r} has no stretching at the pivot ({p}), so an "
                                      "angle study has no direction to align with; move the thread "
                                      "or choose another --pivot")
    return a


def _pivot(scene: Scene, pivot: str) -> str:
    if pivot != "auto":
        return pivot
    skeins = scene.skein_ends()
    if len(skeins) == 1:
        return skeins[0]
    if scene.tail.kind == "pinned" or scene.head.kind == "pinned":
        return "tail" if scene.tail.kind == "pinned" else "head"
    return "mid" if len(skeins) == 2 else "head"


def turned(scene: Scene, angle: float, pivot: str = "auto") -> Scene:
    """``scene`` with a straight thread at ``angle`` (rad), turned about ``pivot``."""
    th = scene.thread
    if th.shape not in ("straight", "arc"):
        raise SceneError("thread.shape", f"must be straight or arc to be turned, got {th.shape!r}")
    L = th.length
    e_old = np.array([math.cos(th.angle), math.sin(th.angle), 0.0])
    e_new = np.array([math.cos(angle), math.sin(angle), 0.0])
    head = np.asarray(th.head_at, float)
    p = _pivot(scene, pivot)
    if p == "head":
        new_head = head
    elif p == "tail":
        new_head = head - L * e_old + L * e_new
    elif p == "mid":
        new_head = head - 0.5 * L * e_old + 0.5 * L * e_new
    else:
        raise SceneError("--pivot", f"must be auto, head, tail or mid, got {pivot!r}")
    angle = math.remainder(float(angle), 2.0 * math.pi)  # in [-pi, pi]: a scene angle in radians
    return with_settings(scene, {"thread.angle": angle,
                                 "thread.head_at": [float(c) for c in new_head]})


def with_force_ratio(scene: Scene, P: float) -> Scene:
    """Every skein's ``peel.force_ratio`` set to ``P`` (the scene must give force ratios)."""
    sets = {}
    for name in scene.skein_ends():
        if scene.ends()[name].peel.force_ratio is None:
            raise SceneError(f"{name}.peel.force_ratio", "is needed for a force-ratio study, got a coefficient")
        sets[f"{name}.peel.force_ratio"] = float(P)
    if not sets:
        raise SceneError("head.kind", "a force-ratio study needs a skein")
    return with_settings(scene, sets)


# --------------------------------------------------------------------------- one point
def run_full(scene: Scene, chunk: float | None = None) -> dict:
    """Run the full model to the scene's stop condition, without files; never raises."""
    from ..engine import Filament
    from ..flows import FlowField

    out = dict(t50=None, t_dep=None, t_align=None, max_curvature=0.0, min_tension=0.0,
               max_length_error=None, status="t_end", wall_s=0.0)
    try:
        sc = with_settings(scene, {"model": "filament"})
        fil = Filament(sc)
        dt = sc.numerics.dt
        n_end = int(math.ceil(sc.run.t_end / dt - 1e-9))
        per = max(1, min(50, int(round((chunk or sc.run.t_end / 400) / dt))))  # fine enough for t_align
        fixed = sc.flow.kind in FIXED_AXIS_FLOWS
        aim = flow_axis(sc) if fixed else None
        field = None if fixed else FlowField(sc.flow)
        start = time.perf_counter()
        while fil.steps < n_end:
            st = fil.advance(min(per, n_end - fil.steps))
            d = fil.diagnostics()
            out["max_curvature"] = max(out["max_curvature"], d["max_curvature"])
            out["min_tension"] = min(out["min_tension"], d["min_tension"])
            if fixed:
                off = abs((d["orientation"] - aim + math.pi) % (2 * math.pi) - math.pi)
            else:  # the local principal stretching direction at the midpoint, either sense
                local = stretching_direction(field, fil.positions.mean(axis=0))
                off = math.inf if local is None else \
                    abs((d["orientation"] - local + math.pi / 2) % math.pi - math.pi / 2)
            if out["t_align"] is None and off < ALIGN_TOL:
                out["t_align"] = fil.t
            if st == "depleted":
                if fil.all_depleted and sc.run.stop == "depleted":
                    out["status"] = "depleted"
                    break
                fil.status = "running"  # one skein of two ran out: carry on (as engine.simulate)
                continue
            if st != "running":
                out["status"] = st
                break
        out["wall_s"] = time.perf_counter() - start
        out["t50"], out["t_dep"] = fil.t50, fil.t_dep
        out["L_final"] = fil.length
        out["max_length_error"] = fil.max_length_error
        if out["status"] == "t_end" and fil.all_depleted:
            out["status"] = "depleted"
    except Exception as exc:  # a failed point is a row, not a crash of the study
        out["status"] = f"error: {type(exc).__name__}: {exc}"
    return out


def run_reduced(scene: Scene) -> dict:
    """The aligned reduced model of ``scene`` (turned to :func:`flow_axis`), or a reason why none."""
    from .sweep import _reduced_summary

    try:
        sc = with_settings(turned(scene, flow_axis(scene)), {"model": "reduced"})
        s = _reduced_summary(sc)
        return dict(t50=s["t50"], t_dep=s["t_dep"], status="depleted" if s["depleted"] else "t_end")
    except SceneError as exc:
        return dict(t50=None, t_dep=None, status=f"no reduced model: {exc}")


def _point(job):
    kind, scene, value = job
    if kind == "reduced":
        return run_reduced(scene)
    return run_full(scene)


def _run_jobs(jobs: list, n_proc: int, quiet: bool, label: str) -> list[dict]:
    from ..progress import Progress

    bar = Progress(len(jobs), quiet=quiet, label=label, unit="points")
    results: list = [None] * len(jobs)
    if n_proc <= 1:
        for i, j in enumerate(jobs):
            results[i] = _point(j)
            bar.update(i + 1)
    else:
        with ProcessPoolExecutor(max_workers=n_proc) as pool:
            futs = {pool.submit(_point, j): i for i, j in enumerate(jobs)}
            for k, f in enumerate(as_completed(futs)):
                results[futs[f]] = f.result()
                bar.update(k + 1)
    bar.close()
    return results


# --------------------------------------------------------------------------- studies
_FULL_COLS = ("t50", "t_dep", "t_align", "max_curvature", "min_tension", "max_length_error", "status", "wall_s")


def angle_study(scene: Scene, angles_deg: list[float], out: str | Path, *, pivot: str = "auto",
                jobs: int = 2, quiet: bool = True, force: bool = False) -> list[dict]:
    """t50, t_dep vs the initial angle (degrees from :func:`alignment_axis`); CSV + PNG in ``out``."""
    from ..output.records import prepare_result_folder

    axis = alignment_axis(scene, pivot)
    scenes = [turned(scene, axis + math.radians(a), pivot) for a in angles_deg]  # refuse early
    out = prepare_result_folder(out, force=force, command="research angle", known=("angle.csv", "angle.png"))
    work = [("full", s, a) for s, a in zip(scenes, angles_deg)] + [("reduced", scene, 0.0)]
    res = _run_jobs(work, jobs, quiet, "angle points")
    red = res[-1]
    rows = []
    for a, r in zip(angles_deg, res[:-1]):
        rows.append(dict(angle_deg=a, axis_deg=math.degrees(axis), **{k: r.get(k) for k in _FULL_COLS},
                         reduced_t50=red["t50"], reduced_t_dep=red["t_dep"], reduced_status=red["status"]))
    _write_csv(out / "angle.csv", rows)
    what = "flow axis" if scene.flow.kind in FIXED_AXIS_FLOWS else "principal stretching direction"
    _plot(out / "angle.png", rows, "angle_deg", f"initial angle to the {what} (deg)", scene.name, log=False)
    return rows


def forceratio_study(scene: Scene, P: list[float], out: str | Path, *, jobs: int = 2,
                     quiet: bool = True, force: bool = False) -> list[dict]:
    """t50, t_dep vs the force ratio P, full model at the scene's angle and aligned reduced model."""
    from ..output.records import prepare_result_folder

    scenes = [with_force_ratio(scene, p) for p in P]
    out = prepare_result_folder(out, force=force, command="research forceratio",
                                known=("forceratio.csv", "forceratio.png"))
    work = [("full", s, p) for s, p in zip(scenes, P)] + [("reduced", s, p) for s, p in zip(scenes, P)]
    res = _run_jobs(work, jobs, quiet, "force-ratio points")
    n = len(P)
    rows = []
    for p, r, q in zip(P, res[:n], res[n:]):
        rows.append(dict(P=p, **{k: r.get(k) for k in _FULL_COLS},
                         reduced_t50=q["t50"], reduced_t_dep=q["t_dep"], reduced_status=q["status"]))
    _write_csv(out / "forceratio.csv", rows)
    angle = math.degrees(scene.thread.angle - flow_axis(scene))
    _plot(out / "forceratio.png", rows, "P", "force ratio P", f"{scene.name} (full model at {angle:.0f} deg)", log=True)
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    from ..output.records import write_text_atomic

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = list(rows[0].keys())
    w.writerow(cols)
    for r in rows:
        w.writerow(["" if r[c] is None else (repr(float(r[c])) if isinstance(r[c], (float, int, np.floating))
                                              and not isinstance(r[c], bool) else r[c]) for c in cols])
    write_text_atomic(path, buf.getvalue())


def _plot(path: Path, rows: list[dict], xkey: str, xlabel: str, title: str, log: bool) -> bool:
    """The study's figure; returns False (and writes nothing) when no point has a value."""
    nan = lambda v: np.nan if v is None else float(v)  # noqa: E731
    x = np.array([r[xkey] for r in rows], float)
    series = {k: np.array([nan(r[k]) for r in rows]) for k in ("t50", "t_dep", "t_align", "reduced_t50",
                                                              "reduced_t_dep")}
    if not any(np.isfinite(v).any() for v in series.values()):
        Path(path).unlink(missing_ok=True)
        return False
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(x, series["t50"], "o-", color="C0", label="t50, full model")
    ax.plot(x, series["t_dep"], "s-", color="C1", label="t_dep, full model")
    if np.isfinite(series["t_align"]).any():
        ax.plot(x, series["t_align"], "^-", color="C2", ms=4, lw=1, label="t_align, full model")
    red50 = list(series["reduced_t50"])
    redd = list(series["reduced_t_dep"])
    if np.isfinite(red50).any():
        ls = "--" if xkey == "P" else ":"
        ax.plot(x, red50, ls, color="C0", lw=1.5, label="t50, aligned reduced model")
        ax.plot(x, redd, ls, color="C1", lw=1.5, label="t_dep, aligned reduced model")
    if log:
        ax.set_xscale("log")
        ys = [v for v in [nan(r["t50"]) for r in rows] + red50 if np.isfinite(v) and v > 0]
        if ys and max(ys) / min(ys) > 20:
            ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("time (s)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# --------------------------------------------------------------------------- CLI
def _angles(name: str, text: str) -> list[float]:
    """``--angles-deg``: comma-separated numbers, in degrees (the unit is in the name)."""
    out = []
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        try:
            v = float(item)
        except ValueError:
            raise SceneError(name, f"takes numbers in degrees, comma-separated (0,15,30), got {item!r}") from None
        if not math.isfinite(v):
            raise SceneError(name, f"must be finite angles in degrees, got {item!r}")
        out.append(v)
    if not out:
        raise SceneError(name, f"must be a non-empty list of angles in degrees, got {text!r}")
    return out


#: the refusal of ``--angles``, whose unit a reader would have to guess
ANGLES_WITHOUT_UNIT = ("has no unit in its name: give degrees with --angles-deg (e.g. --angles-deg 0,15,30); "
                       "a scene's thread.angle, and --set thread.angle=..., is in radians")

def _list(name: str, text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SceneError(name, f"must be a comma-separated list of numbers, got {text!r}") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise SceneError(name, f"must be a non-empty list of finite numbers, got {text!r}")
    return vals


def _range(name: str, text: str) -> list[float]:
    from .sweep import parse_param

    if ":" in text and len(text.split(":")) == 3:
        text += ":log"
    _, vals = parse_param(f"{name}={text}")
    if any(not isinstance(v, float) or v <= 0 for v in vals):
        raise SceneError(name, f"must be positive numbers, got {text!r}")
    return vals


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="study", required=True)
    a = sub.add_parser("angle", help="t50/t_dep vs the initial angle to the flow axis")
    a.add_argument("scene")
    a.add_argument("--angles-deg", default="0,15,30,45,60,75,90", metavar="DEGREES",
                   help="initial angles from the alignment axis, in DEGREES, comma-separated "
                        "(default %(default)s); note that --set thread.angle=... is in radians")
    a.add_argument("--angles", help="refused (the unit is unclear): use --angles-deg")
    a.add_argument("--pivot", default="auto", choices=("auto", "head", "tail", "mid"))
    f = sub.add_parser("forceratio", help="t50/t_dep vs the force ratio P")
    f.add_argument("scene")
    f.add_argument("--P", required=True, help="lo:hi:n (log spaced) or a,b,c")
    g = sub.add_parser("figure", help="centreline snapshots + history of a scene (docs/figures/curved_*.png)")
    g.add_argument("scene")
    g.add_argument("--times", required=True, help="snapshot times, s (comma-separated)")
    g.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    g.add_argument("--out", required=True, help="PNG file")
    g.add_argument("--centred", action="store_true", help="draw each snapshot about its centroid, side by side")
    h = sub.add_parser("hydrodynamics", help="each scene with local drag, skein_flow, nonlocal "
                       "and both: t50/t_dep table and L(t) figure")
    from .hydro_study import add_arguments as hydro_arguments
    hydro_arguments(h)
    nb = sub.add_parser("neighbours", help="a thread with a copy of itself beside it, at several "
                        "distances, with local drag and each [hydrodynamics] effect: t50 table and figure")
    from .neighbour_study import add_arguments as neighbour_arguments
    neighbour_arguments(nb)
    for q in (a, f):
        q.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
        q.add_argument("--out", required=True)
        q.add_argument("--force", action="store_true", help="clear an existing result folder --out first")
        q.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
        q.add_argument("--quiet", action="store_true")


def main(args) -> int:
    if getattr(args, "angles", None) is not None:
        raise SceneError("--angles", ANGLES_WITHOUT_UNIT)
    if args.study == "hydrodynamics":
        from .hydro_study import main as hydro_main
        return hydro_main(args)
    if args.study == "neighbours":
        from .neighbour_study import main as neighbour_main
        return neighbour_main(args)
    scene = one_thread(load_scene(args.scene, args.set), f"filament research {args.study}")
    if getattr(args, "jobs", 1) < 1:
        raise SceneError("--jobs", f"must be at least 1, got {args.jobs}")
    if args.study == "figure":
        info = shape_figure(scene, _list("--times", args.times), args.out, centred=args.centred)
        print(f"{scene.name}: {info['status']} at t = {info['t_final']:.4g} s, {info['wall_s']:.1f} s wall -> {args.out}")
        return 0
    if args.study == "angle":
        rows = angle_study(scene, _angles("--angles-deg", args.angles_deg), args.out, pivot=args.pivot,
                           jobs=args.jobs, quiet=args.quiet, force=args.force)
        key, name = "angle_deg", "angle"
    else:
        rows = forceratio_study(scene, _range("--P", args.P), args.out, jobs=args.jobs, quiet=args.quiet,
                                force=args.force)
        key, name = "P", "forceratio"
    fmt = lambda v: "-" if v is None else f"{v:.6g}"  # noqa: E731
    print(f"{key:>10} {'t50':>9} {'t_dep':>9} {'t_align':>9} {'red t50':>9} {'red t_dep':>9}  status")  # noqa: E501
    for r in rows:
        print(f"{r[key]:>10.4g} {fmt(r['t50']):>9} {fmt(r['t_dep']):>9} {fmt(r['t_align']):>9} "
              f"{fmt(r['reduced_t50']):>9} {fmt(r['reduced_t_dep']):>9}  {r['status']}")
    png = Path(args.out) / (name + ".png")
    print(f"-> {Path(args.out) / (name + '.csv')}, " +
          (str(png) if png.exists() else "no figure (no point reached t50, t_dep or t_align)"))
    bad = sum(str(r["status"]).startswith(("error", "blowup", "ill-posed", "singular")) for r in rows)
    return 1 if bad else 0


# --------------------------------------------------------------------------- doc figures
def shape_figure(scene: Scene, times: list[float], path: str | Path, title: str = "",
                 centred: bool = False) -> dict:
    """Snapshots of the centreline at ``times`` (s) and the history scalars, in one PNG.

    ``centred``: each snapshot is drawn about its own centroid, side by side (for a thread
    that drifts along the stretching axis of a strain flow, where absolute positions grow
    like exp(lambda t)).

    Regenerates docs/figures/curved_<scene>.png (``filament research figure SCENE``).
    """
    from ..engine import Filament

    fil = Filament(with_settings(scene, {"model": "filament"}))
    dt = scene.numerics.dt
    hist = {k: [] for k in ("t", "L", "orientation", "max_curvature", "min_tension")}
    snaps = []
    per = max(1, int(round(min(times[-1] / 300, 50 * dt) / dt)))
    todo = sorted(times)
    if todo and todo[0] <= 0.0:
        snaps.append((0.0, fil.positions.copy(), fil.length))
        todo.pop(0)
    start = time.perf_counter()
    while todo and fil.status in ("running", "depleted"):
        nxt = min(per, max(1, int(round((todo[0] - fil.t) / dt))))
        st = fil.advance(nxt)
        if st == "depleted":
            fil.status = "running"
        d = fil.diagnostics()
        for k in hist:
            hist[k].append(d[k])
        if fil.t >= todo[0] - 0.5 * dt:
            snaps.append((fil.t, fil.positions.copy(), fil.length))
            todo.pop(0)
        if st not in ("running", "depleted"):
            break
    wall = time.perf_counter() - start
    draw_shape_figure(path, scene, snaps, hist, title=title, centred=centred)
    return dict(wall_s=wall, t_final=fil.t, status=fil.status)


def draw_shape_figure(path: str | Path, scene: Scene, snaps: list, hist: dict, title: str = "",
                      centred: bool = False) -> None:
    """Draw the snapshots ``(t, X, L)`` and the history (``t``, ``L``, ``orientation``,
    ``max_curvature``) of :func:`shape_figure`: the centrelines on the left; on the right
    L, the end-to-end angle and the largest curvature against t, each on its own axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 5.2), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.5, 1])
    ax = fig.add_subplot(grid[:, 0])
    cmap = plt.get_cmap("viridis")
    if centred:
        span = max(np.ptp(X[:, 0]) for _, X, _ in snaps) * 1.3
        snaps = [(t, X - X.mean(axis=0) + np.array([i * span, 0.0]), L) for i, (t, X, L) in enumerate(snaps)]
    for i, (t, X, L) in enumerate(snaps):
        c = cmap(i / max(1, len(snaps) - 1))
        ax.plot(X[:, 0] * 1e3, X[:, 1] * 1e3, "-", color=c, lw=1.4, label=f"t = {t:.3g} s, L = {L * 1e3:.3g} mm")
        for e, node in ((scene.tail, 0), (scene.head, -1)):
            if e.has_sphere:
                ax.plot(X[node, 0] * 1e3, X[node, 1] * 1e3, "o", color=c, ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm)" + (", snapshots about their centroids, side by side" if centred else ""))
    ax.set_ylabel("y (mm)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or scene.name, fontsize=10)
    ax.grid(alpha=0.2)
    t = np.array(hist["t"])
    L = np.array(hist["L"]) * 1e3
    curvature = np.array(hist["max_curvature"])
    axL = fig.add_subplot(grid[0, 1])
    axA = fig.add_subplot(grid[1, 1], sharex=axL)
    axK = fig.add_subplot(grid[2, 1], sharex=axL)
    axL.plot(t, L, color="C0")
    axL.set_ylabel("L (mm)")
    if L.size and L.max() / L.min() > 20:
        axL.set_yscale("log")
    angle = np.unwrap(hist["orientation"])
    axA.plot(t, angle, color="C1")
    axA.set_ylabel("end-to-end\nangle (rad)")
    if angle.size and np.ptp(angle) < 0.1:
        # a constant angle (an axis of symmetry): show it as one, not its round-off wiggles
        axA.set_ylim(angle.mean() - 0.1, angle.mean() + 0.1)
    axA.ticklabel_format(axis="y", useOffset=False)
    axK.plot(t, curvature, color="C2")
    axK.set_ylabel("max curvature\n(1/m)")
    positive = curvature[curvature > 0]
    # log scale for a thread that really bends (over a radian along its length); a straight
    # one's curvature is round-off, whose decades a log scale would make look like events
    if positive.size and positive.max() / positive.min() > 100 and positive.max() * L.max() * 1e-3 > 1.0:
        axK.set_yscale("log")
    axK.set_xlabel("t (s)")
    for a in (axL, axA):
        a.tick_params(labelbottom=False)
    for a in (axL, axA, axK):
        a.grid(alpha=0.2)
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":  # pragma: no cover
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="filament research", description=__doc__.splitlines()[0])
    add_arguments(parser)
    try:
        sys.exit(main(parser.parse_args()))
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
