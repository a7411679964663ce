"""``filament bench interactions``: what it costs for threads to act on each other.

K copies of case B's thread (a held skein, R0 = 50 um, in the uniform 1 m/s stream,
N nodes each; 1 mm long at the start, so that the node spacing stays above the thread's
radius, where slender-body theory holds) side by side, their skein centres 0.5 mm apart, after 0.1 s of unraveling
with both ``[hydrodynamics]`` effects, dt = 2.5e-5 s (the first step of 1e-4 s outruns the
swing of the outer threads towards their neighbours at 4 x 128).  For each (K, N):

* ``exchange``: one exchange of the other threads' flows
  (:func:`filament.kernels.interactions.exchange_flows` from the threads' solutions), the
  direct sum over every pair of a point and another thread's segment, O((K N)^2);
* ``step``: a whole coupled step of all threads (the exchanges and solves of the coupling
  iteration), and ``solves/step`` the solves it took;
* ``alone``: one step of each of the K threads alone, with its own effects (no exchange, no
  iteration): the ratio is what acting on each other adds.

Process CPU time, best of repeated chunks from the same state, after compilation.
"""
from __future__ import annotations

import argparse
import platform

import numpy as np

from ..engine import Filament
from ..kernels import interactions as KI
from ..kernels import threads as KT
from ..multi import ThreadSet
from ..scene import parse_scene
from .speed import best_cpu_seconds

CASES = ((2, 64), (2, 256), (4, 128), (4, 256), (8, 128))

_SCENE = """\
name = "bench_interactions"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "uniform"
speed = 1.0
direction = [-1.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 1.0e-3
[head]
kind = "skein"
radius = 50e-6
pinned = true
peel = {{ force_ratio = 0.5, exponent = 0.5, drag = "thread", velocity_scale = 1.0 }}
[hydrodynamics]
skein_flow = {on}
nonlocal = {on}
[run]
t_end = 1.0
[numerics]
nodes = {nodes}
dt = 2.5e-5
[output]
frames = false
"""


def pair_scene(threads: int, nodes: int, effects: bool = True):
    import tomllib

    text = _SCENE.format(nodes=nodes, on=str(effects).lower())
    for k in range(threads):
        text += f'[[threads]]\nname = "t{k}"\nthread = {{ head_at = [0.0, {5e-4 * k:.6e}] }}\n'
    return parse_scene(tomllib.loads(text))


def measure(threads: int, nodes: int, rounds: int, warm: float = 0.1) -> dict:
    ts = ThreadSet(pair_scene(threads, nodes))
    if ts.advance_to(warm) != "running":
        raise RuntimeError(f"benchmark scene stopped: {ts.message}")
    args = (ts.models, ts.states, ts.works, ts.running)
    exchange = best_cpu_seconds(lambda: KI.exchange_flows(*args, True), 10, rounds)
    saved = ts.state_dict()
    steps = 20

    def chunk():
        ts.load_state_dict(saved)
        tries, solves = ts.clock[KT.C_TRIES], ts.clock[KT.C_SOLVES]
        ts.advance(steps)
        chunk.solves = (ts.clock[KT.C_SOLVES] - solves) / max(1.0, ts.clock[KT.C_TRIES] - tries)
    step = best_cpu_seconds(chunk, 1, rounds) / steps
    # the same threads, each with its own effects but alone: what the interaction adds
    singles = [Filament(ts.scene.thread_scene(k)) for k in range(threads)]
    single_states = []
    for k, fil in enumerate(singles):
        prefix = f"{k}/"
        fil.load_state_dict({key[len(prefix):]: v for key, v in saved.items()
                             if key.startswith(prefix) and not key.endswith("/spheres")})
        single_states.append(fil.state_dict())

    def chunk_alone():
        for fil, st in zip(singles, single_states):
            fil.load_state_dict(st)
            fil.advance(steps)
    alone = best_cpu_seconds(chunk_alone, 1, rounds) / steps
    return dict(threads=threads, nodes=nodes, exchange_s=exchange, step_s=step,
                solves=chunk.solves, alone_s=alone)


def table(rows: list[dict]) -> str:
    out = ["| threads | N | points | exchange (ms) | coupled step (ms) | solves/step | the threads "
           "alone (ms) | ratio |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['threads']} | {r['nodes']} | {r['threads'] * r['nodes']} | "
                   f"{1e3 * r['exchange_s']:.3f} | {1e3 * r['step_s']:.3f} | {r['solves']:.2f} | "
                   f"{1e3 * r['alone_s']:.3f} | {r['step_s'] / r['alone_s']:.1f} |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench interactions", description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", nargs="+", default=[f"{k}x{n}" for k, n in CASES], metavar="KxN",
                   help="thread count x nodes per thread (default: " + " ".join(f"{k}x{n}" for k, n in CASES) + ")")
    p.add_argument("--rounds", type=int, default=5, help="timed repeats, the best kept (default 5)")
    args = p.parse_args(argv)
    cases = []
    for c in args.cases:
        try:
            k, n = (int(v) for v in c.lower().split("x"))
        except ValueError:
            p.error(f"--cases: {c!r} is not KxN")
        cases.append((k, n))
    rows = [measure(k, n, args.rounds) for k, n in cases]
    print(f"# filament bench interactions: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, numpy {np.__version__}; process CPU time, best of "
          f"{args.rounds}; case B skeins 0.5 mm apart after 0.1 s, both effects")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
