"""``filament bench stiff_start``: the first stiff steps and the time order at the
hagfish stiffness.

(1) **Start-up drift**: ``scenarios/hard/stiff_wave.toml`` (1 mm, E = 1e-12, free ends
in a quiescent fluid) at dt = 1e-4 .. 0.1 to t = 0.2 s: how far the centroid moves (the
resolved motion moves it by about 0.01 um) and the largest rise of the bending energy
from one step to the next, relative to the initial energy.

(2) **Time order on curved threads** at E = 0, 1e-18 and 5e-18 (the hagfish thread's
stiffness): the node positions at t = 0.1 s for dt = 1e-3 .. 1.25e-4 against a run at
dt = 1e-3 / 64, 64 nodes on a fixed grid (so the runs compare node by node):

* ``sine``: a 200 um thread, one sine wave of amplitude 10 um, in planar extension
  (10 1/s), 2-D, free ends;
* ``helix``: a 200 um helical arc (radius 10 um, pitch 150 um) in a general linear
  flow, 3-D, free ends;
* ``arc + skein``: a 100 um arc (0.3 rad) at 1 rad in shear (10 1/s) with a held
  unravelling skein at its head (R = 20 um), 2-D;
* ``helix + skein``: the helical arc with a free skein (R = 20 um) at its head in the
  linear flow, 3-D.

The error is the largest node distance to the reference over the length; the order is
log2 of the ratio of successive errors.  Prints markdown.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ..engine import Filament
from ..bundled import bundled_root
from ..scene import load_scene, parse_scene

ROOT = bundled_root()
WAVE = "scenarios/hard/stiff_wave.toml"
DRIFT_STEPS = (1e-4, 1e-3, 1e-2, 1e-1)
LADDER = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
REFERENCE_DT = 1e-3 / 64
T_OBS = 0.1
STIFFNESSES = (0.0, 1e-18, 5e-18)
#: a traceless velocity gradient (1/s): extension along z, the helix axis, with a rotation
#: about it and out-of-plane shear, so that the thread stays in tension
GRADIENT = ((-5.0, 2.0, 0.0), (-2.0, -5.0, 1.0), (1.0, 0.0, 10.0))


def drift_row(dt: float, t_end: float = 0.2) -> dict:
    """Centroid displacement (um) and the largest step-to-step rise of the bending
    energy (relative to the initial one) of the stiff wave at step ``dt``."""
    every = max(dt, 1e-3)
    f = Filament(load_scene(ROOT / WAVE, [f"numerics.dt={dt}", f"run.t_end={t_end}",
                                          "numerics.refine=false", f"output.every={every}",
                                          f"output.history_every={every}"]))
    c0 = f.X.mean(axis=0).copy()
    energy = [f.diagnostics()["bending_energy"]]
    t0 = time.process_time()
    while f.t < t_end * (1.0 - 1e-12):
        status = f.advance(1)
        energy.append(f.diagnostics()["bending_energy"])
        if status != "running":
            break
    e = np.array(energy)
    return dict(dt=dt, steps=f.steps, status=f.status,
                drift_um=float(np.linalg.norm(f.X.mean(axis=0) - c0)) * 1e6,
                rise=float((np.diff(e) / e[0]).max()), cpu=time.process_time() - t0)


def _helix(L: float, n: int = 401):
    """Points of a helical arc of length ``L`` (radius 10 um, pitch 150 um), its last
    point at the origin."""
    a, pitch = 10e-6, 150e-6
    b = pitch / (2.0 * math.pi)
    turns = L / math.hypot(a, b)
    s = np.linspace(0.0, turns, n)
    pts = np.stack([a * np.cos(s), a * np.sin(s), b * s], axis=1)
    return (pts - pts[-1]).tolist()


def _sine(L: float, n: int = 401):
    """One sine wave of amplitude 10 um over a length close to ``L``, along x."""
    x = np.linspace(-0.5 * L, 0.5 * L, n)
    return np.stack([x, 10e-6 * np.sin(2.0 * math.pi * (x / L + 0.5))], axis=1).tolist()


def order_scene(case: str, E: float, dt: float):
    """The scene of ``case`` at bending modulus ``E`` and step ``dt``."""
    thread = dict(radius=1e-6, bending_modulus=E)
    tail = dict(kind="free")
    head = dict(kind="free")
    if case == "sine":
        flow = dict(kind="extension", rate=10.0)
        thread.update(shape="points", points=_sine(200e-6))
    elif case == "arc + skein":
        flow = dict(kind="shear", rate=10.0)
        thread.update(shape="arc", arc_angle=0.3, length=1e-4, angle=1.0, head_at=[0.0, 0.0, 0.0])
        head = dict(kind="skein", radius=20e-6, pinned=True,
                    peel=dict(force_ratio=7.0, exponent=1.0, drag="skein", velocity_scale=1.0))
    else:
        flow = dict(kind="linear", gradient=[list(r) for r in GRADIENT])
        thread.update(shape="points", points=_helix(200e-6))
        if case == "helix + skein":
            head = dict(kind="skein", radius=20e-6,
                        peel=dict(force_ratio=7.0, exponent=1.0, drag="skein", velocity_scale=1.0))
    return parse_scene(dict(
        name=f"order-{case}", model="filament", fluid=dict(viscosity=1e-3), flow=flow,
        thread=thread, tail=tail, head=head, run=dict(t_end=T_OBS, stop="t_end"),
        numerics=dict(nodes=64, dt=dt, refine=False, max_turn=3.0), output=dict(every=0.0)))


def positions_at(case: str, E: float, dt: float):
    f = Filament(order_scene(case, E, dt))
    t0 = time.process_time()
    status = f.advance(int(round(T_OBS / dt)))
    if status not in ("running", "t_end", "completed"):
        raise RuntimeError(f"{case}, E = {E:g}, dt = {dt:g}: {f.status}: {f.message}")
    return f.X.copy(), f.length, time.process_time() - t0


def order_rows(case: str, E: float):
    ref, L, _ = positions_at(case, E, REFERENCE_DT)
    rows = []
    for dt in LADDER:
        X, _, cpu = positions_at(case, E, dt)
        rows.append(dict(dt=dt, err=float(np.linalg.norm(X - ref, axis=1).max() / L), cpu=cpu))
    for k, r in enumerate(rows):
        r["order"] = math.log2(rows[k - 1]["err"] / r["err"]) if k > 0 and r["err"] > 0 else None
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench stiff_start", description=__doc__.split("\n\n")[0])
    p.add_argument("--part", choices=("drift", "order", "all"), default="all")
    a = p.parse_args(argv)
    if a.part in ("drift", "all"):
        print(f"**Start-up drift**: {WAVE} to t = 0.2 s, fixed steps")
        print()
        print("| dt (s) | steps | centroid moved (um) | largest energy rise / E(0) | CPU (s) |")
        print("|---:|---:|---:|---:|---:|")
        for dt in DRIFT_STEPS:
            r = drift_row(dt)
            print(f"| {dt:g} | {r['steps']} | {r['drift_um']:.4f} | {r['rise']:.1e} | {r['cpu']:.2f} |", flush=True)
        print()
    if a.part in ("order", "all"):
        print(f"**Time order on curved threads**: node positions at t = {T_OBS:g} s against "
              f"dt = {REFERENCE_DT:.4g} s, 64 nodes, error = max node distance / L")
        print()
        print("| case | E (N m^2) | " + " | ".join(f"error at {dt:g}" for dt in LADDER)
              + " | orders | mean order |")
        print("|---|---:|" + "---:|" * (len(LADDER) + 2))
        for case in ("sine", "helix", "arc + skein", "helix + skein"):
            for E in STIFFNESSES:
                rows = order_rows(case, E)
                orders = [r["order"] for r in rows[1:]]
                mean = math.log2(rows[0]["err"] / rows[-1]["err"]) / (len(rows) - 1)
                print(f"| {case} | {E:g} | " + " | ".join(f"{r['err']:.2e}" for r in rows)
                      + " | " + ", ".join(f"{o:.2f}" for o in orders) + f" | {mean:.2f} |", flush=True)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
