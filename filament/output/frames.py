"""The frames of a run directory, as listed by its ``frames.pvd``.

Shared by the renderer (:mod:`filament.output.render`) and the plots
(:mod:`filament.output.plots`), which read the same frame files.
"""
from __future__ import annotations

from pathlib import Path

from .vtk import read_pvd, read_vtm

__all__ = ["load_frames", "read_vtm"]

PARTS = {0: "thread", 1: "skeins", 2: "spheres"}


def load_frames(run: Path) -> list[dict]:
    """One dict per frame, in time order: ``t`` and the files of its parts (``thread``, ``skeins``).

    A run of several threads (one ``.vtm`` per frame): ``thread`` and ``skeins`` are lists,
    one file per thread in the scene's order, and ``names`` the threads' names.
    """
    run = Path(run)
    frames: dict[float, dict] = {}
    for e in read_pvd(run / "frames.pvd"):
        path = run / e["file"]
        if path.suffix == ".vtm":
            blocks = read_vtm(path)
            frames[e["timestep"]] = {
                "t": e["timestep"], "names": [name for name, _ in blocks],
                "thread": [parts["thread"] for _, parts in blocks],
                "skeins": [parts["skeins"] for _, parts in blocks if "skeins" in parts]}
            continue
        frames.setdefault(e["timestep"], {"t": e["timestep"]})[PARTS.get(e["part"], str(e["part"]))] = path
    return [frames[t] for t in sorted(frames)]
