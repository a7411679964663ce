"""``filament bench NAME``: benchmarks print tables; they never assert.

Each benchmark is a module ``filament.benchmarks.NAME`` with ``main(argv) -> int``.
"""
from __future__ import annotations

import argparse
import importlib

BENCHMARKS = {
    "reduced": "one reduced case end to end and the whole Fig. 8 grid",
    "speed": "node-steps per second of the filament engine versus N",
    "profile": "where one step spends its time (the step kernel cut after each section)",
    "accuracy": "work-precision: error versus wall time over nodes, dt and integrator",
    "adaptive": "error-controlled steps: achieved error, steps and CPU time for rtol 1e-3 .. 1e-6",
    "frames": "cost of writing a VTK frame relative to a time step",
    "startup": "cold and warm start of a small scene",
    "stability": "the hard cases of docs/stability.md, measured",
    "convergence": "the convergence tables of docs/validation.md",
    "ensemble": "ensemble members per second on 1 and 2 workers (case C size, both models)",
    "hydrodynamics": "ms per step of each [hydrodynamics] effect against local drag (N = 64 and 256)",
    "nonlocal_sbt": "the nonlocal operator in the step: its floor, its effect's convergence, its cost",
    "threads": "many threads in one scene (one compiled step) against one thread's cost",
    "interactions": "threads acting on each other: the exchange of their flows and the coupled step",
    "stiff_start": "the first stiff steps (start-up drift) and the time order on curved threads at the hagfish stiffness",
    "tolerance": "rtol against the delivered error through depletion (tilted case C, rtol 1e-3 .. 1e-8) and over a long run (--long)",
    "stokeslet": "the Stokeslet sum over 1e3..1e6 points, direct against FMM (fmm3dpy), and their crossover",
    "contact": "threads up close: GMRES iterations of close threads' coupling, the squeezed pair's gap, the 100-skein network's wall time",
    "resolution": "the node count following the thread: mixing members with refinement on and off, the paper's cases",
}


def add_arguments(p) -> None:
    p.add_argument("name", choices=sorted(BENCHMARKS), help="; ".join(f"{k}: {v}" for k, v in BENCHMARKS.items()))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options of that benchmark")


def main(args) -> int:
    module = importlib.import_module(f"filament.benchmarks.{args.name}")
    return int(module.main(args.rest) or 0)
