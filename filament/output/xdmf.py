"""Frames as one XDMF index + HDF5 files (``output.format = "xdmf"``).

A run directory gets, instead of ``frames.pvd`` and ``frames/*.vtp``::

    frames.xdmf               the XML index: two temporal collections, "skeins" and "thread"
    frames/frames-000120.h5   the arrays of frames 120, 121, ... (up to the next file's first):
                              /thread/<frame>/points, .../tension, ...,
                              /skeins/<frame>/points, .../radius, ..., /topology/...

A file holds the frames of one stretch of the run: a new one begins after each checkpoint
and after each rewrite of the index (below), and is named after its first frame.  Tens of
files instead of three per frame: for runs of 10^4 frames and more, where tens of
thousands of .vtp files are slow to list, copy and open.  ParaView opens
``frames.xdmf`` (XDMF3 reader) as one time series whose blocks are named "thread"
and "skeins"; :class:`meshio.xdmf.TimeSeriesReader` reads it too (it sees the
"thread" collection, the last one).  Each frame has its own geometry (the thread
moves); its polyline topology (N - 1 two-node segments) is stored once per node
count in each file, ``/topology/line_<N>``, and each frame's grid names the one of its
own count in its own file, so the node count may change from frame to frame.  The skein
spheres (part 2 of the .vtp series) are not written: ParaView draws them as glyphs of
``radius``.  Frame-level values (``TimeValue``, ``L``, ``tail_R``, ...) are HDF5
attributes of each frame's group and ``Information`` elements of its grid.

The layout inside a file is meshio's (one HDF5 dataset per array and frame, referenced as
``frames/frames-000120.h5:/path``, relative to the index), written here with h5py
directly: meshio's ``TimeSeriesWriter`` keeps one static geometry for all steps, holds
the whole XML until it is closed and puts the .h5 file in the current folder.

Crash safety.  HDF5 rewrites a file's metadata (its group indexes) in place as frames are
added, so a process killed inside a write can leave the file it is writing unreadable,
flushed or not.  Hence the file being written is named ``frames/.frames-000120.h5.tmp<pid>``
and gets its own name only after it is closed, and a closed file is never opened for
writing again.  The series closes its file

* in :meth:`XdmfFrameSeries.flush`, which a run calls before every checkpoint, so every
  frame a checkpoint covers is in a closed file before the checkpoint exists;
* when the index is rewritten: after frames 1, 2, 4, ..., 256, every 256th, from 2048
  on after every further eighth (counts of the whole series: a resumed run closes its
  files where the uninterrupted one did), and in :meth:`XdmfFrameSeries.close`.

The index lists the frames of closed files only, and is written to a temporary name and
then renamed over the old one (``os.replace``), so a reader opening it never meets a half
index nor a file being written.  A SIGKILL at any moment thus leaves closed files, each whole (their bytes were handed to
the OS when the close returned), at most one temporary file, whose frames no checkpoint
covers, and the old or the new index.  A resume (``resume_at = t0``, the checkpoint's
time) removes the temporary files unread, keeps each closed file whose frames all have
``t <= t0`` as it is, removes the later ones, and lists the kept frames in a new index.
A file that holds frames on both sides of ``t0`` (a resume from a time that is not a
checkpoint's) is copied, its frames up to ``t0`` into a new file that then replaces it:
the old one is only read.  Each file also stores, as it is closed, its own list of its
frames with their grids of the index (the dataset ``/index``, JSON), so that a resume
keeps a file without reading every frame's groups.  With ``fsync`` (off in runs, as for
the .vtp frames), each file and the folder are also fsync'ed when it is closed.

A full disk: HDF5 crashes the process (a segfault as it closes the file) once one of its
own writes fails, so each write first checks the disk's free space (4 times the frame's
arrays plus 256 kB) and raises ENOSPC, naming the file, before HDF5 meets the full disk;
the file being written, whose frames are all later than the last checkpoint, is then
removed.  A resume's copy of a file that holds frames on both sides of ``t0`` checks
each frame it copies alike; the copy is then removed and the file copied from stays.  An
h5py write error that still comes (the disk filled by another process in between) is
raised as an OSError with its errno where HDF5 names one.

The single-file layout, every frame in one ``frames.h5`` next to the index, which a kill
can damage, is still read: :func:`frame_files` gives it, and a resume copies its frames
up to the checkpoint into ``frames/frames-000000.h5`` (first repairing its superblock as
``h5clear -s -i`` would, :func:`_repair_superblock`) and then removes it.  ``filament bench frames`` measures the
cost of a frame; the numbers are in docs/performance.md.
"""
from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .vtk import _RESUME_ATOL, _RESUME_RTOL, _atomic_write_bytes, _xml_name, _xyz

__all__ = ["XdmfFrameSeries", "XDMF_NAME", "FRAMES_DIR", "H5_NAME", "frame_files", "stored_frames"]

#: the index, the folder of the frame files (relative to the run), and the one file of the
#: single-file layout (read, and replaced by a resume)
XDMF_NAME, FRAMES_DIR, H5_NAME = "frames.xdmf", "frames", "frames.h5"
#: a closed frame file, named after its first frame; and one being written
_FILE_RE = re.compile(r"^frames-(\d{6,})\.h5$")
_TMP_RE = re.compile(r"^\.frames-\d{6,}\.h5\.tmp\d+$")
#: the HDF5 file format written: 1.8's, which readers built on HDF5 1.8 open too
_LIBVER = ("v108", "v108")
_PARTS = ("skeins", "thread")  # the thread collection last: meshio's reader takes the last one
#: the index is rewritten after frames 1, 2, 4, ..., 256, then every 256 frames, and from
#: 2048 frames on after every further eighth: a rewrite costs O(frames), so a long series
#: stays O(frames) in all (about 9 index sizes per frame count)
_INDEX_EVERY = 256
#: the dataset of a closed file that holds its frames' grids of the index (JSON, UTF-8 bytes)
_OWN_INDEX = "index"
#: free space a frame write needs besides 4x its arrays: HDF5 crashes the process (it
#: segfaults as it closes a file) once a write of its own fails, so a full disk is found
#: before HDF5 writes (:meth:`XdmfFrameSeries._need_room`)
_ROOM = 256 << 10
#: what h5py raises on a damaged file
_H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError)


#: the errors of a write that say the disk or the folder refused it, not the data read
_DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM)


class _CopyFailed(Exception):
    """A resume could not write its copy of a frame file; ``error`` is the OSError."""

    def __init__(self, error: OSError):
        super().__init__(str(error))
        self.error = error


def _file_name(first: int) -> str:
    return f"frames-{first:06d}.h5"


def _next_index(n: int) -> int:
    """The smallest frame count greater than ``n`` at which the index is rewritten.  The
    schedule depends on the count alone, not on where a series was resumed, so that a
    resumed run's files and index are those of the uninterrupted run."""
    s = 1
    while s <= n:
        s = min(2 * s, s + max(_INDEX_EVERY, s // 8))
    return s


_M32 = 0xFFFFFFFF


_H5_ERRNO = re.compile(r"errno = (\d+)")


def _as_os_error(exc: Exception, path: Path) -> OSError | None:
    """The OSError (with its errno and ``path``) an h5py write error stands for, or None
    when it is not an error of the operating system: HDF5 reports a failed write (a full
    disk) as an OSError without errno or as a RuntimeError, naming the errno in its text."""
    m = _H5_ERRNO.search(str(exc))
    if isinstance(exc, OSError) and exc.errno is not None:
        return OSError(exc.errno, exc.strerror or str(exc), str(path))   # not a temporary name
    if m is None:
        return OSError(errno.EIO, str(exc), str(path)) if isinstance(exc, OSError) else None
    n = int(m.group(1))
    return OSError(n, os.strerror(n), str(path))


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



# --------------------------------------------------------------------------- reading
def frame_files(run_path: str | Path) -> list[Path]:
    """The closed frame files of a run, in the order of their frames:
    ``frames/frames-NNNNNN.h5`` by ``NNNNNN``, or the one ``frames.h5`` of the single-file
    layout.  Files being written (temporary names) are not among them."""
    run = Path(run_path)
    folder = run / FRAMES_DIR
    numbered = []
    if folder.is_dir():
        for p in folder.iterdir():
            m = _FILE_RE.match(p.name)
            if m:
                numbered.append((int(m.group(1)), p))
    if not numbered and (run / H5_NAME).is_file():
        return [run / H5_NAME]
    return [p for _, p in sorted(numbered)]


def _frame_order(key: str) -> tuple[int, str]:
    """Frame keys in frame order, past 999999 (seven digits) too."""
    return len(key), key


def _complete_frames(h5) -> list[tuple[str, float]]:
    """(key, t) of the frames of an open file whose thread part was written to the end."""
    thread = h5["thread"] if "thread" in h5 else {}
    out = []
    for k in sorted(thread.keys(), key=_frame_order):
        try:
            a = thread[k].attrs
            if a.get("complete", False):
                out.append((k, float(a["t"])))
        except _H5_ERRORS:
            pass   # a frame a kill cut short (a file of the single-file layout)
    return out


#: (path, inode, mtime, size) -> the file's complete frames: a closed file does not
#: change, so reading frame after frame opens only the file that holds it
_LISTINGS: dict[tuple, list[tuple[str, float]]] = {}


def _own_index(h5) -> list[dict] | None:
    """The frames a closed file lists for itself (key, t and each part's grid), written
    when it was closed; None without one."""
    if _OWN_INDEX not in h5:
        return None
    return json.loads(h5[_OWN_INDEX][()].tobytes().decode())


def _listing(h5py, path: Path) -> list[tuple[str, float]]:
    st = path.stat()
    key = (str(path), st.st_ino, st.st_mtime_ns, st.st_size)
    got = _LISTINGS.get(key)
    if got is None:
        with h5py.File(path, "r") as h5:
            own = _own_index(h5)
            got = [(f["key"], float(f["t"])) for f in own] if own is not None else _complete_frames(h5)
        if len(_LISTINGS) > 8192:
            _LISTINGS.clear()
        _LISTINGS[key] = got
    return got


def stored_frames(run_path: str | Path) -> list[tuple[Path, str, float]]:
    """``(file, key, t)`` of every complete frame in the run's closed frame files, in
    order: frame ``key`` is the groups ``/thread/<key>`` (and ``/skeins/<key>``) of
    ``file``."""
    h5py = _h5py()
    return [(p, k, t) for p in frame_files(run_path) for k, t in _listing(h5py, p)]


# --------------------------------------------------------------------------- writing
class XdmfFrameSeries:
    """The frames of one run as ``frames.xdmf`` + ``frames/frames-*.h5`` (see module doc).

    Same interface as :class:`filament.output.vtk.FrameSeries`: ``write(t, points,
    point_data, skeins, field_data)``, ``flush()``, ``close()``, ``times``,
    ``frame_count``; ``resume_at=t0`` keeps the frames with ``t <= t0`` and drops later
    ones.  ``sphere_mesh`` is accepted and ignored (no sphere surfaces in this format).
    """

    def __init__(self, run_path: str | Path, resume_at: float | None = None, *,
                 sphere_mesh: bool = True, fsync: bool = True):
        self._h5py = _h5py()
        self.run_path = Path(run_path)
        self.frames_path = self.run_path / FRAMES_DIR
        self.frames_path.mkdir(parents=True, exist_ok=True)
        self.xdmf_path = self.run_path / XDMF_NAME
        self.fsync = fsync
        self.times: list[float] = []
        self._frames: list[dict] = []   # per frame: key, t and, per part, its grid's XML
        self._listable = 0       # frames in closed files: those the index may list
        self._closed = False
        self._h5 = None          # the file being written, between _open and _close_file
        self._tmp: Path | None = None
        self._first = 0          # the index of its first frame (its name)
        self._topologies: set[str] = set()
        if resume_at is None:
            self._remove_all()
        else:
            self._resume(float(resume_at))
        self._write_xml()

    # ---- files ------------------------------------------------------------------------
    def _ours(self, name: str) -> bool:
        return bool(_FILE_RE.match(name) or _TMP_RE.match(name))

    def _remove_all(self) -> None:
        """A new series: the frame files of an earlier one go (nothing else in frames/)."""
        for p in self.frames_path.iterdir():
            if self._ours(p.name):
                p.unlink(missing_ok=True)
        (self.run_path / H5_NAME).unlink(missing_ok=True)

    def _rel(self, first: int) -> str:
        """How the index names the file whose first frame is ``first``."""
        return f"{FRAMES_DIR}/{_file_name(first)}"

    def _open(self) -> None:
        self._first = len(self.times)
        self._tmp = self.frames_path / f".{_file_name(self._first)}.tmp{os.getpid()}"
        self._h5 = self._h5py.File(self._tmp, "w", libver=_LIBVER)
        self._h5.attrs["format"] = "filament frames (XDMF 3 index: frames.xdmf)"
        self._topologies = set()

    def _fsync_path(self, path: Path) -> None:
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def _writing(self):
        """An HDF5 write that fails (a full disk) raises OSError naming the file, after the
        file being written is dropped: its frames are later than the last checkpoint (a
        run closes its file before each checkpoint), and its space is given back."""
        try:
            yield
        except (OSError, RuntimeError) as exc:
            err = _as_os_error(exc, self._writing_name())
            if err is None:
                raise
            self._abandon()
            if err is exc:
                raise
            raise err from exc

    def _need_room(self, nbytes: int) -> None:
        """Raise ENOSPC (naming the file) unless the disk has room for ``nbytes`` of arrays
        and HDF5's metadata: checked before each HDF5 write, so HDF5 itself never meets the
        full disk (a disk that another process fills in between still can crash it)."""
        try:
            st = os.statvfs(self.frames_path)
        except (OSError, AttributeError):
            return
        if st.f_blocks and st.f_bavail * st.f_frsize < _ROOM + 4 * nbytes:   # (0: not reported)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self._writing_name()))

    def _writing_name(self) -> Path:
        """The file being written, or the next one, by the name it gets once closed (the
        file a message about a failed write names)."""
        return self.frames_path / _file_name(self._first if self._h5 is not None else len(self.times))

    def _abandon(self) -> None:
        """Close the file being written as well as HDF5 still can, and remove it."""
        h5, self._h5 = self._h5, None
        if h5 is not None:
            # empty the file first: HDF5 still flushes its metadata as it closes, and a
            # close that fails leaves objects whose release crashes the process
            with contextlib.suppress(Exception):
                os.ftruncate(h5.id.get_vfd_handle(), 0)
            with contextlib.suppress(Exception):
                h5.close()
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                self._tmp.unlink(missing_ok=True)
            self._tmp = None
        # the frames of the dropped file are gone: the index lists only closed files
        del self._frames[self._listable:]
        del self.times[self._listable:]

    def _close_file(self) -> None:
        """Close the file being written and give it its name: from then on it is only read."""
        if self._h5 is None:
            return
        with self._writing():
            self._close_file_now()

    def _close_file_now(self) -> None:
        self._need_room(0)
        # the file's own list of its frames and their grids: a resume that keeps the file
        # takes them from here instead of reading every frame's groups
        own = json.dumps(self._frames[self._first:]).encode()
        self._h5.create_dataset(_OWN_INDEX, data=np.frombuffer(own, np.uint8), compression="gzip")
        self._h5.close()
        self._h5 = None
        if self.fsync:
            self._fsync_path(self._tmp)
        os.replace(self._tmp, self.frames_path / _file_name(self._first))
        if self.fsync:
            self._fsync_path(self.frames_path)
        self._tmp = None
        self._listable = len(self.times)

    # ---- resume -------------------------------------------------------------------
    def _resume(self, t0: float) -> None:
        """Keep the frames with ``t <= t0``: the closed files that hold only such frames as
        they are; a file that also holds later ones copied (those frames) into a new file
        that replaces it; the later files, and every file a kill left unclosed, removed."""
        h5py = self._h5py
        t_keep = t0 * (1 + math.copysign(_RESUME_RTOL, t0)) + _RESUME_ATOL
        for p in self.frames_path.iterdir():
            if _TMP_RE.match(p.name):    # being written when the run stopped: no checkpoint covers it
                p.unlink(missing_ok=True)
        for p in self.run_path.glob(f".{XDMF_NAME}.tmp*"):   # an index a kill cut short
            p.unlink(missing_ok=True)
        legacy = self.run_path / H5_NAME
        closed = frame_files(self.run_path) if not legacy.is_file() else []
        if legacy.is_file():
            # frame files next to the single file are those of a copy of it a kill cut
            # short (the copy comes before the file is removed): the file is still whole
            for p in self.frames_path.iterdir():
                if _FILE_RE.match(p.name):
                    p.unlink(missing_ok=True)
            _repair_superblock(legacy)
            closed = [legacy]
        cut = False      # a frame after t0 was met: every later file goes
        for path in closed:
            if cut:
                path.unlink(missing_ok=True)
                continue
            try:
                with h5py.File(path, "r") as src:
                    cut = self._take(src, path, t_keep, as_is=path != legacy)
            except _CopyFailed as exc:   # the disk, not the file read: exit 5 naming the file
                raise exc.error from None
            except _H5_ERRORS as exc:
                self._close_file_unfinished()
                raise self._unreadable(path, exc) from None
        legacy.unlink(missing_ok=True)
        self._listable = len(self.times)

    def _take(self, src, path: Path, t_keep: float, as_is: bool) -> bool:
        """Take the frames of ``src`` up to ``t_keep``; True if it also held later (or
        unfinished) ones, which were left out."""
        own = _own_index(src) if as_is else None
        keys = sorted(src["thread"].keys(), key=_frame_order) if "thread" in src else []
        if own is not None and [f["key"] for f in own] != keys:
            own = None     # not this file's own list: its groups say what it holds
        frames = [(f["key"], float(f["t"])) for f in own] if own is not None else _complete_frames(src)
        kept = [(k, t) for k, t in frames if t <= t_keep]
        first = len(self.times)
        whole = (as_is and len(kept) == len(keys) > 0 and path.name == _file_name(first)
                 and [k for k, _ in kept] == [f"{first + i:06d}" for i in range(len(kept))])
        fragments = None
        if whole:   # every frame stays: the file is kept as it is, only read
            fragments = own
            if fragments is None:
                try:
                    fragments = [dict({part: self._fragment_from(src, part, k, self._rel(first), own=False)
                                       for part in _PARTS if k in src.get(part, {})}, key=k, t=t)
                                 for k, t in kept]
                except KeyError:
                    fragments = None    # a topology missing: the copy below makes it anew
        if fragments is not None:
            self._frames.extend(fragments)
            self.times.extend(t for _, t in kept)
            return False
        # the frames up to t_keep into a new file, renumbered from `first`, each after the
        # free-space check of a frame write (HDF5 must not meet a full disk here either)
        for i, (k, t) in enumerate(kept):
            key = f"{first + i:06d}"
            frame = {"key": key, "t": t}
            groups = [(part, src[part][k]) for part in _PARTS if part in src and k in src[part]]
            with self._copying():
                self._need_room(sum(getattr(ds, "nbytes", 0) for _, g in groups for ds in g.values()))
                if self._h5 is None:
                    self._open()
                for part, g in groups:
                    src.copy(g, self._h5.require_group(part), name=key)
                    frame[part] = self._fragment_from(self._h5, part, key, self._rel(first), own=True)
            self._frames.append(frame)
            self.times.append(t)
            # not /topology: the segments of each point count are made anew (above), so
            # none a kill left unfinished in a file of the single-file layout is used again
        with self._copying():
            self._close_file()      # (this replaces `path` when it has the new file's name)
        if path.name != _file_name(first) or not kept:
            path.unlink(missing_ok=True)    # only now: until the copy is closed, `path` holds its frames
        return True

    @contextlib.contextmanager
    def _copying(self):
        """A write of a resume's copy that fails for want of room or permission: the file
        being written is dropped (:meth:`_writing`) and the error comes out as
        :class:`_CopyFailed`, apart from the errors of reading the file copied from."""
        try:
            with self._writing():
                yield
        except OSError as exc:
            if exc.errno in _DISK_ERRNOS:
                raise _CopyFailed(exc) from exc
            raise

    def _close_file_unfinished(self) -> None:
        """Drop the file being written (a resume that stops)."""
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
            self._tmp.unlink(missing_ok=True)

    def _unreadable(self, path: Path, exc: Exception):
        """The refusal (exit 2) of a resume whose frame file cannot be read: the file is
        left as it is."""
        from ..errors import SceneError

        return SceneError("--resume", f"cannot read {str(path)!r} ({exc}), which holds frames up to "
                                      "the checkpoint; move it (and the frame files after it) away to "
                                      "resume with a new frame series from there, or start again "
                                      "with --force")

    # ---- writing --------------------------------------------------------------------
    @property
    def frames_dir(self) -> Path:
        """Where the frames go (the folder of the HDF5 files), for messages about a failed
        write."""
        return self.frames_path

    @property
    def frame_count(self) -> int:
        return len(self.times)

    def _topology(self, h5, kind: str, n: int, own: bool) -> str:
        """The path of the segments (``kind`` "line") or vertices of ``n`` points in
        ``h5``; made there if ``own`` (the file being written) and not there yet."""
        path = f"/topology/{kind}_{n}"
        if own:
            if path not in self._topologies:
                if path not in h5:
                    conn = (np.column_stack([np.arange(n - 1), np.arange(1, n)]) if kind == "line"
                            else np.arange(n).reshape(-1, 1)).astype(np.int64)
                    h5.create_dataset(path, data=conn)
                self._topologies.add(path)
        elif path not in h5:
            raise KeyError(path)
        return path

    def _fragment(self, h5, part: str, t: float, arrays: dict[str, tuple], fields: Mapping[str, float],
                  n: int, key: str, file: str, own: bool = True) -> str:
        """The XML of one frame of one part, stored in ``h5`` (named ``file`` in the
        index); ``arrays`` name -> (shape, dtype) as stored."""
        base = f"/{part}/{key}/"
        rows = [f'<Grid Name="{part}" GridType="Uniform">', f'<Time Value="{t!r}"/>']
        rows += [f'<Information Name="{_xml_name(k)}" Value="{float(v)!r}"/>' for k, v in fields.items()]
        if part == "thread" and n >= 2:
            topo = self._topology(h5, "line", n, own)
            rows.append(f'<Topology TopologyType="Polyline" NumberOfElements="{n - 1}" NodesPerElement="2">'
                        + _data_item(file, topo, (n - 1, 2), np.dtype(np.int64)) + "</Topology>")
        else:
            topo = self._topology(h5, "vertex", n, own)
            rows.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1">'
                        + _data_item(file, topo, (n, 1), np.dtype(np.int64)) + "</Topology>")
        shape, dtype = arrays["points"]
        rows.append('<Geometry GeometryType="XYZ">' + _data_item(file, base + "points", shape, dtype)
                    + "</Geometry>")
        for name, (shape, dtype) in arrays.items():
            if name != "points":
                rows.append(f'<Attribute Name="{_xml_name(name)}" AttributeType="{_attribute_type(shape)}" '
                            f'Center="Node">' + _data_item(file, base + name, shape, dtype) + "</Attribute>")
        rows.append("</Grid>")
        return "\n".join(rows)

    def _fragment_from(self, h5, part: str, key: str, file: str, own: bool) -> str:
        g = h5[part][key]
        arrays = {name: (ds.shape, ds.dtype) for name, ds in g.items()}
        fields = dict(zip(_strings(g.attrs.get("field_names", [])), g.attrs.get("field_values", [])))
        return self._fragment(h5, part, float(g.attrs["t"]), arrays, fields, g["points"].shape[0], key,
                              file, own)

    def _store(self, part: str, key: str, t: float, points: np.ndarray,
               point_data: Mapping[str, np.ndarray], fields: Mapping[str, float]) -> str:
        """Write one part of a frame into the file being written; returns its XML fragment."""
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
        return self._fragment(self._h5, part, t, arrays, fields, n, key, self._rel(self._first))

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
        with self._writing():
            return self._write(key, t, pts, point_data, skeins, fields)

    def _write(self, key, t, pts, point_data, skeins, fields) -> Path:
        self._need_room(pts.nbytes + sum(np.asarray(v).nbytes for v in (point_data or {}).values()))
        if self._h5 is None:
            self._open()
        frame = {"key": key, "t": t}
        m = len(skeins)
        if m:
            radius = np.array([float(s["radius"]) for s in skeins])
            sk_fields = dict(fields)
            for j, s in enumerate(skeins):
                sk_fields[f"{s.get('name', j)}_R"] = radius[j]
            frame["skeins"] = self._store("skeins", key, t, _xyz([s["center"] for s in skeins]),
                                          {"radius": radius, "diameter": 2 * radius,
                                           "velocity": _xyz([s.get("velocity", (0.0, 0.0, 0.0)) for s in skeins]),
                                           "skein_id": np.arange(m, dtype=np.int64)}, sk_fields)
            self._h5["skeins"][key].attrs["skein_names"] = [str(s.get("name", j)) for j, s in enumerate(skeins)]
        frame["thread"] = self._store("thread", key, t, pts, point_data or {}, fields)
        self._h5["thread"][key].attrs["complete"] = True  # written last: the frame is whole
        self._frames.append(frame)
        self.times.append(t)
        if len(self.times) >= self._index_at:
            self._close_file()      # the index lists closed files only
            self._write_xml()
        return self.xdmf_path

    def _write_xml(self) -> None:
        self._index_at = _next_index(len(self.times))
        body = []
        listed = self._frames[:self._listable]
        for part in _PARTS:
            body.append(f'<Grid Name="{part}" GridType="Collection" CollectionType="Temporal">')
            body.extend(f[part] for f in listed if part in f)
            body.append("</Grid>")
        text = ('<?xml version="1.0"?>\n<Xdmf Version="3.0">\n<Domain>\n' + "\n".join(body)
                + "\n</Domain>\n</Xdmf>\n")
        _atomic_write_bytes(self.xdmf_path, [text.encode()], fsync=self.fsync)

    def flush(self) -> None:
        """Close the file being written (a run calls this before each checkpoint): its
        frames are then in a file that is only read from then on, so no later kill can
        damage them; the next frame begins a new file.  The index is not rewritten (a
        resumed run rebuilds it from the files)."""
        self._close_file()

    def close(self) -> None:
        """Close the file being written and write the final XML index."""
        if self._closed:
            return
        self._close_file()
        self._write_xml()
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
