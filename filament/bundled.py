"""``filament scenes``: the scenes and the ParaView script that come with the package.

In a checkout they are the repository's ``scenarios/`` and ``viz/`` folders; an
installed wheel carries the same files as package data (``filament/scenarios``,
``filament/viz``).  :func:`bundled_root` finds whichever is there, so the
commands work the same from a checkout and from an installed wheel:

* ``filament scenes`` lists the bundled scenes (``scenarios/paper/*.toml``,
  ``scenarios/curved/*.toml``) with their descriptions;
* ``filament scenes path scenarios/paper/pinned_skein.toml`` prints the full path
  of a bundled file (``viz/paraview_render.py`` too), for ``pvbatch "$(...)"``;
* ``filament scenes copy DIR`` copies ``scenarios/`` and ``viz/`` into ``DIR``, to
  edit them or to follow the tutorial outside a checkout.

A scene path given to ``filament run`` (and the other commands that read
scenes) that does not exist relative to the current folder but names a bundled
file, such as ``scenarios/paper/pinned_skein.toml``, is read from the bundle;
:func:`resolve_scene_path` does that and says so on stderr.
"""
from __future__ import annotations

import shutil
import sys
import tomllib
from pathlib import Path

__all__ = ["bundled_root", "bundled_path", "bundled_scenes", "resolve_scene_path"]

_PACKAGE = Path(__file__).resolve().parent
_FOLDERS = ("scenarios", "viz")


def bundled_root() -> Path:
    """The folder holding ``scenarios/`` and ``viz/``: the package itself (installed
    wheel) or the repository root (checkout, editable install)."""
    if (_PACKAGE / "scenarios").is_dir():
        return _PACKAGE
    return _PACKAGE.parent


def bundled_path(relative: str | Path) -> Path | None:
    """``scenarios/...`` or ``viz/...`` inside the bundle, or None if there is no such file."""
    rel = Path(relative)
    if rel.is_absolute() or not rel.parts or rel.parts[0] not in _FOLDERS or ".." in rel.parts:
        return None
    p = bundled_root() / rel
    return p if p.is_file() else None


def bundled_scenes() -> list[Path]:
    """Every bundled scene file, as paths relative to :func:`bundled_root`."""
    root = bundled_root()
    return sorted(p.relative_to(root) for p in (root / "scenarios").glob("*/*.toml"))


def resolve_scene_path(path: str | Path, *, quiet: bool = False) -> Path:
    """``path`` if it exists; else the bundled file it names (``scenarios/...``); else ``path``
    unchanged, so the caller reports the missing file as usual."""
    p = Path(path)
    if p.exists():
        return p
    found = bundled_path(p)
    if found is None:
        return p
    if not quiet:
        print(f"note: {p} is not in the current folder; using the bundled {found}", file=sys.stderr)
    return found


# --------------------------------------------------------------------------- CLI
def add_arguments(p) -> None:
    p.add_argument("action", nargs="?", default="list", choices=("list", "path", "copy"),
                   help="list the bundled scenes (default), print the path of one bundled file, "
                        "or copy scenarios/ and viz/ into a folder")
    p.add_argument("target", nargs="?",
                   help="path: a bundled file such as scenarios/paper/pinned_skein.toml or "
                        "viz/paraview_render.py; copy: the destination folder")
    p.add_argument("--force", action="store_true", help="copy: overwrite files that already exist")


def _description(path: Path) -> str:
    try:
        text = tomllib.loads(path.read_text(encoding="utf-8")).get("description", "")
    except (OSError, tomllib.TOMLDecodeError):
        return ""
    first = str(text).split(". ")[0].strip()
    return first if len(first) <= 90 else first[:87] + "..."


def main(args) -> int:
    from .errors import SceneError

    root = bundled_root()
    if args.action == "list":
        for rel in bundled_scenes():
            print(f"{rel.as_posix():<48} {_description(root / rel)}")
        print(f"(bundled in {root}; viz/paraview_render.py is the ParaView script)")
        return 0
    if not args.target:
        raise SceneError(args.action, "needs a target (a bundled file for path, a folder for copy), got none")
    if args.action == "path":
        found = bundled_path(args.target)
        if found is None:
            raise SceneError("path", f"must name a bundled file under scenarios/ or viz/ "
                                     f"(see filament scenes), got {args.target!r}")
        print(found)
        return 0
    dest = Path(args.target)
    sources = [p for folder in _FOLDERS for p in sorted((root / folder).rglob("*"))
               if p.is_file() and (p.suffix in (".toml", ".py")) and "__pycache__" not in p.parts]
    clashes = [dest / p.relative_to(root) for p in sources if (dest / p.relative_to(root)).exists()]
    if clashes and not args.force:
        raise SceneError("copy", f"would overwrite {clashes[0]} (and {len(clashes) - 1} more); "
                                 "use --force, got an existing file")
    for p in sources:
        target = dest / p.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, target)
    print(f"copied {len(sources)} files (scenarios/, viz/) into {dest}")
    return 0
