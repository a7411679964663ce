"""``filament bench tolerance``: the tolerance asked for against the error delivered,
through to depletion, on tilted case C.

``scenarios/curved/free_skein_extension_angle.toml`` (a free skein and a free thread in
planar extension, E = 5e-18, 32 nodes) with the thread at 30, 45 and 70 degrees to the
stretching axis, at ``numerics.rtol`` = 1e-3 .. 1e-8: t50 and t_dep against the exact
tilted reduced model (``model = "reduced"``, ``filament/reduced/tilted.py``), their
relative errors in units of rtol, the steps, rejected steps and CPU time of the
stepping.  A run that stops before depleting is a row with its status and message.

``--long``: the delivered error over a long run, ``scenarios/curved/shear_skein.toml``
(a free skein and its thread turning in shear, 3 s) at rtol = 1e-4 .. 1e-6: the thread
length at t = 1, 2 and 3 s (dense output) against a Richardson extrapolation of fixed
steps dt = 2.5e-5 and 1.25e-5 s, in units of rtol.  Prints markdown.
"""
from __future__ import annotations

import argparse
import math
import time

from ..bundled import bundled_root
from ..engine import Filament
from ..reduced.model import reduced_case
from ..reduced.tilted import tilted_times
from ..scene import load_scene, with_settings

ROOT = bundled_root()
SCENE = "scenarios/curved/free_skein_extension_angle.toml"
ANGLES_DEG = (30.0, 45.0, 70.0)
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


def reference(angle_deg: float) -> tuple[float, float]:
    """t50 and t_dep of the tilted reduced model at ``angle_deg``."""
    scene = with_settings(load_scene(ROOT / SCENE), {"thread.angle": math.radians(angle_deg)})
    r = tilted_times(reduced_case(scene).case)
    return float(r.t50), float(r.t_dep)


def full_row(angle_deg: float, rtol: float) -> dict:
    scene = with_settings(load_scene(ROOT / SCENE), {"thread.angle": math.radians(angle_deg),
                                                      "numerics.rtol": rtol, "output.every": 0.0})
    f = Filament(scene)
    f.warm_up()
    t0 = time.process_time()
    status = f.advance_to(scene.run.t_end)
    cpu = time.process_time() - t0
    return dict(status=status, t50=f.t50, t_dep=f.t_dep, steps=f.steps,
                rejected=int(f.state.sc[7]), cpu=cpu, message=f.message, t=f.t)


def _cell(value, ref, rtol):
    if value is None or not math.isfinite(value):
        return "-", "-"
    e = value / ref - 1.0
    return f"{e:+.2e}", f"{abs(e) / rtol:.2f}"


LONG_SCENE = "scenarios/curved/shear_skein.toml"
LONG_TIMES = (1.0, 2.0, 3.0)


def lengths_at(settings: dict, times=LONG_TIMES) -> tuple[list, int, float]:
    """The thread length at ``times`` (dense output), the steps and the CPU time."""
    f = Filament(with_settings(load_scene(ROOT / LONG_SCENE), {"output.every": 0.0, **settings}))
    f.warm_up()
    t0 = time.process_time()
    out = []
    for t in times:
        status = f.advance_to(t)
        if status != "running":
            raise RuntimeError(f"{LONG_SCENE} {settings}: {f.status}: {f.message}")
        out.append(f.at(t).length if f.t > t else f.length)
    return out, f.steps, time.process_time() - t0


def long_run_table(rtols=(1e-4, 1e-5, 1e-6)) -> None:
    coarse, _, _ = lengths_at({"numerics.dt": 2.5e-5})
    fine, _, _ = lengths_at({"numerics.dt": 1.25e-5})
    ref = [b + (b - a) / 3.0 for a, b in zip(coarse, fine)]
    print(f"**Delivered error over a long run** ({LONG_SCENE}; thread length against the "
          "Richardson extrapolation of fixed dt = 2.5e-5 and 1.25e-5 s, in units of rtol; "
          f"the finer fixed run is within {max(abs(b / r - 1) for b, r in zip(fine, ref)):.1e} of it)")
    print()
    print("| rtol | " + " | ".join(f"t = {t:g} s" for t in LONG_TIMES) + " | steps | CPU (s) |")
    print("|---:|" + "---:|" * (len(LONG_TIMES) + 2))
    for rtol in rtols:
        vals, steps, cpu = lengths_at({"numerics.rtol": rtol})
        print(f"| {rtol:g} | " + " | ".join(f"{abs(v / r - 1) / rtol:.2f}" for v, r in zip(vals, ref))
              + f" | {steps} | {cpu:.2f} |", flush=True)
    print()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench tolerance", description=__doc__.split("\n\n")[0])
    p.add_argument("--angles-deg", default=",".join(f"{a:g}" for a in ANGLES_DEG))
    p.add_argument("--rtols", default=",".join(f"{r:g}" for r in RTOLS))
    p.add_argument("--long", action="store_true", help="the delivered error over a long run instead")
    a = p.parse_args(argv)
    if a.long:
        long_run_table()
        return 0
    angles = [float(x) for x in a.angles_deg.split(",")]
    rtols = [float(x) for x in a.rtols.split(",")]
    print(f"**Tilted case C to depletion** ({SCENE}, 32 nodes; errors against the tilted "
          "reduced model, and in units of rtol)")
    print()
    print("| angle (deg) | rtol | status | t50 error | / rtol | t_dep error | / rtol | steps | rejected | CPU (s) |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for angle in angles:
        t50_ref, tdep_ref = reference(angle)
        for rtol in rtols:
            r = full_row(angle, rtol)
            e50, u50 = _cell(r["t50"], t50_ref, rtol)
            edep, udep = _cell(r["t_dep"], tdep_ref, rtol)
            status = r["status"] if r["status"] != "blowup" else f"stopped at t = {r['t']:.6f} s"
            print(f"| {angle:g} | {rtol:g} | {status} | {e50} | {u50} | {edep} | {udep} | "
                  f"{r['steps']} | {r['rejected']} | {r['cpu']:.2f} |", flush=True)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
