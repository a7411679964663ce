"""The frames of a run directory: those ``frames.pvd`` lists, or those of ``frames.xdmf``.

Shared by the renderer (:mod:`filament.output.render`) and the plots
(:mod:`filament.output.plots`), which read the same frames.
"""
from __future__ import annotations

from pathlib import Path

from .vtk import read_pvd, read_vtm

__all__ = ["load_frames", "read_vtm", "read_part", "XdmfPart"]

PARTS = {0: "thread", 1: "skeins", 2: "spheres"}


class XdmfPart:
    """The ``thread`` or ``skeins`` part of the frame stored as ``key`` (``"000123"``) in the
    HDF5 file ``file`` of an XDMF series (``frames.xdmf`` + ``frames/frames-*.h5``), read
    when :meth:`read` is called."""

    def __init__(self, file: Path, key: str, part: str):
        self.file, self.key, self.part = Path(file), key, part

    def read(self):
        """The part as a :class:`pyvista.PolyData` (as :func:`filament.load_run` gives it)."""
        import h5py

        from ..runs import _xdmf_frame, frame_multiblock

        with h5py.File(self.file, "r") as h5:
            arrays = _xdmf_frame(h5, self.key)
        return frame_multiblock(arrays)[self.part]

    def __repr__(self) -> str:
        return f"XdmfPart({str(self.file)!r}, {self.key!r}, {self.part!r})"


def read_part(pv, part):
    """The mesh of one part of a frame: a frame file, or an :class:`XdmfPart`."""
    return part.read() if isinstance(part, XdmfPart) else pv.read(part)


def load_frames(run: Path) -> list[dict]:
    """One dict per frame, in time order: ``t`` and the files of its parts (``thread``, ``skeins``;
    for an XDMF series, :class:`XdmfPart` objects, read with :func:`read_part`).

    A run of several threads (one ``.vtm`` per frame): ``thread`` and ``skeins`` are lists,
    one file per thread in the scene's order, and ``names`` the threads' names.
    """
    run = Path(run)
    if not (run / "frames.pvd").is_file() and (run / "frames.xdmf").is_file():
        from .xdmf import stored_frames

        return [{"t": t, "thread": XdmfPart(f, k, "thread"), "skeins": XdmfPart(f, k, "skeins")}
                for f, k, t in stored_frames(run)]   # the complete frames, in order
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
