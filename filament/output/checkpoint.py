"""Checkpoints: the complete stepper state as one ``.npz``, written atomically.

A resumed run loads the newest valid checkpoint and continues bit for bit as the
uninterrupted run would (the state holds both BDF levels and every counter).  Each
checkpoint carries a sha256 of its arrays (names, dtypes, shapes and bytes) in its
metadata; a truncated or altered file fails that check and the next older one is
used, with one line on stderr saying so.  Only the two newest checkpoints are kept.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

from ..scene import SceneError

__all__ = ["save_checkpoint", "load_checkpoint", "find_checkpoint", "newest_checkpoint"]

_PREFIX = "checkpoint_"


def _digest(state: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(state):
        a = np.ascontiguousarray(state[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_checkpoint(folder: Path, state: dict, meta: dict, keep: int = 2) -> Path:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    steps = int(state["sc"][1])
    path = folder / f"{_PREFIX}{steps:010d}.npz"
    tmp = folder / f".{path.name}.tmp{os.getpid()}"
    meta = dict(meta, sha256=_digest(state))
    from .records import named_io

    try:
        with named_io(path, tmp):     # a failure names the checkpoint, not its temporary name
            with open(tmp, "wb") as fh:
                np.savez(fh, __meta__=np.array(json.dumps(meta)), **state)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    for old in sorted(folder.glob(f"{_PREFIX}*.npz"))[:-keep]:
        old.unlink(missing_ok=True)
    return path


def _read(path: Path) -> tuple[dict, dict]:
    """One checkpoint's (state, meta); ValueError saying why it is not valid."""
    try:
        with np.load(path, allow_pickle=False) as z:
            state = {k: z[k] for k in z.files if k != "__meta__"}
            meta = json.loads(str(z["__meta__"]))
    except Exception as exc:  # noqa: BLE001 - BadZipFile, EOFError, OSError, KeyError, ...
        raise ValueError(f"unreadable: {type(exc).__name__}") from None
    want = meta.get("sha256")
    if want is None:
        raise ValueError("no checksum")
    if _digest(state) != want:
        raise ValueError("checksum mismatch")
    return state, meta


def find_checkpoint(folder: Path) -> tuple[Path, dict, dict, list[tuple[Path, str]]]:
    """The newest valid checkpoint: (path, state, meta, [(damaged newer file, why), ...]).
    SceneError (exit 2) when none is valid."""
    folder = Path(folder)
    files = sorted(folder.glob(f"{_PREFIX}*.npz"))
    bad: list[tuple[Path, str]] = []
    for path in reversed(files):
        try:
            state, meta = _read(path)
        except ValueError as exc:
            bad.append((path, str(exc)))
            continue
        return path, state, meta, bad
    what = "; ".join(f"{p.name} {why}" for p, why in bad) or "none there"
    raise SceneError("--resume", f"found no valid checkpoint in {str(folder)!r} ({what}); "
                                 "start the run again with --force")


def load_checkpoint(folder: Path) -> tuple[dict, dict]:
    """(state, meta) of the newest valid checkpoint; says in one line when it skipped one."""
    path, state, meta, bad = find_checkpoint(folder)
    if bad:
        skipped = ", ".join(f"{p.name} ({why})" for p, why in bad)
        print(f"resume: skipped damaged checkpoint {skipped}; resuming from {path.name} "
              f"(step {int(state['sc'][1])})", file=sys.stderr)
    return state, meta


def newest_checkpoint(folder: Path) -> str:
    """A short description of the newest valid checkpoint, for messages ("none" if none)."""
    try:
        path, state, _, _ = find_checkpoint(folder)
    except SceneError:
        return "none"
    return f"{path.name} (t = {float(state['sc'][0]):.6g} s)"
