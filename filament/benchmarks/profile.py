"""``filament bench profile``: where one step of the engine spends its time.

The step (:func:`filament.kernels.step.step`) is a short function calling named
phases, each a compiled function of its own.  This benchmark calls every phase
directly, many times, on the state of the speed benchmark's scene (mid-run, so
the state is a real one), and prints ns per node for each next to the whole step
(process CPU time, best of five batches, as ``bench speed``: other load on a shared
machine inflates it less than wall time).
The assembly's rows are also timed one by one (indented rows; they are part of
``assemble``).  The rows of nodes 2 .. N-4 are assembled by ``solve_coupled`` as it
eliminates them, so their cost is in that phase; ``assemble`` writes the others.  Each phase called from Python also pays a few us of call overhead
(unpacking the state's and workspace's tuples), which the compiled step does not, so
at small N the phases add up to more than the whole step; the step's own bookkeeping
(the BDF coefficients, the end slots, the loop's decisions) is not timed apart.
"""
from __future__ import annotations

import argparse
import time

from ..engine import Filament
from ..kernels import layout as KL
from ..kernels import step as S
from ..kernels.constraint import constraint_rows
from ..kernels.ends import end_row
from ..kernels.motion import node_rows
from ..laws import slenderness, thread_drag
from .speed import bench_scene, best_cpu_seconds, machine

#: the phases of one step, in the order the step calls them; the sub-phases of the
#: assembly are timed on their own too (each row is a function the step runs)
PHASES = ("extrapolate_with_history", "extrapolate_ends", "drag_coefficients", "geometry",
          "flow_at_shape", "frozen_coefficients", "assemble", "solve_coupled", "peel_speeds",
          "combine", "segment_extremes", "check_new_state", "commit")
SUBPHASES = {"assemble": ("node_rows", "end_row", "constraint_rows")}


def _phase_calls(f: Filament):
    """A callable per phase, with the arguments the step gives it (frozen at this state)."""
    m, st, wk = f.model, f.state, f._work
    N, d = st.X.shape
    par = m.par
    es = wk.ends
    dt = par[KL.P_DT]
    h = f.length / (N - 1)
    delta = slenderness(par[KL.P_R], f.length)
    eta = thread_drag(par[KL.P_MU], delta)
    iso, anis = 1.0 + 2.0 * delta, 1.0 - 2.0 * delta
    Ebar = par[KL.P_E] / eta
    c0 = 1.5 / dt
    S.assemble(m, st, wk, c0, eta, iso, anis, h, h, 0.0, 0.0, False)
    blk_ready, rhs_ready = wk.blk.copy(), wk.rhs.copy()

    def solve():
        wk.blk[...] = blk_ready
        wk.rhs[...] = rhs_ready
        S.solve_coupled(m, wk, st.code, N, c0, eta, iso, anis, h, h, 0.0, 0.0)

    def copy_only():
        wk.blk[...] = blk_ready
        wk.rhs[...] = rhs_ready

    state_copy = {k: getattr(st, k).copy() for k in KL.STATE_FIELDS}
    diag = st.diag.copy()

    def commit():
        S.commit(m, st, wk, False, eta, h, KL.ST_OK, c0, 2.0, 0.5, 1.0)
        for k, v in state_copy.items():
            getattr(st, k)[...] = v

    def check():
        S.check_new_state(par, st, wk, eta, h, 0.0)
        st.diag[...] = diag

    return {
        "extrapolate_with_history": lambda: S.extrapolate_with_history(st, wk, False, 2.0, 1.0,
                                                                       1.0 / dt, 2.0, 0.5),
        "extrapolate_ends": lambda: S.extrapolate_ends(par, st, es, False, dt, 1.0, 2.0, 1.0,
                                                       False),
        "drag_coefficients": lambda: S.drag_coefficients(par, st.code, es, h, N),
        "geometry": lambda: S.geometry(wk),
        "flow_at_shape": lambda: S.flow_at_shape(m, wk, float(st.sc[KL.S_T])),
        "frozen_coefficients": lambda: S.frozen_coefficients(m, st, wk, False, 2.0, 1.0, iso,
                                                             False),
        "assemble": lambda: S.assemble(m, st, wk, c0, eta, iso, anis, h, h, 0.0, 0.0, False),
        "node_rows": lambda: node_rows(wk.seg, wk.tang, wk.stiff, wk.wstar, m.sigma, wk.hist,
                                       wk.u3, wk.blk, wk.rhs, c0, Ebar, iso, anis, h, wk.stencil,
                                       h, 0.0, 0.0, *S.interior_rows(wk.blk, N)),
        "end_row": lambda: [end_row(e, int(es[KL.E_KIND + e]), wk.seg, wk.tang, wk.hist, wk.u3,
                                    st.pin, wk.blk, wk.rhs, c0, Ebar, iso, anis, h, eta,
                                    es[KL.E_ZETA + e], es[KL.E_TCORR + e], es[KL.E_KFREE + e])
                              for e in range(2)],
        "constraint_rows": lambda: [constraint_rows(wk.seg, wk.blk, wk.rhs, h, h, 0.0, 0.0, i, i)
                                    for i in (0, N - 1)],
        "solve_coupled": solve,
        "peel_speeds": lambda: S.peel_speeds(par, st, wk, es, eta),
        "combine": lambda: S.combine(wk, es[KL.E_V], es[KL.E_V + 1]),
        "segment_extremes": lambda: S.segment_extremes(wk.Xnew),
        "check_new_state": check,
        "commit": commit,
        "_copy": copy_only,
    }


def _best(fn, repeats: int) -> float:
    fn()
    return best_cpu_seconds(fn, repeats, 5)


def profile(nodes: int, *, bending: bool, dims: int) -> dict:
    f = Filament(bench_scene(nodes, bending=bending, skein=True, dims=dims))
    f.advance(20)
    repeats = max(20, int(2e5 / nodes))
    calls = _phase_calls(f)
    names = [n for p in PHASES for n in (p,) + SUBPHASES.get(p, ())]
    out = {name: _best(calls[name], repeats) / nodes * 1e9 for name in names}
    out["solve_coupled"] -= _best(calls["_copy"], repeats) / nodes * 1e9
    g = Filament(bench_scene(nodes, bending=bending, skein=True, dims=dims))
    g.advance(20)
    t0 = time.process_time()
    g.advance(repeats)
    out["whole step"] = (time.process_time() - t0) / repeats / nodes * 1e9
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench profile", description=__doc__.splitlines()[0])
    p.add_argument("--nodes", type=int, nargs="+", default=[1024, 4096])
    args = p.parse_args(argv)
    print(f"machine: {machine()}")
    print()
    for dims in (2, 3):
        for bending in (False, True):
            rows = {n: profile(n, bending=bending, dims=dims) for n in args.nodes}
            print(f"**{dims}-D, {'with' if bending else 'without'} bending, a free skein** (ns per node per step)")
            print()
            print("| phase | " + " | ".join(f"N = {n}" for n in args.nodes) + " |")
            print("|---|" + "---:|" * len(args.nodes))
            for name in PHASES + ("whole step",):
                print(f"| {name} | " + " | ".join(f"{rows[n][name]:.1f}" for n in args.nodes) + " |")
                for sub in SUBPHASES.get(name, ()):
                    print(f"| - {sub} | " + " | ".join(f"{rows[n][sub]:.1f}" for n in args.nodes)
                          + " |")
            print()
    return 0
