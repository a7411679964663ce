"""``filament bench frames``: wall time to write one VTK frame (SPEC section 4 outputs).

Prints, for N = 256 and 4096 nodes, the median time of a whole frame (thread +
skein points + skein spheres + the .pvd rewrite) for

* ``numpy``: :class:`filament.output.vtk.FrameSeries` as used by the engine
  (own appended-raw writer, fsync on), also with fsync off and without spheres;
* ``vtk``: the same thread file through ``vtkXMLPolyDataWriter`` (appended raw),
  for comparison — the reason the numpy writer is the default;
* ``xdmf``: :class:`filament.output.xdmf.XdmfFrameSeries` (``output.format = "xdmf"``:
  HDF5 files and their XDMF index), fsync on and off;

and the cost relative to one time step at the engine's target speed of 1e7
node-steps/s (``cost / (N * 1e-7 s)``): a value of 20 means one frame costs as
much as 20 steps.  ``--series F`` then writes whole series of F frames (N = the
first size, fsync off as in runs) in both formats and prints the total time, the
worst single frame (the XDMF index is rewritten, and a new HDF5 file begun, after
frames 1, 2, 4, ..., every 256th and then every further eighth), the number of files and
the bytes.  A benchmark measures, never asserts.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from ..output.vtk import FrameSeries
from ..output.vtk_synthetic import synthetic_frame

TARGET_NODE_STEPS_PER_S = 1e7


def _median_time(fn, repeats: int) -> float:
    fn()  # warm up (first file in a folder, imports)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _series_case(root: Path, n: int, repeats: int, **kw) -> float:
    s = FrameSeries(root, **kw)
    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    k = [0]

    def one():
        s.write(1e-3 * k[0], pts, pd, skeins=sk, field_data=fd)
        k[0] += 1

    return _median_time(one, repeats)


def _xdmf_case(root: Path, n: int, repeats: int, **kw) -> float:
    from ..output.xdmf import XdmfFrameSeries

    s = XdmfFrameSeries(root, **kw)
    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    k = [0]

    def one():
        s.write(1e-3 * k[0], pts, pd, skeins=sk, field_data=fd)
        k[0] += 1

    try:
        return _median_time(one, repeats)
    finally:
        s.close()


def _whole_series(root: Path, fmt: str, n: int, frames: int) -> tuple[float, float, int, int]:
    """(total s, worst frame s, files, bytes) of ``frames`` frames written as ``fmt``."""
    from ..output.series import open_frame_series

    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    worst = 0.0
    t0 = time.perf_counter()
    s = open_frame_series(root, fmt, fsync=False)
    for k in range(frames):
        t1 = time.perf_counter()
        s.write(1e-3 * k, pts, pd, skeins=sk, field_data=fd)
        worst = max(worst, time.perf_counter() - t1)
    s.close()
    total = time.perf_counter() - t0
    files = [p for p in root.rglob("*") if p.is_file()]
    return total, worst, len(files), sum(p.stat().st_size for p in files)


def _vtk_case(root: Path, n: int, repeats: int) -> float:
    import pyvista as pv
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    k = [0]
    (root / "frames").mkdir(parents=True, exist_ok=True)

    def one():
        mesh = pv.lines_from_points(pts)
        for name, a in pd.items():
            mesh.point_data[name] = a
        for name, v in fd.items():
            mesh.field_data[name] = np.array([v])
        path = root / "frames" / f"thread_{k[0]:06d}.vtp"
        tmp = path.with_name("." + path.name + ".tmp")
        w = vtkXMLPolyDataWriter()
        w.SetFileName(str(tmp))
        w.SetInputData(mesh)
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        w.Write()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        k[0] += 1

    return _median_time(one, repeats)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench frames", description=__doc__.split("\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 4096])
    p.add_argument("--repeats", type=int, default=21)
    p.add_argument("--dir", help="where to write (default: a temporary folder under the cwd's filesystem)")
    p.add_argument("--series", type=int, default=0, metavar="F",
                   help="also write whole series of F frames in both formats (e.g. 10000)")
    a = p.parse_args(argv)
    cases = [
        ("numpy, FrameSeries, fsync on", lambda r, n: _series_case(r, n, a.repeats)),
        ("numpy, no sphere meshes", lambda r, n: _series_case(r, n, a.repeats, sphere_mesh=False)),
        ("numpy, fsync off (what runs use)", lambda r, n: _series_case(r, n, a.repeats, fsync=False)),
        ("vtk writer, thread file only", lambda r, n: _vtk_case(r, n, a.repeats)),
        ("xdmf (h5py), fsync on", lambda r, n: _xdmf_case(r, n, a.repeats)),
        ("xdmf (h5py), fsync off (as runs)", lambda r, n: _xdmf_case(r, n, a.repeats, fsync=False)),
    ]
    print(f"frame write cost, median of {a.repeats}; relative = cost / (N * 1e-7 s), "
          f"i.e. in steps at {TARGET_NODE_STEPS_PER_S:.0e} node-steps/s")
    print(f"{'writer':<38} {'N':>6} {'ms/frame':>10} {'relative':>10}")
    base = Path(a.dir) if a.dir else Path.cwd()
    for label, fn in cases:
        for n in a.sizes:
            with tempfile.TemporaryDirectory(dir=base if base.is_dir() else None, prefix=".bench_frames") as d:
                t = fn(Path(d), n)
            rel = t / (n / TARGET_NODE_STEPS_PER_S)
            print(f"{label:<38} {n:>6} {1e3 * t:>10.3f} {rel:>10.1f}")
    if a.series:
        n = a.sizes[0]
        print(f"\nwhole series of {a.series} frames, N = {n}, fsync off")
        print(f"{'format':<8} {'total s':>9} {'ms/frame':>9} {'worst ms':>9} {'files':>7} {'MB':>8}")
        for fmt in ("vtp", "xdmf"):
            with tempfile.TemporaryDirectory(dir=base if base.is_dir() else None, prefix=".bench_frames") as d:
                total, worst, files, size = _whole_series(Path(d), fmt, n, a.series)
            print(f"{fmt:<8} {total:>9.2f} {1e3 * total / a.series:>9.3f} {1e3 * worst:>9.1f} "
                  f"{files:>7} {size / 1e6:>8.1f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
