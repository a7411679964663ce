"""``filament run``: load a scene, run the model it names, write the outputs.

The Python API is :func:`run_scene`; the CLI is a thin layer over it.  The run
folder records the run (docs/output.md): the resolved scene (``scene.toml``, which
``filament run`` can run again), ``history.csv``, frames, checkpoints and
``summary.json`` (results plus provenance: versions, command line, start time and
the hash of the resolved scene).
"""
from __future__ import annotations

import contextlib
import datetime
import platform
import shlex
import signal
import sys
import threading
import time
from pathlib import Path

from .output.records import RunDirectory, RunIOError
from .progress import Progress, RunInterrupted
from .scene import Scene, SceneError, first_difference, load_scene, resolved_dict, scene_hash, with_settings


def add_arguments(p) -> None:
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", help="output directory (default: the scene's output.dir)")
    p.add_argument("--model", choices=("reduced", "filament"), help="override the scene's model")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene value (repeatable), e.g. thread.bending_modulus=1e-17; "
                        "angles in radians or with a unit: thread.angle=45deg")
    p.add_argument("--resume", action="store_true",
                   help="continue from the last valid checkpoint in --out (the scene must be the same)")
    p.add_argument("--force", action="store_true", help="replace an existing run in --out")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def provenance(command: list[str] | None = None) -> dict:
    """Versions, command line and start time, for summary.json."""
    import numpy

    from .version import __version__

    try:
        import numba
        numba_version = numba.__version__
    except ImportError:  # pragma: no cover - numba is a dependency
        numba_version = None
    argv = command if command is not None else [Path(sys.argv[0]).name, *sys.argv[1:]]
    return {
        "filament_version": __version__,
        "python_version": platform.python_version(),
        "numpy_version": numpy.__version__,
        "numba_version": numba_version,
        "command": shlex.join(str(a) for a in argv),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(),
    }


def _check_resume(run_dir: RunDirectory, scene: Scene) -> None:
    """--resume continues only the run of the same resolved scene (model included)."""
    recorded = run_dir.recorded_scene()
    if recorded is None:
        raise SceneError("--resume", f"{str(run_dir.path)!r} has no scene.toml recording its scene, "
                                     "so it cannot be checked; start again with --force")
    now = resolved_dict(scene)
    key = first_difference(recorded, now)
    if key is not None:
        from .scene import flatten

        old, new = flatten(recorded).get(key, "(absent)"), flatten(now).get(key, "(absent)")
        raise SceneError("--resume", f"differs from the run in {str(run_dir.path)!r}: {key} is "
                                     f"{old!r} there but {new!r} now; resume with the same scene, "
                                     "or start a new run (--force or another --out)")


def _check_checkpoint(run_dir: RunDirectory, scene: Scene) -> None:
    """The checkpoint to resume from holds this scene's state: the same arrays, of the
    same shapes (a checkpoint copied from a run of another grid or thread count is not)."""
    import numpy as np

    from .output.checkpoint import find_checkpoint
    from .simulation import stepper

    path, state, _, _ = find_checkpoint(run_dir.checkpoint_dir)
    for key, want in stepper(scene).state_dict().items():
        if key == "birth" or key.endswith("/birth"):
            continue   # the material record grows as the thread peels
        got = state.get(key)
        if got is None or np.shape(got) != np.shape(want):
            there = "absent" if got is None else f"of shape {np.shape(got)}"
            raise SceneError("--resume", f"{path.name} in {str(run_dir.path)!r} is not a checkpoint "
                                         f"of this scene ({key} is {there} there, of shape "
                                         f"{np.shape(want)} here); start the run again with --force")


def _io_message(exc: RunIOError, run_dir: RunDirectory) -> str:
    from .output.checkpoint import newest_checkpoint

    err = exc.error
    what = err.filename
    if what is not None:
        try:
            what = str(Path(what).relative_to(run_dir.path))
        except ValueError:
            what = str(what)
    else:
        what = "an output file"
    reason = err.strerror or type(err).__name__
    when = "before the first step" if exc.t is None else f"at simulated time t = {exc.t:.6g} s"
    ckpt = newest_checkpoint(run_dir.checkpoint_dir) if run_dir.checkpoint_dir.is_dir() else "none"
    then = "free space, then run again with --resume" if ckpt != "none" else \
        "free space, then run again with --force"
    return (f"could not write {what} ({reason}) in {str(run_dir.path)!r} {when}; "
            f"last checkpoint: {ckpt}; {then}")


#: the exit status of a run stopped by a signal: 128 + the signal's number (SIGINT 130,
#: SIGTERM 143), as a shell reports a process the signal killed
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def run_scene(scene: Scene, out: str | Path | None = None, *, resume: bool = False,
              force: bool = False, quiet: bool = True, command: list[str] | None = None,
              stop_on_signals: bool = False) -> dict:
    """Run ``scene`` and write its outputs to ``out``; return the summary dictionary.

    Raises SceneError for a bad request (exit 2) and RunIOError when a file cannot be
    written (exit 5; a summary with status ``io_error`` is written if there is room).
    With ``stop_on_signals`` (the CLI), SIGINT or SIGTERM stops a full-model run at the
    end of its current stretch of steps (to the next row, frame or checkpoint), after a
    checkpoint there, with
    :class:`~filament.progress.RunInterrupted` (a second signal stops at once, with
    KeyboardInterrupt).
    """
    info = provenance(command)
    run_dir = RunDirectory(out or scene.output.dir, resume=resume, force=force,
                           field="--out" if out else "output.dir")
    try:
        return _run(scene, run_dir, resume, quiet, info, stop_on_signals, command)
    finally:
        run_dir.close()


@contextlib.contextmanager
def _signals_stop(progress: Progress, enabled: bool):
    """While the run steps, the first SIGINT or SIGTERM asks it to stop (the loop
    checkpoints, then :meth:`Progress.update` raises); a second one stops at once."""
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if progress.stop_signal is not None:
            raise KeyboardInterrupt
        progress.stop_signal = signum

    old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _resume_command(command: list[str] | None, run_dir: RunDirectory) -> str:
    """The command line that continues this run: the same one, with --resume for --force."""
    argv = [str(a) for a in (command or ["filament", "run", "SCENE"]) if a != "--force"]
    if "--out" not in argv and not any(a.startswith("--out=") for a in argv):
        argv += ["--out", str(run_dir.path)]
    if "--resume" not in argv:
        argv.append("--resume")
    return shlex.join(argv)


def _interrupted_message(exc: RunInterrupted, run_dir: RunDirectory, scene: Scene,
                         command: list[str] | None) -> str:
    from .output.checkpoint import newest_checkpoint

    name = signal.Signals(exc.signum).name
    when = "before the first step" if exc.t is None else f"at simulated time t = {exc.t:.6g} s"
    ckpt = newest_checkpoint(run_dir.checkpoint_dir) if run_dir.checkpoint_dir.is_dir() else "none"
    if ckpt == "none":
        return (f"stopped by {name} {when}; no checkpoint in {str(run_dir.path)!r} to resume "
                f"from: run again with --force")
    return (f"stopped by {name} {when}; checkpoint {ckpt} written in {str(run_dir.path)!r}; "
            f"continue with: {_resume_command(command, run_dir)}")


def _run(scene: Scene, run_dir: RunDirectory, resume: bool, quiet: bool, info: dict,
         stop_on_signals: bool = False, command: list[str] | None = None) -> dict:
    if scene.model == "reduced":
        from .reduced import check_scene, simulate
    else:
        from .simulation import check_scene, simulate
    check_scene(scene)  # model-specific refusals happen before any file is written
    if resume:
        _check_resume(run_dir, scene)
        if scene.model != "reduced":
            _check_checkpoint(run_dir, scene)
    info.update(scene_hash=scene_hash(scene), resumed=bool(resume))
    progress = Progress(scene.run.t_end, quiet=quiet)
    start = time.perf_counter()
    try:
        run_dir.create()
        if not resume:
            run_dir.save_scene(scene)
        try:
            # the reduced model has no checkpoints: a signal stops it as any program
            with _signals_stop(progress, stop_on_signals and scene.model != "reduced"):
                summary = simulate(scene, run_dir, progress)
            progress.close(summary.get("stop_reason") or _stop_reason(scene, summary))
        finally:
            progress.close()
    except RunInterrupted as exc:
        exc.message = _interrupted_message(exc, run_dir, scene, command)
        raise
    except RunIOError as exc:
        exc.message = _io_message(exc, run_dir)
        _write_io_summary(exc, scene, run_dir, info, time.perf_counter() - start)
        raise
    except OSError as exc:  # making the folder or writing scene.toml
        err = RunIOError(exc)
        err.message = _io_message(err, run_dir)
        _write_io_summary(err, scene, run_dir, info, time.perf_counter() - start)
        raise err from exc
    summary.setdefault("effects", scene.effects())
    summary["model"] = scene.model
    # every summary says how the run ended (the reduced model does not report it)
    summary.setdefault("status", "completed")
    summary.setdefault("exit_status", 0)
    summary.setdefault("stop_reason", _stop_reason(scene, summary))
    # the compile (or the load of numba's cache) is reported apart: compile_time_s
    summary["wall_time_s"] = (summary.get("wall_time_s", 0.0) + time.perf_counter() - start
                              - summary.get("compile_time_s", 0.0))
    summary.setdefault("scene", scene.name)
    summary.update(info)
    try:
        run_dir.write_summary(summary)
    except OSError as exc:
        err = RunIOError(exc, t=summary.get("t_final"))
        err.message = _io_message(err, run_dir)
        raise err from exc
    return summary


def _write_io_summary(exc: RunIOError, scene: Scene, run_dir: RunDirectory, info: dict,
                      wall: float) -> None:
    """summary.json with status io_error, if there is room for it."""
    summary = {"t_dep": None, "t50": None, "L_final": None, "Lmax": scene.max_length,
               "depleted": False, "steps": None, "max_length_error": None,
               "effects": scene.effects(), "model": scene.model}
    summary.update(exc.partial)
    summary.update(wall_time_s=wall, scene=scene.name, status="io_error",
                   exit_status=5, stop_reason=exc.message, t_failed=exc.t, **info)
    try:
        run_dir.write_summary(summary)
    except OSError:
        pass  # no room even for the summary: the one-line message says it all


def _stop_reason(scene: Scene, summary: dict) -> str:
    """Why a run that does not report it (the reduced model) stopped."""
    if summary.get("depleted") and scene.run.stop == "depleted":
        return "all skeins depleted"
    return "reached run.t_end"


#: a run of several threads prints the results of this many threads
THREADS_PRINTED = 20


def main(args) -> int:
    scene = load_scene(args.scene, args.set)
    if args.model and args.model != scene.model:
        scene = with_settings(scene, {"model": args.model})
    summary = run_scene(scene, args.out, resume=args.resume, force=args.force, quiet=args.quiet,
                        command=getattr(args, "command_line", None), stop_on_signals=True)
    out = args.out or scene.output.dir

    def fmt(v):
        return "not reached" if v is None else f"{v:.6g} s"

    threads = summary.get("threads")
    count = f"{len(threads)} threads, " if threads else ""
    print(f"{scene.name} [{scene.model}]: {count}t50 {fmt(summary['t50'])}, t_dep {fmt(summary['t_dep'])}, "
          f"L_final {summary['L_final']:.6g} m of Lmax {summary['Lmax']:.6g} m, "
          f"{summary['steps']} steps in {summary['wall_time_s']:.2f} s -> {out}")
    if threads:
        # each thread's results (the run's t50, t_dep: the last thread's; lengths: summed)
        shown = list(threads.items())[:THREADS_PRINTED]
        for name, r in shown:
            print(f"  {name}: t50 {fmt(r['t50'])}, t_dep {fmt(r['t_dep'])}, L_final "
                  f"{r['L_final']:.6g} m of Lmax {r['Lmax']:.6g} m")
        if len(threads) > len(shown):
            print(f"  ... {len(threads) - len(shown)} more threads in {out}/summary.json")
    status = summary.get("exit_status", 0)
    if status:
        print(f"stopped: {summary.get('stop_reason', '')}", file=sys.stderr)
    return status
