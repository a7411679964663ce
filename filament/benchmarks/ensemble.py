"""``filament bench ensemble``: ensemble members per second on 1 and 2 workers.

Members of ``scenarios/ensemble/free_skein_force_ratio.toml``: the paper's case C size
(32 nodes, dt = 1 ms, 1,400-3,000 steps to depletion or t_end = 3 s), the force ratio
drawn log-uniformly over 1..100 and the exponent from {1/2, 1}.  Each member runs
in-process through :func:`filament.studies.ensemble.run_batch` (no process start, import,
compile or file per member), in batches, on a pool of ``W`` worker processes that is
started and warmed up (one batch per worker: imports and the numba cache) before the
clock starts.  Goal: >= 10 members per second per core for both models.  Parallel
efficiency = rate(W) / (W rate(1)); on a machine whose cores are shared it measures
the neighbours too.
"""
from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor, wait
from pathlib import Path

from .speed import machine

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenarios" / "ensemble" / "free_skein_force_ratio.toml"


def _measure(scene, spec, model: str, workers: int, batch: int) -> tuple[float, float]:
    """(wall seconds, mean steps or ODE rows per member) for all members of ``spec``."""
    from ..studies.ensemble import draw_members, run_batch

    items = list(enumerate(draw_members(spec)))
    times = list(spec.times)
    tasks = [items[i:i + batch] for i in range(0, len(items), batch)]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        warm = [pool.submit(run_batch, scene, model, times, items[:2]) for _ in range(workers)]
        wait(warm)
        t0 = time.perf_counter()
        futs = [pool.submit(run_batch, scene, model, times, t) for t in tasks]
        rows = [r for f in futs for r in f.result()]
        wall = time.perf_counter() - t0
    bad = [r for r in rows if r["status"] not in ("depleted", "t_end")]
    if bad:
        raise RuntimeError(f"{len(bad)} members failed: {bad[0]['status']}")
    return wall, sum(r["wall_time_s"] for r in rows) / len(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench ensemble", description=__doc__.splitlines()[0])
    p.add_argument("--members", type=int, default=200, help="members per measurement")
    p.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    p.add_argument("--models", default="reduced,filament", help="models, comma-separated")
    p.add_argument("--batch", type=int, default=0, help="members per task (0: members / (4 workers))")
    args = p.parse_args(argv)
    from ..studies.ensemble import parse_ensemble
    from ..scene import load_scene

    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=args.members, seed=1)
    workers = [int(w) for w in args.workers.split(",")]
    print(f"machine: {machine()}")
    print(f"scene: {SCENE.relative_to(ROOT)}, {args.members} members (seed 1)")
    print()
    print("| model | workers | wall (s) | members/s | members/s per worker | mean member (ms) | parallel efficiency |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for model in args.models.split(","):
        base = None
        for w in workers:
            batch = args.batch or max(1, math.ceil(args.members / (4 * w)))
            wall, member = _measure(scene, spec, model, w, batch)
            rate = args.members / wall
            if base is None:
                base = rate / w
            eff = rate / (w * base)
            print(f"| {model} | {w} | {wall:.2f} | {rate:.1f} | {rate / w:.1f} | {1e3 * member:.1f} | "
                  f"{eff:.2f} |", flush=True)
    return 0
