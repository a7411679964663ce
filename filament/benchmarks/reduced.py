"""``filament bench reduced``: the reduced model's cost (prints a table, asserts nothing).

* one case end to end: ``run_scene`` of a paper scene into a temporary directory
  (quadrature for t50/t_dep, ODE for the history rows, files written);
* the whole Fig. depletiontime_all grid (4 cases x 6 m x 40 P) with the vectorised
  Gauss-Legendre t50 (:func:`filament.reduced.grid.t50_gauss`), single process;
* with ``--check``: the same grid by adaptive quadrature (the reference, in processes)
  and the largest relative difference.
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from ..bundled import bundled_root


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench reduced")
    p.add_argument("--scene", default=str(bundled_root() / "scenarios/paper/pinned_skein.toml"))
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--check", action="store_true", help="also compute the grid by quadrature and compare")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = p.parse_args(argv)

    from ..reduced.grid import PAPER_EXPONENTS, PAPER_FORCE_RATIOS, paper_cases, t50_gauss
    from ..reduced.times import unravel_times
    from ..runner import run_scene
    from ..scene import load_scene

    scene = load_scene(args.scene)
    P = np.asarray(PAPER_FORCE_RATIOS)
    m = np.asarray(PAPER_EXPONENTS)
    cases = paper_cases()

    def one_run():
        with tempfile.TemporaryDirectory() as d:
            run_scene(scene, Path(d) / "run", force=True, quiet=True)

    def grid():
        return np.array([t50_gauss(c, P[None, :], m[:, None]) for c in cases])

    one_run()  # warm: imports, numba cache
    G = grid()
    rows = [
        (f"one case end to end ({scene.name}, run_scene)", _best(one_run, args.repeat)),
        (f"one case t50 + t_dep by quadrature ({scene.name})",
         _best(lambda: unravel_times(cases[1]), args.repeat)),
        (f"grid {len(cases)} cases x {len(m)} m x {len(P)} P, vectorised Gauss-Legendre",
         _best(grid, args.repeat)),
    ]
    print(f"machine: {_cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"{'what':<72} {'wall (s)':>10}")
    for what, sec in rows:
        print(f"{what:<72} {sec:>10.4f}")
    if args.check:
        from ..studies.figures import quad_grid
        t = time.perf_counter()
        Q = quad_grid(jobs=args.jobs, quiet=True)
        tq = time.perf_counter() - t
        fin = np.isfinite(Q) & np.isfinite(G)
        err = float(np.max(np.abs(G[fin] - Q[fin]) / Q[fin]))
        agree = int(np.sum(np.isfinite(Q) == np.isfinite(G)))
        print(f"{'grid by adaptive quadrature (' + str(args.jobs) + ' processes)':<72} {tq:>10.4f}")
        print(f"Gauss-Legendre vs quadrature: max relative difference {err:.2e}; "
              f"reached/not-reached agree in {agree}/{G.size} entries")
    return 0
