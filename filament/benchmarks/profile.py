"""``filament bench profile``: where one step of the engine spends its time.

The step (:func:`filament.kernels.step.solve_step`, then
:func:`~filament.kernels.step.commit_step`) is a short function calling named phases.
This benchmark times every phase in a compiled loop of its own, on the state of the
speed benchmark's scene (mid-run, so the state is a real one), and prints ns per node
for each next to the whole step (process CPU time, best of five batches; the host's
load comes in bursts, so every case is profiled ``--rounds`` times, one round after
the other, and each entry is its best).

The phases are compiled into their caller, in the step as in these loops, so what is
timed is the phase's own work, with no call in between.  The rows that ``assemble``
writes are the end rows; the solve builds the other rows as it sweeps
(the compiled core), and it destroys the system, so its loop writes the end rows again
before each solve and that time is taken off.  The row ``remainder`` is what the
phases leave of the whole step: its bookkeeping (the BDF coefficients, the end slots,
the loop's decisions, the stored thread), its one call (``solve_step``'s), and what a
phase loses to the others' data in the caches, which a loop of one phase does not see
(a few ns per node at N = 1024; it can come out negative by as much where a loop of
one phase runs slower than the same phase in the step).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from numba import njit

from ..engine import Filament
from ..kernels import layout as KL
from ..kernels import step as S
from ..kernels.cache import drop_stale_caches, kernel_sources
from ..kernels.ends import end_row
from ..laws import slenderness, thread_drag
from .speed import bench_scene, best_cpu_seconds, machine

# the loops below inline the kernels' phases: their cache is stale whenever a kernel is
drop_stale_caches(kernel_sources() + [Path(__file__).resolve()], owners=[Path(__file__).resolve()])

#: the phases of one step, in the order the step calls them
PHASES = ("extrapolate_with_history", "extrapolate_ends", "drag_coefficients", "geometry",
          "flow_at_shape", "frozen_coefficients", "assemble", "solve_coupled", "peel_speeds",
          "combine", "segment_extremes", "check_new_state", "commit")


# ---- one compiled loop per phase, with the arguments the step gives it; each returns a
# sum of what the phase returns, so that the compiler cannot drop a call whose result
# is unused
@njit(cache=True)
def _extrapolate_with_history(st, wk, idt, repeats):
    for _ in range(repeats):
        S.extrapolate_with_history(st, wk, False, 2.0, 1.0, idt, 2.0, 0.5)
    return 0.0


@njit(cache=True)
def _extrapolate_ends(par, st, es, dt, repeats):
    acc = 0.0
    for _ in range(repeats):
        h_c, h_t, h_h = S.extrapolate_ends(par, st, es, False, dt, 1.0, 2.0, 1.0, False)
        acc += h_c
    return acc


@njit(cache=True)
def _drag_coefficients(par, st, es, h, repeats):
    acc = 0.0
    for _ in range(repeats):
        eta, iso, anis = S.drag_coefficients(par, st.code, es, h, st.X.shape[0])
        acc += eta
    return acc


@njit(cache=True)
def _geometry(wk, repeats):
    for _ in range(repeats):
        S.geometry(wk)
    return 0.0


@njit(cache=True)
def _flow_at_shape(m, wk, t, repeats):
    for _ in range(repeats):
        S.flow_at_shape(m, wk, t)
    return 0.0


@njit(cache=True)
def _frozen_coefficients(m, st, wk, iso, repeats):
    for _ in range(repeats):
        S.frozen_coefficients(m, st, wk, False, 2.0, 1.0, iso, False)
    return 0.0


@njit(cache=True)
def _assemble(m, st, wk, c0, eta, iso, anis, h, repeats):
    for _ in range(repeats):
        S.assemble(m, st, wk, c0, eta, iso, anis, h, h, 0.0, 0.0)
    return 0.0


@njit(cache=True)
def _solve_coupled(m, st, wk, c0, eta, iso, anis, h, repeats):
    """The solve, after the system is assembled again (the solve destroys it): the
    assembly's own time is taken off by the caller."""
    acc = 0.0
    for _ in range(repeats):
        S.assemble(m, st, wk, c0, eta, iso, anis, h, h, 0.0, 0.0)
        acc += S.solve_coupled(m, wk, st.code, c0, eta, iso, anis, h, h, 0.0, 0.0)
    return acc


@njit(cache=True)
def _peel_speeds(par, st, wk, eta, repeats):
    acc = 0.0
    for _ in range(repeats):
        acc += S.peel_speeds(par, st, wk, wk.ends, eta)
    return acc


@njit(cache=True)
def _combine(st, wk, repeats):
    es = wk.ends
    for _ in range(repeats):
        S.combine(wk, st.code, es[KL.E_V], es[KL.E_V + 1])
    return 0.0


@njit(cache=True)
def _segment_extremes(wk, repeats):
    acc = 0.0
    for _ in range(repeats):
        smin, smax = S.segment_extremes(wk.Xnew)
        acc += smin + smax
    return acc


@njit(cache=True)
def _check_new_state(par, st, wk, eta, h, repeats):
    acc = 0
    for _ in range(repeats):
        acc += S.check_new_state(par, st, wk, eta, h, 0.0)
    return acc


@njit(cache=True)
def _commit(m, st, wk, eta, h, c0, repeats):
    """The commit, again and again: each moves the same new shape in, so the state stays
    finite (it is not the run's any more: the commit is timed last)."""
    for _ in range(repeats):
        S.commit(m, st, wk, False, eta, h, KL.ST_OK, c0, 2.0, 0.5, 1.0)
    return 0.0


def _phase_loops(f: Filament):
    """A callable per phase, ``loop(repeats)``, with the arguments the step gives it
    (frozen at this state)."""
    m, st, wk = f.model, f.state, f._work
    N, d = st.X.shape
    par = m.par
    es = wk.ends
    dt = par[KL.P_DT]
    h = f.length / (N - 1)
    delta = slenderness(par[KL.P_R], f.length)
    eta = thread_drag(par[KL.P_MU], delta)
    iso, anis = 1.0 + 2.0 * delta, 1.0 - 2.0 * delta
    c0 = 1.5 / dt
    # a step solved but not committed leaves the workspace as the phases find it
    S.solve_step(m, st, wk)
    S.assemble(m, st, wk, c0, eta, iso, anis, h, h, 0.0, 0.0)
    t = float(st.sc[KL.S_T])
    return {
        "extrapolate_with_history": lambda r: _extrapolate_with_history(st, wk, 1.0 / dt, r),
        "extrapolate_ends": lambda r: _extrapolate_ends(par, st, es, dt, r),
        "drag_coefficients": lambda r: _drag_coefficients(par, st, es, h, r),
        "geometry": lambda r: _geometry(wk, r),
        "flow_at_shape": lambda r: _flow_at_shape(m, wk, t, r),
        "frozen_coefficients": lambda r: _frozen_coefficients(m, st, wk, iso, r),
        "assemble": lambda r: _assemble(m, st, wk, c0, eta, iso, anis, h, r),
        "solve_coupled": lambda r: _solve_coupled(m, st, wk, c0, eta, iso, anis, h, r),
        "peel_speeds": lambda r: _peel_speeds(par, st, wk, eta, r),
        "combine": lambda r: _combine(st, wk, r),
        "segment_extremes": lambda r: _segment_extremes(wk, r),
        "check_new_state": lambda r: _check_new_state(par, st, wk, eta, h, r),
        "commit": lambda r: _commit(m, st, wk, eta, h, c0, r),
    }


def _per_call(loop, repeats: int) -> float:
    """CPU seconds per call of the phase: the best of five batches of ``repeats``."""
    loop(1)
    return best_cpu_seconds(lambda: loop(repeats), 1, 5) / repeats


def profile(nodes: int, *, bending: bool, dims: int) -> dict:
    """ns per node of each phase, the whole step and the remainder."""
    f = Filament(bench_scene(nodes, bending=bending, skein=True, dims=dims))
    f.advance(20)
    repeats = max(50, int(2e6 / nodes))
    loops = _phase_loops(f)
    out = {name: _per_call(loops[name], repeats) for name in PHASES}
    out["solve_coupled"] -= out["assemble"]
    g = Filament(bench_scene(nodes, bending=bending, skein=True, dims=dims))
    g.advance(20)
    steps = max(20, int(2e5 / nodes))
    out["whole step"] = best_cpu_seconds(lambda: g.advance(steps), 1, 5) / steps
    out["remainder"] = out["whole step"] - sum(out[p] for p in PHASES)
    return {k: v / nodes * 1e9 for k, v in out.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench profile", description=__doc__.splitlines()[0])
    p.add_argument("--nodes", type=int, nargs="+", default=[64, 1024, 4096])
    p.add_argument("--rounds", type=int, default=3,
                   help="profile every case this many times and print each entry's best")
    args = p.parse_args(argv)
    print(f"machine: {machine()}; each entry the best of {args.rounds} rounds")
    print()
    cases = [(dims, bending) for dims in (2, 3) for bending in (False, True)]
    rows = {case: {n: [] for n in args.nodes} for case in cases}
    for _ in range(args.rounds):   # the rounds one after the other, every case in each
        for dims, bending in cases:
            for n in args.nodes:
                rows[(dims, bending)][n].append(profile(n, bending=bending, dims=dims))
    for dims, bending in cases:
        best = {}
        for n, runs in rows[(dims, bending)].items():
            b = {k: min(r[k] for r in runs) for k in runs[0]}
            b["remainder"] = b["whole step"] - sum(b[p] for p in PHASES)
            best[n] = b
        print(f"**{dims}-D, {'with' if bending else 'without'} bending, a free skein** (ns per node per step)")
        print()
        print("| phase | " + " | ".join(f"N = {n}" for n in args.nodes) + " |")
        print("|---|" + "---:|" * len(args.nodes))
        for name in PHASES + ("remainder", "whole step"):
            print(f"| {name} | " + " | ".join(f"{best[n][name]:.1f}" for n in args.nodes) + " |")
        print()
    return 0
