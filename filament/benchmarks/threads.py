"""``filament bench threads``: the cost of many threads in one scene against one thread.

The thread of ``filament bench speed`` (tilted, bent, in planar extension, a free skein
at its head; 2-D, N = 32 by default) alone, stepped by :class:`filament.engine.Filament`,
and K copies of it in one scene (each 1 um further along the stretching axis, so no
two are the same), stepped together by :class:`filament.multi.ThreadSet` with fixed
steps.  Time per grid step as process CPU time, best of repeated chunks after
compilation, every row timing the same steps from the same state (the cost of a step
depends on the state), the rows timed in turn so that they share the machine's load.  ``ratio`` is the cost of the K-thread step over K times the
one-thread step (1: no per-thread overhead); ``overhead`` the difference per thread and
step.  For comparison, K single-thread steppers advanced one after another from Python.
"""
from __future__ import annotations

import argparse
import math
import platform
import time

from ..engine import Filament
from ..scene import parse_scene, resolved_dict
from .speed import bench_scene

COUNTS = (1, 10, 100, 1000)


def thread_scene(nodes: int, count: int, dt: float = 1e-5):
    """``count`` copies of the benchmark thread, 1 um apart along the stretching axis,
    without contact."""
    one = resolved_dict(bench_scene(nodes, bending=True, skein=True, dims=2, dt=dt))
    base = {k: v for k, v in one.items() if k not in ("thread", "tail", "head")}
    head_at = one["thread"]["head_at"]
    base.update(thread=one["thread"], tail=one["tail"], head=one["head"])
    # copies nearly on top of each other: the step's cost, not their contact
    base["contact"] = {"enabled": False}
    base["threads"] = [{"name": f"t{k:04d}",
                        "thread": {"head_at": [head_at[0] + 1e-6 * k, head_at[1], 0.0]}}
                       for k in range(count)]
    return parse_scene(base)


def _chunk(stepper, saved, steps: int) -> float:
    """CPU time per step of ``steps`` steps from the state ``saved``."""
    stepper.load_state_dict(saved)
    c0 = time.process_time()
    status = stepper.advance(steps)
    c1 = time.process_time()
    if status != "running":
        raise RuntimeError(f"benchmark scene stopped: {stepper.message}")
    return (c1 - c0) / steps


class _OneByOne:
    """K single-thread steppers advanced one after the other (a Python loop over threads)."""

    def __init__(self, scene):
        self.threads = [Filament(scene.thread_scene(i)) for i in range(len(scene.threads))]
        self.message = ""

    def advance(self, steps: int) -> str:
        for f in self.threads:
            if f.advance(steps) != "running":
                self.message = f.message
                return f.status
        return "running"

    def state_dict(self):
        return [f.state_dict() for f in self.threads]

    def load_state_dict(self, states):
        for f, s in zip(self.threads, states):
            f.load_state_dict(s)


def measure(nodes: int, counts, steps: int, rounds: int, one_by_one: int) -> list[dict]:
    """Time every stepper in turn, ``rounds`` times, and keep each one's best: the rows
    then share the machine's load as far as it can be shared."""
    from ..multi import ThreadSet

    rows = [{"what": "one thread alone (Filament)", "threads": 1,
             "stepper": Filament(bench_scene(nodes, bending=True, skein=True, dims=2))}]
    for k in counts:
        rows.append({"what": "threads in one scene (ThreadSet)", "threads": k,
                     "stepper": ThreadSet(thread_scene(nodes, k))})
    if one_by_one:
        rows.append({"what": "separate threads, one after another", "threads": one_by_one,
                     "stepper": _OneByOne(thread_scene(nodes, one_by_one))})
    for r in rows:
        r["stepper"].advance(3)   # compile / load the cache; leave the start-up steps out
        r["saved"] = r["stepper"].state_dict()
        r["step_s"] = math.inf
    for _ in range(rounds):
        for r in rows:
            r["step_s"] = min(r["step_s"], _chunk(r["stepper"], r["saved"], steps))
    one = rows[0]["step_s"]
    for r in rows:
        r["ratio"] = r["step_s"] / (r["threads"] * one)
        r["overhead_s"] = r["step_s"] / r["threads"] - one
    return rows


def table(rows: list[dict], nodes: int) -> str:
    out = ["| stepper | threads | N | us/grid step | us/thread-step | node-steps/s | ratio to K x one "
           "| overhead us/thread-step |",
           "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        k = r["threads"]
        out.append(f"| {r['what']} | {k} | {nodes} | {1e6 * r['step_s']:.1f} | "
                   f"{1e6 * r['step_s'] / k:.2f} | {k * nodes / r['step_s']:.3g} | {r['ratio']:.3f} | "
                   f"{1e6 * r['overhead_s']:+.2f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench threads", description=__doc__.split("\n\n")[0])
    p.add_argument("--nodes", type=int, default=32, help="nodes per thread (default 32)")
    p.add_argument("--threads", type=int, nargs="+", default=list(COUNTS),
                   help=f"thread counts of the one-scene runs (default {' '.join(map(str, COUNTS))})")
    p.add_argument("--steps", type=int, default=200,
                   help="grid steps per timed chunk, the same for every row (default 200)")
    p.add_argument("--rounds", type=int, default=7,
                   help="times each stepper is timed, in turn; the best is kept (default 7)")
    p.add_argument("--one-by-one", type=int, default=100, metavar="K",
                   help="also time K single-thread steppers advanced one after another "
                        "(0: leave out; default 100)")
    args = p.parse_args(argv)
    rows = measure(args.nodes, args.threads, args.steps, args.rounds, args.one_by_one)
    print(f"# filament bench threads: {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}; process CPU time per grid step, best of "
          f"{args.rounds} chunks of {args.steps} steps from the same state, the rows in turn")
    print(table(rows, args.nodes))
    return 0
