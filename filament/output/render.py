"""``filament render RUN``: PNG snapshots, GIF/MP4 animations and plots of a run (SPEC section 4).

Uses pyvista off-screen, no ParaView and no X server: VTK >= 9.4 wheels render
through EGL/OSMesa, so ``pyvista.start_xvfb()`` is not needed (on this project's
machines VTK 9.7 picks ``vtkEGLRenderWindow``; we ask for it directly when there
is no ``DISPLAY`` so VTK does not first try X and print a warning).

Each image: left, every thread as a tube, coloured by one thread's colour each with a
legend of the names (the default for a run of several threads) or by a field with one
colour range for the run (``tension`` by default for one thread; ``--color``), the skeins
as translucent spheres of their true radius and a fixed-size dot each (a skein is up to
~1000 times smaller than the thread), a scale bar, and the view fitted to the threads
(:func:`fit_view`, :func:`in_view`); right, a zoom on a head skein where the thread
leaves it (one thread: its own; several: the one named by ``--zoom``; 12 radii across,
but at least twice as magnified as the overview; the frame's own radius, no sphere once
the skein is depleted).  The tube radius is a fraction of the view, not the real 1 µm:
the picture is to scale along the thread, not across it.  ``--plots`` writes L(t), R(t)
and tension(s) PNGs (:mod:`filament.output.plots`).  GIF is written with Pillow (a
pyvista dependency); MP4 needs the ``movie`` extra (imageio + imageio-ffmpeg).
viz/paraview_render.py draws the same picture in ParaView.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from .frames import load_frames, read_part

__all__ = ["add_arguments", "main", "render_frames", "load_frames"]


def add_arguments(p) -> None:
    p.add_argument("run", help="run directory (holds frames.pvd or frames.xdmf)")
    p.add_argument("--out", help="output folder (default RUN/render)")
    p.add_argument("--format", choices=("png", "gif", "mp4"), default="png",
                   help="png: one image per frame; gif/mp4: one animation (default png)")
    p.add_argument("--every", type=int, default=1, metavar="K", help="use every K-th frame")
    p.add_argument("--times", metavar="T1,T2,...",
                   help="only the frames nearest these simulated times (s), instead of --every")
    p.add_argument("--size", default="1280x640", help="image size WxH in pixels")
    p.add_argument("--fps", type=float, default=10.0, help="frames per second of an animation")
    p.add_argument("--color", "--colour", dest="color", metavar="thread|FIELD",
                   help="thread: a colour per thread with a legend of the names (the default for "
                        "several threads); or a point array of the threads, with a colour bar: "
                        "tension (the default for one thread), curvature, arclength, "
                        "material_age, velocity, drag (vectors by their magnitude); or a number "
                        "of each thread's frame: L (its length), head_R, ...")
    p.add_argument("--log", action="store_true",
                   help="a logarithmic colour scale (a field above 0, e.g. --color L)")
    p.add_argument("--color-range", "--tension-range", dest="color_range", default="run",
                   metavar="run|frame|LO,HI",
                   help="colour scale of the --color field: the whole run's range (default; one "
                        "scale for an animation), each frame's own (early frames of a growing "
                        "thread carry little tension), or fixed limits in the field's unit")
    p.add_argument("--zoom", metavar="NAME",
                   help="a zoom panel on the head skein of thread NAME (a run of several threads; "
                        "a run of one thread has the zoom on its head skein unless --no-zoom)")
    p.add_argument("--no-zoom", action="store_true", help="leave out the zoom panel")
    p.add_argument("--no-legend", action="store_true", help="leave out the colour bar or legend")
    p.add_argument("--view", default="fit", metavar="fit|all|X0,X1,Y0,Y1",
                   help="the region shown: fit (default) fits each frame to its threads and skeins, "
                        "from 10 threads on leaving out the few carried far from the others (the "
                        "label counts them); all: every thread; X0,X1,Y0,Y1: that region in m in "
                        "every frame (write --view=X0,... when X0 is negative)")
    p.add_argument("--cells", action="store_true",
                   help="draw the cell boundaries of a cellular flow (from RUN/scene.toml)")
    p.add_argument("--plots", action="store_true", help="also write L(t), R(t), tension plots")
    p.add_argument("--reduced", metavar="RUN2", help="reduced-model run whose L(t) --plots overlays")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _setup_offscreen():
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def _fmt_length(x: float) -> str:
    for unit, f in (("m", 1.0), ("mm", 1e-3), ("\u00b5m", 1e-6)):
        if abs(x) >= f:
            return f"{x / f:.3g} {unit}"
    return f"{x / 1e-6:.3g} \u00b5m"


def _nice_length(x: float) -> float:
    """The largest 1, 2 or 5 times a power of ten that is at most ``x`` (a scale bar's length)."""
    k = math.floor(math.log10(x))
    m = x / 10.0 ** k
    return (5 if m >= 5 else 2 if m >= 2 else 1) * 10.0 ** k


# A tension smaller than this fraction of the largest |tension| is round-off (a free end's
# tension is ~1e-18 N where the thread carries ~1e-6 N), not compression.
ROUND_OFF_TENSION = 1e-6
#: the unit of each point array of a thread, for the colour bar's title
UNITS = {"L": "m", "tension": "N", "curvature": "1/m", "arclength": "m", "material_age": "s",
         "velocity": "m/s", "drag": "N/m"}
_TAB10 = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
          "#7f7f7f", "#bcbd22", "#17becf"]


def thread_colour(k: int, n: int) -> tuple[float, float, float]:
    """The colour of thread ``k`` of ``n`` (RGB in [0, 1]): matplotlib's tab10 for up to ten
    threads, else hues around the circle in steps of the golden angle, with two lightnesses,
    so that neighbours in the scene's order differ.  viz/paraview_render.py uses the same."""
    import colorsys

    if n <= len(_TAB10):
        h = _TAB10[k].lstrip("#")
        return tuple(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
    hue = (k * 0.6180339887498949) % 1.0
    return colorsys.hsv_to_rgb(hue, 0.8, 0.85 if k % 2 == 0 else 0.6)


# the part of the main panel the threads are fitted into (fractions of its width and height):
# room above for the label line, below for the colour bar and the scale bar
FIT_LEFT, FIT_BOTTOM, FIT_TOP = 0.03, 0.15, 0.92


def fit_view(lo, hi, aspect: float, right: float = 0.97, left: float = FIT_LEFT,
             bottom: float = FIT_BOTTOM, top: float = FIT_TOP) -> tuple[np.ndarray, float]:
    """``(centre, half_h)`` of a parallel camera on a panel of width/height ``aspect`` that
    shows the box ``lo``..``hi`` inside the fractions [left, right] x [bottom, top] of it."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    w, h = max(hi[0] - lo[0], 0.0), max(hi[1] - lo[1], 0.0)
    half_h = 1.04 * max(h / (2 * (top - bottom)), w / (2 * aspect * (right - left)), 1e-12)
    half_w = half_h * aspect
    centre = 0.5 * (lo + hi)
    centre[0] += half_w * (1 - (left + right))
    centre[1] += half_h * (1 - (bottom + top))
    return centre, half_h


def _read(pv, files):
    """The meshes of a frame's thread (or skeins) files: one file, or one per thread."""
    if not isinstance(files, (list, tuple)):
        return [read_part(pv, files)]
    return [read_part(pv, f) for f in files]


def _values(mesh, field: str) -> np.ndarray | None:
    """A point array of ``mesh`` as one value per point (vectors by their magnitude), or a
    number of the thread's frame (field data such as ``L``) at each of its points."""
    if not mesh.n_points:
        return None
    if field in mesh.point_data:
        v = np.asarray(mesh.point_data[field], float)
        return np.linalg.norm(v, axis=1) if v.ndim == 2 else v
    if field in mesh.field_data and np.asarray(mesh.field_data[field]).dtype.kind in "fiu":
        return np.full(mesh.n_points, float(np.asarray(mesh.field_data[field]).ravel()[0]))
    return None


def _field_range(frames, pv, field: str = "tension") -> tuple[float, float]:
    """The colour limits of ``field`` over these frames (each a dict of files, or a mesh).

    For the tension, symmetric about 0 only if the thread is really compressed somewhere:
    values below ``ROUND_OFF_TENSION`` times the largest |tension| count as zero.
    """
    lo, hi = np.inf, -np.inf
    for f in frames:
        for m in (_read(pv, f["thread"]) if isinstance(f, dict) else [f]):
            v = _values(m, field)
            if v is not None:
                lo, hi = min(lo, np.nanmin(v)), max(hi, np.nanmax(v))
    if not np.isfinite(lo):
        return 0.0, 1.0
    if field == "tension":
        zero = ROUND_OFF_TENSION * max(abs(lo), abs(hi))
        if -zero <= lo < 0.0:
            lo = 0.0
        if 0.0 < hi <= zero:
            hi = 0.0
        if lo < 0 < hi:
            lo, hi = -max(-lo, hi), max(-lo, hi)
    return (float(lo), float(hi)) if hi > lo else (float(lo), float(lo) + (abs(lo) or 1.0))


def _tension_range(frames, pv) -> tuple[float, float]:
    return _field_range(frames, pv, "tension")


def _zoom_target(thread, skeins) -> tuple[str, np.ndarray, float]:
    """``(end, centre, R)`` of the skein the zoom panel shows: the head's, else the tail's.

    The radius is the frame's own (field data ``head_R``/``tail_R``), 0 once that skein is
    depleted; the centre is that skein's point (the one nearest the thread's end node), or
    the end node itself once the skein is gone.  A frame without those fields (another
    writer) zooms on its last skein point.
    """
    fd, pts = thread.field_data, np.asarray(thread.points)
    for end, node in (("head", -1), ("tail", 0)):
        if f"{end}_R" in fd and pts.shape[0]:
            r = max(float(fd[f"{end}_R"][0]), 0.0)
            centre = pts[node]
            if r > 0 and skeins is not None and skeins.n_points:
                d = np.linalg.norm(np.asarray(skeins.points) - centre, axis=1)
                if d.min() <= 3 * r:
                    centre = np.asarray(skeins.points[int(np.argmin(d))])
            return end, centre, r
    if skeins is not None and skeins.n_points:
        return "head", np.asarray(skeins.points[-1]), float(skeins.point_data["radius"][-1])
    return "head", pts[-1] if pts.shape[0] else np.zeros(3), 0.0


def frames_name(thread_file) -> str:
    """The thread a frame file of a run of several threads belongs to (its folder's name)."""
    return Path(thread_file).parent.name


def cell_lines(scene: dict, lo, hi) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The cell boundaries x, y = n pi / k of a cellular flow inside the box lo..hi, as
    segments ((x0, y0), (x1, y1)); none for another flow.  ``scene`` as load_run reads it."""
    flow = scene.get("flow", {})
    if flow.get("kind") != "cellular" or not flow.get("wavenumber"):
        return []
    w = math.pi / float(flow["wavenumber"])
    segs = [((n * w, lo[1]), (n * w, hi[1])) for n in range(math.ceil(lo[0] / w), math.floor(hi[0] / w) + 1)]
    segs += [((lo[0], n * w), (hi[0], n * w)) for n in range(math.ceil(lo[1] / w), math.floor(hi[1] / w) + 1)]
    return segs


#: from this many threads on, the fitted view leaves out threads far from the others
FIT_OUTLIERS_FROM = 10


def in_view(boxes, spread: float = 1.0) -> list[bool]:
    """Which threads (boxes (lo, hi), or None for a thread without points) the fitted view
    holds: all of them for fewer than ``FIT_OUTLIERS_FROM``; else those whose centre lies
    within ``spread`` times the box of the 10 %-90 % quantiles of the centres, around that
    box, so that a few threads carried far away do not shrink all the others to dots."""
    have = [b is not None for b in boxes]
    if sum(have) < FIT_OUTLIERS_FROM:
        return have
    centres = np.array([0.5 * (b[0] + b[1]) for b in boxes if b is not None])[:, :2]
    q_lo, q_hi = np.quantile(centres, 0.1, axis=0), np.quantile(centres, 0.9, axis=0)
    size = q_hi - q_lo
    size = np.where(size > 0, size, np.max(size) if np.max(size) > 0 else 1.0)
    lo, hi = q_lo - spread * size, q_hi + spread * size
    return [b is not None and bool(np.all((0.5 * (b[0] + b[1])[:2] >= lo) & (0.5 * (b[0] + b[1])[:2] <= hi)))
            for b in boxes]


class NothingToDraw(ValueError):
    """A frame in which no thread has a point: its picture would be blank."""


class _Scene:
    """A pyvista plotter drawing one frame at a time (overview + optional zoom panel).

    Actors are named, so drawing the next frame replaces them (pyvista's idiom) and
    the plotter, its GL context and the colour bar or legend are made once per animation.
    ``names``: the threads of a run of several threads (None: one thread); ``color``:
    ``"thread"`` or a point array; ``zoom``: False, True (one thread: its head skein) or
    the name of the thread whose head skein the zoom panel shows.
    """

    # the colour bar, in the main panel's normalised coordinates; its title sits to its left
    BAR = dict(position_x=0.32, position_y=0.03, width=0.36, height=0.06)
    ZOOM_WEIGHT = 0.25   # share of the window width the zoom panel takes
    LEGEND_SHARE = 0.14  # the most of the main panel's width one legend column takes
    LEGEND_ROWS = 26     # names per legend column

    def __init__(self, pv, size, clim, zoom, names=None, color="tension", legend=True,
                 view=None, cells=(), log=False):
        self.pv = pv
        self.log = log
        self.clim = clim
        self.names = names
        self.color = color
        self.zoom = bool(zoom)
        self.zoom_name = zoom if isinstance(zoom, str) else None
        self.legend = legend
        self.fixed_view = view if view not in ("fit", "all") else None
        self.fit = view if view in ("fit", "all") else "fit"
        self.outside = 0
        self.cells = list(cells)
        w = self.ZOOM_WEIGHT
        kw = dict(shape=(1, 2), col_weights=[1 - w, w], border=False) if self.zoom else {}
        self.pl = pv.Plotter(off_screen=True, window_size=size, **kw)
        self.pl.set_background("white")
        if self.zoom:
            self.pl.subplot(0, 1)
            self.pl.set_background((0.95, 0.95, 0.95), all_renderers=False)
        self._names: dict[int, set] = {0: set(), 1: set()}
        self._bar = False
        self._legend = False

    @property
    def legend_column(self) -> float:
        """The width of one legend column, a share of the main panel's width."""
        longest = max((len(n) for n in self.names or []), default=1)
        return min(self.LEGEND_SHARE, (40 + 11 * longest) / self._panel_px(0)[0])

    @property
    def legend_room(self) -> float:
        if self.color != "thread" or not self.legend or self.names is None:
            return 0.0
        cols = -(-len(self.names) // self.LEGEND_ROWS)
        return self.legend_column * cols

    def _panel_px(self, col: int) -> tuple[float, float]:
        w, h = self.pl.window_size
        share = ((1 - self.ZOOM_WEIGHT) if col == 0 else self.ZOOM_WEIGHT) if self.zoom else 1.0
        return w * share, float(h)

    def _aspect(self, col: int) -> float:
        w, h = self._panel_px(col)
        return w / h

    def _select(self, col: int) -> None:
        if self.zoom:
            self.pl.subplot(0, col)

    def _tubes(self, threads, radius):
        """One mesh of every thread's tube, with the colour array ``_colour``."""
        pv = self.pv
        parts = []
        for k, th in enumerate(threads):
            if th.n_points < 2:
                continue
            line = pv.PolyData(np.asarray(th.points), lines=np.concatenate([[th.n_points], np.arange(th.n_points)]))
            if self.color == "thread":
                rgb = np.array(thread_colour(k, len(threads)))
                line.point_data["_colour"] = np.tile((255 * rgb).astype(np.uint8), (th.n_points, 1))
            else:
                v = _values(th, self.color)
                line.point_data["_colour"] = v if v is not None else np.full(th.n_points, np.nan)
            parts.append(line.tube(radius=radius, n_sides=12, capping=True))
        if not parts:
            return None
        return parts[0] if len(parts) == 1 else parts[0].merge(parts[1:])

    def _draw(self, col, threads, skeins, width_frac, center=None, half_width=None):
        pv, pl = self.pv, self.pl
        self._select(col)
        names = set()
        aspect = self._aspect(col)
        if center is None:  # fit every thread and the skeins, or the given region
            if self.fixed_view is not None:
                x0, x1, y0, y1 = self.fixed_view
                lo, hi = np.array([x0, y0, 0.0]), np.array([x1, y1, 0.0])
            else:
                boxes = [self._box(th, skeins[k] if k < len(skeins) else None)
                         for k, th in enumerate(threads)]
                keep = in_view(boxes) if self.fit == "fit" else [b is not None for b in boxes]
                self.outside = sum(1 for b, k in zip(boxes, keep) if b is not None and not k)
                kept = [b for b, k in zip(boxes, keep) if k] or [(np.zeros(3), np.zeros(3))]
                lo = np.min([b[0] for b in kept], axis=0)
                hi = np.max([b[1] for b in kept], axis=0)
            center, half_h = fit_view(lo, hi, aspect, right=0.97 - self.legend_room)
            if self.cells and col == 0:
                self._cells(center, half_h * aspect, half_h, names)
        else:
            half_h = half_width / aspect
        tube = self._tubes(threads, width_frac * 2 * half_h)
        if tube is not None:
            if self.color == "thread":
                pl.add_mesh(tube, scalars="_colour", rgb=True, smooth_shading=True,
                            name=f"thread{col}", render=False)
            else:
                cmap = "coolwarm" if self.color == "tension" else "viridis"
                pl.add_mesh(tube, scalars="_colour", cmap=cmap, clim=self.clim, show_scalar_bar=False,
                            log_scale=self.log, smooth_shading=True, name=f"thread{col}", render=False)
            names.add(f"thread{col}")
            if col == 0 and self.legend and not (self._bar or self._legend):
                self._thread_legend() if self.color == "thread" else self._colour_bar()
        several = self.names is not None
        spheres, dots = [], []
        live = [(sk, j) for sk in skeins for j in self._live(sk)]
        res = 48 if len(live) <= 10 else 20     # smooth when a skein can fill the view
        for sk, j in live:
            c, r = np.asarray(sk.points[j]), float(sk.point_data["radius"][j])
            spheres.append(pv.Sphere(radius=r, center=c, theta_resolution=res, phi_resolution=res))
            dots.append(c)
        skein_rgb = (0.35, 0.35, 0.35) if self.color == "thread" else (0.2, 0.6, 0.3)
        if spheres:
            pl.add_mesh(spheres[0].merge(spheres[1:]) if len(spheres) > 1 else spheres[0],
                        color=skein_rgb, opacity=0.4, smooth_shading=True, name=f"skein{col}",
                        render=False)
            pl.add_mesh(pv.PolyData(np.array(dots)), color=tuple(0.4 * c for c in skein_rgb),
                        point_size=5 if several and len(self.names) > 10 else 9,
                        render_points_as_spheres=True, name=f"dots{col}", render=False)
            names |= {f"skein{col}", f"dots{col}"}
        right = 0.96 - (self.legend_room if col == 0 else 0.0)
        names |= self._scale_bar(col, np.asarray(center, float), half_h, right)
        for stale in self._names[col] - names:  # e.g. a skein that is gone
            pl.remove_actor(stale, render=False)
        self._names[col] = names
        cam = pl.camera
        cam.parallel_projection = True
        cam.focal_point = tuple(center)
        cam.position = tuple(np.asarray(center) + np.array([0.0, 0.0, 20 * half_h]))
        cam.up = (0.0, 1.0, 0.0)
        cam.parallel_scale = half_h
        pl.renderer.ResetCameraClippingRange()
        return half_h

    def _box(self, th, sk):
        """(lo, hi) of a thread's points and its live skeins' spheres, or None (no points)."""
        pts = [np.asarray(th.points)] if th.n_points else []
        live = self._live(sk)
        if live:
            c, r = np.asarray(sk.points)[live], np.asarray(sk.point_data["radius"])[live][:, None]
            pts += [c - r, c + r]
        if not pts:
            return None
        allp = np.concatenate(pts)
        return allp.min(0), allp.max(0)

    @staticmethod
    def _live(sk) -> list[int]:
        """The skeins of a skeins mesh not yet depleted (radius > 0)."""
        if sk is None or not sk.n_points or "radius" not in sk.point_data:
            return []
        return [j for j in range(sk.n_points) if float(sk.point_data["radius"][j]) > 0.0]

    def _cells(self, center, half_w, half_h, names) -> None:
        lo = (center[0] - half_w, center[1] - half_h)
        hi = (center[0] + half_w, center[1] + half_h)
        segs = cell_lines({"flow": self.cells[0]}, lo, hi) if self.cells else []
        if segs:
            pts = np.array([[*p, -1e-9] for seg in segs for p in seg])
            lines = np.concatenate([[2, 2 * i, 2 * i + 1] for i in range(len(segs))])
            self.pl.add_mesh(self.pv.PolyData(pts, lines=lines), color="#c8c8c8", line_width=1,
                             name="cells", render=False)
            names.add("cells")

    def _colour_bar(self) -> None:
        pl = self.pl
        # no title on the bar itself: VTK puts a horizontal bar's title on its middle label
        pl.add_scalar_bar("", color="black", vertical=False, fmt="%.2e", n_labels=3,
                          label_font_size=11, render=False, **self.BAR)
        w, h = self._panel_px(0)
        unit = UNITS.get(self.color)
        what = self.color + (" magnitude" if self.color in ("velocity", "drag") else "")
        title = pl.add_text(f"{what} ({unit})" if unit else what,
                            position=(self.BAR["position_x"] * w - 40,
                                      (self.BAR["position_y"] + 0.25 * self.BAR["height"]) * h),
                            font_size=9, color="black", name="bartitle", render=False)
        title.GetTextProperty().SetJustificationToRight()
        self._bar = True

    def _thread_legend(self) -> None:
        """The thread names in their colours, in columns of LEGEND_ROWS on the right."""
        import vtk

        names = self.names or []
        n = len(names)
        cols = -(-n // self.LEGEND_ROWS)
        rows = -(-n // cols)
        x_right = 0.99
        width = self.legend_column * 0.95
        square = self.pv.PolyData(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
                                  faces=[4, 0, 1, 2, 3])
        for c in range(cols):
            chunk = list(range(c * rows, min(n, (c + 1) * rows)))
            box = vtk.vtkLegendBoxActor()
            box.SetNumberOfEntries(len(chunk))
            for i, k in enumerate(chunk):
                box.SetEntry(i, square, names[k], list(thread_colour(k, n)))
            box.GetEntryTextProperty().SetColor(0.1, 0.1, 0.1)
            box.SetUseBackground(True)       # over the cell lines
            box.SetBackgroundColor(1.0, 1.0, 1.0)
            box.SetBorder(False)
            box.SetPadding(2)
            height = min(0.8, 0.8 * len(chunk) / self.LEGEND_ROWS * 1.0 + 0.03)
            x0 = x_right - (cols - c) * self.legend_column
            box.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
            box.GetPositionCoordinate().SetValue(x0, FIT_TOP - height)
            box.GetPosition2Coordinate().SetCoordinateSystemToNormalizedViewport()
            box.GetPosition2Coordinate().SetValue(width, height)
            self.pl.add_actor(box, name=f"legend{c}", reset_camera=False, render=False)
        self._legend = True

    def _scale_bar(self, col: int, center: np.ndarray, half_h: float, right: float = 0.96) -> set:
        """A bar of a round length, about a fifth of the panel wide, in its lower right corner."""
        pv, pl = self.pv, self.pl
        w_px, h_px = self._panel_px(col)
        m_per_px = 2 * half_h / h_px
        length = _nice_length(0.2 * w_px * m_per_px)
        right_px, y_px = right * w_px, 0.06 * h_px
        left_px = right_px - length / m_per_px
        to_world = lambda px, py: (center[0] + (px - w_px / 2) * m_per_px,  # noqa: E731
                                   center[1] + (py - h_px / 2) * m_per_px, center[2] + half_h)
        pl.add_mesh(pv.Line(to_world(left_px, y_px), to_world(right_px, y_px)), color="black",
                    line_width=3, name=f"scale{col}", render=False)
        label = pl.add_text(_fmt_length(length), position=(right_px, y_px + 5),
                            font_size=9, color="black", name=f"scalelabel{col}", render=False)
        label.GetTextProperty().SetJustificationToRight()   # never past the panel's edge
        return {f"scale{col}", f"scalelabel{col}"}

    def frame(self, thread_file, skein_file, t: float, clim=None) -> np.ndarray:
        """One image; ``clim`` replaces the colour limits from this frame on."""
        pv, pl = self.pv, self.pl
        several = isinstance(thread_file, (list, tuple))
        threads = _read(pv, thread_file)
        if not any(th.n_points for th in threads):
            raise NothingToDraw(f"error: frame at t = {t:.6g} s has no thread points: nothing to draw")
        if clim is not None and tuple(clim) != tuple(self.clim):
            self.clim = clim
            if self._bar:   # the bar follows the mapper it was made with: make it anew
                pl.remove_scalar_bar(render=False)
                self._bar = False
        skeins = _read(pv, skein_file) if skein_file else []
        half_h = self._draw(0, threads, skeins, 0.004 if len(threads) <= 10 else 0.002)
        main_width = 2 * half_h * self._aspect(0)
        self._select(0)
        Ls = [float(th.field_data["L"][0]) if "L" in th.field_data else float("nan") for th in threads]
        what = f"{len(threads)} threads, total L = {_fmt_length(sum(Ls))}" if several \
            else f"L = {_fmt_length(Ls[0])}"
        if self.outside:
            what += f" ({self.outside} outside the view)"
        pl.add_text(f"t = {t:.4g} s    {what}    view {_fmt_length(main_width)} wide",
                    position="upper_left", font_size=11, color="black", name="label", render=False)
        if self.zoom:
            k = self.names.index(self.zoom_name) if several and self.zoom_name in (self.names or []) else 0
            own_skeins = skeins[k] if k < len(skeins) else None
            end, centre, r = _zoom_target(threads[k], own_skeins)
            # at least twice the main view's magnification (pixels per metre), so the zoom
            # never shows less detail than the overview on a short thread
            widest = 0.5 * main_width * self._panel_px(1)[0] / self._panel_px(0)[0]
            zoom_width = min(12 * r, widest) if r > 0 else widest
            self._draw(1, threads, skeins, 0.006, center=centre, half_width=zoom_width / 2)
            if several:
                end = f"{self.names[k]} {end}"
            text = (f"zoom: {end} skein, R = {_fmt_length(r)}" if r > 0
                    else f"zoom: {end} end, skein depleted (R = 0)")
            pl.add_text(text, position="upper_left", font_size=10, color="black", name="zlabel",
                        render=False)
        pl.render()   # the actors were added without rendering: once per frame, here
        return pl.screenshot(None, return_img=True)

    def close(self):
        self.pl.close()


def render_frames(run: Path, frames: list[dict], size=(1280, 640), zoom=True, progress=None,
                  tension_range="run", color=None, legend=True, view=None, cells=False, log=False):
    """Yield an RGB image (H, W, 3) per frame.

    ``zoom``: False, True (a run of one thread: its head skein) or a thread's name;
    ``color``: ``"thread"`` or a point array (default: ``"thread"`` for several threads,
    ``"tension"`` for one); ``tension_range``: the colour limits of that field, "run" (one
    scale for all frames), "frame" (each frame's own) or a pair (lo, hi); ``view``:
    (x0, x1, y0, y1) in m, the same region in every frame; ``cells``: draw the cell
    boundaries of the run's cellular flow.
    """
    pv = _setup_offscreen()
    names = frames[0].get("names") if frames else None
    color = color or ("thread" if names else "tension")
    if names is None and zoom:
        # no skein panel for a run without skeins (it would stay empty)
        zoom = any(f.get("skeins") and any(m.n_points for m in _read(pv, f["skeins"])) for f in frames[:1])
    elif names is not None and not isinstance(zoom, str):
        zoom = False      # several threads: a zoom only on a thread named for it
    if color == "thread":
        clim = (0.0, 1.0)
    elif tension_range == "run":
        clim = _field_range(frames, pv, color)
    elif tension_range == "frame":
        clim = _field_range(frames[:1], pv, color)
    else:
        clim = tuple(float(v) for v in tension_range)
    flows = []
    if cells:
        from ..runs import _read_scene

        flows = [_read_scene(Path(run)).get("flow", {})]
    if log and not clim[0] > 0:
        raise ValueError(f"--log: the colour range of {color} reaches {clim[0]:.3g}, not above 0")
    scene = _Scene(pv, size, clim, zoom, names=names, color=color, legend=legend, view=view,
                   cells=flows, log=log)
    try:
        for f in frames:
            own = _field_range([f], pv, color) if tension_range == "frame" and color != "thread" else None
            yield scene.frame(f["thread"], f.get("skeins"), f["t"], own)
            if progress is not None:
                progress.update(1)
    finally:
        scene.close()


def _progress(total: int, quiet: bool):
    from tqdm import tqdm

    # tqdm on a non-terminal stderr would print one line per refresh: print sparsely then
    return tqdm(total=total, unit="frame", file=sys.stderr, disable=quiet,
                mininterval=0.2 if sys.stderr.isatty() else 5.0, dynamic_ncols=sys.stderr.isatty())


def _refuse(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _point_arrays(frame: dict) -> set:
    import pyvista as pv

    meshes = _read(pv, frame["thread"])
    have = None
    for m in meshes:
        keys = set(m.point_data.keys()) | {k for k in m.field_data.keys()
                                           if np.asarray(m.field_data[k]).dtype.kind in "fiu"}
        have = keys if have is None else have & keys
    return have or set()


def main(args) -> int:
    run = Path(args.run)
    if not (run / "frames.pvd").is_file() and not (run / "frames.xdmf").is_file():
        return _refuse(f"run: no frames.pvd or frames.xdmf in {str(run)!r}")
    if args.every < 1:
        return _refuse("--every: must be >= 1")
    try:
        size = tuple(int(v) for v in args.size.lower().split("x"))
        assert len(size) == 2 and min(size) > 0
    except (ValueError, AssertionError):
        return _refuse(f"--size: expected WxH, got {args.size!r}")
    color_range = args.color_range
    if color_range not in ("run", "frame"):
        try:
            lo, hi = (float(v) for v in color_range.split(","))
            assert np.isfinite(lo) and np.isfinite(hi) and hi > lo
        except (ValueError, AssertionError):
            return _refuse(f"--color-range: expected run, frame or LO,HI with LO < HI, "
                           f"got {args.color_range!r}")
        color_range = (lo, hi)
    view = args.view
    if view not in ("fit", "all"):
        try:
            view = tuple(float(v) for v in args.view.split(","))
            assert len(view) == 4 and all(map(np.isfinite, view)) and view[1] > view[0] and view[3] > view[2]
        except (ValueError, AssertionError):
            return _refuse(f"--view: expected fit, all or X0,X1,Y0,Y1 in m with X0 < X1 and Y0 < Y1, got {args.view!r}")
    if args.zoom is not None and args.no_zoom:
        return _refuse("--zoom and --no-zoom: give one")
    frames = load_frames(run)
    if not frames:
        return _refuse(f"run: {'frames.pvd' if (run / 'frames.pvd').is_file() else 'frames.xdmf'} "
                       "lists no frames")
    names = frames[0].get("names")
    if args.times:
        try:
            wanted = [float(v) for v in args.times.split(",")]
        except ValueError:
            return _refuse(f"--times: expected T1,T2,... in s, got {args.times!r}")
        ts = np.array([f["t"] for f in frames])
        frames = [frames[i] for i in sorted({int(np.argmin(np.abs(ts - t))) for t in wanted})]
    else:
        frames = frames[:: args.every]
    if args.zoom is not None:
        if names is None:
            return _refuse("--zoom: names a thread of a run of several threads; a run of one "
                           "thread has the zoom on its head skein unless --no-zoom")
        if args.zoom not in names:
            return _refuse(f"--zoom: no thread {args.zoom!r} in the run; threads: {', '.join(names)}")
    color = args.color or ("thread" if names else "tension")
    if color != "thread":
        import pyvista as pv

        have = _point_arrays(frames[0])
        empty = not any(m.n_points for m in _read(pv, frames[0]["thread"]))
        if color not in have and not empty:     # (an empty frame fails below: nothing to draw)
            return _refuse(f"--color: {color!r} is not a point array or frame value of the threads; "
                           f"use thread or one of {', '.join(sorted(have))}")
    if args.log and color == "thread":
        return _refuse("--log: needs --color FIELD (a colour per thread has no scale)")
    if args.plots and names:
        return _refuse("--plots: a run of several threads has no single L(t); plot "
                       "filament.load_run(RUN).thread_history(name) instead")
    from .records import check_folder_path, make_folder

    out = Path(args.out) if args.out else run / "render"
    check_folder_path(out)
    make_folder(out)
    writer = None
    if args.format == "mp4":
        try:
            import imageio.v2 as imageio
        except ImportError:
            return _refuse("--format mp4 needs imageio and imageio-ffmpeg "
                           "(pip install 'hagfish-filament[movie]')")
        writer = imageio.get_writer(out / "frames.mp4", fps=args.fps, codec="libx264",
                                    quality=8, macro_block_size=16)
    zoom = args.zoom if args.zoom is not None else not args.no_zoom
    bar = _progress(len(frames), args.quiet)
    images = []
    try:
        for k, img in enumerate(render_frames(run, frames, size, zoom, bar, color_range, color=color,
                                              legend=not args.no_legend, view=view, cells=args.cells,
                                              log=args.log)):
            if args.format == "png":
                from PIL import Image

                Image.fromarray(img).save(out / f"frame_{k:04d}.png")
            elif args.format == "gif":
                images.append(img)
            else:
                writer.append_data(_pad16(img))
    except NothingToDraw as e:
        print(e, file=sys.stderr)
        return 1
    except ValueError as e:      # a colour range that --log cannot show
        if str(e).startswith("--log:"):
            return _refuse(str(e))
        raise
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    if args.format == "gif":
        from PIL import Image

        pics = [Image.fromarray(i).quantize(colors=255, method=Image.Quantize.MEDIANCUT) for i in images]
        pics[0].save(out / "frames.gif", save_all=True, append_images=pics[1:],
                     duration=int(1000 / args.fps), loop=0, optimize=False)
    written = {"png": f"{len(frames)} PNG frames", "gif": "frames.gif", "mp4": "frames.mp4"}[args.format]
    if args.plots:
        from .plots import write_plots

        made = write_plots(run, out, reduced=Path(args.reduced) if args.reduced else None)
        written += ", " + ", ".join(p.name for p in made)
    if not args.quiet:
        print(f"wrote {written} to {out}", file=sys.stderr)
    return 0


def _pad16(img: np.ndarray) -> np.ndarray:
    """Pad to a multiple of 16 pixels (H.264 macro blocks) with white."""
    h, w = img.shape[:2]
    H, W = -(-h // 16) * 16, -(-w // 16) * 16
    if (H, W) == (h, w):
        return img
    out = np.full((H, W, 3), 255, np.uint8)
    out[:h, :w] = img
    return out
