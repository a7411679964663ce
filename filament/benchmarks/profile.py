"""``filament bench profile``: where one step of the engine spends its time.

The step kernel is one compiled function, which sampling profilers cannot see
inside.  This benchmark compiles copies of ``filament/kernels/step.py`` that return
early after each section (the copies live in a temporary directory and are not
cached) and times them on the state of the speed benchmark's scene; the difference
between consecutive cuts is the cost of a section.  Prints ns per node.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

from ..engine import Filament
from .speed import bench_scene, machine

STEP_SOURCE = Path(__file__).resolve().parents[1] / "kernels" / "step.py"

#: (section that ends at the cut, text of the line the cut is placed at, before it?)
CUTS = (
    ("finiteness check, extrapolation, x_s .. x_ssss", "        shape_derivatives(Xs, h, W,", False),
    ("flow (u and grad u at every node)", "        # ---- 2. tension", True),
    ("tension rows + tridiagonal solve", "        tridiagonal_solve(tri_l[:n_in]", False),
    ("end conditions, peel roots, stored thread", "        # ---- 4. implicit position solve", True),
    ("position right-hand side and matrix rows", "            # condense the end nodes", True),
    ("end condensation, solve, copy", "    # ---- 5. projection", True),
    ("length defect (and projection if on)", "    # ---- 6. commit", True),
    ("commit, length error", None, False),
)


def cut_source(k: int) -> str:
    """step.py with an early (successful) return at cut k; the last cut is the whole step."""
    src = STEP_SOURCE.read_text()
    src = (src.replace("from ..reduced.peel", "from filament.reduced.peel")
              .replace("from .banded", "from filament.kernels.banded")
              .replace("from .flow", "from filament.kernels.flow")
              .replace("from .cache", "from filament.kernels.cache")
              .replace("from . import banded, flow", "from filament.kernels import banded, flow")
              .replace("from ..reduced import peel", "from filament.reduced import peel")
              .replace("cache=True, ", ""))
    src = src.replace("\n_drop_stale_caches()\n", "\n")
    marker, before = CUTS[k][1], CUTS[k][2]
    if marker is None:
        return src
    lines = src.split("\n")
    hits = [i for i, ln in enumerate(lines) if ln.startswith(marker)]
    if len(hits) != 1:
        raise RuntimeError(f"profile cut {k}: {marker.strip()!r} found {len(hits)} times in step.py")
    i = hits[0]
    indent = lines[i][:len(lines[i]) - len(lines[i].lstrip())]
    # a condition the compiler cannot fold keeps the code after the cut well-formed
    ret = f"{indent}if par[0] > -1.0:\n{indent}    return ST_OK"
    if before:
        lines.insert(i, ret)
    else:
        j = i
        while lines[j].rstrip().endswith(",") or lines[j].count("(") > lines[j].count(")"):
            j += 1   # the call may continue on the next lines
        lines.insert(j + 1, ret)
    return "\n".join(lines)


def time_cut(step, fil: Filament, steps: int, repeats: int) -> float:
    @njit
    def loop(n, args):
        for _ in range(n):
            step(*args)

    def fresh():
        return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in fil._args())

    loop(2, fresh())
    best = float("inf")
    for _ in range(repeats):
        args = fresh()
        t0 = time.process_time()
        loop(steps, args)
        best = min(best, time.process_time() - t0)
    return best / steps


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench profile", description=__doc__.splitlines()[0])
    p.add_argument("--nodes", default="1024,16384", help="comma-separated N")
    p.add_argument("--dims", type=int, default=3, choices=(2, 3))
    p.add_argument("--no-bending", action="store_true", help="E = 0 (the matrix-row cut is then skipped)")
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.nodes.split(",")]
    bending = not args.no_bending
    print(f"machine: {machine()}; one core; process CPU time, best of 5")
    print(f"scene: the speed benchmark's, {args.dims}-D, bending {'yes' if bending else 'no'}, "
          "free skein at the head; ns per node per step")
    print()
    per = {}
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, tmp)
        try:
            for k in range(len(CUTS)):
                name = f"_step_cut{k}"
                path = Path(tmp) / f"{name}.py"
                path.write_text(cut_source(k))
                spec = importlib.util.spec_from_file_location(name, path)
                mod = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(mod)
                for n in sizes:
                    fil = Filament(bench_scene(n, bending=bending, skein=True, dims=args.dims))
                    fil.advance(3)
                    per[k, n] = 1e9 * time_cut(mod.step, fil, max(10, int(2e6 / n)), 5) / n
                print(f"  cut {k + 1}/{len(CUTS)} timed", file=sys.stderr, flush=True)
        finally:
            sys.path.remove(tmp)
    print("| section | " + " | ".join(f"N = {n}" for n in sizes) + " |")
    print("|---|" + "---:|" * len(sizes))
    for k, (label, _, _) in enumerate(CUTS):
        cells = [max(per[k, n] - (per[k - 1, n] if k else 0.0), 0.0) for n in sizes]
        print(f"| {label} | " + " | ".join(f"{c:.1f}" for c in cells) + " |")
    print("| **whole step** | " + " | ".join(f"**{per[len(CUTS) - 1, n]:.1f}**" for n in sizes) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
