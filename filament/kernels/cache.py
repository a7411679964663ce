"""Keep numba's on-disk cache of the kernels consistent with their sources.

numba invalidates a cached function only when the file that defines it changes.
The step kernel inlines and links functions from other files (the banded solvers,
the flows, the peel root), so after an edit of one of those the cached step would
silently keep running the old code.  :func:`drop_stale_caches` records a digest of
all kernel sources next to the cache files and deletes the kernels' cache files
whenever that digest changes, so everything compiles afresh once.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core.registry import CPUDispatcher

STAMP = "filament-kernels.stamp"


def source_digest(sources) -> str:
    h = hashlib.sha256()
    for path in sorted(Path(p) for p in sources):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_dirs(dispatchers) -> set[Path]:
    """The directories numba caches these compiled functions in."""
    dirs = set()
    for fn in dispatchers:
        path = getattr(getattr(fn, "_cache", None), "_cache_path", None)
        if path:
            dirs.add(Path(path))
    return dirs


def drop_stale_caches(modules) -> None:
    """Delete the cached kernels of ``modules`` if any of their sources changed.

    A read-only or missing cache directory is left alone (numba then compiles in
    memory or writes elsewhere itself).
    """
    sources = [Path(m.__file__) for m in modules]
    names = {p.stem for p in sources}
    digest = source_digest(sources)
    dispatchers = [v for m in modules for v in vars(m).values() if isinstance(v, CPUDispatcher)]
    for folder in cache_dirs(dispatchers):
        stamp = folder / STAMP
        try:
            if stamp.read_text() == digest:
                continue
        except OSError:
            pass
        try:
            folder.mkdir(parents=True, exist_ok=True)
            for f in folder.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".", 1)[0] in names:
                    f.unlink()
            stamp.write_text(digest)
        except OSError:
            continue
