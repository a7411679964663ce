"""``filament warmup [SCENE ...|--all]``: compile the full model's kernels ahead of time.

numba compiles a run's kernels on its first call and caches them on disk; a run of a
scene whose kernels are cached starts at once.  This command does that first call for
each scene named (or every bundled scene, ``--all``) without running it: the stepper
is built from the scene and each kernel the run will call is called once with no step
to take (:meth:`filament.engine.Filament.warm_up`).  Kernels shared by several scenes
compile once.  Useful before a batch of runs, on a Dask cluster's shared file system,
or in an image build.
"""
from __future__ import annotations

import sys
import time

from .bundled import bundled_root, bundled_scenes
from .scene import load_scene, with_settings
from .simulation import check_scene, stepper


def add_arguments(p) -> None:
    p.add_argument("scenes", nargs="*", help="scene files (bundled ones by their path, "
                   "e.g. scenarios/paper/pinned_skein.toml)")
    p.add_argument("--all", action="store_true", help="every bundled scene")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene value before compiling (as for filament run)")


def warm_up(scene) -> float:
    """Compile (or load) the kernels a full-model run of ``scene`` calls; returns seconds."""
    scene = with_settings(scene, {"model": "filament"})
    check_scene(scene)
    start = time.perf_counter()
    stepper(scene).warm_up()
    return time.perf_counter() - start


def main(args) -> int:
    from .errors import SceneError

    paths = list(args.scenes)
    if args.all:
        root = bundled_root()
        paths += [str(root / rel) for rel in bundled_scenes()]
    if not paths:
        raise SceneError("scenes", "name at least one scene file, or --all for every bundled scene")
    total = 0.0
    for path in paths:
        scene = load_scene(path, args.set)
        print(f"{path}: ", end="", file=sys.stderr, flush=True)
        took = warm_up(scene)
        total += took
        print(f"kernels ready in {took:.1f} s", file=sys.stderr, flush=True)
    print(f"{len(paths)} scene(s), {total:.1f} s", file=sys.stderr)
    return 0
