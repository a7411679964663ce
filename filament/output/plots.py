"""Matplotlib plots of a run directory (SPEC section 4 outputs): L(t), R(t), tension(s).

* ``L(t)`` from ``history.csv`` (``t, L`` and, when present, ``L_bound``), with the
  L(t) of a reduced-model run overlaid when one is given;
* ``R(t)`` of each skein (columns ``<end>_R``, e.g. ``tail_R``, ``head_R``; an end whose
  column is all zeros has no skein and is left out);
* tension against arclength at a few frame times (read from the VTK frames).

Used by ``filament render RUN --plots [--reduced RUN2]``.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["read_history", "plot_length", "plot_radii", "plot_tension", "write_plots"]


def read_history(run: Path) -> dict[str, np.ndarray]:
    """Columns of ``run/history.csv`` as float arrays (empty dict if there is none)."""
    path = Path(run) / "history.csv"
    if not path.is_file():
        return {}
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return {}
    head, body = rows[0], [r for r in rows[1:] if r]
    data = np.array([[float(x) if x not in ("", "nan") else np.nan for x in r] for r in body], float)
    data = data.reshape(len(body), len(head))
    return {name: data[:, j] for j, name in enumerate(head)}


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120, constrained_layout=True)
    return plt, fig, ax


def plot_length(run: Path, path: Path, reduced: Path | None = None) -> Path:
    h = read_history(run)
    plt, fig, ax = _figure()
    if "L" in h:
        ax.plot(h["t"], 1e3 * h["L"], label=f"{Path(run).name} (L)", color="C0")
    if "L_bound" in h:
        ax.plot(h["t"], 1e3 * h["L_bound"], "--", color="C0", alpha=0.6, label="L_bound")
    if reduced is not None:
        r = read_history(reduced)
        if "L" in r:
            ax.plot(r["t"], 1e3 * r["L"], ":", color="C3", lw=2, label=f"reduced: {Path(reduced).name}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("thread length L (mm)")
    ax.set_title("L(t)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_radii(run: Path, path: Path) -> Path:
    h = read_history(run)
    plt, fig, ax = _figure()
    # an end without a skein (a free or clamped end) has an R column of zeros: not a skein
    skeins = [c for c in h if c.endswith("_R") and np.nanmax(np.abs(h[c]), initial=0.0) > 0.0]
    for k, name in enumerate(skeins):
        ax.plot(h["t"], 1e6 * h[name], color=f"C{k}", label=name[:-2] or name)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("skein radius R (\u00b5m)")
    ax.set_title("R(t) per skein")
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_tension(run: Path, path: Path, times: Sequence[float] | None = None, n_curves: int = 5) -> Path:
    """Tension along the thread at the frames nearest ``times`` (default: n evenly spread)."""
    import pyvista as pv

    from .frames import load_frames, read_part

    frames = load_frames(Path(run))
    if times is None:
        idx = sorted(set(np.linspace(0, len(frames) - 1, min(n_curves, len(frames))).round().astype(int)))
    else:
        ft = np.array([f["t"] for f in frames])
        idx = sorted({int(np.argmin(np.abs(ft - t))) for t in times})
    plt, fig, ax = _figure()
    cmap = plt.get_cmap("viridis")
    for k, i in enumerate(idx):
        m = read_part(pv, frames[i]["thread"])
        if "tension" not in m.point_data:
            continue
        s = np.asarray(m.point_data["arclength"]) if "arclength" in m.point_data else np.arange(m.n_points)
        ax.plot(1e3 * s, m.point_data["tension"], color=cmap(k / max(len(idx) - 1, 1)),
                label=f"t = {frames[i]['t']:.3g} s")
    ax.set_xlabel("arclength s from the tail (mm)")
    ax.set_ylabel("tension (N)")
    ax.set_title("tension along the thread")
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=8)
    fig.savefig(path)
    plt.close(fig)
    return path


def write_plots(run: Path, out: Path, reduced: Path | None = None,
                times: Sequence[float] | None = None) -> list[Path]:
    """Write ``length.png``, ``radius.png`` and ``tension.png`` (what the run has) into ``out``."""
    run, out = Path(run), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    if (run / "history.csv").is_file():
        made.append(plot_length(run, out / "length.png", reduced))
        made.append(plot_radii(run, out / "radius.png"))
    if (run / "frames.pvd").is_file() or (run / "frames.xdmf").is_file():
        made.append(plot_tension(run, out / "tension.png", times))
    return made
