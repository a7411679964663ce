"""VTK frames and the ``frames.pvd`` time series (SPEC section 4, "Outputs").

A run directory gets::

    frames.pvd                     one ParaView collection, every completed frame
    frames/thread_000000.vtp       part 0: the thread, a polyline tail -> head
    frames/skeins_000000.vtp       part 1: one vertex per skein (glyph-ready)
    frames/spheres_000000.vtp      part 2: each skein as a triangulated sphere
    flow.vti                       optional: the background flow on a grid

The parts are named in ``frames.pvd`` (``name="thread"``, ``"skeins"``,
``"spheres"``), which ParaView shows as the block names; the skein files carry
a string field ``skein_names`` (``skein_id`` -> end name, e.g. ``["head"]``), from
which :func:`filament.load_run` reads with the same blocks (docs/output.md, "Block names").
With ``output.format = "xdmf"`` the frames are one XDMF + HDF5 time series instead
(:mod:`filament.output.xdmf`).

Files are VTK XML PolyData with binary data in an *appended raw* block, written
by :func:`write_vtp` below with plain numpy rather than by ``vtkXMLPolyDataWriter``:
the engine then does not import VTK (about 0.3 s of start-up, see
``filament bench startup``) and a frame costs less (``filament bench frames``
measures both writers; numbers in docs/performance.md, "Frame output").
Every file is read back by pyvista and by ParaView in the tests.

Crash safety: each file, and ``frames.pvd`` after each frame, is written to a
temporary name in the same folder, fsync'ed and moved into place with
``os.replace``.  Frame files are in place before the .pvd that lists them, so a
process killed at any moment leaves a .pvd whose every listed frame is complete.
Files of an unfinished frame are not listed and are removed on resume.
"""
from __future__ import annotations

import functools
import math
import os
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

__all__ = ["FrameSeries", "ThreadFrameSeries", "write_vtp", "write_vti", "write_flow_grid",
           "read_pvd", "sphere_mesh", "PARTS", "PART_NAMES", "read_vtm"]

#: part number in frames.pvd -> file prefix
PARTS = {0: "thread", 1: "skeins", 2: "spheres"}
#: part number -> block name (the ``name`` of its DataSet in frames.pvd, shown by ParaView)
PART_NAMES = {0: "thread", 1: "skeins", 2: "spheres"}
_FRAME_RE = re.compile(r"^(thread|skeins|spheres)_(\d{6,})\.vtp$")
_VTM_RE = re.compile(r"^frame_(\d{6,})\.vtm$")
_BYTE_ORDER = "LittleEndian" if sys.byteorder == "little" else "BigEndian"
_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32",
              np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32",
              np.dtype(np.uint8): "UInt8"}
#: a frame is kept on resume if its time is <= t0 * (1 + _RESUME_RTOL) + _RESUME_ATOL
_RESUME_RTOL, _RESUME_ATOL = 1e-9, 1e-15


# ---------------------------------------------------------------------------- files
def _atomic_write_bytes(path: Path, chunks: Sequence[bytes], fsync: bool = True) -> None:
    """Write ``chunks`` to ``path`` so that ``path`` is either the old or the whole new
    file; a failure is an OSError naming ``path`` (not its temporary name)."""
    from .records import named_io

    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with named_io(path, tmp):
            with open(tmp, "wb") as fh:
                for c in chunks:
                    fh.write(c)
                fh.flush()
                if fsync:
                    os.fsync(fh.fileno())
            os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)   # a full disk gets its space back
        raise


def _as_array(a, dtype=np.float64) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=dtype)
    if a.dtype.byteorder not in ("=", "|"):
        a = a.astype(a.dtype.newbyteorder("="))
    return a


class _Appended:
    """Collects arrays for an ``<AppendedData encoding="raw">`` block (UInt64 headers)."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.offset = 0

    def add(self, a: np.ndarray) -> int:
        return self.add_bytes(a.tobytes())

    def add_bytes(self, raw: bytes) -> int:
        at = self.offset
        self.chunks.append(np.uint64(len(raw)).tobytes())
        self.chunks.append(raw)
        self.offset += 8 + len(raw)
        return at


def _data_array(app: _Appended, a: np.ndarray, name: str | None, ncomp: int | None = None) -> str:
    t = _VTK_TYPES[a.dtype]
    if ncomp is None:
        ncomp = 1 if a.ndim == 1 else a.shape[1]
    nm = f' Name="{_xml_name(name)}"' if name is not None else ""
    return (f'<DataArray type="{t}"{nm} NumberOfComponents="{ncomp}" format="appended" '
            f'offset="{app.add(a)}"/>')


def _xml_name(name: str) -> str:
    return (str(name).replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;"))


def _field_xml(app: _Appended, field_data: Mapping[str, float] | None) -> str:
    if not field_data:
        return ""
    rows = []
    for k, v in field_data.items():
        if isinstance(v, str) or (isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v)):
            # VTK's binary string array: the strings, each ended by a NUL byte
            words = [v] if isinstance(v, str) else list(v)
            raw = b"".join(w.encode() + b"\0" for w in words)
            rows.append(f'<Array type="String" Name="{_xml_name(k)}" NumberOfTuples="{len(words)}" '
                        f'format="appended" offset="{app.add_bytes(raw)}"/>')
            continue
        a = _as_array(np.atleast_1d(np.asarray(v, dtype=np.float64)).ravel())
        rows.append(f'<DataArray type="Float64" Name="{_xml_name(k)}" NumberOfTuples="{a.size}" '
                    f'NumberOfComponents="1" format="appended" offset="{app.add(a)}"/>')
    return "<FieldData>\n" + "\n".join(rows) + "\n</FieldData>\n"


def _point_data_xml(app: _Appended, point_data: Mapping[str, np.ndarray], n: int) -> str:
    rows = []
    for k, v in (point_data or {}).items():
        a = np.asarray(v)
        a = _as_array(a, np.int64 if a.dtype.kind in "iub" else np.float64)
        if a.shape[0] != n or a.ndim not in (1, 2):
            raise ValueError(f"point array {k!r} has shape {a.shape}, expected ({n},) or ({n}, k)")
        rows.append(_data_array(app, a, k))
    return "<PointData>\n" + "\n".join(rows) + "\n</PointData>\n" if rows else ""


def write_vtp(path: str | Path, points, point_data: Mapping[str, np.ndarray] | None = None,
              *, lines: Sequence[Sequence[int]] = (), verts: Sequence[int] = (),
              polys: tuple[np.ndarray, np.ndarray] | None = None,
              field_data: Mapping[str, float] | None = None, fsync: bool = True) -> None:
    """Write one VTK XML PolyData file (binary, appended raw), atomically.

    ``points`` (N, 2 or 3) in m; ``lines`` a list of point-index sequences (polylines);
    ``verts`` point indices drawn as vertices; ``polys`` ``(connectivity, offsets)``
    in VTK's layout (offsets = end of each cell); ``point_data`` name -> (N,) or
    (N, k) arrays; ``field_data`` name -> number, short 1-D array, string or list of
    strings.
    """
    path = Path(path)
    pts = _as_array(points)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points must be (N, 3) (or (N, 2)), got {pts.shape}")
    if pts.shape[1] == 2:
        pts = np.ascontiguousarray(np.column_stack([pts, np.zeros(len(pts))]))
    n = pts.shape[0]
    app = _Appended()
    field = _field_xml(app, field_data)
    pdata = _point_data_xml(app, point_data or {}, n)
    cells = {}
    line_list = [np.asarray(c, dtype=np.int64) for c in lines]
    if line_list:
        cells["Lines"] = (np.concatenate(line_list), np.cumsum([len(c) for c in line_list]))
    if len(verts):
        v = np.asarray(verts, dtype=np.int64)
        cells["Verts"] = (v, np.arange(1, len(v) + 1, dtype=np.int64))
    if polys is not None:
        cells["Polys"] = (np.asarray(polys[0], dtype=np.int64), np.asarray(polys[1], dtype=np.int64))
    counts = " ".join(f'NumberOf{k}="{len(cells[k][1]) if k in cells else 0}"'
                      for k in ("Verts", "Lines", "Strips", "Polys"))
    body = [f'<Piece NumberOfPoints="{n}" {counts}>\n', pdata,
            "<Points>\n", _data_array(app, pts, "Points", 3), "\n</Points>\n"]
    for k in ("Verts", "Lines", "Polys"):
        if k in cells:
            conn, offs = cells[k]
            body += [f"<{k}>\n", _data_array(app, _as_array(conn, np.int64), "connectivity", 1), "\n",
                     _data_array(app, _as_array(offs, np.int64), "offsets", 1), f"\n</{k}>\n"]
    body.append("</Piece>\n")
    head = ('<?xml version="1.0"?>\n'
            f'<VTKFile type="PolyData" version="1.0" byte_order="{_BYTE_ORDER}" header_type="UInt64">\n'
            "<PolyData>\n" + field + "".join(body) + "</PolyData>\n"
            '<AppendedData encoding="raw">\n_')
    tail = "\n</AppendedData>\n</VTKFile>\n"
    _atomic_write_bytes(path, [head.encode(), *app.chunks, tail.encode()], fsync=fsync)


def write_vti(path: str | Path, origin, spacing, shape, point_data: Mapping[str, np.ndarray],
              field_data: Mapping[str, float] | None = None) -> None:
    """Write VTK XML ImageData; point arrays are (nx*ny*nz[, k]) in x-fastest order."""
    path = Path(path)
    nx, ny, nz = (int(s) for s in shape)
    app = _Appended()
    field = _field_xml(app, field_data)
    pdata = _point_data_xml(app, point_data, nx * ny * nz)
    ext = f"0 {nx - 1} 0 {ny - 1} 0 {nz - 1}"
    head = ('<?xml version="1.0"?>\n'
            f'<VTKFile type="ImageData" version="1.0" byte_order="{_BYTE_ORDER}" header_type="UInt64">\n'
            f'<ImageData WholeExtent="{ext}" Origin="{" ".join(repr(float(o)) for o in origin)}" '
            f'Spacing="{" ".join(repr(float(s)) for s in spacing)}">\n' + field +
            f'<Piece Extent="{ext}">\n' + pdata + "</Piece>\n</ImageData>\n"
            '<AppendedData encoding="raw">\n_')
    tail = "\n</AppendedData>\n</VTKFile>\n"
    _atomic_write_bytes(path, [head.encode(), *app.chunks, tail.encode()])


@functools.lru_cache(maxsize=4)
def _unit_sphere(n_theta: int, n_phi: int):
    th = np.linspace(0.0, math.pi, n_theta + 1)[1:-1]
    ph = np.linspace(0.0, 2 * math.pi, n_phi, endpoint=False)
    st, ct = np.sin(th)[:, None], np.cos(th)[:, None]
    ring = np.stack([st * np.cos(ph), st * np.sin(ph), np.broadcast_to(ct, (len(th), n_phi))], -1)
    unit = np.vstack([[0, 0, 1], ring.reshape(-1, 3), [0, 0, -1]])
    nr = len(th)
    j = np.arange(n_phi)
    jn = (j + 1) % n_phi
    ring_idx = lambda i, jj: 1 + i * n_phi + jj  # noqa: E731
    tris = [np.column_stack([np.zeros_like(j), ring_idx(0, j), ring_idx(0, jn)]),
            np.column_stack([np.full_like(j, len(unit) - 1), ring_idx(nr - 1, jn), ring_idx(nr - 1, j)])]
    for i in range(nr - 1):
        tris.append(np.column_stack([ring_idx(i, j), ring_idx(i + 1, j), ring_idx(i + 1, jn)]))
        tris.append(np.column_stack([ring_idx(i, j), ring_idx(i + 1, jn), ring_idx(i, jn)]))
    conn = np.concatenate(tris).astype(np.int64).ravel()
    unit.setflags(write=False)
    conn.setflags(write=False)
    return unit, conn


def sphere_mesh(center, radius: float, n_theta: int = 16, n_phi: int = 24):
    """A UV sphere: ``(points (M, 3), connectivity, offsets)`` of triangles."""
    unit, conn = _unit_sphere(n_theta, n_phi)
    pts = np.asarray(center, float) + radius * unit
    return pts, conn.copy(), np.arange(3, len(conn) + 1, 3, dtype=np.int64)


# ---------------------------------------------------------------------------- the .pvd
def read_pvd(path: str | Path) -> list[dict]:
    """Entries of a .pvd: dicts with ``timestep`` (float), ``part`` (int), ``file`` (str)."""
    root = ET.parse(path).getroot()
    out = []
    for ds in root.iter("DataSet"):
        out.append({"timestep": float(ds.get("timestep", "0")), "part": int(ds.get("part", "0")),
                    "file": ds.get("file")})
    return out


def _read_pvd_for_resume(path: Path) -> tuple[list[dict] | None, str | None]:
    """(entries, None) of a readable .pvd; (None, what is wrong) of a damaged one."""
    try:
        return read_pvd(path), None
    except (ET.ParseError, ValueError, TypeError) as exc:
        return None, f"damaged ({type(exc).__name__})"
    except OSError as exc:
        return None, f"unreadable ({exc.strerror})"


def _pvd_text(entries: Sequence[tuple[float, int, str]], names: Mapping[int, str] = PART_NAMES) -> str:
    rows = "".join(f'    <DataSet timestep="{t!r}" group="" part="{p}" name="{_xml_name(names.get(p, p))}" '
                   f'file="{f}"/>\n' for t, p, f in entries)
    return ('<?xml version="1.0"?>\n'
            f'<VTKFile type="Collection" version="0.1" byte_order="{_BYTE_ORDER}">\n'
            f"  <Collection>\n{rows}  </Collection>\n</VTKFile>\n")


_TIME_ARRAY = re.compile(rb'<DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" '
                         rb'NumberOfComponents="1" format="appended" offset="(\d+)"/>')
_APPENDED = b'<AppendedData encoding="raw">\n_'


def frame_file_time(path: Path) -> float | None:
    """The ``TimeValue`` of a frame file :func:`write_vtp` wrote (None: not such a file,
    or cut short)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
            start = head.find(_APPENDED)
            m = _TIME_ARRAY.search(head, 0, start)
            if start < 0 or m is None:
                return None
            fh.seek(start + len(_APPENDED) + int(m.group(1)))
            raw = fh.read(16)
    except OSError:
        return None
    if len(raw) != 16 or int(np.frombuffer(raw[:8], np.uint64)[0]) != 8:
        return None
    t = float(np.frombuffer(raw[8:], np.float64)[0])
    return t if math.isfinite(t) else None


def _entries_from_files(frames_dir: Path, folder: str, sphere_mesh: bool) -> list[dict]:
    """The entries a ``frames.pvd`` listed, rebuilt from the frame files in ``frames_dir``:
    every frame whose parts are all there (the thread's file readable), in order."""
    parts: dict[int, dict[int, str]] = {}
    for p in frames_dir.iterdir():
        m = _FRAME_RE.match(p.name)
        if m:
            part = {v: k for k, v in PARTS.items()}[m.group(1)]
            parts.setdefault(int(m.group(2)), {})[part] = p.name
    want = {0, 1, 2} if sphere_mesh else {0, 1}
    out = []
    for i in sorted(parts):
        if not want <= set(parts[i]):
            continue   # a frame the kill cut short
        t = frame_file_time(frames_dir / parts[i][0])
        if t is None:
            continue
        out.extend({"timestep": t, "part": k, "file": f"{folder}/{parts[i][k]}"} for k in sorted(parts[i]))
    return out


def _t_keep(resume_at: float) -> float:
    return float(resume_at) * (1 + math.copysign(_RESUME_RTOL, resume_at)) + _RESUME_ATOL


def _missing_frame_error(pvd_path: Path, missing: Path):
    """The refusal of a resume whose ``frames.pvd`` lists a frame file that is gone."""
    from ..errors import SceneError

    return SceneError("--resume", f"{str(pvd_path)!r} lists {str(missing)!r}, which is missing; "
                                  "restore it, or delete frames.pvd to resume with the frames "
                                  "still there (it is rebuilt from them), or start the run again "
                                  "with --force")


def check_listed_frames(run_path: str | Path, resume_at: float) -> None:
    """Raise SceneError (``--resume``, exit 2) if the readable ``frames.pvd`` of the run in
    ``run_path`` lists, up to ``resume_at``, a frame file that is missing: of a one-thread
    series a ``.vtp``, of a scene of several threads a ``.vtm`` or a file it names.  A
    missing or damaged ``frames.pvd`` passes (a resume rebuilds it from the files)."""
    run_path = Path(run_path)
    pvd_path = run_path / "frames.pvd"
    if not pvd_path.is_file():
        return
    listed, _ = _read_pvd_for_resume(pvd_path)
    if listed is None:
        return
    t_keep = _t_keep(resume_at)
    for e in listed:
        if e["timestep"] > t_keep:
            continue
        f = run_path / e["file"]
        if not f.is_file():
            raise _missing_frame_error(pvd_path, f)
        if f.suffix == ".vtm":
            try:
                sets = [p for _, parts in read_vtm(f) for p in parts.values()]
            except (OSError, ET.ParseError):
                continue   # a damaged .vtm: the resume drops that frame
            for p in sets:
                if not p.is_file():
                    raise _missing_frame_error(pvd_path, p)


def _xyz(rows) -> np.ndarray:
    """(M, 3) from a list of 2- or 3-vectors (z = 0 for 2-D)."""
    out = np.zeros((len(rows), 3))
    for j, r in enumerate(rows):
        r = np.asarray(r, float).ravel()
        out[j, :r.size] = r
    return out


class FrameSeries:
    """The frames of one run: ``frames/*.vtp`` plus ``frames.pvd`` (see module doc).

    ``FrameSeries(run_path)`` starts a new series (old frame files in ``frames/`` are
    removed); ``FrameSeries(run_path, resume_at=t0)`` continues one, keeping the
    frames with ``t <= t0`` (within 1e-9 relative) and deleting later or unfinished
    ones.  ``sphere_mesh=False`` leaves out part 2 (triangulated skein spheres);
    ``fsync=False`` skips the fsyncs: a killed process still leaves only complete
    files (write-then-rename is atomic), only a power cut or OS crash might not.
    Runs use it (frames are cheap to redo); their checkpoints are fsync'ed.
    """

    def __init__(self, run_path: str | Path, resume_at: float | None = None, *,
                 sphere_mesh: bool = True, fsync: bool = True, folder: str = "frames",
                 pvd: bool = True, resume_entries: list[dict] | None = None):
        self.run_path = Path(run_path)
        self.folder = folder
        self.frames_dir = self.run_path / folder
        self.pvd_path = self.run_path / "frames.pvd"
        self.pvd = pvd    # False: a part of a ThreadFrameSeries, which writes the .pvd
        self.sphere_mesh = sphere_mesh
        self.fsync = fsync
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self._entries: list[tuple[float, int, str]] = []  # (t, part, relative file)
        self.times: list[float] = []
        self._next = 0
        self._closed = False
        damage = None
        if resume_at is not None and resume_entries is None and pvd:
            check_listed_frames(self.run_path, resume_at)   # before anything is deleted
        if resume_at is not None and resume_entries is None and pvd and self.pvd_path.exists():
            listed, damage = _read_pvd_for_resume(self.pvd_path)
            if listed is not None:
                resume_entries = listed
        if resume_at is not None and resume_entries is None and pvd and (
                damage or not self.pvd_path.exists()):
            # frames.pvd lost (deleted by hand) or damaged: the frame files say what it listed
            resume_entries = _entries_from_files(self.frames_dir, folder, sphere_mesh)
            if resume_entries or damage:
                print(f"resume: {self.pvd_path} was {damage or 'missing'}; rebuilt it from the "
                      f"{sum(e['part'] == 0 for e in resume_entries)} frames in {self.frames_dir}",
                      file=sys.stderr)
        if resume_at is not None and (resume_entries is not None or self.pvd_path.exists()):
            t_keep = float(resume_at) * (1 + math.copysign(_RESUME_RTOL, resume_at)) + _RESUME_ATOL
            frames: dict[int, list[tuple[float, int, str]]] = {}
            # a part of a ThreadFrameSeries is given its frames (read from the .vtm files)
            for e in read_pvd(self.pvd_path) if resume_entries is None else resume_entries:
                m = _FRAME_RE.match(Path(e["file"]).name)
                if m and e["timestep"] <= t_keep:
                    frames.setdefault(int(m.group(2)), []).append((e["timestep"], e["part"], e["file"]))
            for i in sorted(frames):
                self._entries.extend(sorted(frames[i], key=lambda x: x[1]))
                self.times.append(frames[i][0][0])
            self._next = max(frames) + 1 if frames else 0
        keep = {Path(f).name for _, _, f in self._entries}
        for p in self.frames_dir.iterdir():  # later, unfinished or stale frames
            if (_FRAME_RE.match(p.name) or ".tmp" in p.name) and p.name not in keep:
                p.unlink(missing_ok=True)
        self._write_pvd()

    @property
    def frame_count(self) -> int:
        return len(self.times)

    def write(self, t: float, points, point_data: Mapping[str, np.ndarray],
              skeins: Sequence[Mapping] = (), field_data: Mapping[str, float] | None = None) -> Path:
        """Write one frame at simulated time ``t`` (s); returns the thread file's path.

        ``points`` (N, 3) centreline tail -> head (m); ``point_data`` name -> (N,) or
        (N, 3); ``skeins`` dicts with ``name``, ``center`` (3,), ``radius`` (m),
        ``velocity`` (3,) (m/s); ``field_data`` name -> float (``TimeValue`` = t is added).
        """
        if self._closed:
            raise RuntimeError("FrameSeries is closed")
        t = float(t)
        i = self._next
        fields = {"TimeValue": t}
        fields.update({k: float(v) for k, v in (field_data or {}).items()})
        pts = np.asarray(points, dtype=np.float64)
        n = pts.shape[0]
        thread = self.frames_dir / f"thread_{i:06d}.vtp"
        write_vtp(thread, pts, point_data, lines=[np.arange(n)] if n >= 2 else (),
                  verts=np.arange(n) if n == 1 else (), field_data=fields, fsync=self.fsync)
        new = [(t, 0, f"{self.folder}/{thread.name}")]

        m = len(skeins)
        centers = _xyz([s["center"] for s in skeins])
        radius = np.array([float(s["radius"]) for s in skeins], float)
        vel = _xyz([s.get("velocity", (0.0, 0.0, 0.0)) for s in skeins])
        sk_fields = dict(fields)
        for j, s in enumerate(skeins):
            sk_fields[f"{s.get('name', j)}_R"] = radius[j]
        if m:  # skein_id j -> the name of its end
            sk_fields["skein_names"] = [str(s.get("name", j)) for j, s in enumerate(skeins)]
        sk = self.frames_dir / f"skeins_{i:06d}.vtp"
        write_vtp(sk, centers, {"radius": radius, "diameter": 2 * radius,
                                              "velocity": vel,
                                              "skein_id": np.arange(m, dtype=np.int64)},
                  verts=np.arange(m), field_data=sk_fields, fsync=self.fsync)
        new.append((t, 1, f"{self.folder}/{sk.name}"))

        if self.sphere_mesh:
            allp, conns, offs, rad, ids = [], [], [], [], []
            base = 0
            for j in range(m):
                p, c, o = sphere_mesh(centers[j], radius[j])
                allp.append(p)
                conns.append(c + base)
                offs.append(o + (offs[-1][-1] if offs else 0))
                rad.append(np.full(len(p), radius[j]))
                ids.append(np.full(len(p), j, dtype=np.int64))
                base += len(p)
            sp = self.frames_dir / f"spheres_{i:06d}.vtp"
            cat = lambda xs, d: np.concatenate(xs) if xs else np.zeros(d)  # noqa: E731
            write_vtp(sp, cat(allp, (0, 3)), {"radius": cat(rad, 0), "skein_id": cat(ids, 0).astype(np.int64)},
                      polys=(cat(conns, 0), cat(offs, 0)), field_data=sk_fields, fsync=self.fsync)
            new.append((t, 2, f"{self.folder}/{sp.name}"))

        self._entries.extend(new)
        self.times.append(t)
        self._next = i + 1
        self._write_pvd()
        return thread

    def _write_pvd(self) -> None:
        if self.pvd:
            _atomic_write_bytes(self.pvd_path, [_pvd_text(self._entries).encode()], fsync=self.fsync)

    def flush(self) -> None:
        """Nothing to do: every frame is in its files, and listed, once :meth:`write` returns."""

    def close(self) -> None:
        """Nothing is buffered (the .pvd is current after every frame); marks the series done."""
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class ThreadFrameSeries:
    """The frames of a scene of several threads: ``frames.pvd`` lists one multiblock file
    per frame, ``frames/frame_000000.vtm``, with one block per thread named after it.

    Thread k (named ``a``) is written as a one-thread series would be, into
    ``frames/a/thread_000000.vtp``, ``skeins_...``, ``spheres_...``; the frame's
    ``.vtm`` holds, in thread order, a block ``a`` with the data sets ``thread``,
    ``skeins`` and ``spheres``.  ParaView and pyvista show the blocks by these names and
    animate every thread together; every frame holds every thread (a finished thread in
    its last state).  Each ``.vtm`` is in place before the ``.pvd`` that lists it.
    """

    def __init__(self, run_path: str | Path, names: Sequence[str], *, sphere_mesh: bool = True,
                 fsync: bool = True, resume_at: float | None = None):
        self.run_path = Path(run_path)
        self.frames_dir = self.run_path / "frames"
        self.pvd_path = self.run_path / "frames.pvd"
        self.names = list(names)
        self.fsync = fsync
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self._entries: list[tuple[float, int, str]] = []
        self.times: list[float] = []
        per_thread: dict[str, list[dict]] | None = None
        listed = None
        damage = None
        if resume_at is not None:
            check_listed_frames(self.run_path, resume_at)   # before anything is deleted
        if resume_at is not None and self.pvd_path.exists():
            listed, damage = _read_pvd_for_resume(self.pvd_path)
        if resume_at is not None and listed is None:
            # frames.pvd lost (deleted by hand) or damaged: the .vtm files say what it listed
            listed = self._entries_from_vtm()
            if listed or damage:
                print(f"resume: {self.pvd_path} was {damage or 'missing'}; rebuilt it from the "
                      f"{len(listed)} frames in {self.frames_dir}", file=sys.stderr)
        if listed is not None:
            # keep the frames up to t0 (as FrameSeries does), each thread's files with them
            t_keep = float(resume_at) * (1 + math.copysign(_RESUME_RTOL, resume_at)) + _RESUME_ATOL
            per_thread = {name: [] for name in self.names}
            part_of = {v: k for k, v in PART_NAMES.items()}
            for e in listed:
                vtm = self.run_path / e["file"]
                if e["timestep"] > t_keep or not vtm.is_file():
                    continue
                for name, sets in read_vtm(vtm):
                    for part, path in sets.items():
                        per_thread.setdefault(name, []).append(
                            {"timestep": e["timestep"], "part": part_of[part],
                             "file": f"{name}/{path.name}"})
                self._entries.append((e["timestep"], 0, e["file"]))
                self.times.append(e["timestep"])
        keep = {Path(f).name for _, _, f in self._entries}
        for p in self.frames_dir.glob("*.vtm"):     # later or unfinished frames
            if p.name not in keep:
                p.unlink(missing_ok=True)
        for p in self.frames_dir.glob(".*.tmp*"):
            p.unlink(missing_ok=True)
        self.parts = [FrameSeries(self.frames_dir, resume_at=resume_at, sphere_mesh=sphere_mesh,
                                  fsync=fsync, folder=name, pvd=False,
                                  resume_entries=None if per_thread is None else per_thread[name])
                      for name in self.names]
        self._write_pvd()

    def _entries_from_vtm(self) -> list[dict]:
        """The entries ``frames.pvd`` listed, rebuilt from the ``.vtm`` files (each written
        after its threads' files): those whose files are all there, with the time of
        their first thread's file."""
        out = []
        numbered = [(int(m.group(1)), p) for p in self.frames_dir.glob("frame_*.vtm")
                    if (m := _VTM_RE.match(p.name))]
        for _, vtm in sorted(numbered):
            try:
                blocks = read_vtm(vtm)
            except (OSError, ET.ParseError):
                continue
            files = [f for _, sets in blocks for f in sets.values()]
            t = frame_file_time(files[0]) if files and all(f.is_file() for f in files) else None
            if t is not None:
                out.append({"timestep": t, "part": 0, "file": f"frames/{vtm.name}"})
        return out

    @property
    def frame_count(self) -> int:
        return len(self.times)

    def write(self, frames: Sequence[Mapping]) -> Path:
        """One frame of every thread: ``frames[k]`` is thread k's
        :meth:`filament.engine.Filament.frame` (``t``, ``points``, ``point_data``,
        ``skeins``, ``field_data``).  The frame's time is the latest of theirs (a
        finished thread reports the time it finished).  Returns the ``.vtm`` path."""
        t = max(float(f["t"]) for f in frames)
        i = len(self.times)
        blocks = []
        for k, (series, fr) in enumerate(zip(self.parts, frames)):
            before = len(series._entries)
            fields = dict(fr["field_data"])
            fields["thread_index"] = float(k)
            fields["thread_t"] = float(fr["t"])
            series.write(t, fr["points"], fr["point_data"], skeins=fr["skeins"], field_data=fields)
            sets = "".join(f'    <DataSet index="{j}" name="{PART_NAMES[p]}" file="{f}"/>\n'
                           for j, (_, p, f) in enumerate(series._entries[before:]))
            blocks.append(f'  <Block index="{k}" name="{_xml_name(self.names[k])}">\n{sets}  </Block>\n')
        vtm = self.frames_dir / f"frame_{i:06d}.vtm"
        text = ('<?xml version="1.0"?>\n'
                f'<VTKFile type="vtkMultiBlockDataSet" version="1.0" byte_order="{_BYTE_ORDER}">\n'
                "<vtkMultiBlockDataSet>\n" + "".join(blocks) + "</vtkMultiBlockDataSet>\n"
                "</VTKFile>\n")
        _atomic_write_bytes(vtm, [text.encode()], fsync=self.fsync)
        self._entries.append((t, 0, f"frames/{vtm.name}"))
        self.times.append(t)
        self._write_pvd()
        return vtm

    def _write_pvd(self) -> None:
        _atomic_write_bytes(self.pvd_path, [_pvd_text(self._entries, {0: "threads"}).encode()],
                            fsync=self.fsync)

    def flush(self) -> None:
        """Nothing to do: every frame is in its files, and listed, once :meth:`write` returns."""

    def close(self) -> None:
        for series in self.parts:
            series.close()


def write_flow_grid(run_path: str | Path, flow_field, bounds, shape, name: str = "flow.vti") -> Path:
    """The background flow ``flow_field.velocity`` sampled on a grid, as ``run_path/flow.vti``.

    ``bounds`` (xmin, xmax, ymin, ymax[, zmin, zmax]) in m, ``shape`` (nx, ny[, nz]);
    point arrays ``velocity`` (m/s) and ``speed``.  Written once per run (steady flows).
    """
    b = list(map(float, bounds)) + [0.0, 0.0] * (len(bounds) == 4)
    shp = list(map(int, shape)) + [1] * (len(shape) == 2)
    axes = [np.linspace(b[2 * k], b[2 * k + 1], shp[k]) for k in range(3)]
    spacing = [(b[2 * k + 1] - b[2 * k]) / (shp[k] - 1) if shp[k] > 1 else 1.0 for k in range(3)]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")  # x fastest
    pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    u = np.asarray(flow_field.velocity(pts), float).reshape(len(pts), -1)
    if u.shape[1] == 2:
        u = np.column_stack([u, np.zeros(len(u))])
    path = Path(run_path) / name
    write_vti(path, [b[0], b[2], b[4]], spacing, shp,
              {"velocity": u, "speed": np.linalg.norm(u, axis=1)})
    return path


def read_vtm(path: Path) -> list[tuple[str, dict[str, Path]]]:
    """The blocks of a frame's ``.vtm`` (a run of several threads): (thread name, {data set
    name: file}) in order."""
    path = Path(path)
    out = []
    for block in ET.parse(path).getroot().iter("Block"):
        out.append((block.get("name"), {ds.get("name"): path.parent / ds.get("file")
                                        for ds in block.iter("DataSet")}))
    return out
