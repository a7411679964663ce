"""``filament bench stokeslet``: the Stokeslet sum over M points, direct against FMM.

Sources = targets = M points on random-walk threads (:func:`thread_points`): 128 nodes
8 um apart (a 1 mm thread at case B's resolution), each step turned by a random angle
of about 0.2 rad, their first nodes uniform in a cube of one mm^3 per thread; the force
on the fluid at each node is the node spacing times a unit force density, one random
direction per thread plus a quarter of that varying node to node; the regularisation
is the threads' (3 radii of 1 um), mu = 1e-3 Pa s.  For each M:

* ``direct``: :func:`filament.fastsum.stokeslet_sum` with ``backend="direct"``, every
  pair; above ``--direct-max`` points on the first ``--direct-targets`` targets only, its
  time scaled by M over that count (a row marked ``scaled``: the cost is linear in the
  targets);
* ``FMM``: ``backend="fmm"`` at ``--eps`` (default 1e-6) with its near correction at the
  smaller of the default cutoff and ``--cutoff`` (the pairs nearer than it summed
  directly, regularised in, singular out), its wall time, and per point;
* ``FMM error``: the FMM's own error, its singular sum (the near correction taken back
  out) against the direct singular sum on the first 1000 targets, over the largest
  velocity there;
* ``rel. diff``: the largest difference between the corrected FMM and the direct sum
  over the largest direct velocity, on the targets both computed: the FMM's error plus
  the regularisation of the pairs beyond the cutoff, which the FMM sums singular.

Wall time, best of ``--rounds`` (one above M = 1e4), after compilation, the FMM on one
thread (``OMP_NUM_THREADS=1`` unless set before the command).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
QUICK_MAX = 100_000
NODES = 128
SPACING = 8e-6
TURN = 0.2
CELL = 1e-3
MU = 1e-3
REG = 3.0e-6
#: above this M each sum is timed once
ROUNDS_MAX = 10_000
#: the FMM's own error is measured on this many targets
CHECK_TARGETS = 1_000


def thread_points(total: int, seed: int = 0, nodes: int = NODES, spacing: float = SPACING):
    """``(points, forces)``, each ``(total, 3)``: ``total`` nodes on threads of ``nodes``
    (the last one shorter) as described in the module docstring."""
    rng = np.random.default_rng(seed)
    threads = -(-total // nodes)
    box = CELL * threads ** (1.0 / 3.0)
    pts = np.empty((threads, nodes, 3))
    frc = np.empty((threads, nodes, 3))
    t = rng.standard_normal((threads, 3))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    pts[:, 0] = rng.uniform(0.0, box, (threads, 3))
    for i in range(1, nodes):
        t = t + TURN * rng.standard_normal((threads, 3)) / math.sqrt(3.0)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        pts[:, i] = pts[:, i - 1] + spacing * t
    drift = rng.standard_normal((threads, 1, 3))
    drift /= np.linalg.norm(drift, axis=2, keepdims=True)
    frc[:] = spacing * (drift + 0.25 * rng.standard_normal((threads, nodes, 3)))
    return pts.reshape(-1, 3)[:total].copy(), frc.reshape(-1, 3)[:total].copy()


def _best(fn, rounds: int) -> tuple[float, np.ndarray]:
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(total: int, eps: float, cutoff: float, direct_max: int, direct_targets: int,
            rounds: int) -> dict:
    from ..fastsum import default_cutoff, near_correction, near_pairs, stokeslet_sum

    pts, frc = thread_points(total)
    cut = min(default_cutoff(REG, eps), cutoff)
    runs = rounds if total <= ROUNDS_MAX else 1
    fmm_s, u_fmm = _best(lambda: stokeslet_sum(pts, frc, pts, MU, REG, backend="fmm", eps=eps,
                                               cutoff=cut), runs)
    scaled = total > direct_max
    tgt = pts[:direct_targets] if scaled else pts
    direct_s, u_dir = _best(lambda: stokeslet_sum(pts, frc, tgt, MU, REG, backend="direct"), runs)
    if scaled:
        direct_s *= total / len(tgt)
    diff = np.abs(u_fmm[:len(tgt)] - u_dir).max() / np.abs(u_dir).max()
    # the FMM's own error: its singular sum (the near correction taken back out) against
    # the direct singular sum, on the first CHECK_TARGETS targets
    check = pts[:CHECK_TARGETS]
    singular = (u_fmm - near_correction(pts, frc, pts, MU, REG, cut))[:CHECK_TARGETS]
    exact = stokeslet_sum(pts, frc, check, MU, 0.0, backend="direct")
    fmm_error = np.abs(singular - exact).max() / np.abs(exact).max()
    return dict(M=total, direct_s=direct_s, scaled=scaled, fmm_s=fmm_s, diff=diff,
                fmm_error=fmm_error, cutoff=cut, near=len(near_pairs(pts, pts, cut)) / total)


def crossover(rows: list[dict]) -> str:
    """Between which two sizes the FMM first beats the direct sum (and stays ahead)."""
    faster = [r["fmm_s"] < r["direct_s"] for r in rows]
    for k in range(len(rows)):
        if all(faster[k:]):
            if k == 0:
                return f"the FMM is faster already at M = {rows[0]['M']:.3g}"
            return (f"between M = {rows[k - 1]['M']:.3g} and {rows[k]['M']:.3g} "
                    f"(direct/FMM {rows[k - 1]['direct_s'] / rows[k - 1]['fmm_s']:.2f} "
                    f"and {rows[k]['direct_s'] / rows[k]['fmm_s']:.2f})")
    return f"not reached by M = {rows[-1]['M']:.3g}"


def table(rows: list[dict]) -> str:
    out = ["| M | direct (s) | FMM (s) | FMM per point (us) | direct / FMM | FMM error | "
           "rel. diff | near pairs per point |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        direct = f"{r['direct_s']:.3g}" + (" (scaled)" if r["scaled"] else "")
        out.append(f"| {r['M']:.3g} | {direct} | {r['fmm_s']:.3g} | {1e6 * r['fmm_s'] / r['M']:.1f} | "
                   f"{r['direct_s'] / r['fmm_s']:.3g} | {r['fmm_error']:.1e} | {r['diff']:.1e} | "
                   f"{r['near']:.1f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench stokeslet", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help=f"stop at M = {QUICK_MAX:.0e}")
    p.add_argument("--sizes", type=lambda v: [int(float(m)) for m in v.split(",")],
                   default=list(SIZES), help="the values of M, comma-separated (default "
                   + ",".join(f"{m:.0e}" for m in SIZES) + ")")
    p.add_argument("--eps", type=float, default=1e-6, help="the FMM's precision (default 1e-6)")
    p.add_argument("--cutoff", type=float, default=8 * SPACING,
                   help="the largest near-correction cutoff in m (default 8 spacings, 64 um)")
    p.add_argument("--direct-max", type=int, default=100_000,
                   help="the largest M summed directly over all targets (default 1e5)")
    p.add_argument("--direct-targets", type=int, default=10_000,
                   help="above --direct-max, the direct sum's targets, its time scaled (default 1e4)")
    p.add_argument("--rounds", type=int, default=3, help="timed repeats, the best kept (default 3)")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from ..fastsum import fmm_available, stokeslet_sum

    if not fmm_available():
        print("filament bench stokeslet: fmm3dpy is not installed (pip install 'hagfish-filament[fmm]')")
        return 1
    # compile (and load fmm3dpy) outside the timings
    pts, frc = thread_points(1_000)
    stokeslet_sum(pts, frc, pts, MU, REG, backend="direct")
    stokeslet_sum(pts, frc, pts, MU, REG, backend="fmm", eps=args.eps, cutoff=args.cutoff)
    sizes = [m for m in args.sizes if not args.quick or m <= QUICK_MAX]
    rows = []
    for m in sizes:
        rows.append(measure(m, args.eps, args.cutoff, args.direct_max, args.direct_targets,
                            args.rounds))
        print(f"# M = {m:.3g} done", flush=True)
    print(f"# filament bench stokeslet: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, numpy {np.__version__}; wall time, best of {args.rounds} "
          f"(1 above M = {ROUNDS_MAX:.0e}); FMM eps {args.eps:g}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}, "
          f"near cutoff {rows[0]['cutoff'] * 1e6:.3g} um; threads of {NODES} nodes {SPACING * 1e6:g} um "
          f"apart, reg {REG * 1e6:g} um")
    print(table(rows))
    print(f"# crossover: {crossover(rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
