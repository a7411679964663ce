"""``filament sweep``: run a scene over a grid of parameter values (SPEC section 4).

::

    filament sweep SCENE --param head.peel.force_ratio=0.1:100:20:log \\
                         --param head.peel.exponent=0,0.5,1 [--model reduced|filament]
                         [--jobs N] [--scheduler ADDRESS] --out DIR [--force]

Every combination of the ``--param`` values is one scene (:func:`filament.scene.with_settings`),
validated before any work starts, so a bad name or value is a SceneError (exit 2, one
line).  ``reduced`` points call the solver directly (no files); ``filament`` points run
:func:`filament.runner.run_scene` into ``DIR/runs/NNNN``.  The points run in local processes
(default, ``--jobs`` of them), serially (``--jobs 1``) or on a Dask cluster
(``--scheduler tcp://host:port``, which needs dask.distributed).  Results: ``DIR/sweep.csv``
(the parameters, ``t50``, ``t_dep``, ``L_final``, ``max_length_error``, ``wall_time_s``,
``status``, ``run_dir``; see docs/output.md) and ``DIR/sweep.png`` (t50 against the first
parameter, one line per value of the second).  An existing, non-empty ``DIR`` is refused
unless ``--force``, which clears it first (:func:`filament.output.records.prepare_result_folder`),
so no stale point of an earlier sweep is left beside the new ones.

``t50`` and ``t_dep`` are those of a run to ``run.t_end`` (empty when not reached by
then), the same for both models; ``status`` is ``depleted``, ``t_end`` (ran to the end
without depleting), ``stalled`` (an m = 0 thread stopped), or ``error: ...``.
"""
from __future__ import annotations

import csv
import itertools
import math
import os
from pathlib import Path

import numpy as np

from ..scene import Scene, SceneError, load_scene, with_settings

__all__ = ["parse_param", "sweep_points", "run_point", "run_sweep", "require_dask", "add_arguments",
           "main"]


def add_arguments(p) -> None:
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--param", action="append", default=[], metavar="SECTION.KEY=VALUES",
                   help="values to sweep: a,b,c (list) or lo:hi:n[:log|lin] (range); repeatable; "
                        "angles in radians or with a unit (thread.angle=0deg,30deg)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="fixed override applied to every point")
    p.add_argument("--model", choices=("reduced", "filament"), help="override the scene's model")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="local processes (1: serial)")
    p.add_argument("--scheduler", help="Dask scheduler address (run the points on that cluster)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="clear an existing result folder --out first")
    p.add_argument("--quiet", action="store_true", help="no progress output")


# --------------------------------------------------------------------------- parameters
def _number(name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SceneError(f"--param {name}", f"value {text!r} is not a number") from None
    if not math.isfinite(v):
        raise SceneError(f"--param {name}", f"value {text!r} is not finite")
    return v


def parse_param(item: str) -> tuple[str, list]:
    """``name=a,b,c`` or ``name=lo:hi:n[:log|lin]`` -> (name, values)."""
    if "=" not in item:
        raise SceneError("--param", f"expects section.key=values, got {item!r}")
    name, spec = (s.strip() for s in item.split("=", 1))
    if not name or any(not p for p in name.split(".")):
        raise SceneError("--param", f"has an empty key in {item!r}")
    if not spec:
        raise SceneError(f"--param {name}", "has no values")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) not in (3, 4):
            raise SceneError(f"--param {name}", f"range must be lo:hi:n[:log|lin], got {spec!r}")
        lo, hi = _number(name, parts[0]), _number(name, parts[1])
        try:
            n = int(parts[2])
        except ValueError:
            raise SceneError(f"--param {name}", f"count {parts[2]!r} is not an integer") from None
        if n < 1:
            raise SceneError(f"--param {name}", f"count must be at least 1, got {n}")
        scale = parts[3] if len(parts) == 4 else "lin"
        if scale == "log":
            if lo <= 0 or hi <= 0:
                raise SceneError(f"--param {name}", "a log range needs positive ends")
            values = np.geomspace(lo, hi, n)
        elif scale == "lin":
            values = np.linspace(lo, hi, n)
        else:
            raise SceneError(f"--param {name}", f"scale must be log or lin, got {scale!r}")
        return name, [float(v) for v in values]
    values = []
    for text in spec.split(","):
        text = text.strip()
        try:
            values.append(_number(name, text))
        except SceneError:
            values.append(text)  # a word (e.g. a flow kind): the scene validator judges it
    return name, values


def sweep_points(scene: Scene, params: list[tuple[str, list]]) -> list[dict]:
    """All combinations, each validated now (SceneError names the parameter)."""
    names = [n for n, _ in params]
    points = [dict(zip(names, combo)) for combo in itertools.product(*(v for _, v in params))]
    for pt in points:
        try:
            with_settings(scene, pt)
        except SceneError as exc:
            raise SceneError(f"--param {exc.field}", f"{exc.problem} (at {_label(pt)})") from None
    return points


def _label(pt: dict) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in pt.items())


# --------------------------------------------------------------------------- one point
def run_point(scene: Scene, point: dict, model: str, out_dir: str | None = None) -> dict:
    """Run one sweep point; never raises (an error becomes its status)."""
    import time

    result = dict(point)
    start = time.perf_counter()
    try:
        sc = with_settings(scene, dict(point, model=model))
        if model == "reduced":
            summary = _reduced_summary(sc)
        else:
            from ..runner import run_scene

            # force: a point retried on another worker replaces a partial run (a live one
            # holds the folder's lock, and the retry is refused instead)
            summary = run_scene(sc, out_dir, force=True, quiet=True)
        status = "depleted" if summary.get("depleted") else (
            "stalled" if summary.get("L_stall") is not None else "t_end")
        if summary.get("exit_status"):
            status = f"stopped: {summary.get('stop_reason', '')}"
        result.update(t50=summary["t50"], t_dep=summary["t_dep"], L_final=summary["L_final"],
                      max_length_error=summary.get("max_length_error"), status=status)
    except Exception as exc:  # noqa: BLE001 - one failing point must not end the sweep
        result.update(t50=None, t_dep=None, L_final=None, max_length_error=None,
                      status=f"error: {type(exc).__name__}: {exc}".replace("\n", " "))
    result["wall_time_s"] = time.perf_counter() - start
    result["run_dir"] = out_dir or ""
    return result


def _reduced_summary(scene: Scene) -> dict:
    """The reduced model's summary values for a run to run.t_end, without files."""
    from ..reduced.model import check_scene
    from ..reduced.times import unravel_times
    from ..reduced.model import trajectory

    case = check_scene(scene).case
    times = unravel_times(case)
    t_end = scene.run.t_end
    depleted = times.t_dep is not None and times.t_dep <= t_end
    if depleted:
        L_final = case.max_length
    else:
        L_final = trajectory(case, t_end, t_end, times)[-1][1]
    within = lambda v: v if (v is not None and v <= t_end) else None  # noqa: E731
    return dict(t50=within(times.t50), t_dep=within(times.t_dep), depleted=depleted,
                L_final=float(case.total_length(L_final)),
                L_stall=times.L_stall if (times.L_stall is not None and not depleted) else None)


# --------------------------------------------------------------------------- the sweep
#: what a sweep writes into its folder (``--force`` clears a folder of only these)
SWEEP_FILES = ("sweep.csv", "sweep.png", "runs")


def require_dask() -> None:
    """SceneError on ``--scheduler`` (exit 2, one line) when dask.distributed is missing."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise SceneError("--scheduler", "needs dask.distributed, which is not installed "
                                        "(pip install 'dask[distributed]')") from None


def run_sweep(scene: Scene, params: list[tuple[str, list]], out: str | Path, *, model: str | None = None,
              jobs: int = 1, scheduler=None, quiet: bool = True, force: bool = False) -> list[dict]:
    """Run every combination; write ``out/sweep.csv`` and ``out/sweep.png``; return the rows.

    ``scheduler`` is a Dask scheduler address or a ``dask.distributed.Client``.  A
    non-empty ``out`` is refused (SceneError) unless ``force``, which clears it first.
    """
    from ..output.records import prepare_result_folder
    from ..progress import Progress

    model = model or scene.model
    points = sweep_points(scene, params)  # refuse bad parameters before any work
    if scheduler is not None:
        require_dask()
    out = prepare_result_folder(out, force=force, command="sweep", known=SWEEP_FILES)
    dirs = [str(out / "runs" / f"{i:04d}") if model == "filament" else None for i in range(len(points))]
    results: list[dict | None] = [None] * len(points)
    bar = Progress(len(points), quiet=quiet, label="sweep points", unit="points")
    done = 0

    if scheduler is not None:
        from dask.distributed import Client, as_completed as dask_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futs = client.map(run_point, [scene] * len(points), points, [model] * len(points), dirs,
                              pure=False)
            index = {f.key: i for i, f in enumerate(futs)}
            for f in dask_completed(futs):
                results[index[f.key]] = f.result()
                done += 1
                bar.update(done)
        finally:
            if client is not scheduler:
                client.close()
    elif jobs <= 1:
        for i, (pt, d) in enumerate(zip(points, dirs)):
            results[i] = run_point(scene, pt, model, d)
            done += 1
            bar.update(done)
    else:
        from .pool import StudyInterrupted, run_in_processes

        def record(i, result):
            nonlocal done
            results[i] = result
            done += 1
            bar.update(done)

        try:
            run_in_processes(run_point, [(scene, pt, model, d) for pt, d in zip(points, dirs)],
                             jobs, record, what="sweep points")
        except StudyInterrupted as exc:
            import signal

            exc.message = (f"stopped by {signal.Signals(exc.signum).name} after {done} of "
                           f"{len(points)} sweep points; a sweep does not resume: run it again "
                           "with --force")
            raise
    bar.close()
    names = [n for n, _ in params]
    _write_csv(out / "sweep.csv", names, results)
    _plot(out / "sweep.png", names, params, results, scene.name, model)
    return results


def _write_csv(path: Path, names: list[str], rows: list[dict]) -> None:
    from ..output.records import write_text_atomic
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    numbers = ("t50", "t_dep", "L_final", "max_length_error", "wall_time_s")
    w.writerow(names + list(numbers) + ["status", "run_dir"])
    for r in rows:
        w.writerow([r[n] for n in names] +
                   ["" if r.get(k) is None else repr(float(r[k])) for k in numbers] +
                   [r["status"], r.get("run_dir") or ""])
    write_text_atomic(path, buf.getvalue())


def _plot(path: Path, names, params, rows, title, model) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = names[0]
    xs = params[0][1]
    numeric = all(isinstance(v, float) for v in xs)
    groups = params[1][1] if len(params) > 1 else [None]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for g in groups:
        sel = [r for r in rows if g is None or r[names[1]] == g]
        x = [r[first] for r in sel]
        y = [np.nan if r["t50"] is None else r["t50"] for r in sel]
        label = None if g is None else f"{names[1]} = {g:g}" if isinstance(g, float) else f"{names[1]} = {g}"
        ax.plot(x if numeric else range(len(x)), y, "o-", ms=3, label=label)
    if numeric and all(v > 0 for v in xs) and max(xs) / min(xs) > 20:
        ax.set_xscale("log")
    ys = [r["t50"] for r in rows if r["t50"] is not None]
    if ys and max(ys) / min(ys) > 20:
        ax.set_yscale("log")
    if not numeric:
        ax.set_xticks(range(len(xs)), [str(v) for v in xs])
    ax.set_xlabel(first)
    ax.set_ylabel("t50 (s)")
    ax.set_title(f"{title} [{model}]" + ("" if len(names) < 3 else " (further parameters overlaid)"))
    if groups[0] is not None:
        ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args) -> int:
    if not args.param:
        raise SceneError("--param", "give at least one parameter to sweep")
    scene = load_scene(args.scene, args.set)
    params = [parse_param(p) for p in args.param]
    names = [n for n, _ in params]
    if len(set(names)) != len(names):
        raise SceneError("--param", "names a parameter twice")
    if args.jobs < 1:
        raise SceneError("--jobs", f"must be at least 1, got {args.jobs}")
    if args.scheduler:
        require_dask()
    rows = run_sweep(scene, params, args.out, model=args.model, jobs=args.jobs,
                     scheduler=args.scheduler, quiet=args.quiet, force=args.force)
    bad = sum(r["status"].startswith(("error", "stopped")) for r in rows)
    print(f"{len(rows)} points, {bad} failed -> {Path(args.out) / 'sweep.csv'}, {Path(args.out) / 'sweep.png'}")
    return 1 if bad else 0
