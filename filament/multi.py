"""Several threads in one scene (``[[threads]]``): one stepper and one run for all.

:class:`ThreadSet` holds one :class:`filament.engine.Filament` per thread (each built
from :meth:`filament.scene.Scene.thread_scene`, so the assembly is the single thread's)
and steps them all in one compiled call (:mod:`filament.kernels.threads`): one time
step for every thread, no Python per thread and step.  With fixed steps each thread
is bit for bit its run alone; with error control the step is shared, chosen by the
largest error of the threads.

:func:`simulate` is the run: ``history.csv`` with a ``thread`` column, frames with the
blocks of every thread named after it in one ``frames.pvd``
(:class:`filament.output.vtk.ThreadFrameSeries`), checkpoints, and a summary with the
results of each thread.  With ``[hydrodynamics]`` the threads act on each other (every
thread feels the others' nonlocal flow and spheres, :mod:`filament.kernels.interactions`),
and every thread takes the same steps; without, they do not interact.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .engine import EXIT_STATUS, ST_UNRESOLVED, Filament, next_after
from .kernels import control as KC
from .kernels import layout as KL
from .kernels import threads as KT
from .scene import Scene, SceneError

__all__ = ["ThreadSet", "simulate", "check_scene"]

_FAILED = ("blowup", "ill-posed", "singular", "unresolved")


def check_scene(scene: Scene) -> None:
    """The full model's refusals for every thread, before any file is written."""
    from .engine import check_scene as check_one

    for i in range(len(scene.threads)):
        try:
            check_one(scene.thread_scene(i))
        except SceneError as exc:
            top = exc.field.split(".")[0]
            if top in ("thread", "tail", "head"):
                raise SceneError(f"threads[{i}].{exc.field}", exc.problem) from None
            raise
    if scene.contact.on(len(scene.threads)):
        _check_apart(scene)


def _check_apart(scene: Scene) -> None:
    """With contact, no thread may start inside another: the pushes separate threads that
    touch, not threads already through each other.  Checked on the starting centrelines
    (their segments sampled, at the scene's node count)."""
    from scipy.spatial import cKDTree

    from .engine import initial_centreline

    nm = scene.numerics
    lines = []
    for i in range(len(scene.threads)):
        one = scene.thread_scene(i)
        X = initial_centreline(one, nm.nodes, scene.dimensions)
        X3 = np.zeros((len(X), 3))
        X3[:, :X.shape[1]] = X
        w = np.linspace(0.0, 1.0, 8, endpoint=False)
        pts = (X3[:-1, None, :] + w[None, :, None] * np.diff(X3, axis=0)[:, None, :]).reshape(-1, 3)
        lines.append((np.vstack([pts, X3[-1]]), one.thread.radius))
    trees = [cKDTree(p) for p, _ in lines]
    for j in range(1, len(lines)):
        pj, rj = lines[j]
        for i in range(j):
            pi, ri = lines[i]
            D = ri + rj
            d, _ = trees[i].query(pj, distance_upper_bound=D * (1.0 - scene.contact.tolerance))
            if np.isfinite(d).any():
                gap = float(d[np.isfinite(d)].min())
                raise SceneError(f"threads[{j}].thread", f"starts inside threads[{i}] "
                                 f"({scene.thread_names[i]!r}): centrelines {gap:.3g} m apart, "
                                 f"less than their radii's sum {D:.3g} m; move it, or set "
                                 "contact.enabled = false")


class ThreadSet:
    """The threads of a multi-thread scene, stepped together.

    ``threads[k]`` is thread k's :class:`~filament.engine.Filament` (positions, tension,
    diagnostics, frames as for one thread); :meth:`advance` / :meth:`advance_to` step
    every running thread.  A thread whose skeins are all depleted is frozen by
    :meth:`finish` (it keeps its last state while the others go on).
    """

    def __init__(self, scene: Scene):
        if not scene.threads:
            raise ValueError("ThreadSet needs a scene with [[threads]]")
        self.scene = scene
        self.names = scene.thread_names
        self.threads = [Filament(scene.thread_scene(i)) for i in range(len(scene.threads))]
        #: the threads act on each other (an effect of [hydrodynamics] with two threads or more)
        self.interacting = bool(scene.hydrodynamics.effects()) and len(self.threads) > 1
        #: steric contact between the threads and their spheres (kernels/contact.py)
        self.contact = scene.contact.on(len(self.threads))
        #: every thread takes the same steps, one at a time for all
        self.lockstep = self.interacting or self.contact
        for fil in self.threads:
            if not (self.interacting or self.contact):
                break
            N, d = fil.state.X.shape
            fil.others = self.interacting
            fil.contact = self.contact
            fil._work = KL.allocate_work(N, d, nonlocal_sbt=fil.nonlocal_sbt, others=fil.others,
                                         contact=fil.contact)
            fil.par[KL.P_OTHERS] = 1.0 if self.interacting else 0.0
            fil.par[KL.P_CONTACT] = 1.0 if self.contact else 0.0
            fil.par[KL.P_CONTACT_TOL] = scene.contact.tolerance
        self.adaptive = self.threads[0].adaptive
        self.dt = scene.numerics.dt
        first = self.threads[0]
        self.models, self.states, self.works = KT.new_thread_lists(first.model, first.state,
                                                                   first._work)
        for fil in self.threads[1:]:
            KT.append_thread(self.models, self.states, self.works, fil.model, fil.state, fil._work)
        n = len(self.threads)
        self.running = np.ones(n, np.int64)
        self._status = np.zeros(n, np.int64)
        self.clock = np.zeros(KT.N_CLOCK)
        self.clock[KT.C_DTNEXT] = scene.numerics.dt
        #: a thread whose skeins are all depleted stops there (run.stop = "depleted")
        self.freeze = 1 if scene.run.stop == "depleted" else 0
        self._reported: set[int] = set()
        self.status = "running"
        self.message = ""
        self.failed_thread: int | None = None
        self._seen_depletions: set[tuple[int, int]] = set()

    def __len__(self) -> int:
        return len(self.threads)

    # ---- stepping -------------------------------------------------------------------
    @property
    def t(self) -> float:
        return float(self.clock[KT.C_T])

    @property
    def steps(self) -> int:
        return int(self.clock[KT.C_STEPS])

    def advance(self, steps: int) -> str:
        """Up to ``steps`` steps of every running thread; stops early after a step in
        which a skein ran out (``depleted``) or at a failure (``blowup``, ...)."""
        self._check_running()
        if self.adaptive:
            before = self.steps
            st, k = self._drive(self._start_call, 0)
            taken = self.steps - before
            if st == KL.ST_OK and taken < steps:
                st, k = self._drive(lambda n: KT.advance_adaptive_threads(
                    np.inf, n, *self._args(), self._status, self.interacting), int(steps) - taken)
        elif self.lockstep:
            st, k = self._drive(lambda n: KT.advance_interacting_threads(
                np.inf, n, *self._args(), self.freeze, self._status, self.interacting), int(steps))
        else:
            # each thread to the same grid time (a thread whose grid was redrawn on the
            # way catches up with the others)
            t_goal = self.t + int(steps) * self.dt
            st, k = self._drive(lambda n: KT.advance_threads(t_goal, 1 << 62, *self._args(),
                                                             self.freeze), None)
        return self._after(st, k)

    # ---- the grids ------------------------------------------------------------------
    def _replace(self, k: int) -> None:
        fil = self.threads[k]
        KT.replace_thread(self.models, self.states, self.works, k, fil.model, fil.state, fil._work)

    def _drive(self, call, steps):
        """As :meth:`filament.engine.Filament._drive` for the threads: every thread whose
        monitor asks gets its new grid, and the call goes on.  Returns (status, thread)."""
        from .kernels.step import regrid_wanted

        for j, fil in enumerate(self.threads):
            if fil._pending_regrid and self.running[j]:
                if not fil._redraw_for(rejected=False):
                    return ST_UNRESOLVED, j
                self._replace(j)
        left = steps
        while True:
            st, done, k = call(int(left) if left is not None else 1 << 62)
            if not self.adaptive and not self.lockstep:
                self._sync_clock()
            if left is not None:
                left -= done
            if st != KL.ST_REGRID:
                return st, k
            for j, fil in enumerate(self.threads):
                if not self.running[j]:
                    continue
                refused = j == k and fil._step_refused()
                if refused or regrid_wanted(fil.par, fil.state):
                    if not fil._redraw_for(rejected=refused):
                        return ST_UNRESOLVED, j
                    self._replace(j)
            if left is not None and left <= 0:
                return KL.ST_OK, -1

    def _sync_clock(self) -> None:
        """The shared clock of threads stepped in turn: the furthest thread's time."""
        ahead = [f for j, f in enumerate(self.threads) if self.running[j]] or self.threads
        lead = max(ahead, key=lambda f: f.t)
        self.clock[KT.C_T] = lead.t
        self.clock[KT.C_STEPS] = lead.steps

    def advance_to(self, t_stop: float, max_steps: int = 1 << 62) -> str:
        """Step until ``t >= t_stop`` (error control: the last step may pass it, but never
        ``run.t_end``, on which it lands), or an event."""
        self._check_running()
        if self.adaptive:
            st, k = self._drive(self._start_call, 0)
            if st == KL.ST_OK and self.t < t_stop:
                st, k = self._drive(lambda n: KT.advance_adaptive_threads(
                    float(t_stop), n, *self._args(), self._status, self.interacting), int(max_steps))
        elif self.lockstep:
            st, k = self._drive(lambda n: KT.advance_interacting_threads(
                float(t_stop), n, *self._args(), self.freeze, self._status, self.interacting),
                int(max_steps))
        else:
            st, k = self._drive(lambda n: KT.advance_threads(float(t_stop), n, *self._args(),
                                                             self.freeze), int(max_steps))
        return self._after(st, k)

    def warm_up(self) -> None:
        """Compile this run's kernels, or load them from numba's cache (as
        :meth:`filament.engine.Filament.warm_up`)."""
        if self.adaptive:
            KT.advance_adaptive_threads(-np.inf, 0, *self._args(), self._status, self.interacting)
        elif self.lockstep:
            KT.advance_interacting_threads(-np.inf, 0, *self._args(), self.freeze, self._status,
                                           self.interacting)
        else:
            KT.advance_threads(-np.inf, 0, *self._args(), self.freeze)
        self.threads[0].derivatives()

    def _args(self):
        return self.models, self.states, self.works, self.running, self.clock

    def _check_running(self):
        if self.status != "running":
            raise RuntimeError(f"cannot step threads whose status is {self.status!r}")

    def _start_call(self, _steps: int) -> tuple[int, int, int]:
        st, k = self._start_adaptive()
        return st, 0, k

    def _start_adaptive(self) -> tuple[int, int]:
        """The first two steps of an error-controlled run, for all threads at once, judged
        as for one thread (:meth:`filament.engine.Filament._start_adaptive`) by the
        largest of the threads' backward-Euler error estimates."""
        if self.steps > 0:
            return KL.ST_OK, -1
        saved = self.state_dict()
        st, k = KL.ST_OK, -1
        par = self.threads[0].par
        for _ in range(16):
            st, _, k = KT.advance_adaptive_threads(np.inf, 2, *self._args(), self._status,
                                                   self.interacting)
            if st != KL.ST_OK or self.steps < 2:
                return st, k
            err = 0.0
            for j, fil in enumerate(self.threads):
                if not self.running[j]:
                    continue
                x0, x1, x2 = fil.state.Xpp, fil.state.Xp, fil.state.X
                tol = par[KL.P_ATOL] + KC.local_tolerance(float(par[KL.P_RTOL])) * fil.length
                err = max(err, 0.5 * float(np.abs(x2 - 2.0 * x1 + x0).max()) / tol)
            dt = float(self.clock[KT.C_DTPREV])
            if err <= 1.0 or dt <= par[KL.P_DTMIN]:
                return st, k
            self.load_state_dict(saved)
            self.clock[KT.C_DTNEXT] = max(dt * max(0.05, 0.9 / math.sqrt(err)), par[KL.P_DTMIN])
        return st, k

    def _after(self, st: int, k: int) -> str:
        for j, fil in enumerate(self.threads):
            fil._record_birth()
            if self.freeze and self.running[j] and fil.all_depleted:
                self.running[j] = 0    # error control: the kernel returned at the depletion
        if st in (KL.ST_OK, KL.ST_DEPLETED):
            for j, fil in enumerate(self.threads):
                if fil._stop_if_length_lost():
                    st, k = ST_UNRESOLVED, j
                    break
        if st == KL.ST_OK:
            return "running"
        if st == KL.ST_DEPLETED:
            return "depleted"
        fil = self.threads[k]
        if st != ST_UNRESOLVED:
            fil._fail(st)
        self.status = fil.status
        self.failed_thread = k
        self.message = f"thread {self.names[k]!r} (threads[{k}]): {fil.message}"
        return self.status

    def new_depletions(self) -> list[tuple[int, int, float]]:
        """(thread, end, t_dep) of the skeins that ran out since the last call."""
        out = []
        for k, fil in enumerate(self.threads):
            for e in range(2):
                t = float(fil.diag[KL.D_TDEP0 + e])
                if math.isfinite(t) and (k, e) not in self._seen_depletions:
                    self._seen_depletions.add((k, e))
                    out.append((k, e, t))
        return out

    def newly_finished(self) -> list[int]:
        """The threads that stopped (skeins all depleted) since the last call."""
        out = [k for k in range(len(self.threads)) if not self.running[k] and k not in self._reported]
        self._reported.update(out)
        return out

    def finish(self, k: int) -> None:
        """Freeze thread k: it keeps its state while the others go on."""
        self.running[k] = 0

    @property
    def finished(self) -> list[bool]:
        return [not bool(r) for r in self.running]

    @property
    def all_depleted(self) -> bool:
        return all(f.all_depleted for f in self.threads)

    # ---- checkpoints ----------------------------------------------------------------
    def state_dict(self) -> dict:
        out = {"sc": np.array([self.t, float(self.steps)]), "clock": self.clock.copy(),
               "running": self.running.copy()}
        for k, fil in enumerate(self.threads):
            for key, v in fil.state_dict().items():
                out[f"{k}/{key}"] = v
            if self.interacting:
                # the records of its spheres, which the other threads' next step extrapolates
                out[f"{k}/spheres"] = fil._work.ot_sph.copy()
        return out

    def load_state_dict(self, state: dict) -> None:
        self.clock[...] = state["clock"]
        self.running[...] = state["running"]
        for k, fil in enumerate(self.threads):
            prefix = f"{k}/"
            fil.load_state_dict({key[len(prefix):]: v for key, v in state.items()
                                 if key.startswith(prefix) and key != f"{k}/spheres"})
            self._replace(k)   # its arrays may be new (another node count)
            if self.interacting:
                fil._work.ot_sph[...] = state[f"{k}/spheres"]
        # the events up to this state count as reported
        self._seen_depletions = {(k, e) for k, fil in enumerate(self.threads) for e in range(2)
                                 if math.isfinite(fil.diag[KL.D_TDEP0 + e])}
        self._reported = {k for k in range(len(self.threads)) if not self.running[k]}
        self.status = "running"

    # ---- results --------------------------------------------------------------------
    def coupling_note(self) -> str:
        """The progress line's account of the coupling and the contacts so far."""
        out = ""
        c = self.clock
        if self.interacting and c[KT.C_TRIES] > 0:
            out += (f", {c[KT.C_SOLVES] / c[KT.C_TRIES]:.1f} solves/step, GMRES <= "
                    f"{int(c[KT.C_KRYLOV_MAX])}")
        if self.contact:
            out += f", {int(c[KT.C_CONTACTS])} contacts"
        return out

    def thread_summary(self, k: int) -> dict:
        fil = self.threads[k]
        sc = fil.scene
        return {
            "t50": fil.t50, "t_dep": fil.t_dep, "depleted": fil.all_depleted,
            "L_final": fil.length, "Lmax": sc.max_length,
            "max_length_error": fil.max_length_error, "t_final": fil.t, "steps": fil.steps,
            "finished": not bool(self.running[k]),
            "t_dep_per_end": {n: (None if not math.isfinite(fil.diag[KL.D_TDEP0 + e])
                                  else float(fil.diag[KL.D_TDEP0 + e]))
                              for e, n in enumerate(fil.end_names) if sc.ends()[n].kind == "skein"},
            "near_depletion_clamps": int(fil.diag[KL.D_CLAMPS]),
            "explicit_peel_steps": int(fil.diag[KL.D_EXPLICIT]),
            "max_constraint_defect": float(fil.diag[KL.D_DEFECT]),
            "min_tension": float(fil.diag[KL.D_MINT]) if math.isfinite(fil.diag[KL.D_MINT]) else None,
            "effects": fil.effects, **fil.resolution_summary,
            **(self._contact_summary(fil.diag[KL.D_MINGAP_RUN], fil.diag[KL.D_CONTACTS_MAX])
               if self.contact else {}),
        }

    @staticmethod
    def _contact_summary(min_gap: float, most: float) -> dict:
        """The smallest surface gap (m; None when no pair ever came within range) and the
        most pairs in contact at once."""
        return {"min_gap": float(min_gap) if math.isfinite(min_gap) else None,
                "contacts_max": int(most)}


# ----------------------------------------------------------------------------- a run
def _latest(values):
    """The last of the threads' times (None unless every thread has one)."""
    return None if any(v is None for v in values) else max(values)


def simulate(scene: Scene, run_dir, progress) -> dict:
    """Run every thread of ``scene`` to the stop condition; write history, frames,
    checkpoints; return the summary (per thread under ``threads``)."""
    from .output.records import RunIOError

    ts = ThreadSet(scene)
    try:
        return _simulate(ts, scene, run_dir, progress)
    except OSError as exc:
        raise RunIOError(exc, t=ts.t, partial={"t_final": ts.t, "steps": ts.steps}) from exc


def _simulate(ts: ThreadSet, scene: Scene, run_dir, progress) -> dict:
    from .engine import history_columns
    from .output.checkpoint import load_checkpoint, save_checkpoint
    from .output.records import HistoryWriter, named_io

    resume_t = None
    wall_before = 0.0
    events: list[dict] = []   # the checkpoint carries the events up to its state
    if run_dir.resume:
        state, meta = load_checkpoint(run_dir.checkpoint_dir)
        ts.load_state_dict(state)
        resume_t = ts.t
        wall_before = float(meta.get("wall_time_s", 0.0))
        events = list(meta.get("events", []))
        if scene.output.frames and scene.output.every > 0:
            from .output.vtk import check_listed_frames

            check_listed_frames(run_dir.path, resume_t)   # refused before history.csv is cut back
    history = HistoryWriter(run_dir.path / "history.csv", ["thread"] + history_columns(ts.threads[0]),
                            resume_at=resume_t)
    frames = None
    if scene.output.frames and scene.output.every > 0:
        from .output.vtk import ThreadFrameSeries

        frames = ThreadFrameSeries(run_dir.path, ts.names, fsync=False, resume_at=resume_t)
        if scene.output.flow and resume_t is None:
            from .engine import _write_flow
            _write_flow(ts.threads[0], run_dir)
    compile_s = progress.warm_up(ts.warm_up)
    start = time.perf_counter()

    def views(t=None):
        """Each thread at time t (dense output of the running ones), or as it is."""
        if t is None:
            return ts.threads
        return [fil.at(t) if ts.running[k] else fil for k, fil in enumerate(ts.threads)]

    def rows(fils, which=None):
        for k in (range(len(fils)) if which is None else which):
            history.write_row([ts.names[k], *fils[k].diagnostics().values()])

    def running_rows(fils):
        rows(fils, [k for k in range(len(fils)) if ts.running[k]])

    def write_frame(fils):
        if frames is None:
            return
        history.flush()
        with named_io(frames.frames_dir):
            frames.write([f.frame() for f in fils])

    def checkpoint():
        history.flush(durable=True)
        if frames is not None:
            frames.flush()
        save_checkpoint(run_dir.checkpoint_dir, ts.state_dict(),
                        {"wall_time_s": wall_before + time.perf_counter() - start, "events": events})

    def depletions() -> list[int]:
        """Record the depletions since the last call; the threads that have stopped."""
        for k, e, t_dep in sorted(ts.new_depletions(), key=lambda x: x[2]):
            events.append({"t": t_dep, "event": "depleted", "thread": ts.names[k],
                           "end": ts.threads[k].end_names[e]})
        return ts.newly_finished()

    if resume_t is None:
        rows(ts.threads)
        write_frame(ts.threads)
    if resume_t is not None and not ts.running.any():
        status, reason = "depleted", "all skeins depleted"   # it had finished
    elif resume_t is not None and ts.t >= scene.run.t_end * (1 - 1e-12):
        status, reason = "running", "reached run.t_end"
    elif ts.adaptive:
        status, reason = _run_adaptive(ts, scene, views, rows, running_rows, write_frame,
                                       checkpoint, depletions, progress)
    else:
        status, reason = _run_fixed(ts, scene, rows, running_rows, write_frame, checkpoint,
                                    depletions, progress)
    history.close()
    if frames is not None:
        frames.close()
    exit_status = EXIT_STATUS.get(status, 0)
    per = {name: ts.thread_summary(k) for k, name in enumerate(ts.names)}
    if ts.failed_thread is not None:
        per[ts.names[ts.failed_thread]]["status"] = status
    problems = {}
    for k, name in enumerate(ts.names):
        per[name].setdefault("status", "completed")
        problem = ts.threads[k].resolution_problem()
        per[name]["resolved"] = not problem
        if problem:
            problems[k] = problem
            if per[name]["status"] == "completed":
                per[name]["status"] = "unresolved"
    if problems and not exit_status:
        # a run is reported as done only when every thread was resolved
        k = min(problems)
        status, exit_status = "unresolved", EXIT_STATUS["unresolved"]
        reason = f"thread {ts.names[k]!r} (threads[{k}]): {problems[k]}"
    res = [ts.threads[k].resolution_summary for k in range(len(ts))]
    sc = ts.clock
    return {
        "resolved": not problems, "nodes_min": min(r["nodes_min"] for r in res),
        "nodes_max": max(r["nodes_max"] for r in res),
        "max_turn_angle": max(r["max_turn_angle"] for r in res),
        "regrids": sum(r["regrids"] for r in res), "max_turn": res[0]["max_turn"],
        "t_dep": _latest([p["t_dep"] for p in per.values()]),
        "t50": _latest([p["t50"] for p in per.values()]),
        "L_final": float(sum(p["L_final"] for p in per.values())),
        "Lmax": float(sum(p["Lmax"] for p in per.values())),
        "depleted": ts.all_depleted, "steps": ts.steps,
        "max_length_error": float(max(p["max_length_error"] for p in per.values())),
        "effects": scene.effects(), "wall_time_s": wall_before, "compile_time_s": compile_s,
        "t_final": ts.t,
        "exit_status": exit_status, "stop_reason": reason,
        "status": status if exit_status else "completed",
        "nodes": scene.numerics.nodes, "dt": scene.numerics.dt,
        "integrator": scene.numerics.integrator, "dimensions": scene.dimensions,
        "events": events, "rtol": scene.numerics.rtol,
        "rejected_steps": int(sc[KT.C_REJECTED]) if ts.adaptive else 0,
        "dt_min": float(sc[KT.C_DTLO]) if ts.adaptive else scene.numerics.dt,
        "dt_max": float(sc[KT.C_DTHI]) if ts.adaptive else scene.numerics.dt,
        "thread_count": len(ts), "threads": per,
        "coupling_solves_per_step": (float(sc[KT.C_SOLVES]) / float(sc[KT.C_TRIES])
                                     if ts.interacting and sc[KT.C_TRIES] > 0 else None),
        "gmres_iterations_max": int(sc[KT.C_KRYLOV_MAX]) if ts.interacting else None,
        **(ts._contact_summary(min(f.diag[KL.D_MINGAP_RUN] for f in ts.threads),
                               sc[KT.C_CONTACTS_MAX]) if ts.contact else {}),
    }


def _settle(ts, status, rows, running_rows, write_frame, checkpoint, depletions) -> bool:
    """After an advance: on a failure write the last good rows, frame and checkpoint and
    return True; after a depletion write each finished thread's last row, at its
    depletion, and let the others run on."""
    if status in _FAILED:
        running_rows(ts.threads)
        write_frame(ts.threads)
        checkpoint()
        return True
    if status == "depleted":
        done = depletions()
        if done:
            rows(ts.threads, done)
        ts.status = "running"
    return False


def _run_fixed(ts, scene, rows, running_rows, write_frame, checkpoint, depletions, progress):
    dt = scene.numerics.dt
    n_end = int(math.ceil(scene.run.t_end / dt - 1e-9))

    def every_steps(interval: float) -> int:
        return max(1, int(round(interval / dt))) if interval > 0 else 0

    frame_steps = every_steps(scene.output.every) if scene.output.frames else 0
    hist_steps = every_steps(scene.output.history_every) or (frame_steps or 1)
    ckpt_steps = every_steps(scene.numerics.checkpoint_every) or (10 * frame_steps or max(1, n_end // 20))
    while ts.steps < n_end and ts.running.any():
        s = ts.steps
        target = min([n_end] + [(s // k + 1) * k for k in (frame_steps, hist_steps, ckpt_steps) if k])
        status = ts.advance(target - s)
        s = ts.steps
        if _settle(ts, status, rows, running_rows, write_frame, checkpoint, depletions):
            return status, ts.message
        last = s >= n_end or not ts.running.any()
        if hist_steps and s % hist_steps == 0 or last:
            running_rows(ts.threads)
        if frame_steps and s % frame_steps == 0 or last:
            write_frame(ts.threads)
        if progress.stopping or ckpt_steps and s % ckpt_steps == 0 or last:
            checkpoint()
        progress.update(ts.t, f"{int(ts.running.sum())}/{len(ts)} threads running, "
                              f"N<={max(f.nodes for f in ts.threads)}{ts.coupling_note()}")
    if not ts.running.any():
        return "depleted", "all skeins depleted"
    return "running", "reached run.t_end"


def _run_adaptive(ts, scene, views, rows, running_rows, write_frame, checkpoint, depletions,
                  progress):
    """Error-controlled steps: rows and frames at their exact times by each running
    thread's dense output (:meth:`filament.engine.Filament.at`)."""
    t_end = scene.run.t_end
    frame_dt = scene.output.every if scene.output.frames and scene.output.every > 0 else 0.0
    row_dt = scene.output.history_every if scene.output.history_every > 0 else frame_dt
    ckpt_dt = scene.numerics.checkpoint_every if scene.numerics.checkpoint_every > 0 else (
        10 * frame_dt if frame_dt else t_end / 20)

    t0 = ts.t   # 0, or the time of the checkpoint resumed from
    t_row, t_frame, t_ckpt = next_after(t0, row_dt), next_after(t0, frame_dt), next_after(t0, ckpt_dt)
    while True:
        target = min(t_end, t_row, t_frame, t_ckpt)
        status = ts.advance_to(target)
        while True:
            nxt = min(t_row, t_frame)
            if nxt > ts.t or nxt > t_end:
                break
            fils = views(nxt)
            if t_row <= nxt or row_dt <= 0:
                running_rows(fils)
            if t_row <= nxt:
                t_row = next_after(t_row, row_dt)
            if t_frame <= nxt:
                write_frame(fils)
                t_frame = next_after(t_frame, frame_dt)
        if row_dt <= 0:
            running_rows(ts.threads)
        if _settle(ts, status, rows, running_rows, write_frame, checkpoint, depletions):
            return status, ts.message
        all_done = not ts.running.any()
        done = ts.t >= t_end * (1 - 1e-12) or all_done
        if done:
            running_rows(ts.threads)
            write_frame(ts.threads)
        if progress.stopping or ts.t >= t_ckpt or done:
            t_ckpt = next_after(ts.t, ckpt_dt)
            checkpoint()
        progress.update(min(ts.t, t_end), f"{int(ts.running.sum())}/{len(ts)} threads running "
                                          f"dt={ts.clock[KT.C_DTPREV]:.2e} s{ts.coupling_note()}")
        if all_done:
            return "depleted", "all skeins depleted"
        if done:
            return "running", "reached run.t_end"
