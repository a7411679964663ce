"""``filament convert RUN --to xdmf|vtu``: the frames of a finished run in another format.

* ``--to xdmf``: ``frames.xdmf`` + ``frames/frames-*.h5`` (one XDMF + HDF5 time series, as
  ``output.format = "xdmf"`` writes it; :mod:`filament.output.xdmf`);
* ``--to vtu``: one VTK unstructured-grid file per frame and part, written by meshio,
  ``vtu/thread_000000.vtu``, ``vtu/skeins_000000.vtu``, listed with their times and
  block names in ``frames_vtu.pvd`` (for tools that read .vtu but not .vtp).  A run of
  several threads gets each thread's files in ``vtu/<name>/`` and, per frame, a
  multiblock ``vtu/frame_000000.vtm`` with a block per thread named after it (as its
  ``frames/*.vtm``), which ``frames_vtu.pvd`` lists.

Each frame keeps its own point count (a thread's may change from frame to frame).

The source is whichever series the run has (``frames.pvd`` or ``frames.xdmf``); the
converted files go into ``--out`` (default: the run directory itself).  Existing
output files are refused without ``--force``.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .runs import frame_format, frame_times, read_frame_arrays
from .scene import SceneError


def add_arguments(p) -> None:
    p.add_argument("run", help="run directory (with frames.pvd or frames.xdmf)")
    p.add_argument("--to", required=True, choices=("xdmf", "vtu"), help="target format")
    p.add_argument("--out", help="folder for the converted files (default: the run directory)")
    p.add_argument("--force", action="store_true", help="replace converted files that exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _skein_list(skeins: dict | None) -> list[dict]:
    if skeins is None:
        return []
    names = skeins["field_data"].get("skein_names")
    n = len(skeins["points"])
    if not isinstance(names, (list, tuple)) or len(names) != n:
        names = [str(j) for j in range(n)]
    pd = skeins["point_data"]
    vel = pd.get("velocity", np.zeros((n, 3)))
    return [{"name": names[j], "center": skeins["points"][j], "radius": float(pd["radius"][j]),
             "velocity": vel[j]} for j in range(n)]


def to_xdmf(run: Path, out: Path, progress=None) -> Path:
    """Write the frames of ``run`` as ``out/frames.xdmf`` + ``out/frames/frames-*.h5``."""
    from .output.xdmf import XdmfFrameSeries

    n = len(frame_times(run))
    with XdmfFrameSeries(out, fsync=True) as series:
        for i in range(n):
            fr = read_frame_arrays(run, i)
            th = fr["thread"]
            fields = {k: v for k, v in th["field_data"].items()
                      if k not in ("TimeValue", "skein_names") and np.ndim(v) == 0}
            series.write(fr["t"], th["points"], th["point_data"], skeins=_skein_list(fr["skeins"]),
                         field_data=fields)
            if progress is not None:
                progress.update(i + 1)
    return out / "frames.xdmf"


def _write_vtu_parts(fr: dict, folder: Path, i: int) -> list[tuple[str, str]]:
    """Write the thread and skeins parts of one thread's frame ``i`` (``fr``, as
    :func:`filament.runs.read_frame_arrays` gives it) into ``folder``; returns
    ``[(part, file name)]``."""
    import meshio

    written = []
    for part, arrays in (("thread", fr["thread"]), ("skeins", fr["skeins"])):
        if arrays is None:
            continue
        pts = arrays["points"]
        n = len(pts)
        if part == "thread" and n >= 2:
            cells = [("line", np.column_stack([np.arange(n - 1), np.arange(1, n)]))]
        else:
            cells = [("vertex", np.arange(n).reshape(-1, 1))]
        field = {k: np.atleast_1d(np.asarray(v, float)) for k, v in arrays["field_data"].items()
                 if k != "skein_names"}
        mesh = meshio.Mesh(pts, cells, point_data=dict(arrays["point_data"]), field_data=field)
        name = f"{part}_{i:06d}.vtu"
        meshio.write(folder / name, mesh, file_format="vtu")
        written.append((part, name))
    return written


def to_vtu(run: Path, out: Path, progress=None) -> Path:
    """Write the frames of ``run`` as ``out/vtu/*.vtu`` (meshio) and ``out/frames_vtu.pvd``
    (several threads: ``out/vtu/<name>/*.vtu`` and a ``out/vtu/frame_*.vtm`` per frame)."""
    from .output.vtk import _BYTE_ORDER, _atomic_write_bytes, _xml_name

    folder = out / "vtu"
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for i in range(len(frame_times(run))):
        fr = read_frame_arrays(run, i)
        if "threads" not in fr:
            for part, name in _write_vtu_parts(fr, folder, i):
                entries.append((fr["t"], 0 if part == "thread" else 1, part, f"vtu/{name}"))
        else:   # a block per thread, named after it, as the run's own frames/*.vtm
            blocks = []
            for k, (thread, parts) in enumerate(fr["threads"].items()):
                (folder / thread).mkdir(exist_ok=True)
                sets = "".join(f'    <DataSet index="{j}" name="{part}" file="{_xml_name(thread)}/{name}"/>\n'
                               for j, (part, name) in enumerate(_write_vtu_parts(parts, folder / thread, i)))
                blocks.append(f'  <Block index="{k}" name="{_xml_name(thread)}">\n{sets}  </Block>\n')
            vtm = f"frame_{i:06d}.vtm"
            text = ('<?xml version="1.0"?>\n'
                    f'<VTKFile type="vtkMultiBlockDataSet" version="1.0" byte_order="{_BYTE_ORDER}">\n'
                    "<vtkMultiBlockDataSet>\n" + "".join(blocks) + "</vtkMultiBlockDataSet>\n</VTKFile>\n")
            _atomic_write_bytes(folder / vtm, [text.encode()])
            entries.append((fr["t"], 0, "threads", f"vtu/{vtm}"))
        if progress is not None:
            progress.update(i + 1)
    rows = "".join(f'    <DataSet timestep="{t!r}" group="" part="{p}" name="{nm}" file="{f}"/>\n'
                   for t, p, nm, f in entries)
    pvd = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
           f"{rows}  </Collection>\n</VTKFile>\n")
    _atomic_write_bytes(out / "frames_vtu.pvd", [pvd.encode()])
    return out / "frames_vtu.pvd"


def main(args) -> int:
    from .progress import Progress

    run = Path(args.run)
    fmt = frame_format(run)
    if fmt is None:
        raise SceneError("run", f"must be a run directory with frames (frames.pvd or frames.xdmf), "
                                f"got {str(run)!r}")
    if fmt == "vtp" and args.to == "xdmf" and \
            (run / "frames.pvd").read_text(encoding="utf-8").find(".vtm\"") >= 0:
        raise SceneError("--to", f"xdmf takes a run of one thread; this one holds several "
                                 f"(frames/*.vtm), whose frames are already one series "
                                 f"(--to vtu converts them), got {str(run)!r}")
    if fmt == args.to:
        raise SceneError("--to", f"must differ from the run's own frame format, got {args.to!r} "
                                 f"for a run written as {fmt}")
    out = Path(args.out) if args.out else run
    if args.to == "xdmf":   # frames/ may hold the run's own .vtp files: only the .h5 files are targets
        from .output.xdmf import H5_NAME, frame_files

        targets = [out / "frames.xdmf", out / H5_NAME] + [p for p in frame_files(out) if p.name != H5_NAME]
    else:
        targets = [out / "frames_vtu.pvd", out / "vtu"]
    existing = [p for p in targets if p.exists()]
    if existing and not args.force:
        raise SceneError("--out", f"{str(existing[0])!r} already exists; use --force to replace it")
    for p in existing:
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    n = len(frame_times(run))
    bar = Progress(n, quiet=args.quiet, label=f"frames -> {args.to}", unit="frames")
    try:
        path = (to_xdmf if args.to == "xdmf" else to_vtu)(run, out, bar)
    finally:
        bar.close()
    print(f"converted {n} frames of {run} ({fmt}) -> {path}")
    return 0
