"""``filament bench contact``: threads up close -- the coupling's GMRES iterations, the
contact passes, and the network's cost.

1. **Close threads with interactions** (``hydrodynamics.nonlocal``, E = 5e-18): two free
   1 mm threads, parallel, in a planar extension of 10 1/s, centrelines 3, 5 and 10 r
   apart; eight 1 mm threads 0.3 mm apart at 30 degrees in a shear of 10 1/s; 20 steps
   of 1 ms (64 nodes): the solves per step, the GMRES iterations per step (mean, most)
   and the wall time per step.
2. **The squeezed pair** (two free 100 um threads 3 r apart in the same extension, local
   drag, 0.3 s): the final and smallest centreline gap over 2 r, the contact passes per
   step, over nodes and dt.
3. **The network** (``scenarios/network/stagnation_100.toml``, 100 skeins, 0.1 s): the
   wall time of the run (after compilation), its steps, the most pairs at once, the
   smallest gap over the contact distance.

Wall times are of this machine, with whatever else runs on it; ``--quick`` leaves out
the network.
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from ..kernels import threads as KT
from ..multi import ThreadSet
from ..scene import load_scene

PAIR = """\
name = "close_pair"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "extension"
rate = 10.0
[thread]
radius = 1.0e-6
length = {length!r}
bending_modulus = {E!r}
shape = "straight"
angle = {angle}
[tail]
kind = "free"
[head]
kind = "free"
{hydro}
[run]
t_end = {t_end!r}
stop = "t_end"
[numerics]
nodes = {nodes}
dt = {dt!r}
[output]
every = 0.0
"""


def _pair(gap_r: float, length=1e-3, E=5e-18, hydro=True, t_end=0.02, nodes=64, dt=1e-3) -> str:
    text = PAIR.format(length=length, E=E, angle="0.0", t_end=t_end, nodes=nodes, dt=dt,
                       hydro="[hydrodynamics]\nnonlocal = true" if hydro else "")
    half = 0.5 * gap_r * 1e-6
    for name, y in (("a", half), ("b", -half)):
        text += f'[[threads]]\nname = "{name}"\nthread = {{ head_at = [{0.5 * length!r}, {y!r}, 0.0] }}\n'
    return text


def _eight() -> str:
    text = PAIR.format(length=1e-3, E=5e-18, angle='"30 deg"', t_end=0.02, nodes=64, dt=1e-3,
                       hydro="[hydrodynamics]\nnonlocal = true").replace('kind = "extension"',
                                                                        'kind = "shear"')
    for i in range(8):
        text += f'[[threads]]\nname = "t{i}"\nthread = {{ head_at = [5.0e-4, {i * 3e-4!r}, 0.0] }}\n'
    return text


def _run(text: str, folder: Path, label: str, measure=None):
    path = folder / f"{label}.toml"
    path.write_text(text)
    scene = load_scene(path)
    ts = ThreadSet(scene)
    ts.warm_up()
    start = time.perf_counter()
    krylov = []
    extreme = float("inf")
    while ts.t < scene.run.t_end * (1 - 1e-12):
        before = ts.clock[KT.C_KRYLOV]
        status = ts.advance(1)
        if status != "running":
            return ts, krylov, time.perf_counter() - start, status + ": " + ts.message, extreme
        krylov.append(ts.clock[KT.C_KRYLOV] - before)
        if measure is not None:
            extreme = min(extreme, measure(ts))
    return ts, krylov, time.perf_counter() - start, "completed", extreme


def _gap(ts) -> float:
    from scipy.spatial import cKDTree
    import numpy as np

    def pts(X):
        X3 = np.zeros((len(X), 3))
        X3[:, :X.shape[1]] = X
        w = np.linspace(0.0, 1.0, 20, endpoint=False)
        return (X3[:-1, None, :] + w[None, :, None] * np.diff(X3, axis=0)[:, None, :]).reshape(-1, 3)

    a, b = (pts(f.X) for f in ts.threads)
    return float(cKDTree(b).query(a)[0].min())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="filament bench contact", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="leave out the network")
    args = ap.parse_args(argv)
    print(f"# filament bench contact -- {platform.node()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("\n## Close threads with the nonlocal operator (20 steps of 1 ms, 64 nodes)\n")
        print("| case | status | solves / step | GMRES / step | GMRES most | ms / step |")
        print("|---|---|---:|---:|---:|---:|")
        cases = [(f"pair {g:g} r apart", _pair(g)) for g in (3.0, 5.0, 10.0)]
        cases.append(("eight 0.3 mm apart, shear", _eight()))
        for label, text in cases:
            ts, krylov, wall, status, _ = _run(text, folder, "c")
            c = ts.clock
            solves = c[KT.C_SOLVES] / max(c[KT.C_TRIES], 1.0)
            mean = sum(krylov) / max(len(krylov), 1)
            print(f"| {label} | {status} | {solves:.2f} | {mean:.2f} | {max(krylov, default=0):.0f} | "
                  f"{1e3 * wall / max(ts.steps, 1):.1f} |")
        print("\n## The squeezed pair (100 um threads 3 r apart, 10 1/s extension, 0.3 s, local drag)\n")
        print("| nodes | dt (s) | final gap / 2r | smallest gap / 2r | solves / step |")
        print("|---:|---:|---:|---:|---:|")
        for nodes, dt in ((16, 1e-3), (32, 1e-3), (32, 5e-4), (64, 5e-4), (64, 2.5e-4)):
            text = _pair(3.0, length=1e-4, E=0.0, hydro=False, t_end=0.3, nodes=nodes, dt=dt)
            ts, _, wall, status, smallest = _run(text, folder, "s", measure=_gap)
            final = _gap(ts)
            solves = 1.0 + ts.clock[KT.C_SOLVES] / max(ts.steps, 1)
            print(f"| {nodes} | {dt:g} | {final / 2e-6:.5f} | {smallest / 2e-6:.5f} | {solves:.2f} |")
        if not args.quick:
            from ..bundled import resolve_scene_path

            scene = load_scene(resolve_scene_path(Path("scenarios/network/stagnation_100.toml")))
            ts = ThreadSet(scene)
            ts.warm_up()
            start = time.perf_counter()
            status = ts.advance_to(scene.run.t_end)
            wall = time.perf_counter() - start
            print("\n## The network (scenarios/network/stagnation_100.toml: 100 skeins, 0.1 s)\n")
            print("| threads | steps | status | wall (s) | most pairs at once | total nodes |")
            print("|---:|---:|---|---:|---:|---:|")
            print(f"| {len(ts)} | {ts.steps} | {status} | {wall:.1f} | "
                  f"{ts.clock[KT.C_CONTACTS_MAX]:.0f} | {sum(f.nodes for f in ts.threads)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
