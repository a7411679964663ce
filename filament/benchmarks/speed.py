"""``filament bench speed``: node-steps per second of the engine versus N.

Planar and 3-D threads, with and without bending and a skein, N = 64 .. 16384.
Prints a markdown table (process CPU time, so other load on a shared machine
matters less; wall time is printed too), the fitted cost exponent in N and the
engine's memory per node (the bytes of its state and workspace arrays, which is
all it allocates: nothing is allocated per step).
"""
from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

from ..engine import Filament
from ..scene import parse_scene

SIZES = (64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384)


def best_cpu_seconds(fn, repeats: int, rounds: int) -> float:
    """Process CPU time of one call of ``fn``: the best of ``rounds`` batches of
    ``repeats`` calls (other load on a shared machine inflates the best batch least)."""
    best = math.inf
    for _ in range(rounds):
        c0 = time.process_time()
        for _ in range(repeats):
            fn()
        best = min(best, (time.process_time() - c0) / repeats)
    return best


def bench_scene(nodes: int, *, bending: bool, skein: bool, dims: int, dt: float = 1e-5):
    """A thread in planar extension (tilted and bent), a free skein at its head."""
    head = (dict(kind="skein", radius=50e-6,
                 peel=dict(force_ratio=10.0, exponent=0.5, drag="skein", velocity_scale=5e-4))
            if skein else dict(kind="free"))
    return parse_scene(dict(
        name="speed", model="filament", fluid=dict(viscosity=1e-3),
        flow=dict(kind="extension", rate=10.0, axis=0.2),
        thread=dict(radius=1e-6, length=1e-3, bending_modulus=5e-18 if bending else 0.0,
                    shape="arc", arc_angle=0.5, head_at=[5e-4, 0.0, 0.0]),
        tail=dict(kind="free"), head=head, run=dict(t_end=10.0, stop="t_end"),
        numerics=dict(nodes=nodes, dt=dt, dimensions=dims), output=dict(every=0.0)))


def workspace_bytes(f: Filament) -> int:
    arrays = list(f.state) + list(f._work)
    return int(sum(a.nbytes for a in arrays))


def measure(nodes: int, *, bending: bool, skein: bool, dims: int, seconds: float = 0.3):
    f = Filament(bench_scene(nodes, bending=bending, skein=skein, dims=dims))
    f.advance(3)  # compile / load the cache, leave the start-up steps out
    steps = max(10, int(2e5 / nodes))
    best_cpu = math.inf
    best_wall = math.inf
    spent = 0.0
    while spent < seconds:
        c0, w0 = time.process_time(), time.perf_counter()
        status = f.advance(steps)
        c1, w1 = time.process_time(), time.perf_counter()
        if status != "running":
            raise RuntimeError(f"benchmark scene stopped: {f.message}")
        best_cpu = min(best_cpu, (c1 - c0) / steps)
        best_wall = min(best_wall, (w1 - w0) / steps)
        spent += w1 - w0
    return {"nodes": nodes, "bending": bending, "skein": skein, "dims": dims,
            "step_s": best_cpu, "wall_step_s": best_wall,
            "node_steps_per_s": nodes / best_cpu, "steps_per_s": 1.0 / best_cpu,
            "bytes_per_node": workspace_bytes(f) / nodes}


def exponent(rows) -> float:
    """Least-squares slope of log(time per step) against log N, for N >= 256."""
    pts = [(math.log(r["nodes"]), math.log(r["step_s"])) for r in rows if r["nodes"] >= 256]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def machine() -> str:
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import os

    return f"{name}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench speed", description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma-separated N")
    p.add_argument("--quick", action="store_true", help="N = 64, 1024, 4096 and the planar cases only")
    p.add_argument("--seconds", type=float, default=0.3, help="time per measurement")
    p.add_argument("--rounds", type=int, default=1,
                   help="measure every row this many times, the rounds one after the other, "
                        "and print each row's best (a shared machine's load comes in bursts)")
    args = p.parse_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    sizes = [64, 1024, 4096] if args.quick else [int(s) for s in args.sizes.split(",")]
    configs = [(2, False, False), (2, True, False), (2, False, True), (2, True, True)]
    if not args.quick:
        configs += [(3, False, True), (3, True, True)]
    print(f"machine: {machine()}; one core (numba, no threads); times are process CPU time"
          + (f"; each row the best of {args.rounds} rounds" if args.rounds > 1 else ""))
    print()
    best = {}

    def measure_best(dims, bending, skein, n):
        """Measure the row once more; its best so far."""
        r = measure(n, bending=bending, skein=skein, dims=dims, seconds=args.seconds)
        key = (dims, bending, skein, n)
        if key not in best or r["step_s"] < best[key]["step_s"]:
            best[key] = r
        return best[key]

    for _ in range(args.rounds - 1):
        for dims, bending, skein in configs:
            for n in sizes:
                measure_best(dims, bending, skein, n)
    print("| dims | bending | skein | N | us/step | node-steps/s | steps/s | wall us/step | bytes/node |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    summary = []
    for dims, bending, skein in configs:
        rows = [measure_best(dims, bending, skein, n) for n in sizes]
        for r in rows:
            print(f"| {dims}-D | {'yes' if bending else 'no'} | {'yes' if skein else 'no'} | "
                  f"{r['nodes']} | {1e6 * r['step_s']:.1f} | {r['node_steps_per_s']:.3g} | "
                  f"{r['steps_per_s']:.3g} | {1e6 * r['wall_step_s']:.1f} | {r['bytes_per_node']:.0f} |",
                  flush=True)
        big = [r["node_steps_per_s"] for r in rows if r["nodes"] >= 1024]
        summary.append((dims, bending, skein, exponent(rows), min(big) if big else float("nan"),
                        rows[0]["steps_per_s"] if rows[0]["nodes"] == 64 else float("nan")))
    print()
    print("| dims | bending | skein | cost exponent (N >= 256) | min node-steps/s at N >= 1024 | steps/s at N = 64 |")
    print("|---|---|---|---:|---:|---:|")
    for dims, bending, skein, ex, big, small in summary:
        print(f"| {dims}-D | {'yes' if bending else 'no'} | {'yes' if skein else 'no'} | {ex:.3f} | "
              f"{big:.3g} | {small:.3g} |")
    return 0
