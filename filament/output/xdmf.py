"""Frames as one XDMF + HDF5 time series (``output.format = "xdmf"``).

A run directory gets, instead of ``frames.pvd`` and ``frames/*.vtp``::

    frames.xdmf    the XML index: two temporal collections, "skeins" and "thread"
    frames.h5      the arrays: /thread/<frame>/points, .../tension, ...,
                   /skeins/<frame>/points, .../radius, ..., /topology/...

Two files instead of three per frame: for runs of 10^4 frames and more, where tens of
thousands of .vtp files are slow to list, copy and open.  ParaView opens
``frames.xdmf`` (XDMF3 reader) as one time series whose blocks are named "thread"
and "skeins"; :class:`meshio.xdmf.TimeSeriesReader` reads it too (it sees the
"thread" collection, the last one).  Each frame has its own geometry (the thread
moves); its polyline topology (N - 1 two-node segments) is stored once per node
count, ``/topology/line_<N>``, and each frame's grid names the one of its own count, so
the node count may change from frame to frame.  The skein spheres (part 2 of the .vtp
series) are not written: ParaView draws them as glyphs of ``radius``.  Frame-level values (``TimeValue``, ``L``,
``tail_R``, ...) are HDF5 attributes of each frame's group and ``Information``
elements of its grid.

The file layout is meshio's (one HDF5 dataset per array and frame, referenced as
``frames.h5:/path``), written here with h5py directly: meshio's
``TimeSeriesWriter`` keeps one static geometry for all steps, holds the whole XML
until it is closed and puts the .h5 file in the current folder.

Crash safety: after frames 1, 2, 4, ..., 256, every 256th frame, from frame 2048
on after every further eighth of the series, and on :meth:`XdmfFrameSeries.close`,
the HDF5 file is flushed and then the XML index is rewritten (to a temporary name,
then ``os.replace``), so a killed run leaves an index whose listed frames are
complete (the frames after the last rewrite are not listed).  A run also calls
:meth:`XdmfFrameSeries.flush` before each checkpoint, so every frame up to the
checkpoint is in the file.  The file is written in the HDF5 1.8 format, which has no
"open for writing" flag: a killed run's file opens again.  A resumed run first repairs
the superblock as ``h5clear -s -i`` would (:func:`_repair_superblock`: the flag of a file
of the newer format, as earlier versions wrote, and an end of file a kill inside a flush
left short), copies its frames up to the checkpoint into a new file that replaces it
(the killed file is only read, never edited; the topologies are made anew, not copied,
so segments a kill left half stored are not used again), and writes the later ones again.
HDF5 itself is not crash-proof: should a kill inside an HDF5 write leave the file
unreadable, ``--resume`` stops with one line and leaves the file as it is.
``filament bench frames`` measures the cost of a frame; the numbers are in
docs/performance.md.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .vtk import _RESUME_ATOL, _RESUME_RTOL, _atomic_write_bytes, _xml_name, _xyz

__all__ = ["XdmfFrameSeries", "XDMF_NAME", "H5_NAME"]

XDMF_NAME, H5_NAME = "frames.xdmf", "frames.h5"
#: the HDF5 file format written: 1.8's, whose superblock has no "open for writing" flag that
#: would keep a killed run's file from opening again
_LIBVER = ("v108", "v108")
_PARTS = ("skeins", "thread")  # the thread collection last: meshio's reader takes the last one
#: the XML index is rewritten (and the HDF5 file flushed) after frames 1, 2, 4, ..., 256, then
#: every 256 frames, and from 2048 frames on after every further eighth: a rewrite costs
#: O(frames), so a long series stays O(frames) in all (about 9 index sizes per frame count)
_INDEX_EVERY = 256
#: what h5py raises on a damaged file
_H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError)


def _next_index(n: int) -> int:
    """The frame count at which the index is rewritten next, after a rewrite at ``n``."""
    return min(2 * n, n + max(_INDEX_EVERY, n // 8)) if n > 0 else 1


_M32 = 0xFFFFFFFF


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _M32


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle``: the checksum of HDF5's metadata."""
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & _M32
    i = 0
    word = lambda j: int.from_bytes(data[j:j + 4], "little")  # noqa: E731
    while n > 12:
        a, b, c = (a + word(i)) & _M32, (b + word(i + 4)) & _M32, (c + word(i + 8)) & _M32
        a = (a - c) & _M32; a ^= _rot(c, 4); c = (c + b) & _M32    # noqa: E702
        b = (b - a) & _M32; b ^= _rot(a, 6); a = (a + c) & _M32    # noqa: E702
        c = (c - b) & _M32; c ^= _rot(b, 8); b = (b + a) & _M32    # noqa: E702
        a = (a - c) & _M32; a ^= _rot(c, 16); c = (c + b) & _M32   # noqa: E702
        b = (b - a) & _M32; b ^= _rot(a, 19); a = (a + c) & _M32   # noqa: E702
        c = (c - b) & _M32; c ^= _rot(b, 4); b = (b + a) & _M32    # noqa: E702
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:] + bytes(12 - n)
    a = (a + int.from_bytes(tail[0:4], "little")) & _M32
    b = (b + int.from_bytes(tail[4:8], "little")) & _M32
    c = (c + int.from_bytes(tail[8:12], "little")) & _M32
    c = ((c ^ b) - _rot(b, 14)) & _M32
    a = ((a ^ c) - _rot(c, 11)) & _M32
    b = ((b ^ a) - _rot(a, 25)) & _M32
    c = ((c ^ b) - _rot(b, 16)) & _M32
    a = ((a ^ c) - _rot(c, 4)) & _M32
    b = ((b ^ a) - _rot(a, 14)) & _M32
    c = ((c ^ b) - _rot(b, 24)) & _M32
    return c


def _repair_superblock(path: Path) -> list[str]:
    """Undo what a process killed while writing leaves in the superblock of an HDF5 file
    of format 1.8 or later (version 2 or 3, at the start of the file), as ``h5clear -s
    -i`` does: clear the "open for writing" flags (version 3), and raise the recorded end
    of the file to its size (metadata the killed process wrote past it becomes
    readable).  Returns what was done; nothing is changed unless the superblock's
    checksum, computed here, matches the stored one."""
    done = []
    try:
        with open(path, "r+b") as fh:
            head = fh.read(12)
            if len(head) < 12 or head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] not in (2, 3):
                return done
            size = head[9]   # of an address; four follow the flags, then the checksum
            end = 12 + 4 * size
            fh.seek(0)
            block = bytearray(fh.read(end + 4))
            if len(block) != end + 4 or _lookup3(bytes(block[:end])) != int.from_bytes(block[end:], "little"):
                return done
            if block[11]:
                block[11] = 0
                done.append("cleared the 'open for writing' flag")
            base = int.from_bytes(block[12:12 + size], "little")
            eof_at = 12 + 2 * size
            eof = int.from_bytes(block[eof_at:eof_at + size], "little")
            actual = os.fstat(fh.fileno()).st_size - base
            if actual > eof:
                block[eof_at:eof_at + size] = actual.to_bytes(size, "little")
                done.append(f"extended its end of file from {eof} to {actual} bytes")
            if done:
                block[end:] = _lookup3(bytes(block[:end])).to_bytes(4, "little")
                fh.seek(0)
                fh.write(block)
                fh.flush()
                os.fsync(fh.fileno())
    except OSError:
        return []
    return done


def _strings(values) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in values]


def _h5py():
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is in the test extra
        from ..errors import SceneError

        raise SceneError("output.format", "= 'xdmf' needs h5py (pip install 'hagfish-filament[xdmf]'), "
                                          "got no h5py") from None
    return h5py


def _number_type(a: np.ndarray) -> tuple[str, int]:
    return ("Int", a.dtype.itemsize) if a.dtype.kind in "iu" else ("Float", a.dtype.itemsize)


def _data_item(h5_name: str, path: str, a_shape: tuple, dtype: np.dtype) -> str:
    kind, prec = _number_type(np.empty(0, dtype))
    dims = " ".join(str(s) for s in a_shape)
    return (f'<DataItem DataType="{kind}" Precision="{prec}" Dimensions="{dims}" '
            f'Format="HDF">{h5_name}:{path}</DataItem>')


def _attribute_type(shape: tuple) -> str:
    if len(shape) == 1:
        return "Scalar"
    return {3: "Vector", 9: "Tensor"}.get(shape[1], "Matrix")


class XdmfFrameSeries:
    """The frames of one run as ``frames.xdmf`` + ``frames.h5`` (see module doc).

    Same interface as :class:`filament.output.vtk.FrameSeries`: ``write(t, points,
    point_data, skeins, field_data)``, ``close()``, ``times``, ``frame_count``;
    ``resume_at=t0`` keeps the frames with ``t <= t0`` and drops later ones.
    ``sphere_mesh`` is accepted and ignored (no sphere surfaces in this format).
    """

    def __init__(self, run_path: str | Path, resume_at: float | None = None, *,
                 sphere_mesh: bool = True, fsync: bool = True):
        h5py = _h5py()
        self.run_path = Path(run_path)
        self.run_path.mkdir(parents=True, exist_ok=True)
        self.xdmf_path = self.run_path / XDMF_NAME
        self.h5_path = self.run_path / H5_NAME
        self.fsync = fsync
        self.times: list[float] = []
        self._fragments: dict[str, list[str]] = {p: [] for p in _PARTS}
        self._closed = False
        self._h5 = None
        self._topologies: set[str] = set()
        if resume_at is not None and self.h5_path.exists():
            self._h5 = self._kept_until(h5py, float(resume_at))
        if self._h5 is None:
            for p in (self.xdmf_path, self.h5_path):
                p.unlink(missing_ok=True)
            self._h5 = h5py.File(self.h5_path, "w", libver=_LIBVER)
            self._h5.attrs["format"] = "filament frames (XDMF 3 index: frames.xdmf)"
        self._write_xml()

    # ---- resume -------------------------------------------------------------------
    def _kept_until(self, h5py, t0: float):
        """A new ``frames.h5`` holding the killed or finished run's frames with
        ``t <= t0``, open for appending.  The killed file is only read (its superblock
        repaired first, :func:`_repair_superblock`): its frames up to the checkpoint are
        copied into a temporary file, which then replaces it.  Editing the killed file in
        place (deleting the later frames) would have HDF5 rewrite the link index a kill
        may have left half written."""
        _repair_superblock(self.h5_path)
        tmp = self.h5_path.with_name(self.h5_path.name + ".resume")
        t_keep = t0 * (1 + math.copysign(_RESUME_RTOL, t0)) + _RESUME_ATOL
        try:
            with h5py.File(self.h5_path, "r") as src, h5py.File(tmp, "w", libver=_LIBVER) as dst:
                for key, value in src.attrs.items():
                    dst.attrs[key] = value
                thread = src["thread"] if "thread" in src else {}
                kept = []
                for k in sorted(thread.keys()):
                    try:
                        a = thread[k].attrs
                        if a.get("complete", False) and float(a["t"]) <= t_keep:
                            kept.append((float(a["t"]), k))
                    except _H5_ERRORS:
                        pass   # a frame the kill cut short
                for part in _PARTS:
                    g = dst.require_group(part)
                    if part not in src:
                        continue
                    for _, k in kept:
                        if k in src[part]:
                            src.copy(src[part][k], g, name=k)
                # not /topology: the segments of each point count are made anew (below) for
                # the frames kept, so none the kill left unfinished is used again
        except _H5_ERRORS as exc:
            tmp.unlink(missing_ok=True)
            raise self._unreadable(exc) from None
        if self.fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, self.h5_path)
        self._h5 = h5 = h5py.File(self.h5_path, "a", libver=_LIBVER)
        self.times = [t for t, _ in kept]
        for _, k in kept:   # (each fragment stores the topology of its point count)
            for part in _PARTS:
                if k in h5[part]:
                    self._fragments[part].append(self._fragment_from(h5, part, k))
        return h5

    def _unreadable(self, exc: Exception):
        """The refusal (exit 2) of a resume whose ``frames.h5`` cannot be read: the file
        is left as it is, with the frames before the checkpoint."""
        from ..errors import SceneError

        return SceneError("--resume", f"cannot read {str(self.h5_path)!r} ({exc}), which holds the "
                                      "frames before the checkpoint; move it away to resume with a "
                                      "new frame series, or start again with --force")

    # ---- writing --------------------------------------------------------------------
    @property
    def frames_dir(self) -> Path:
        """Where the frames go (the HDF5 file), for messages about a failed write."""
        return self.h5_path

    @property
    def frame_count(self) -> int:
        return len(self.times)

    def _topology(self, kind: str, n: int) -> str:
        path = f"/topology/{kind}_{n}"
        if path not in self._topologies:
            if path not in self._h5:
                conn = (np.column_stack([np.arange(n - 1), np.arange(1, n)]) if kind == "line"
                        else np.arange(n).reshape(-1, 1)).astype(np.int64)
                self._h5.create_dataset(path, data=conn)
            self._topologies.add(path)
        return path

    def _fragment(self, part: str, t: float, arrays: dict[str, tuple], fields: Mapping[str, float],
                  n: int, key: str) -> str:
        """The XML of one frame of one part; ``arrays`` name -> (shape, dtype) as stored."""
        h5 = f"/{part}/{key}/"
        rows = [f'<Grid Name="{part}" GridType="Uniform">', f'<Time Value="{t!r}"/>']
        rows += [f'<Information Name="{_xml_name(k)}" Value="{float(v)!r}"/>' for k, v in fields.items()]
        if part == "thread" and n >= 2:
            topo = self._topology("line", n)
            rows.append(f'<Topology TopologyType="Polyline" NumberOfElements="{n - 1}" NodesPerElement="2">'
                        + _data_item(H5_NAME, topo, (n - 1, 2), np.dtype(np.int64)) + "</Topology>")
        else:
            topo = self._topology("vertex", n)
            rows.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1">'
                        + _data_item(H5_NAME, topo, (n, 1), np.dtype(np.int64)) + "</Topology>")
        shape, dtype = arrays["points"]
        rows.append('<Geometry GeometryType="XYZ">' + _data_item(H5_NAME, h5 + "points", shape, dtype)
                    + "</Geometry>")
        for name, (shape, dtype) in arrays.items():
            if name != "points":
                rows.append(f'<Attribute Name="{_xml_name(name)}" AttributeType="{_attribute_type(shape)}" '
                            f'Center="Node">' + _data_item(H5_NAME, h5 + name, shape, dtype) + "</Attribute>")
        rows.append("</Grid>")
        return "\n".join(rows)

    def _fragment_from(self, h5, part: str, key: str) -> str:
        g = h5[part][key]
        arrays = {name: (ds.shape, ds.dtype) for name, ds in g.items()}
        fields = dict(zip(_strings(g.attrs.get("field_names", [])), g.attrs.get("field_values", [])))
        return self._fragment(part, float(g.attrs["t"]), arrays, fields, g["points"].shape[0], key)

    def _store(self, part: str, key: str, t: float, points: np.ndarray,
               point_data: Mapping[str, np.ndarray], fields: Mapping[str, float]) -> str:
        """Write one part of a frame into the HDF5 file; returns its XML fragment."""
        # in creation order: the index a resumed run rebuilds lists the arrays as they came
        g = self._h5.require_group(part).create_group(key, track_order=True)
        arrays = {}
        pts = np.ascontiguousarray(points, np.float64)
        n = len(pts)
        for name, a in {"points": pts, **point_data}.items():
            a = np.asarray(a)
            a = a.astype(np.int64 if a.dtype.kind in "iub" else np.float64, copy=False)
            if a.shape[0] != n or a.ndim not in (1, 2):
                raise ValueError(f"point array {name!r} has shape {a.shape}, expected ({n},) or ({n}, k)")
            g.create_dataset(name, data=a)
            arrays[name] = (a.shape, a.dtype)
        g.attrs["t"] = t
        g.attrs["field_names"] = list(fields)
        g.attrs["field_values"] = np.array([float(v) for v in fields.values()])
        return self._fragment(part, t, arrays, fields, n, key)

    def write(self, t: float, points, point_data: Mapping[str, np.ndarray],
              skeins: Sequence[Mapping] = (), field_data: Mapping[str, float] | None = None) -> Path:
        """Write one frame at simulated time ``t`` (s); returns the path of ``frames.xdmf``.

        Arguments as :meth:`filament.output.vtk.FrameSeries.write`.
        """
        if self._closed:
            raise RuntimeError("XdmfFrameSeries is closed")
        t = float(t)
        key = f"{len(self.times):06d}"
        fields = {"TimeValue": t}
        fields.update({k: float(v) for k, v in (field_data or {}).items()})
        pts = _xyz(np.asarray(points, np.float64)) if np.ndim(points) == 2 and np.shape(points)[1] == 2 \
            else np.asarray(points, np.float64)
        m = len(skeins)
        if m:
            radius = np.array([float(s["radius"]) for s in skeins])
            sk_fields = dict(fields)
            for j, s in enumerate(skeins):
                sk_fields[f"{s.get('name', j)}_R"] = radius[j]
            frag = self._store("skeins", key, t, _xyz([s["center"] for s in skeins]),
                               {"radius": radius, "diameter": 2 * radius,
                                "velocity": _xyz([s.get("velocity", (0.0, 0.0, 0.0)) for s in skeins]),
                                "skein_id": np.arange(m, dtype=np.int64)}, sk_fields)
            self._h5["skeins"][key].attrs["skein_names"] = [str(s.get("name", j)) for j, s in enumerate(skeins)]
            self._fragments["skeins"].append(frag)
        frag = self._store("thread", key, t, pts, point_data or {}, fields)
        self._h5["thread"][key].attrs["complete"] = True  # written last: the frame is whole
        self._fragments["thread"].append(frag)
        self.times.append(t)
        if len(self.times) >= self._index_at:
            self._write_xml()
        return self.xdmf_path

    def _write_xml(self) -> None:
        self._index_at = _next_index(len(self.times))
        body = []
        for part in _PARTS:
            body.append(f'<Grid Name="{part}" GridType="Collection" CollectionType="Temporal">')
            body.extend(self._fragments[part])
            body.append("</Grid>")
        text = ('<?xml version="1.0"?>\n<Xdmf Version="3.0">\n<Domain>\n' + "\n".join(body)
                + "\n</Domain>\n</Xdmf>\n")
        if self._h5 is not None:  # the frames the index lists are in the file first
            self._h5.flush()
            if self.fsync:
                with open(self.h5_path, "rb") as fh:
                    os.fsync(fh.fileno())
        _atomic_write_bytes(self.xdmf_path, [text.encode()], fsync=self.fsync)

    def flush(self) -> None:
        """Hand every frame written so far to the OS (``fsync``: to the disk), so that a
        process killed later leaves them in the file; the index is not rewritten (a
        resumed run rebuilds it from the file)."""
        self._h5.flush()
        if self.fsync:
            with open(self.h5_path, "rb") as fh:
                os.fsync(fh.fileno())

    def close(self) -> None:
        """Write the final XML index and close the HDF5 file."""
        if self._closed:
            return
        self._write_xml()
        self._h5.close()
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
