"""Keep numba's on-disk cache of the kernels consistent with their sources.

numba invalidates a cached function only when the file that defines it changes.
The step kernel inlines and links functions from other files (the assembly,
the flows, the peel root, :mod:`filament.laws`), so after an edit of one of those the
cached step would silently keep running the old code.  :func:`drop_stale_caches`
records a digest of all kernel sources in every folder numba caches them in, and
deletes the kernels' cache files there whenever that digest changes, so everything
compiles afresh once.

The folders are found the way numba finds them (its cache locators, in numba's
order), so ``NUMBA_CACHE_DIR`` and the per-user fallback for a read-only install are
honoured as well as ``__pycache__`` beside the sources.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

STAMP = "filament-kernels.stamp"
KERNELS = Path(__file__).resolve().parent


def kernel_sources() -> list[Path]:
    """Every file whose code a compiled kernel may hold: the kernel modules and the
    laws they inline."""
    return sorted(KERNELS.glob("*.py")) + [KERNELS.parent / "laws.py"]


def source_digest(sources) -> str:
    h = hashlib.sha256()
    for path in sorted(Path(p) for p in sources):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _probe():  # pragma: no cover - only its code object is read
    pass


def cache_folder(source: Path) -> Path | None:
    """The folder numba caches the functions of ``source`` in (None: no cache possible)."""
    from numba.core import caching, config

    if getattr(config, "CACHE_LOCATOR_CLASSES", None):  # a user's own locators
        return None
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl   # renamed in numba 0.61
    for cls in impl._locator_classes:
        try:
            locator = cls.from_function(_probe, str(source))
        except Exception:  # a locator that cannot serve this file
            locator = None
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


def drop_stale_caches(sources=None, owners=None) -> list[Path]:
    """Delete the cached functions of ``owners`` (default: ``sources``) in every cache
    folder whose stamp does not match the digest of ``sources`` (default:
    :func:`kernel_sources`); returns the folders cleared.  Each folder is guarded by one
    set of owners.  A read-only or missing cache folder is left alone (numba then
    compiles in memory or writes elsewhere itself)."""
    sources = [Path(p) for p in (sources or kernel_sources())]
    owners = [Path(p) for p in (owners or sources)]
    names = {p.stem for p in owners}
    digest = source_digest(sources)
    folders = {f for f in (cache_folder(p) for p in owners) if f is not None}
    cleared = []
    for folder in sorted(folders):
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
            cleared.append(folder)
        except OSError:
            continue
    return cleared
