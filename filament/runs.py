"""Reading a finished (or interrupted) run directory back: :func:`load_run`.

>>> run = filament.load_run("out/pinned_skein")          # doctest: +SKIP
>>> run.history["t"], run.history["L"]                    # numpy arrays, one per column
>>> run.summary["t50"], run.scene["thread"]["radius"]
>>> mesh = run.frames[-1]                                 # a pyvista.MultiBlock
>>> mesh["thread"].point_data["tension"], mesh["spheres"]

Frames are read from ``frames.pvd`` + ``frames/*.vtp`` or from ``frames.xdmf`` +
``frames/frames-*.h5`` (``output.format = "xdmf"``; also the single ``frames.h5`` of that
layout), whichever the run has, one frame at a
time when it is asked for.  Each frame is a :class:`pyvista.MultiBlock` with the
blocks

* ``"thread"``: the centreline polyline with its point arrays (``tension``,
  ``arclength``, ``velocity``, ...) and field data (``TimeValue``, ``L``, ...);
* ``"skeins"``: one point per skein with ``radius``, ``velocity``, ``skein_id``, and the
  field ``skein_names`` (``skein_id`` -> the end it belongs to); no points once every
  skein is depleted;
* ``"spheres"``: every skein not yet depleted as a sphere surface of its radius, one data
  set, with the point arrays ``radius`` and ``skein_id``.

These are the names of the frame files' parts (docs/output.md, "Block names"), so ParaView,
pyvista reading a frame's files and this reader show the same blocks.
A run of several threads (``[[threads]]``) has a block per thread, by name, each holding
the blocks above (``run.frames[-1]["a"]["thread"]``); ``history`` then has a ``thread``
column of names (:meth:`Run.thread_history` gives one thread's rows), ``run.threads`` the
names and ``summary["threads"]`` each thread's results.

:func:`read_frame_arrays` gives the same content as plain numpy arrays without
pyvista; ``filament convert`` uses it.
"""
from __future__ import annotations

import csv
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np

__all__ = ["load_run", "Run", "Frames", "read_frame_arrays", "frame_times", "frame_format"]


def frame_format(run_path: str | Path) -> str | None:
    """``"vtp"`` (frames.pvd), ``"xdmf"`` (frames.xdmf) or None (a run without frames)."""
    run_path = Path(run_path)
    if (run_path / "frames.pvd").is_file():
        return "vtp"
    if (run_path / "frames.xdmf").is_file():
        return "xdmf"
    return None


# --------------------------------------------------------------------------- .vtp series
def _vtp_entries(run_path: Path) -> list[dict]:
    from .output.vtk import PARTS, read_pvd

    frames: dict[float, dict] = {}
    for e in read_pvd(run_path / "frames.pvd"):
        if e["file"].endswith(".vtm"):   # several threads: the frame's multiblock file
            frames[e["timestep"]] = {"t": e["timestep"], "vtm": run_path / e["file"]}
            continue
        frames.setdefault(e["timestep"], {"t": e["timestep"]})[PARTS.get(e["part"], str(e["part"]))] = \
            run_path / e["file"]
    return [frames[t] for t in sorted(frames)]


def _thread_parts(parts: dict) -> dict:
    skeins = _read_vtp(parts["skeins"]) if "skeins" in parts else None
    if skeins is not None and len(skeins["points"]) == 0:
        skeins = None
    return {"thread": _read_vtp(parts["thread"]), "skeins": skeins}


def _read_vtp(path: Path) -> dict:
    import pyvista as pv

    mesh = pv.read(path)
    field_data = {}
    for k in mesh.field_data.keys():
        v = np.asarray(mesh.field_data[k])
        field_data[k] = v.tolist() if v.dtype.kind in "US" else (float(v[0]) if v.size == 1 else v)
    return {"points": np.asarray(mesh.points, float),
            "point_data": {k: np.asarray(mesh.point_data[k]) for k in mesh.point_data.keys()},
            "field_data": field_data}


# --------------------------------------------------------------------------- .xdmf series
def _strings(values) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in values]


def _read_h5_group(g) -> dict:
    field_data = dict(zip(_strings(g.attrs.get("field_names", [])),
                          (float(v) for v in g.attrs.get("field_values", []))))
    if "skein_names" in g.attrs:
        field_data["skein_names"] = _strings(g.attrs["skein_names"])
    return {"points": g["points"][()],
            "point_data": {k: g[k][()] for k in g.keys() if k != "points"},
            "field_data": field_data}


def _xdmf_frame(h5, key: str) -> dict:
    """The frame stored under ``key`` in an open frame file, as :func:`read_frame_arrays`."""
    thread = _read_h5_group(h5["thread"][key])
    skeins = _read_h5_group(h5["skeins"][key]) if key in h5.get("skeins", {}) else None
    return {"t": float(h5["thread"][key].attrs["t"]), "thread": thread, "skeins": skeins}


# --------------------------------------------------------------------------- common
def frame_times(run_path: str | Path) -> np.ndarray:
    """Simulated times (s) of the frames of a run, in order."""
    run_path = Path(run_path)
    fmt = frame_format(run_path)
    if fmt == "vtp":
        return np.array([e["t"] for e in _vtp_entries(run_path)])
    if fmt == "xdmf":
        from .output.xdmf import stored_frames

        return np.array([t for _, _, t in stored_frames(run_path)])
    return np.zeros(0)


def read_frame_arrays(run_path: str | Path, index: int) -> dict:
    """Frame ``index`` of a run as numpy arrays: ``{"t": t, "thread": part, "skeins": part}``,
    each part ``{"points": (N, 3), "point_data": {...}, "field_data": {...}}``; the
    skeins part is None when no skein is left.  ``skeins["field_data"]["skein_names"]``
    names each skein (its end)."""
    run_path = Path(run_path)
    fmt = frame_format(run_path)
    if fmt == "vtp":
        entry = _vtp_entries(run_path)[index]
        if "vtm" in entry:
            from .output.vtk import read_vtm

            return {"t": entry["t"], "threads": {name: _thread_parts(parts)
                                                 for name, parts in read_vtm(entry["vtm"])}}
        return {"t": entry["t"], **_thread_parts(entry)}
    if fmt == "xdmf":
        import h5py

        from .output.xdmf import stored_frames

        path, key, _ = stored_frames(run_path)[index]
        with h5py.File(path, "r") as h5:
            return _xdmf_frame(h5, key)
    raise FileNotFoundError(f"{run_path} has no frames (frames.pvd or frames.xdmf)")


def _skein_names(skeins: dict) -> list[str]:
    names = skeins["field_data"].get("skein_names")
    n = len(skeins["points"])
    if isinstance(names, (list, tuple)) and len(names) == n:
        return [str(x) for x in names]
    return [str(j) for j in range(n)]


def frame_multiblock(arrays: dict):
    """A :class:`pyvista.MultiBlock` from :func:`read_frame_arrays` (blocks in the module doc;
    several threads: a block per thread, by name, each holding those blocks)."""
    import pyvista as pv

    from .output.vtk import sphere_mesh

    if "threads" in arrays:
        return pv.MultiBlock({name: frame_multiblock(parts) for name, parts in arrays["threads"].items()})

    th = arrays["thread"]
    n = len(th["points"])
    thread = pv.PolyData(th["points"], lines=np.concatenate([[n], np.arange(n)]) if n >= 2 else None)
    for k, v in th["point_data"].items():
        thread.point_data[k] = v
    for k, v in th["field_data"].items():
        thread.field_data[k] = np.atleast_1d(v)
    blocks = {"thread": thread}
    sk = arrays["skeins"]
    skeins, spheres = pv.PolyData(), pv.PolyData()
    if sk is not None:
        pts = sk["points"]
        skeins = pv.PolyData(pts)
        for k, v in sk["point_data"].items():
            skeins.point_data[k] = v
        for k, v in sk["field_data"].items():
            skeins.field_data[k] = np.atleast_1d(np.asarray(v))
        # every skein's sphere surface in one data set, as the frame files' spheres part
        radius = np.asarray(sk["point_data"]["radius"], float)
        pieces, ids = [], []
        for j in range(len(pts)):
            if radius[j] > 0.0:
                p, conn, _ = sphere_mesh(pts[j], radius[j])
                faces = np.column_stack([np.full(len(conn) // 3, 3), conn.reshape(-1, 3)]).ravel()
                sphere = pv.PolyData(p, faces=faces)
                sphere.point_data["radius"] = np.full(len(p), radius[j])
                sphere.point_data["skein_id"] = np.full(len(p), j, dtype=np.int64)
                pieces.append(sphere)
        if pieces:
            spheres = pieces[0].merge(pieces[1:]) if len(pieces) > 1 else pieces[0]
        spheres.field_data["skein_names"] = np.array(_skein_names(sk))
    blocks["skeins"] = skeins
    blocks["spheres"] = spheres
    return pv.MultiBlock(blocks)


class Frames:
    """The frames of a run, read on access: ``len(frames)``, ``frames[i]`` (a
    :class:`pyvista.MultiBlock`, negative ``i`` from the end), iteration; ``times``."""

    def __init__(self, run_path: Path):
        self.run_path = Path(run_path)
        self.times = frame_times(self.run_path)
        self.format = frame_format(self.run_path)

    def __len__(self) -> int:
        return len(self.times)

    def __getitem__(self, index: int):
        n = len(self)
        i = int(index)
        if not -n <= i < n:
            raise IndexError(f"frame {index} of {n}")
        return frame_multiblock(read_frame_arrays(self.run_path, i % n))

    def __iter__(self) -> Iterator:
        for i in range(len(self)):
            yield self[i]

    def at(self, t: float):
        """The frame nearest to simulated time ``t`` (s)."""
        return self[int(np.argmin(np.abs(self.times - float(t))))]


@dataclass
class Run:
    """A run directory read back (see :func:`load_run`)."""

    path: Path
    history: dict[str, np.ndarray]
    summary: dict
    scene: dict
    frames: Frames = field(repr=False)

    @property
    def times(self) -> np.ndarray:
        """Frame times, s."""
        return self.frames.times

    @property
    def threads(self) -> list[str]:
        """The thread names of a run of several threads (``[[threads]]``), else []."""
        return list(self.summary.get("threads", {})) or [
            e["name"] for e in self.scene.get("threads", [])]

    def thread_history(self, name: str) -> dict[str, np.ndarray]:
        """The ``history.csv`` rows of one thread of a run of several threads."""
        if "thread" not in self.history:
            raise KeyError(f"{str(self.path)!r} is a run of one thread (no thread column)")
        rows = self.history["thread"] == name
        if not rows.any():
            raise KeyError(f"no thread {name!r} in {str(self.path)!r}; threads: {', '.join(self.threads)}")
        return {k: v[rows] for k, v in self.history.items() if k != "thread"}


def _read_history(path: Path) -> dict[str, np.ndarray]:
    """history.csv as one array per column: floats, and the names of a ``thread`` column."""
    if not path.is_file():
        return {}
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        rows = [r for r in reader if len(r) == len(header)]
    out = {}
    for j, name in enumerate(header):
        column = [r[j] for r in rows]
        out[name] = np.array(column, dtype=str) if name == "thread" else np.array(column, dtype=float)
    return out


def _read_scene(run_path: Path) -> dict:
    toml, js = run_path / "scene.toml", run_path / "scene.json"
    if toml.is_file():
        return tomllib.loads(toml.read_text(encoding="utf-8"))
    if js.is_file():
        return json.loads(js.read_text(encoding="utf-8"))
    return {}


def load_run(path: str | Path) -> Run:
    """Read the run directory ``path``.

    Returns a :class:`Run` with ``history`` (``history.csv`` as a dict of numpy arrays,
    one per column), ``summary`` (``summary.json``; empty for a run that has not
    finished), ``scene`` (the scene the run recorded, from ``scene.toml`` or
    ``scene.json``, as nested dicts) and ``frames`` (:class:`Frames`: pyvista meshes
    with named blocks, read when indexed).  Raises ``FileNotFoundError`` if ``path``
    holds no run.
    """
    run_path = Path(path)
    if not run_path.is_dir():
        raise FileNotFoundError(f"run directory {str(run_path)!r} does not exist")
    markers = ("history.csv", "summary.json", "frames.pvd", "frames.xdmf", "scene.toml", "scene.json")
    if not any((run_path / m).exists() for m in markers):
        raise FileNotFoundError(f"{str(run_path)!r} holds no run (no history.csv, summary.json or frames)")
    summary_path = run_path / "summary.json"
    summary = json.loads(summary_path.read_text(encoding="utf-8")) if summary_path.is_file() else {}
    return Run(path=run_path, history=_read_history(run_path / "history.csv"), summary=summary,
               scene=_read_scene(run_path), frames=Frames(run_path))
