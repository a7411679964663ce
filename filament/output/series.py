"""The frame writer a run's ``output.format`` asks for: VTK (``frames.pvd`` + one file per
frame, :mod:`filament.output.vtk`) or XDMF + HDF5 (:mod:`filament.output.xdmf`)."""
from __future__ import annotations

from pathlib import Path

from .vtk import FrameSeries


#: output.format -> what the frames are written as
FRAME_FORMATS = ("vtp", "xdmf")


def open_frame_series(run_path: str | Path, format: str = "vtp", resume_at: float | None = None,
                      **kw):
    """The frame writer of ``output.format``: :class:`FrameSeries` (``"vtp"``: ``frames.pvd``
    + ``frames/*.vtp``) or :class:`filament.output.xdmf.XdmfFrameSeries` (``"xdmf"``:
    ``frames.xdmf`` + ``frames.h5``); keyword arguments as :class:`FrameSeries`."""
    if format == "xdmf":
        from .xdmf import XdmfFrameSeries  # h5py only when asked for

        return XdmfFrameSeries(run_path, resume_at=resume_at, **kw)
    if format != "vtp":
        raise ValueError(f"unknown frame format {format!r}, expected one of {FRAME_FORMATS}")
    return FrameSeries(run_path, resume_at=resume_at, **kw)
