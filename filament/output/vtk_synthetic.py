"""A synthetic run directory (frames + history.csv) for tests, benchmarks and docs figures.

Not physics: a curved thread of growing length between two shrinking skeins, with
the arrays the engine writes (SPEC section 4), so the output and rendering code can
be exercised without running the engine.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .series import open_frame_series

__all__ = ["synthetic_frame", "write_synthetic_run"]

L0, L1 = 1e-4, 0.167         # thread length from 100 um to 16.7 cm (m)
R_SKEIN0 = 1e-4               # initial skein radius (m)


def synthetic_frame(n: int, t: float, t_end: float = 1.0):
    """``(points, point_data, skeins, field_data)`` of a frame at time ``t`` with ``n`` nodes."""
    f = min(max(t / t_end, 0.0), 1.0)
    L = L0 * (L1 / L0) ** f
    s = np.linspace(0.0, L, n)
    # a gentle S-curve in the x-y plane with a little out-of-plane twist
    u = s / L
    x = s - 0.5 * L
    y = 0.12 * L * np.sin(2 * math.pi * u) * (1 - 0.4 * u)
    z = 0.03 * L * np.sin(math.pi * u)
    pts = np.column_stack([x, y, z])
    d = np.gradient(pts, s, axis=0)
    dd = np.gradient(d, s, axis=0)
    curvature = np.linalg.norm(np.cross(d, dd), axis=1) / np.maximum(np.linalg.norm(d, axis=1) ** 3, 1e-300)
    tension = 1e-9 * np.sin(math.pi * u) * (1 + 0.5 * np.cos(6 * math.pi * u + 3 * f))
    velocity = np.column_stack([0.05 * (u - 0.5), -0.02 * y / L, np.zeros(n)])
    point_data = {
        "arclength": s,
        "material_age": t * (1 - u),
        "tension": tension,
        "curvature": curvature,
        "velocity": velocity,
        "drag": -1e-6 * velocity,
    }
    r_tail = R_SKEIN0 * (1 - 0.5 * f) ** (1 / 3)
    r_head = R_SKEIN0 * (1 - 0.9 * f) ** (1 / 3)
    skeins = [
        {"name": "tail", "center": pts[0] - r_tail * d[0] / np.linalg.norm(d[0]),
         "radius": r_tail, "velocity": velocity[0]},
        {"name": "head", "center": pts[-1] + r_head * d[-1] / np.linalg.norm(d[-1]),
         "radius": r_head, "velocity": velocity[-1]},
    ]
    field_data = {"t": t, "L": L, "tail_R": r_tail, "head_R": r_head}
    return pts, point_data, skeins, field_data


def write_synthetic_run(run_path: str | Path, n_frames: int = 6, n: int = 200,
                        t_end: float = 1.0, sphere_mesh: bool = True, format: str = "vtp") -> Path:
    """Write ``n_frames`` frames at t = 0 .. t_end and a matching ``history.csv``
    (``format``: ``"vtp"`` or ``"xdmf"``, as ``output.format``)."""
    run_path = Path(run_path)
    run_path.mkdir(parents=True, exist_ok=True)
    series = open_frame_series(run_path, format, sphere_mesh=sphere_mesh, fsync=False)
    rows = []
    for k in range(n_frames):
        t = t_end * k / max(n_frames - 1, 1)
        pts, pd, sk, fd = synthetic_frame(n, t, t_end)
        series.write(t, pts, pd, skeins=sk, field_data=fd)
    for t in np.linspace(0.0, t_end, 101):
        _, _, sk, fd = synthetic_frame(8, float(t), t_end)
        rows.append([t, fd["L"], fd["L"] * 1.05, fd["tail_R"], sk[0]["velocity"][0],
                     fd["head_R"], sk[1]["velocity"][0]])
    series.close()
    with open(run_path / "history.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["t", "L", "L_bound", "tail_R", "tail_V", "head_R", "head_V"])
        w.writerows(rows)
    return run_path


def write_synthetic_threads_run(run_path: str | Path, n_threads: int = 3, n_frames: int = 4,
                                n: int = 40, t_end: float = 1.0, spacing: float = 0.25) -> Path:
    """A run of several threads (one ``.vtm`` per frame, as a ``[[threads]]`` scene writes):
    ``n_threads`` synthetic threads named ``t0``, ``t1``, ... side by side, ``spacing`` times
    the final length apart in y.  Thread k has ``n + 8 k + 4 i`` points in frame i, so the
    point count differs between threads and changes from frame to frame."""
    from .vtk import ThreadFrameSeries

    run_path = Path(run_path)
    run_path.mkdir(parents=True, exist_ok=True)
    names = [f"t{k}" for k in range(n_threads)]
    series = ThreadFrameSeries(run_path, names, fsync=False)
    for i in range(n_frames):
        t = t_end * i / max(n_frames - 1, 1)
        frames = []
        for k in range(n_threads):
            pts, pd, sk, fd = synthetic_frame(n + 8 * k + 4 * i, t, t_end)
            shift = np.array([0.0, spacing * L1 * k, 0.0])
            sk = [dict(s, center=np.asarray(s["center"]) + shift) for s in sk]
            frames.append({"t": t, "points": pts + shift, "point_data": pd, "skeins": sk,
                           "field_data": fd})
        series.write(frames)
    series.close()
    return run_path
