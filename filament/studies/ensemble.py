"""``filament ensemble``: many members of one scene, each with values drawn at random.

::

    filament ensemble SCENE --members N --seed S [--jobs J | --scheduler ADDRESS | --scheduler local]
                            --out DIR [--model reduced|filament] [--set K=V ...] [--resume] [--force]
                            [--frames] [--batch B]

The scene's ``[ensemble]`` table says what varies (the options override ``members`` and
``seed``)::

    [ensemble]
    members = 1000
    seed = 1
    times = [0.1, 0.2, 0.5, 1.0]        # L is reported at these times (default: 20 up to t_end)
    main = "head.peel.force_ratio"      # the input of the t50 scatter plot (default: the first)
    [ensemble.draw]
    "head.peel.force_ratio" = { loguniform = [1.0, 100.0] }
    "thread.angle" = { uniform = [-0.1, 0.1] }
    "head.peel.exponent" = { choice = [0.5, 1.0] }
    "flow.speed" = { normal = [1.0, 0.1] }
    "thread.head_at" = { box = [[0.0, 0.0], [1e-3, 1e-3]] }

Keys are scene values in their dotted ``--set`` form.  Before anything runs, every key
is checked to be a scene value, and the scene is validated (and checked by the model)
with each distribution's bounds substituted: ``lo`` and ``hi`` of uniform and
loguniform, every option of choice, both corners of a box, and ``mean +- 5 sd`` of a
normal; then every drawn member is validated too.  A refusal is exit 2 with one line.

**Reproducibility.** Member ``i``'s inputs are drawn, in the order of the draw table,
from ``numpy.random.default_rng(SeedSequence(seed).spawn(members)[i])``, all members
up front, so member ``i`` has the same inputs whatever ``members``, ``--jobs``,
``--batch`` or the scheduler.  Members run in-process (the Python API, no files), so
the same seed gives the same ``ensemble.csv`` (every column but ``wall_time_s``) on
one worker, in local processes or on a Dask cluster.

**Results** in ``DIR``: ``ensemble.csv`` (member, the drawn inputs, ``t50``, ``t_dep``
(empty if not reached), ``Lmax``, ``L_at_<t>`` at the chosen times, ``status``,
``max_length_error``, ``wall_time_s``), ``ensemble.json`` (summary statistics, the
draws, seed, versions), and the figures ``t50_cdf.png``, ``unravelled.png`` (fraction
of members with ``L >= Lmax/2`` against time) and ``t50_vs_input.png``.  Finished
members are appended to ``members.jsonl`` as their batch completes, so ``--resume``
continues a killed ensemble without rerunning them.  With ``--frames`` each member
runs through :func:`filament.runner.run_scene` into ``DIR/members/NNNNNN`` (VTK frames,
history, summary).

The full model's members take ``L`` at the step nearest each chosen time
(``round(t / dt)`` steps); the reduced model's members integrate the peel ODE
(:func:`filament.reduced.timed.solve_in_time`), which agrees with the quadrature of
``filament run`` to about 1e-10 in t50 and t_dep.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scene import Scene, SceneError, load_scene, one_thread, with_settings

__all__ = ["Draw", "EnsembleSpec", "parse_ensemble", "draw_members", "run_member", "run_batch",
           "run_ensemble", "add_arguments", "main", "prepare_out_dir"]

DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice", "box")
_ENSEMBLE_KEYS = ("members", "seed", "times", "main", "draw")
#: a normal draw is checked at mean +- this many standard deviations
NORMAL_BOUND_SD = 5.0
_FILES = ("ensemble.csv", "ensemble.json", "members.jsonl", "ensemble_spec.json",
          "t50_cdf.png", "unravelled.png", "t50_vs_input.png", "members")


# --------------------------------------------------------------------------- the draws
@dataclass(frozen=True)
class Draw:
    """One ``[ensemble.draw]`` entry: a scene value and its distribution."""
    key: str
    dist: str
    args: tuple

    @property
    def field(self) -> str:
        return f'ensemble.draw."{self.key}"'

    def columns(self) -> list[str]:
        if self.dist == "box":
            return [f"{self.key}[{i}]" for i in range(len(self.args[0]))]
        return [self.key]

    def sample(self, rng: np.random.Generator):
        a = self.args
        if self.dist == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.dist == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.dist == "choice":
            return a[int(rng.integers(len(a)))]
        return [float(v) for v in rng.uniform(a[0], a[1])]

    def bounds(self) -> list:
        """The values the scene must accept for every draw to be valid."""
        a = self.args
        if self.dist in ("uniform", "loguniform"):
            return [a[0], a[1]]
        if self.dist == "normal":
            return [a[0] - NORMAL_BOUND_SD * a[1], a[0] + NORMAL_BOUND_SD * a[1]]
        if self.dist == "choice":
            return list(a)
        return [list(a[0]), list(a[1])]

    def flat(self, value) -> list:
        return list(value) if self.dist == "box" else [value]


def _number(field: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise SceneError(field, f"must be a finite number, got {v!r}")
    return float(v)


def _parse_draw(key: str, spec) -> Draw:
    field = f'ensemble.draw."{key}"'
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise SceneError(field, f"must be one of {{ {' | '.join(f'{d} = [...]' for d in DISTRIBUTIONS)} }}, "
                                f"got {spec!r}")
    dist, a = next(iter(spec.items()))
    name = f"{field}.{dist}"
    if dist == "choice":
        if not isinstance(a, list) or not a:
            raise SceneError(name, f"must be a non-empty list of values, got {a!r}")
        return Draw(key, dist, tuple(a))
    if not isinstance(a, list) or len(a) != 2:
        raise SceneError(name, f"must be a list of two entries, got {a!r}")
    if dist == "box":
        if not all(isinstance(v, list) and v for v in a) or len(a[0]) != len(a[1]):
            raise SceneError(name, f"must be [[lo...], [hi...]] of equal lengths, got {a!r}")
        lo = tuple(_number(name, v) for v in a[0])
        hi = tuple(_number(name, v) for v in a[1])
        if any(l > h for l, h in zip(lo, hi)):
            raise SceneError(name, f"must have lo <= hi in every component, got {a!r}")
        return Draw(key, dist, (lo, hi))
    x, y = _number(name, a[0]), _number(name, a[1])
    if dist == "normal":
        if y < 0:
            raise SceneError(name, f"must have a standard deviation >= 0, got {y:g}")
    elif x > y:
        raise SceneError(name, f"must have lo <= hi, got [{x:g}, {y:g}]")
    elif dist == "loguniform" and x <= 0:
        raise SceneError(name, f"must have lo > 0, got {x:g}")
    return Draw(key, dist, (x, y))


def _flatten(table: dict, prefix: str = "") -> dict:
    """``{"thread": {"angle": {...}}}`` (unquoted TOML keys) -> ``{"thread.angle": {...}}``."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        # a table of tables is a level of the dotted name; a table of lists is a draw
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


@dataclass(frozen=True)
class EnsembleSpec:
    members: int
    seed: int
    draws: tuple
    times: tuple
    main: str            # the CSV column of the t50 scatter plot ("" without draws)

    def columns(self) -> list[str]:
        return [c for d in self.draws for c in d.columns()]

    def describe(self) -> dict:
        return {"members": self.members, "seed": self.seed, "times": list(self.times),
                "main": self.main,
                "draws": {d.key: {d.dist: [list(x) if isinstance(x, tuple) else x for x in d.args]}
                          for d in self.draws}}


def parse_ensemble(scene: Scene, members: int | None = None, seed: int | None = None,
                   model: str | None = None) -> EnsembleSpec:
    """The ``[ensemble]`` table (with CLI overrides), every bound validated on the scene."""
    raw = scene.raw.get("ensemble", {})
    if not isinstance(raw, dict):
        raise SceneError("ensemble", f"must be a table, got {raw!r}")
    for k in raw:
        if k not in _ENSEMBLE_KEYS:
            raise SceneError(f"ensemble.{k}", f"is not a known setting ({', '.join(_ENSEMBLE_KEYS)})")
    # the table's values are checked even when an option overrides them
    raw_members, raw_seed = raw.get("members", 1), raw.get("seed", 0)
    if isinstance(raw_members, bool) or not isinstance(raw_members, int) or raw_members < 1:
        raise SceneError("ensemble.members", f"must be an integer >= 1, got {raw_members!r}")
    if isinstance(raw_seed, bool) or not isinstance(raw_seed, int) or raw_seed < 0:
        raise SceneError("ensemble.seed", f"must be an integer >= 0, got {raw_seed!r}")
    if members is not None and members < 1:
        raise SceneError("--members", f"must be at least 1, got {members}")
    if seed is not None and seed < 0:
        raise SceneError("--seed", f"must be >= 0, got {seed}")
    members = raw_members if members is None else members
    seed = raw_seed if seed is None else seed
    t_end = scene.run.t_end
    times = raw.get("times", [t_end * (i + 1) / 20 for i in range(20)])
    if not isinstance(times, list) or not times:
        raise SceneError("ensemble.times", f"must be a non-empty list of times, got {times!r}")
    times = [_number("ensemble.times", t) for t in times]
    if any(b <= a for a, b in zip(times, times[1:])) or times[0] <= 0 or times[-1] > t_end * (1 + 1e-12):
        raise SceneError("ensemble.times", f"must increase strictly within (0, run.t_end = {t_end:g}], "
                                           f"got {times}")
    draw_table = raw.get("draw", {})
    if not isinstance(draw_table, dict):
        raise SceneError("ensemble.draw", f"must be a table, got {draw_table!r}")
    draws = tuple(_parse_draw(k, v) for k, v in _flatten(draw_table).items())
    for d in draws:
        _check_draw(scene, d, model or scene.model)
    columns = [c for d in draws for c in d.columns()]
    main = raw.get("main", columns[0] if columns else "")
    if columns and main not in columns and main not in [d.key for d in draws]:
        raise SceneError("ensemble.main", f"must be one of the drawn inputs ({', '.join(columns)}), got {main!r}")
    if main in [d.key for d in draws if d.dist == "box"]:
        main = f"{main}[0]"
    return EnsembleSpec(members=int(members), seed=int(seed), draws=draws, times=tuple(times), main=main)


def _model_check(scene: Scene, model: str) -> None:
    if model == "reduced":
        from ..reduced.model import check_scene

        rs = check_scene(scene)
        # a reduced member is integrated by solve_in_time, which solves the aligned cases
        if getattr(rs.case, "time_dependent", False):
            raise SceneError("thread", "is tilted or off the stretching axis (a tilted case C or D), "
                                       "which reduced ensemble members do not solve; align it or "
                                       "use --model filament")
        return
    from ..simulation import check_scene
    check_scene(scene)


def _check_draw(scene: Scene, d: Draw, model: str) -> None:
    """Refuse a key that is not a scene value, or bounds the scene (or model) refuses."""
    if d.key.split(".")[0] in ("ensemble", "name", "description"):
        raise SceneError(d.field, "is not a scene value that can be drawn")
    for value in d.bounds():
        try:
            sc = with_settings(scene, {d.key: value, "model": model})
        except SceneError as exc:
            if exc.field == d.key and "not a known setting" in exc.problem or \
                    d.key.startswith(exc.field + ".") and "not a table" in exc.problem:
                raise SceneError(d.field, f"is not a scene value ({exc})") from None
            raise SceneError(d.field, f"{d.dist} bound {value!r} is refused: {exc}") from None
        try:
            _model_check(sc, model)
        except SceneError as exc:
            raise SceneError(d.field, f"{d.dist} bound {value!r} is refused by the {model} model: "
                                      f"{exc}") from None


def draw_members(spec: EnsembleSpec) -> list[dict]:
    """The drawn settings of every member, ``{key: value}`` in draw order."""
    children = np.random.SeedSequence(spec.seed).spawn(spec.members)
    out = []
    for child in children:
        rng = np.random.default_rng(child)
        out.append({d.key: d.sample(rng) for d in spec.draws})
    return out


# --------------------------------------------------------------------------- one member
def run_member(scene: Scene, times, frames_dir: str | None = None) -> dict:
    """Run one member scene; an error becomes its status, except a failed write (OSError),
    which stops the ensemble.

    Returns ``t50``, ``t_dep``, ``Lmax``, ``L`` (a list at ``times``), ``status``,
    ``max_length_error``, ``wall_time_s``.
    """
    from ..output.records import RunIOError

    start = time.perf_counter()
    times = np.asarray(times, float)
    try:
        if frames_dir is not None:
            out = _member_with_files(scene, times, frames_dir)
        elif scene.model == "reduced":
            out = _reduced_member(scene, times)
        else:
            out = _filament_member(scene, times)
    except RunIOError as exc:
        # a full disk is not the member's result: the ensemble stops (exit 5) and --resume
        # runs the member again (a plain OSError crosses to the driver's process intact)
        err = exc.error
        raise OSError(err.errno, err.strerror or str(err), err.filename) from None
    except OSError:
        raise
    except Exception as exc:  # noqa: BLE001 - one failing member must not end the ensemble
        out = dict(t50=None, t_dep=None, Lmax=scene.max_length, L=[None] * len(times),
                   status=f"error: {type(exc).__name__}: {exc}".replace("\n", " "),
                   max_length_error=None)
    out["wall_time_s"] = time.perf_counter() - start
    return out


def _reduced_member(scene: Scene, times: np.ndarray) -> dict:
    from ..flows import pack_time
    from ..reduced.model import initial_skein_coordinate, reduced_case
    from ..reduced.timed import solve_in_time

    rs = reduced_case(scene)
    case = rs.case
    t_end = scene.run.t_end
    sol = solve_in_time(case, pack_time(scene.flow.time), t_end, times,
                        Q0=initial_skein_coordinate(scene, rs), stop_at_depletion=True)
    L = np.interp(times, sol.t, sol.L)
    if sol.t_dep is not None:
        L[times >= sol.t_dep] = case.max_length
    total = case.total_length
    return dict(t50=sol.t50, t_dep=sol.t_dep, Lmax=float(total(case.max_length)),
                L=[float(total(v)) for v in L],
                status="depleted" if sol.t_dep is not None else "t_end", max_length_error=0.0)


def _run_until(fil, short_of, advance, stop_at_depletion: bool) -> str:
    """Advance ``fil`` while ``short_of()``, continuing through a skein's depletion (or
    stopping once every skein is out, when the scene stops there); the final status."""
    st = "running"
    while short_of():
        st = advance()
        if st == "depleted":
            fil.status = "running"
            if fil.all_depleted and stop_at_depletion:
                return "depleted"
            continue
        if st != "running":
            return st
    return st


def _filament_member(scene: Scene, times: np.ndarray) -> dict:
    from ..engine import Filament

    fil = Filament(scene)
    if fil.adaptive:
        return _adaptive_member(fil, scene, times)
    dt = scene.numerics.dt
    n_end = int(math.ceil(scene.run.t_end / dt - 1e-9))
    targets = [min(n_end, int(round(t / dt))) for t in times]
    L = []
    status = "running"
    stop_at_depletion = scene.run.stop == "depleted"

    def go(n_target: int) -> str:
        return _run_until(fil, lambda: fil.steps < n_target,
                          lambda: fil.advance(n_target - fil.steps), stop_at_depletion)

    for n in targets + [n_end]:
        if status == "running":
            status = go(n)
        if len(L) < len(targets):
            L.append(float(fil.length))
    status = _member_status(fil, status)
    if status == "depleted":  # stopped at depletion: the thread stays at Lmax
        L = [scene.max_length if n > fil.steps else v for n, v in zip(targets, L)]
    return dict(t50=fil.t50, t_dep=fil.t_dep, Lmax=scene.max_length, L=L, status=status,
                max_length_error=fil.max_length_error, **_resolution(fil))


def _adaptive_member(fil, scene: Scene, times: np.ndarray) -> dict:
    """An error-controlled member (``numerics.rtol``): L at each chosen time from the
    step's dense output (:meth:`filament.engine.Filament.at`)."""
    t_end = scene.run.t_end
    L = []
    status = "running"
    stop_at_depletion = scene.run.stop == "depleted"

    def go(t_target: float) -> str:
        return _run_until(fil, lambda: fil.t < t_target, lambda: fil.advance_to(t_target),
                          stop_at_depletion)

    for t in list(times) + [t_end]:
        if status == "running":
            status = go(float(t))
        if len(L) < len(times):
            L.append(float(fil.at(float(t)).length) if fil.t >= t else float(fil.length))
    status = _member_status(fil, status)
    if status == "depleted":  # stopped at depletion: the thread stays at Lmax
        L = [scene.max_length if t > fil.t else v for t, v in zip(times, L)]
    return dict(t50=fil.t50, t_dep=fil.t_dep, Lmax=scene.max_length, L=L, status=status,
                max_length_error=fil.max_length_error, **_resolution(fil))


def _member_status(fil, status: str) -> str:
    if status in ("running", "depleted"):
        problem = fil.resolution_problem()
        if problem:   # a member is reported as done only when it was resolved
            return f"unresolved: {problem}"
    if status == "running":
        return "depleted" if fil.all_depleted else "t_end"
    if status != "depleted":
        return f"{status}: {fil.message}"
    return status


def _resolution(fil) -> dict:
    r = fil.resolution_summary
    return {"nodes_max": r["nodes_max"], "max_turn_angle": r["max_turn_angle"]}


def _member_with_files(scene: Scene, times: np.ndarray, frames_dir: str) -> dict:
    from ..runner import run_scene

    summary = run_scene(scene, frames_dir, force=True, quiet=True)
    hist = np.genfromtxt(Path(frames_dir) / "history.csv", delimiter=",", names=True)
    L = np.interp(times, np.atleast_1d(hist["t"]), np.atleast_1d(hist["L"]))
    status = "depleted" if summary.get("depleted") else "t_end"
    if summary.get("exit_status"):
        status = f"{summary.get('status')}: {summary.get('stop_reason', '')}"
    return dict(t50=summary["t50"], t_dep=summary["t_dep"], Lmax=summary["Lmax"],
                L=[float(v) for v in L], status=status,
                max_length_error=summary.get("max_length_error"),
                nodes_max=summary.get("nodes_max"), max_turn_angle=summary.get("max_turn_angle"))


def run_batch(scene: Scene, model: str, times, items: list, frames_root: str | None = None) -> list[dict]:
    """Run the members ``items = [(member, settings), ...]`` of one task, in this process."""
    rows = []
    for member, settings in items:
        sc = with_settings(scene, dict(settings, model=model))
        frames_dir = None if frames_root is None else os.path.join(frames_root, f"{member:06d}")
        res = run_member(sc, times, frames_dir)
        rows.append(dict(member=member, settings=settings, **res))
    return rows


# --------------------------------------------------------------------------- the ensemble
def prepare_out_dir(out: Path, *, force: bool, resume: bool) -> None:
    """Refuse an ``out`` that already holds results unless ``force`` (remove the
    ensemble's files, if a filament study wrote the folder:
    :func:`filament.output.records.prepare_result_folder`) or ``resume`` (continue the
    ensemble in it).  Call it holding the folder's lock (:func:`run_ensemble` does)."""
    from ..output.records import prepare_result_folder

    if resume:
        if not (out / "ensemble_spec.json").is_file():
            raise SceneError("--resume", f"found no ensemble to resume in {str(out)!r}")
        return
    if not force and (out / "ensemble_spec.json").is_file():
        done = "finished" if (out / "ensemble.json").is_file() else "unfinished"
        raise SceneError("--out", f"{str(out)!r} already holds an {done} ensemble (ensemble_spec.json); "
                                  "use --resume to continue it, --force to replace it, or choose "
                                  "another folder")
    prepare_result_folder(out, force=force, command="ensemble", known=_FILES)


def _batches(pending: list, workers: int, batch: int | None) -> list[list]:
    if not batch:
        # a few tasks per worker (load balance) of at most 64 members (overhead, progress)
        batch = max(1, min(64, math.ceil(len(pending) / (4 * max(1, workers)))))
    return [pending[i:i + batch] for i in range(0, len(pending), batch)]


def _dask_client(scheduler: str, workers: int):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SceneError("--scheduler", "needs dask.distributed, which is not installed "
                                        "(pip install 'dask[distributed]')") from None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        return Client(cluster), cluster
    return Client(scheduler), None


def run_ensemble(scene: Scene, spec: EnsembleSpec, out: str | Path, *, model: str | None = None,
                 jobs: int = 1, scheduler: str | None = None, resume: bool = False,
                 force: bool = False, frames: bool = False, batch: int | None = None,
                 quiet: bool = True) -> list[dict]:
    """Run the ensemble; write the CSV, JSON and figures into ``out``; return the rows.

    The folder's lock (``run.lock``, as a run's) is held from before its files are
    looked at to the end: a second ensemble or run into ``out`` is refused (exit 2)."""
    model = model or scene.model
    out = Path(out).resolve()   # workers never see a path relative to their cwd
    if scene.source and not Path(scene.source).is_absolute():
        from dataclasses import replace
        scene = replace(scene, source=str(Path(scene.source).resolve()))
    _model_check(with_settings(scene, {"model": model}), model)
    settings = draw_members(spec)
    for i, s in enumerate(settings):  # every member valid before anything runs
        try:
            _model_check(with_settings(scene, dict(s, model=model)), model)
        except SceneError as exc:
            raise SceneError("ensemble.draw", f"member {i} ({_label(s)}) is refused: {exc}") from None
    if scheduler is not None:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise SceneError("--scheduler", "needs dask.distributed, which is not installed "
                                            "(pip install 'dask[distributed]')") from None
    identity = dict(spec.describe(), model=model, scene=scene.name,
                    scene_raw=json.loads(json.dumps(scene.raw, default=str)))
    lock = _hold(out, resume)
    try:
        prepare_out_dir(out, force=force, resume=resume)
        return _run_members(scene, spec, out, model, settings, identity, jobs=jobs,
                            scheduler=scheduler, resume=resume, frames=frames, batch=batch,
                            quiet=quiet)
    finally:
        lock.release()


def _hold(out: Path, resume: bool):
    """Take the lock of the ensemble folder ``out`` (made if missing), as a run takes its
    folder's: a second ensemble or run into it is refused, naming the holder."""
    from ..output.records import RunLock

    if resume and not (out / "ensemble_spec.json").is_file():
        raise SceneError("--resume", f"found no ensemble to resume in {str(out)!r}")
    if out.exists() and not out.is_dir():
        raise SceneError("--out", f"must be a folder, got the file {str(out)!r}")
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    lock = RunLock(out, what="ensemble")
    try:
        lock.acquire()
    except BaseException:
        if made:
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    return lock


def _run_members(scene: Scene, spec: EnsembleSpec, out: Path, model: str, settings: list[dict],
                 identity: dict, *, jobs: int, scheduler: str | None, resume: bool, frames: bool,
                 batch: int | None, quiet: bool) -> list[dict]:
    """The members not yet done, then the CSV, JSON and figures; ``out`` is held."""
    from ..output.records import named_io, write_json_atomic
    from ..progress import Progress
    from .pool import StudyInterrupted, WorkersDied

    done: dict[int, dict] = {}
    if resume:
        old = _read_spec(out / "ensemble_spec.json")
        if old != identity:
            raise SceneError("--resume", f"the ensemble in {str(out)!r} differs from this one "
                                         f"({_spec_difference(old, identity)}); resume with the same "
                                         "scene and ensemble, or use --force to start again")
        done = _read_done(out / "members.jsonl")
    else:
        write_json_atomic(out / "ensemble_spec.json", identity)
    pending = [(i, settings[i]) for i in range(spec.members) if i not in done]
    frames_root = str(out / "members") if frames else None
    workers = max(1, jobs)
    bar = Progress(spec.members, quiet=quiet, label="members", unit="members")
    bar.update(len(done))
    start = time.perf_counter()
    times = list(spec.times)
    log = open(out / "members.jsonl", "a", encoding="utf-8")

    def record(rows):
        with named_io(out / "members.jsonl"):
            for r in rows:
                done[r["member"]] = r
                log.write(json.dumps(r) + "\n")
            log.flush()
            os.fsync(log.fileno())
        bar.update(len(done))

    client = cluster = None
    try:
        if model == "filament" and pending and (workers > 1 or scheduler is not None):
            # compiled once here: the workers then load the kernels from numba's cache
            # instead of each compiling them at the same time (a worker compiles at most
            # once either way: it runs all its batches in one process)
            from ..warmup import warm_up

            first = with_settings(scene, dict(pending[0][1], model=model))
            bar.warm_up(lambda: warm_up(first))
        tasks = _batches(pending, workers, batch)
        if scheduler is not None:
            from dask.distributed import KilledWorker
            from dask.distributed import as_completed as dask_completed

            client, cluster = _dask_client(scheduler, workers)
            remote_scene = client.scatter(scene, broadcast=True)
            futs = [client.submit(run_batch, remote_scene, model, times, t, frames_root, pure=False)
                    for t in tasks]
            # a worker that dies has its batches run again elsewhere (the scheduler's
            # allowed-failures); a batch the scheduler gave up on does not stop the others
            lost = 0
            for f in dask_completed(futs):
                try:
                    rows = f.result()
                except KilledWorker:
                    lost += 1
                    continue
                record(rows)
            if lost:
                raise WorkersDied(f"Dask workers died each time they ran {lost} batch"
                                  f"{'es' if lost > 1 else ''} of members (as often as the scheduler "
                                  "allows); the finished ones are kept")
        elif workers == 1:
            for t in tasks:
                record(run_batch(scene, model, times, t, frames_root))
        else:
            from .pool import run_in_processes

            run_in_processes(run_batch, [(scene, model, times, t, frames_root) for t in tasks],
                             workers, lambda i, rows: record(rows), what="batches of members")
    except (StudyInterrupted, KeyboardInterrupt) as exc:
        # Ctrl-C in this process (members run here or on Dask) as a signal to a pool's driver
        signum = exc.signum if isinstance(exc, StudyInterrupted) else signal.SIGINT
        stopped = StudyInterrupted(signum, None)
        stopped.message = (f"stopped by {signal.Signals(signum).name}: {len(done)} of "
                           f"{spec.members} members finished, kept in {str(out / 'members.jsonl')!r}; "
                           "continue with the same command and --resume")
        raise stopped from None
    except WorkersDied as exc:
        raise WorkersDied(f"{exc} in {str(out / 'members.jsonl')!r} ({len(done)} of {spec.members} "
                          "members); continue with the same command and --resume") from None
    finally:
        log.close()
        bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - start
    rows = [done[i] for i in range(spec.members)]
    _write_csv(out / "ensemble.csv", spec, rows)
    summary = _summary(spec, rows, model, scene, wall, len(pending), jobs, scheduler)
    write_json_atomic(out / "ensemble.json", summary)
    _figures(out, spec, rows, scene.name, model)
    return rows


def _read_spec(path: Path) -> dict:
    """The ``ensemble_spec.json`` of the ensemble to resume; SceneError if it is damaged."""
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else f"not JSON: {type(exc).__name__}"
        raise SceneError("--resume", f"cannot read {str(path)!r} ({reason}); start the ensemble "
                                     "again with --force") from None
    if not isinstance(spec, dict):
        raise SceneError("--resume", f"cannot read {str(path)!r} (not a JSON object); start the "
                                     "ensemble again with --force")
    return spec


def _spec_difference(old: dict, new: dict) -> str:
    """The first difference between two ensembles, in the user's words: a scene value
    (``thread.length is 0.0001 there but 0.0002 now``) or an ensemble setting."""
    from ..scene import first_difference, flatten

    for k in new:
        if old.get(k) == new[k]:
            continue
        if k == "scene_raw" and isinstance(old.get(k), dict):
            key = first_difference(old[k], new[k])
            if key is not None:
                was, now = flatten(old[k]).get(key, "(absent)"), flatten(new[k]).get(key, "(absent)")
                return f"the scene's {key} is {was!r} there but {now!r} now"
        name = {"scene": "the scene's name"}.get(k, f"ensemble {k}")
        return f"{name} is {old.get(k, '(absent)')!r} there but {new[k]!r} now"
    return "its record lacks " + ", ".join(sorted(set(old) - set(new)) or ["nothing"])


def _label(settings: dict) -> str:
    return ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in settings.items())


#: the keys of a member's record in members.jsonl (besides member and settings)
_MEMBER_KEYS = ("t50", "t_dep", "Lmax", "L", "status", "max_length_error", "wall_time_s")


def _read_done(path: Path) -> dict[int, dict]:
    """Finished members from ``members.jsonl``; the file is rewritten without a line
    that a kill cut short (that member runs again), so new lines start clean."""
    from ..output.records import write_text_atomic

    done = {}
    if not path.is_file():
        return done
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        # a line that is JSON but not a member's record (damage, an edit) is dropped too:
        # that member runs again
        if not (isinstance(r, dict) and isinstance(r.get("member"), int) and
                isinstance(r.get("settings"), dict) and all(k in r for k in _MEMBER_KEYS) and
                isinstance(r["status"], str) and isinstance(r["L"], list)):
            continue
        done[r["member"]] = r
    write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in done.values()))
    return done


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _l_column(t: float) -> str:
    return f"L_at_{t:g}"


def _write_csv(path: Path, spec: EnsembleSpec, rows: list[dict]) -> None:
    from ..output.records import write_text_atomic

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["member"] + spec.columns() + ["t50", "t_dep", "Lmax"] +
               [_l_column(t) for t in spec.times] + ["status", "max_length_error", "nodes_max",
                                                     "max_turn_angle", "wall_time_s"])
    for r in rows:
        drawn = [v for d in spec.draws for v in d.flat(r["settings"][d.key])]
        w.writerow([r["member"]] + [_fmt(v) for v in drawn] +
                   [_fmt(r["t50"]), _fmt(r["t_dep"]), _fmt(r["Lmax"])] + [_fmt(v) for v in r["L"]] +
                   [r["status"], _fmt(r["max_length_error"]), _fmt(r.get("nodes_max")),
                    _fmt(r.get("max_turn_angle")), _fmt(r["wall_time_s"])])
    write_text_atomic(path, buf.getvalue())


def _stats(values: list) -> dict:
    got = np.array([v for v in values if v is not None], float)
    out: dict[str, Any] = {"reached": int(got.size), "fraction_reached": got.size / max(1, len(values))}
    if got.size:
        out.update(mean=float(got.mean()), sd=float(got.std(ddof=1)) if got.size > 1 else 0.0,
                   min=float(got.min()), p10=float(np.percentile(got, 10)),
                   median=float(np.median(got)), p90=float(np.percentile(got, 90)),
                   max=float(got.max()))
    return out


def _versions() -> dict:
    import numba
    import scipy

    from ..version import __version__
    v = {"filament": __version__, "python": platform.python_version(), "numpy": np.__version__,
         "scipy": scipy.__version__, "numba": numba.__version__}
    try:
        import dask
        import distributed
        v.update(dask=dask.__version__, distributed=distributed.__version__)
    except ImportError:
        pass
    return v


def _summary(spec, rows, model, scene, wall, ran, jobs, scheduler) -> dict:
    ok = [r for r in rows if not r["status"].startswith(("error", "blowup", "ill-posed", "singular"))]
    unravelled = {}
    for j, t in enumerate(spec.times):
        unravelled[f"{t:g}"] = float(np.mean([r["L"][j] is not None and r["L"][j] >= 0.5 * r["Lmax"]
                                              for r in rows]))
    return {
        "scene": scene.name, "model": model, "seed": spec.seed, "members": spec.members,
        "completed": len(ok), "failed": len(rows) - len(ok),
        "t50": _stats([r["t50"] for r in rows]), "t_dep": _stats([r["t_dep"] for r in rows]),
        "fraction_unravelled": unravelled,
        "never_half_by_t_end": float(np.mean([r["t50"] is None for r in rows])),
        "member_wall_time_s": _stats([r["wall_time_s"] for r in rows]),
        "draws": spec.describe()["draws"], "times": list(spec.times), "main": spec.main,
        "run": {"members_run": ran, "wall_time_s": wall,
                "members_per_second": ran / wall if ran and wall > 0 else None,
                "jobs": jobs, "scheduler": scheduler},
        "versions": _versions(),
    }


def _main_values(spec: EnsembleSpec, rows: list[dict]) -> list:
    for d in spec.draws:
        for i, c in enumerate(d.columns()):
            if c == spec.main:
                return [d.flat(r["settings"][d.key])[i] for r in rows]
    return []


def _second_input(spec: EnsembleSpec, rows: list[dict]):
    """(column, values) of the first numeric drawn input that is not the main one and
    varies, or None."""
    for d in spec.draws:
        for i, c in enumerate(d.columns()):
            if c == spec.main:
                continue
            v = [d.flat(r["settings"][d.key])[i] for r in rows]
            if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) and np.ptp(v) > 0:
                return c, np.array(v, float)
    return None


def _fraction_limits(largest: float) -> tuple[float, float]:
    """Limits of a fraction axis: 0-1, or zoomed on fractions that stay below 0.4 (a few
    per cent on a 0-1 axis read as a flat line); a curve at 0 stays above the axis."""
    top = 1.02 if largest >= 0.4 else max(0.05, 1.25 * largest)
    return -0.02 * top, top


def _figures(out: Path, spec: EnsembleSpec, rows: list[dict], title: str, model: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(rows)
    t50 = np.array([np.inf if r["t50"] is None else r["t50"] for r in rows])
    t_end_note = f"{np.isinf(t50).sum()} of {n} never reach Lmax/2"
    # CDF of t50 (members that never reach it keep the curve below 1)
    fig, ax = plt.subplots(figsize=(6, 4))
    fin = np.sort(t50[np.isfinite(t50)])
    if fin.size:
        ax.step(np.concatenate([[0.0], fin]), np.arange(fin.size + 1) / n, where="post")
    ax.set_xlabel("t50 (s)")
    ax.set_ylabel("fraction of members with t50 <= t")
    ax.set_ylim(*_fraction_limits(fin.size / n if n else 0.0))
    ax.set_title(f"{title} [{model}]: CDF of t50, {n} members\n({t_end_note})", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "t50_cdf.png", dpi=110)
    plt.close(fig)

    # fraction unravelled against time, and the spread of L / Lmax
    times = np.array(spec.times)
    Lrel = np.array([[np.nan if v is None else v / r["Lmax"] for v in r["L"]] for r in rows])
    frac = np.nanmean(Lrel >= 0.5, axis=0) if n else np.zeros_like(times)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(np.concatenate([[0.0], times]), np.concatenate([[np.mean(t50 <= 0.0)], frac]), "o-", ms=3)
    a1.set_xlabel("t (s)")
    a1.set_ylabel("fraction with L >= Lmax/2")
    a1.set_ylim(*_fraction_limits(float(np.max(frac)) if n else 0.0))
    a1.grid(alpha=0.3)
    a1.set_title("fraction unravelled", fontsize=10)
    if n:
        lo, med, hi = np.nanpercentile(Lrel, [10, 50, 90], axis=0)
        a2.fill_between(times, lo, hi, alpha=0.3, label="10-90 %")
        a2.plot(times, med, "-", label="median")
        a2.legend(fontsize=8)
    a2.set_xlabel("t (s)")
    a2.set_ylabel("L / Lmax")
    if n and np.nanmax(hi) < 0.25:
        # most members stay far below Lmax/2: on a linear scale their band is a flat line
        a2.set_yscale("log")
        a2.axhline(0.5, color="k", ls=":", lw=1)
        a2.set_ylim(top=1.0)
    else:
        a2.set_ylim(0, 1.02)
    a2.grid(alpha=0.3)
    a2.set_title("unravelled length over the members", fontsize=10)
    fig.suptitle(f"{title} [{model}], {n} members", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "unravelled.png", dpi=110)
    plt.close(fig)

    # t50 against the main drawn input
    fig, ax = plt.subplots(figsize=(6, 4))
    x = _main_values(spec, rows)
    if x:
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in x)
        if numeric:
            xs = np.array(x, float)
        else:
            cats = sorted({str(v) for v in x})
            xs = np.array([cats.index(str(v)) for v in x], float)
            ax.set_xticks(range(len(cats)), cats)
        reached = np.isfinite(t50)
        other = _second_input(spec, rows)
        if other is not None:  # colour by the next numeric input, which often matters as much
            name, c = other
            sc_ = ax.scatter(xs[reached], t50[reached], c=c[reached], s=8, cmap="viridis", label="t50")
            fig.colorbar(sc_, ax=ax, label=name)
        else:
            ax.plot(xs[reached], t50[reached], ".", ms=4, label="t50")
        if (~reached).any():
            top = fin.max() * 1.05 if fin.size else 1.0
            ax.plot(xs[~reached], np.full((~reached).sum(), top), "v", ms=4, color="C3",
                    label="never reach Lmax/2")
            ax.legend(fontsize=8)
        main_draw = next((d for d in spec.draws if spec.main in d.columns()), None)
        if numeric and xs.min() > 0 and main_draw is not None and main_draw.dist == "loguniform":
            # a log scale only for a log-uniform draw: a uniform one near 0 would be squeezed
            ax.set_xscale("log")
        ax.set_xlabel(spec.main)
    else:
        ax.text(0.5, 0.5, "no drawn inputs", ha="center", transform=ax.transAxes)
    ax.set_ylabel("t50 (s)")
    ax.set_title(f"{title} [{model}]: t50 against {spec.main or '-'}", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "t50_vs_input.png", dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- the command
def add_arguments(p) -> None:
    p.add_argument("scene", help="scene file (TOML) with an [ensemble] table")
    p.add_argument("--members", type=int, help="number of members (overrides ensemble.members)")
    p.add_argument("--seed", type=int, help="seed of the draws (overrides ensemble.seed)")
    p.add_argument("--jobs", type=int, default=None,
                   help="local worker processes (default 1: in this process); with --scheduler local, "
                        "the LocalCluster's workers")
    p.add_argument("--scheduler", help="'local' (start a Dask LocalCluster) or a Dask scheduler address")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--model", choices=("reduced", "filament"), help="override the scene's model")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="fixed override applied to every member")
    p.add_argument("--batch", type=int, help="members per task (default: a few tasks per worker, <= 64)")
    p.add_argument("--frames", action="store_true",
                   help="write each member's run (frames, history) into DIR/members/NNNNNN")
    p.add_argument("--resume", action="store_true", help="continue a killed ensemble in --out")
    p.add_argument("--force", action="store_true", help="replace existing results in --out")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def main(args) -> int:
    scene = one_thread(load_scene(Path(args.scene).resolve(), args.set), "filament ensemble")
    if args.scheduler is not None and args.scheduler != "local" and args.jobs is not None:
        raise SceneError("--jobs", "cannot be combined with a scheduler address (the cluster has its "
                                   "own workers)")
    if args.scheduler is not None:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise SceneError("--scheduler", "needs dask.distributed, which is not installed "
                                            "(pip install 'dask[distributed]')") from None
    jobs = 1 if args.jobs is None else args.jobs
    if jobs < 1:
        raise SceneError("--jobs", f"must be at least 1, got {jobs}")
    if args.batch is not None and args.batch < 1:
        raise SceneError("--batch", f"must be at least 1, got {args.batch}")
    model = args.model or scene.model
    spec = parse_ensemble(scene, args.members, args.seed, model)
    rows = run_ensemble(scene, spec, args.out, model=model, jobs=jobs, scheduler=args.scheduler,
                        resume=args.resume, force=args.force, frames=args.frames, batch=args.batch,
                        quiet=args.quiet)
    failed = sum(r["status"].startswith(("error", "blowup", "ill-posed", "singular")) for r in rows)
    out = Path(args.out)
    summary = json.loads((out / "ensemble.json").read_text())
    t50 = summary["t50"]
    med = f"median t50 {t50['median']:.4g} s" if t50.get("median") is not None else "no member reached t50"
    rate = summary["run"]["members_per_second"]
    speed = f", {rate:.3g} members/s" if rate else ""
    print(f"{len(rows)} members [{model}], {failed} failed, {med} "
          f"({100 * t50['fraction_reached']:.0f}% reach Lmax/2){speed} -> {out / 'ensemble.csv'}")
    return 1 if failed else 0
