"""``filament bench nonlocal_sbt``: the nonlocal operator in the step, measured.

* the floor of the discrete ``Lambda + K`` on a straight thread, as written and
  regularised, down to grid spacings well below the thread radius;
* the effect on a curved case -- ``scenarios/curved/pinned_skein_angle.toml``, a thread
  held at 90 degrees to a uniform flow that swings into it, bending -- as the difference
  of its free end's position with and without the operator at ``t = 1e-4 s``, and its
  convergence in N and dt (successive differences and their orders);
* the cost: ms per step at N = 64 and 256 with and without the operator (best of several
  runs of the same steps; the machine's load makes single timings noisy).

It prints tables; it asserts nothing (tests/test_nonlocal.py does).
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CURVED = ROOT / "scenarios" / "curved" / "pinned_skein_angle.toml"
#: the time at which the curved case's effect is read (the swing takes ~L0/U = 0.1 ms)
T_READ = 1.0e-4


def curved_scene(nodes, dt, nonlocal_sbt, path=CURVED):
    from ..scene import load_scene, with_settings

    # a convergence study in N: the grid is the one asked for (refinement off, the monitor's
    # turn limit out of the way)
    return with_settings(load_scene(path), {"numerics.nodes": nodes, "numerics.dt": dt,
                                            "numerics.refine": False, "numerics.max_turn": 3.0,
                                            "hydrodynamics.nonlocal": nonlocal_sbt,
                                            "run.stop": "t_end", "run.t_end": T_READ})


def free_end_at(scene, t=T_READ):
    """Position (2-vector) of the curved case's free end (the tail, node 0) at ``t``."""
    from ..engine import Filament

    fil = Filament(scene)
    status = fil.advance_to(t)
    if status != "running":
        raise RuntimeError(f"{scene.name}: {status} at t = {fil.t}")
    return np.array(fil.positions[0], float)


def curved_effect(nodes, dt):
    """The operator's effect on the curved case: free-end position with minus without (m)."""
    return free_end_at(curved_scene(nodes, dt, True)) - free_end_at(curved_scene(nodes, dt, False))


def convergence(values):
    """Successive differences (norms) of a sequence of vectors and their orders (halving)."""
    diffs = [float(np.linalg.norm(b - a)) for a, b in zip(values[:-1], values[1:])]
    orders = [math.log2(a / b) if b > 0 else math.nan for a, b in zip(diffs[:-1], diffs[1:])]
    return diffs, orders


def effect_in_nodes(nodes=(16, 31, 61, 121), dt=1.0e-6):
    """Effect at each N (N - 1 halving the spacing), fixed dt."""
    return [curved_effect(n, dt) for n in nodes]


def effect_in_dt(dts=(4.0e-6, 2.0e-6, 1.0e-6, 5.0e-7), nodes=32):
    """Effect at each dt (each divides T_READ, so every run ends on it), fixed N."""
    return [curved_effect(nodes, dt) for dt in dts]


def ms_per_step(scene, steps, repeats=3):
    """Best-of-``repeats`` milliseconds per step of ``steps`` steps from the scene's start."""
    from ..engine import Filament

    Filament(scene).advance(5)        # compile / warm
    best = math.inf
    for _ in range(repeats):
        fil = Filament(scene)
        t0 = time.perf_counter()
        fil.advance(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
    return 1e3 * best


def cost_table(nodes=(64, 256), steps=200):
    from ..scene import load_scene, with_settings

    rows = []
    path = ROOT / "scenarios" / "paper" / "free_skein_thread.toml"
    for n in nodes:
        out = {}
        for nl in (False, True):
            sc = with_settings(load_scene(path), {"model": "filament", "numerics.nodes": n,
                                                  "hydrodynamics.nonlocal": nl})
            out[nl] = ms_per_step(sc, steps)
        rows.append((n, out[False], out[True]))
    return rows


def floor_table(length=1e-4, radius=1e-6, spacings=(4.0, 3.0, 2.0, 1.6, 1.0, 0.5, 0.25)):
    from ..kernels.nonlocal_sbt import REGULARISATION, straight_mobility_floor

    rows = []
    for hr in spacings:
        N = int(round(length / (hr * radius))) + 1
        raw = straight_mobility_floor(length, N, radius)
        reg = straight_mobility_floor(length, N, radius, REGULARISATION * radius)
        rows.append((hr, N, raw, reg))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench nonlocal_sbt", description=__doc__.split("\n")[0])
    p.add_argument("--skip-floor", action="store_true", help="leave out the eigenvalue table")
    p.add_argument("--skip-cost", action="store_true", help="leave out the timing table")
    args = p.parse_args(argv)
    from ..kernels.nonlocal_sbt import REGULARISATION

    if not args.skip_floor:
        print(f"smallest eigenvalue of the discrete Lambda + K, straight thread L = 100 um, r = 1 um"
              f" (as written | regularised at {REGULARISATION:g} r)")
        print("| h / r | N | tangential | normal | tangential, reg | normal, reg |")
        print("|---|---|---|---|---|---|")
        for hr, N, raw, reg in floor_table():
            print(f"| {hr:g} | {N} | {raw[0]:.3f} | {raw[1]:.3f} | {reg[0]:.3f} | {reg[1]:.3f} |")
        print(f"(continuous floor of the regularised operator: 4 ln {REGULARISATION:g} - 2 = "
              f"{4 * math.log(REGULARISATION) - 2:.3f}, 1 + 2 ln {REGULARISATION:g} = "
              f"{1 + 2 * math.log(REGULARISATION):.3f})")
    print(f"\ncurved case {CURVED.relative_to(ROOT)}: free end with minus without the operator at "
          f"t = {T_READ:g} s")
    for label, keys, values in (
            ("N (dt = 1e-6 s)", (16, 31, 61, 121), effect_in_nodes()),
            ("dt (N = 32)", (4e-6, 2e-6, 1e-6, 5e-7), effect_in_dt())):
        diffs, orders = convergence(values)
        print(f"| {label} | effect x (um) | effect y (um) | successive difference (um) | order |")
        print("|---|---|---|---|---|")
        for k, (key, v) in enumerate(zip(keys, values)):
            d = f"{1e6 * diffs[k - 1]:.4g}" if k > 0 else ""
            o = f"{orders[k - 2]:.2f}" if k > 1 else ""
            print(f"| {key:g} | {1e6 * v[0]:.5f} | {1e6 * v[1]:.5f} | {d} | {o} |")
    if not args.skip_cost:
        print("\ncost, case C at its default dt, 200 steps from the start, best of 3 (ms per step)")
        print("| N | local | nonlocal | ratio |")
        print("|---|---|---|---|")
        for n, loc, nl in cost_table():
            print(f"| {n} | {loc:.3f} | {nl:.3f} | {nl / loc:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
