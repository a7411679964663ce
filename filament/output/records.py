"""Run directories, ``summary.json``, ``history.csv``, the run lock and result folders
(SPEC section 4; every file is described in docs/output.md).

Everything is written atomically (write to a temporary name in the same folder,
then ``os.replace``), so a run killed at any moment never leaves a half-written
file that looks like a result.  ``summary.json`` is written last, only when a run
ends; its absence marks an unfinished run.

A run marks its folder with :data:`RUN_MARKER` before it writes anything else there;
``--force`` replaces only a folder so marked, and then removes only the files a run
writes (its frames, checkpoints, history, ...), never files a user put beside them.

A run, or an ensemble, holds ``run.lock`` (an ``flock``) while it writes into its
folder: a second one into the same folder is refused naming the holder (pid, host);
the kernel drops the lock of a killed process, so a stale file never blocks
``--resume``.  A failed write
(disk full, ...) becomes :class:`RunIOError`, which the CLI reports in one line with
exit status :data:`EXIT_IO_ERROR`.
"""
from __future__ import annotations

import contextlib
import csv
import datetime
import errno
import io
import json
import math
import os
import re
import shutil
import socket
from pathlib import Path
from typing import Iterable, Sequence

from ..scene import SceneError

__all__ = ["RunDirectory", "HistoryWriter", "write_json_atomic", "write_text_atomic",
           "SUMMARY_KEYS", "RunLock", "RunIOError", "EXIT_IO_ERROR", "named_io",
           "prepare_result_folder", "MARKER", "RUN_MARKER", "is_run_folder"]

#: exit status of a run stopped by a failed write (disk full, permissions, ...)
EXIT_IO_ERROR = 5

#: keys every summary.json carries (SPEC section 4)
SUMMARY_KEYS = ("t_dep", "t50", "L_final", "Lmax", "depleted", "steps", "wall_time_s",
                "max_length_error", "effects", "model")

#: the names whose presence in a folder means it holds a run's output
_RUN_FILES = ("summary.json", "history.csv", "frames.pvd", "frames", "frames.xdmf", "frames.h5", "checkpoints",
              "scene.toml", "scene.json", "flow.vti")
#: the files a run writes at the top of its folder (``frames/`` and ``checkpoints/`` aside)
_RUN_TOP_FILES = ("summary.json", "history.csv", "frames.pvd", "frames.xdmf", "frames.h5",
                  "scene.toml", "scene.json", "flow.vti")
#: the file that marks a folder as a run folder: written first, when a run creates or enters it
RUN_MARKER = ".filament-run"
#: the files a run writes in frames/ (or a thread's folder in it) and in checkpoints/
_FRAME_FILE = re.compile(r"^((thread|skeins|spheres)_\d{6,}\.vtp|frame_\d{6,}\.vtm|frames-\d{6,}\.h5)$")
_CHECKPOINT_FILE = re.compile(r"^checkpoint_\d+\.npz$")
#: a temporary file of write-then-rename: ``.NAME.tmpPID``
_TMP_FILE = re.compile(r"^\.(.+)\.tmp\d+$")


class RunIOError(Exception):
    """A run could not write one of its files; ``t`` is the simulated time then (s),
    ``partial`` the summary values known at that moment (model-specific)."""

    def __init__(self, error: OSError, *, t: float | None = None, partial: dict | None = None):
        self.error = error
        self.t = t
        self.partial = dict(partial or {})
        self.message = ""  # the one line the CLI prints; set by the runner
        super().__init__(str(error))

    def __str__(self) -> str:
        return self.message or str(self.error)


@contextlib.contextmanager
def named_io(path, *aliases):
    """Re-raise an ``OSError`` without a file name, or naming one of ``aliases`` (the
    temporary name ``path`` is written under), as one naming ``path`` (a failed
    ``write()`` on an open file does not say which file it was)."""
    try:
        yield
    except OSError as exc:
        if isinstance(exc, BlockingIOError):
            raise
        if exc.filename is None or str(exc.filename) in {str(a) for a in aliases}:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


def write_text_atomic(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with named_io(path, tmp):
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict, str)):
        try:
            return _jsonable(v.item())
        except (ValueError, AttributeError):
            pass
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def write_json_atomic(path: Path, obj) -> None:
    write_text_atomic(path, json.dumps(_jsonable(obj), indent=2, sort_keys=False) + "\n")


class RunLock:
    """``FOLDER/run.lock``: an exclusive ``flock`` plus the holder's pid, host and start;
    ``what`` (``"run"``, ``"ensemble"``) names the holder in the refusal."""

    NAME = "run.lock"

    def __init__(self, folder: str | Path, what: str = "run"):
        self.path = Path(folder) / self.NAME
        self.what = what
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> None:
        """Take the lock or raise SceneError naming the holder (exit 2)."""
        import fcntl

        if self._fd is not None:
            return
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                os.close(fd)
                info = dict(line.split(" ", 1) for line in holder.splitlines() if " " in line)
                raise SceneError("--out", f"{str(self.path.parent)!r} is in use by another "
                                          f"{info.get('what', 'run')} (pid {info.get('pid', '?')} on host {info.get('host', '?')}, "
                                          f"started {info.get('started', '?')}); wait for it to end "
                                          "or choose another folder") from None
            except OSError:  # a file system without flock: run unlocked rather than not at all
                pass
            # a run releasing the lock unlinks the file: make sure ours is still the lock file
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}\nhost {socket.gethostname()}\nstarted {started}\n"
                          f"what {self.what}\n".encode(), 0)
            self._fd = fd
            return

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder a filament run wrote: it holds :data:`RUN_MARKER`, or
    the ``summary.json`` of a finished run (with its provenance), as runs of versions
    before the marker left them."""
    path = Path(path)
    if (path / RUN_MARKER).is_file():
        return True
    try:
        summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(summary, dict) and "filament_version" in summary and "scene_hash" in summary


def _remove_if(folder: Path, ours, rmdir: bool = True) -> None:
    """Remove the files of ``folder`` whose names ``ours`` accepts (their temporary
    files too), then, with ``rmdir``, the folder itself if that left it empty."""
    if not folder.is_dir() or folder.is_symlink():
        return
    for p in folder.iterdir():
        if p.is_dir() and not p.is_symlink():
            continue
        m = _TMP_FILE.match(p.name)
        if ours(p.name) or (m and ours(m.group(1))):
            p.unlink(missing_ok=True)
    if rmdir:
        with contextlib.suppress(OSError):
            folder.rmdir()  # only if empty


def _remove_run_output(path: Path) -> None:
    """Remove what a run wrote in its folder ``path`` and nothing else: the top-level
    files, the frame files in ``frames/`` and in each thread's folder there, the
    checkpoints, and their temporary files; a folder left empty goes too."""
    _remove_if(path, lambda n: n in _RUN_TOP_FILES, rmdir=False)
    frames = path / "frames"
    if frames.is_dir() and not frames.is_symlink():
        for sub in frames.iterdir():  # a thread's folder in a run of several threads
            if sub.is_dir() and not sub.is_symlink():
                _remove_if(sub, _FRAME_FILE.match)
    _remove_if(frames, _FRAME_FILE.match)
    _remove_if(path / "checkpoints", _CHECKPOINT_FILE.match)


def check_folder_path(path: Path, field: str = "--out") -> None:
    """Refuse (SceneError on ``field``) an output path that names a file, or lies under one."""
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                if p == path:
                    raise SceneError(field, f"must be a folder, got the file {str(p)!r}")
                raise SceneError(field, f"must be a folder, got {str(path)!r} under the file {str(p)!r}")
            return


#: errors of making a folder that say the path is wrong, not the disk
_BAD_PATH_ERRNOS = (errno.ENOENT, errno.ENOTDIR, errno.ENAMETOOLONG, errno.EINVAL, errno.ELOOP,
                    errno.EEXIST)


def make_folder(path: Path, field: str = "--out") -> None:
    """``mkdir -p path``; a path that cannot be a folder is SceneError on ``field`` (exit 2),
    a disk or permission failure stays an OSError naming the folder (exit 5)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.errno in _BAD_PATH_ERRNOS:
            raise SceneError(field, f"must be a folder that can be made, got {str(path)!r} "
                                    f"({exc.strerror})") from None
        raise


class RunDirectory:
    """The output folder of one run.

    A folder that already holds a run is refused unless ``resume`` (continue it)
    or ``force`` (delete the old run's files first) is given; a folder that holds
    files of a run's names but is not a run folder (:func:`is_run_folder`) is refused
    either way, and ``force`` deletes only the files a run writes.  A folder another
    live run holds (``run.lock``) is refused in every case.  Call :meth:`close` at the
    end (it releases the lock).
    """

    def __init__(self, path: str | Path, *, resume: bool = False, force: bool = False,
                 field: str = "--out"):
        from ..scene import check_folder_name

        check_folder_name(field, str(path))
        self.path = Path(path)
        self.field = field
        self.resume = resume
        self.force = force
        check_folder_path(self.path, field)
        self.lock = RunLock(self.path)
        if self.path.is_dir():
            self.lock.acquire()  # a live run in this folder is named before anything else
        try:
            self._existing = [n for n in _RUN_FILES if (self.path / n).exists()]
            checkpoints = self.path / "checkpoints"
            has_checkpoint = checkpoints.is_dir() and any(
                _CHECKPOINT_FILE.match(p.name) for p in checkpoints.iterdir())
            if resume:
                if not checkpoints.is_dir():
                    again = " (it stopped before its first checkpoint); start it again with --force" \
                        if self._existing and is_run_folder(self.path) else ""
                    raise SceneError("--resume", f"found no checkpoint in {str(self.path)!r} to "
                                                 f"resume from{again}")
            elif self._existing and not is_run_folder(self.path):
                raise SceneError("--out", f"{str(self.path)!r} holds {self._existing[0]} but is not a "
                                          f"filament run folder (no {RUN_MARKER}); --force replaces "
                                          "only a run filament wrote, so choose another folder")
            elif self._existing and not force and not has_checkpoint:
                if (self.path / "summary.json").is_file():
                    raise SceneError("--out", f"{str(self.path)!r} already holds a run that finished "
                                              "(summary.json) and has no checkpoint to resume; use "
                                              "--force to replace it")
                raise SceneError("--out", f"{str(self.path)!r} holds a run that stopped before its "
                                          f"first checkpoint ({self._existing[0]}), so it cannot be "
                                          "resumed; use --force to start it again")
            elif self._existing and not force:
                raise SceneError("--out", f"{str(self.path)!r} already holds a run ({self._existing[0]}); "
                                 "use --resume to continue it or --force to replace it")
        except BaseException:
            self.lock.release()
            raise

    def create(self) -> "RunDirectory":
        """Make the folder, take its lock, with ``force`` delete the old run's files, and
        mark the folder as a run folder (:data:`RUN_MARKER`)."""
        make_folder(self.path, self.field)
        self.lock.acquire()
        if self.force and not self.resume:
            _remove_run_output(self.path)
        marker = self.path / RUN_MARKER
        if not marker.is_file():
            stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
            write_text_atomic(marker, f"filament run\n{stamp}\n")
        return self

    def close(self) -> None:
        self.lock.release()

    def recorded_scene(self) -> dict | None:
        """The resolved scene this folder's run recorded (``scene.toml``), or None."""
        import tomllib

        from ..scene import parse_scene, resolved_dict

        p = self.path / "scene.toml"
        if not p.is_file():
            return None
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
            return resolved_dict(parse_scene(data, source=str(p), base_dir=self.path))
        except (OSError, ValueError) as exc:  # TOMLDecodeError and SceneError are ValueErrors
            raise SceneError("--resume", f"cannot read the scene this run recorded ({exc}), "
                                         f"got {str(p)!r}") from None

    @property
    def frames_dir(self) -> Path:
        return self.path / "frames"

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / "checkpoints"

    def write_summary(self, summary: dict) -> None:
        missing = [k for k in SUMMARY_KEYS if k not in summary]
        if missing:  # a programming error, not a user one
            raise KeyError(f"summary lacks {missing}")
        write_json_atomic(self.path / "summary.json", summary)

    def save_scene(self, scene) -> None:
        """``scene.toml``: the resolved scene (every default and override applied)."""
        from ..scene import resolved_toml

        write_text_atomic(self.path / "scene.toml", resolved_toml(scene))


class HistoryWriter:
    """Appends rows to ``history.csv``; flushed at every checkpoint and frame.

    On resume the file is cut back to the rows with ``t <= t_resume`` so the
    continued run appends exactly what an uninterrupted run would have written.
    """

    def __init__(self, path: Path, columns: Sequence[str], *, resume_at: float | None = None):
        self.path = Path(path)
        self.columns = list(columns)
        if resume_at is not None and not self.path.is_file():
            raise SceneError("--resume", f"found no {str(self.path)!r}; its rows up to the checkpoint "
                                         "are lost, so restore it or start the run again with --force")
        if resume_at is not None:
            try:
                kept = self._rows_until(resume_at)
            except (UnicodeDecodeError, csv.Error) as exc:
                why = "not text" if isinstance(exc, UnicodeDecodeError) else f"not CSV: {exc}"
                raise SceneError("--resume", f"cannot read {str(self.path)!r} ({why}); its rows up "
                                             "to the checkpoint are lost, so start the run again "
                                             "with --force") from None
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(self.columns)
            w.writerows(kept)
            write_text_atomic(self.path, buf.getvalue())
            self._fh = open(self.path, "a", newline="")
        else:
            with named_io(self.path):
                self._fh = open(self.path, "w", newline="")
                self._fh.write(",".join(self.columns) + "\n")
        self._writer = csv.writer(self._fh, lineterminator="\n")

    def _rows_until(self, resume_at: float) -> list[list[str]]:
        """The rows of the file with ``t <= resume_at`` (a row cut short is dropped)."""
        kept = []
        with open(self.path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header != self.columns:
                raise SceneError("--resume", "history.csv columns differ from this scene's")
            t_col = self.columns.index("t") if "t" in self.columns else 0
            for row in reader:
                # a row cut short by the kill is dropped, whatever its time
                if len(row) != len(self.columns):
                    continue
                try:
                    t = float(row[t_col])
                except ValueError:
                    continue
                if t <= resume_at:
                    kept.append(row)
        return kept

    def write(self, row: Iterable[float]) -> None:
        with named_io(self.path):
            self._writer.writerow([repr(float(v)) for v in row])

    def write_row(self, row: Iterable) -> None:
        """A row whose strings (a thread's name) are written as they are."""
        with named_io(self.path):
            self._writer.writerow([v if isinstance(v, str) else repr(float(v)) for v in row])

    def flush(self, durable: bool = False) -> None:
        """Hand buffered rows to the OS (enough to survive a killed process);
        ``durable`` also fsyncs (to survive a power cut)."""
        with named_io(self.path):
            self._fh.flush()
            if durable:
                os.fsync(self._fh.fileno())

    def close(self) -> None:
        if not self._fh.closed:
            try:
                self.flush(durable=True)
            finally:
                with contextlib.suppress(OSError):
                    self._fh.close()


# --------------------------------------------------------------------------- result folders
#: the file that marks a folder as written by a filament study (sweep, compare, ...)
MARKER = ".filament-result"


def prepare_result_folder(path: str | Path, *, force: bool, command: str,
                          known: Sequence[str] = ()) -> Path:
    """Make the result folder of a study (``sweep``, ``compare``, ``research``, ``ensemble``).

    An existing non-empty folder is refused (SceneError on ``--out``, exit 2) unless
    ``force``; ``force`` then removes the study's own files (the names in ``known``, and
    :data:`MARKER`) from a folder a study wrote (it holds :data:`MARKER`, or nothing but
    names in ``known``), and leaves whatever else is there: ``--force`` never empties an
    unrelated folder, nor deletes files a user added to a result folder.  The lock file
    of the study that holds the folder (:class:`RunLock`) does not count as a result.
    """
    from ..scene import check_folder_name

    check_folder_name("--out", str(path))
    path = Path(path)
    check_folder_path(path)
    # hidden names (the markers) last: a message names a file the user can see
    entries = sorted((p.name for p in path.iterdir() if p.name != RunLock.NAME),
                     key=lambda n: (n.startswith("."), n)) if path.is_dir() else []
    if entries:
        if not force:
            raise SceneError("--out", f"{str(path)!r} already holds results ({entries[0]}); "
                                      "use --force to replace them or choose another folder")
        ours = MARKER in entries or all(n in known for n in entries)
        if not ours:
            raise SceneError("--out", f"{str(path)!r} holds files no filament study wrote "
                                      f"({entries[0]}); --force clears only result folders, "
                                      "so choose another folder")
        mine = set(known) | {MARKER}
        for n in entries:
            m = _TMP_FILE.match(n)
            if n not in mine and not (m and m.group(1) in mine):
                continue  # a file the user added
            p = path / n
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
    make_folder(path)
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    write_text_atomic(path / MARKER, f"{command}\n{stamp}\n")
    return path
