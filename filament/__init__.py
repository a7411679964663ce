"""filament: slender elastic threads in viscous flow, unravelling from shrinking skeins.

The model and the user contract are in SPEC.md (kept as ``docs/spec.md``).  The
package's layers, from the bottom: ``laws``, ``errors``, ``grid`` and the compiled
``kernels``; ``scene`` (TOML -> validated scene) and ``flows``; ``reduced`` (the
paper's 1-D models) and ``engine`` / ``multi`` (the full filament, one thread or
several, behind ``simulation``); ``output`` (history, summary, VTK frames,
checkpoints); ``runner`` (one run into a folder); ``studies`` and ``benchmarks``;
``cli`` on top.

The API: :func:`load_scene` / :func:`with_settings` to read and vary a scene,
:func:`run_scene` to run it into a folder, :func:`load_run` to read a run back
(history as numpy arrays, summary, scene, and the frames as pyvista meshes with named
blocks).  Submodules (``filament.runner``, ``filament.engine``, ...) load on first use.
"""
import importlib

from .runs import Run, load_run  # noqa: F401
from .scene import Scene, SceneError, load_scene, parse_scene, with_settings  # noqa: F401
from .version import __version__  # noqa: F401

__all__ = ["load_run", "Run", "load_scene", "parse_scene", "with_settings", "Scene", "SceneError",
           "run_scene", "__version__"]


def __getattr__(name):
    # run_scene and the submodules import numba's kernels: only when first used, so that
    # ``import filament`` stays quick
    if name == "run_scene":
        from .runner import run_scene

        globals()["run_scene"] = run_scene   # resolved once, then an attribute like the others
        return run_scene
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
