"""Render a run's frames.pvd (or frames.xdmf) to PNG frames with ParaView (pvbatch / pvpython).

    xvfb-run -a pvbatch viz/paraview_render.py RUN_DIR [--out PNG_DIR] [--every K]
        [--size 1280x720] [--color thread|FIELD] [--zoom NAME | --no-zoom] [--no-legend]

Tested with Debian bookworm's ParaView 5.11 (``apt-get install paraview
python3-paraview xvfb``; pvpython/pvbatch need X, hence xvfb-run).  The run
directory layout is described in docs/output.md.  A run of one thread has the blocks
``thread`` (polyline), ``skeins`` (one point each, ``radius`` array) and ``spheres``
(the skeins as sphere surfaces, not used here); a run of several threads
(``[[threads]]``, one ``.vtm`` per frame) has a block per thread, by name, each holding
those three.  A run written as XDMF (``output.format = "xdmf"``: ``frames.xdmf`` +
``frames/frames-*.h5``, no ``frames.pvd``) is read with ParaView's XDMF Reader, whose blocks are
``thread`` and ``skeins``; its frame values are not field data there, so a thread's
length is that of its ``arclength`` array.  A thread's point count may change from frame
to frame in either format.

What is drawn, per frame:
* every thread as a tube, coloured by ``--color``: ``thread`` (each thread its own
  colour, with a legend of the names; the default for several threads) or a point
  array of the threads (``tension``, the default for one thread; ``curvature``,
  ``arclength``, ``material_age``, ``velocity``, ``drag``: vectors by magnitude), one
  colour range over the whole run and every thread (a tension range is symmetric about
  0 only when the thread is really compressed; tensions below 1e-6 of the largest are
  round-off).  The real thread (radius 1 um, up to 1e5 times longer) would be
  invisible, so the tube radius is a fraction of the view: the picture is to scale
  along the threads, not across them;
* each skein as a translucent sphere of its true radius plus a fixed-size dot, so a
  skein much smaller than the thread still shows; a depleted skein is not drawn;
* the camera fitted to every thread and skein in each frame (a thread grows ~1000-fold),
  with the time, length and field of view written in the corner, a scale bar of a
  round length in the lower right and the colour bar (or the legend) clear of the
  picture;
* on the right, a zoom on one thread's head skein (``--zoom NAME``; a run of one thread
  zooms on its head skein unless ``--no-zoom``): 12 skein radii across, but at least
  twice as magnified as the overview.
Then ``PNG_DIR/frame_0000.png ...`` (default ``RUN_DIR/pv``); make a movie with e.g.
``ffmpeg -framerate 10 -i PNG_DIR/frame_%04d.png run.mp4``.

Exit status 2 with one line on bad input (no run, an unknown field or thread name);
1 with one line when a frame would be drawn empty (no thread points in it).
"""
import argparse
import colorsys
import math
import os
import sys
import xml.etree.ElementTree as ET

# a tension below this fraction of the largest |tension| is round-off, not compression
ROUND_OFF_TENSION = 1e-6
# the colour bar: horizontal, bottom centre, in normalised view coordinates
BAR_X, BAR_Y, BAR_LENGTH = 0.3, 0.02, 0.4
ZOOM_SHARE = 0.25        # share of the image width the zoom view takes
LEGEND_SHARE = 0.16      # share of the main view's width kept free for the thread legend
UNITS = {"L": "m", "tension": "N", "curvature": "1/m", "arclength": "m", "material_age": "s",
         "velocity": "m/s", "drag": "N/m"}
TAB10 = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
         "#7f7f7f", "#bcbd22", "#17becf"]


class Refused(Exception):
    """Bad input or nothing to draw: one line, then exit status ``code``."""

    def __init__(self, message, code=2):
        super().__init__(message)
        self.code = code


def thread_colour(k, n):
    """The colour of thread ``k`` of ``n`` (RGB in [0, 1]): matplotlib's tab10 for up to
    ten threads, else hues around the circle in steps of the golden angle, with two
    lightnesses, so that neighbours in the scene's order differ.  The same as
    ``filament.output.render.thread_colour``."""
    if n <= len(TAB10):
        h = TAB10[k].lstrip("#")
        return [int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)]
    hue = (k * 0.6180339887498949) % 1.0
    return list(colorsys.hsv_to_rgb(hue, 0.8, 0.85 if k % 2 == 0 else 0.6))


def _args(argv):
    p = argparse.ArgumentParser(prog="paraview_render.py", description=__doc__.split("\n")[0])
    p.add_argument("run", help="run directory holding frames.pvd or frames.xdmf")
    p.add_argument("--out", help="folder for the PNG frames (default RUN/pv)")
    p.add_argument("--every", type=int, default=1, help="render every K-th frame")
    p.add_argument("--size", default="1280x720", help="image size WxH in pixels")
    p.add_argument("--color", "--colour", dest="color", default=None,
                   help="thread: a colour per thread (default for several threads); or a point "
                        "array: tension (default for one thread), curvature, arclength, ...")
    p.add_argument("--log", action="store_true", help="a logarithmic colour scale (e.g. --color L)")
    p.add_argument("--zoom", metavar="NAME", help="zoom on the head skein of thread NAME")
    p.add_argument("--no-zoom", action="store_true", help="no zoom (a run of one thread has one)")
    p.add_argument("--no-legend", action="store_true", help="leave out the colour bar or legend")
    p.add_argument("--times", metavar="T1,T2,...", help="only the frames nearest these times (s)")
    p.add_argument("--view", default="fit", metavar="fit|all|X0,X1,Y0,Y1",
                   help="fit (default): each frame fitted to its threads, from 10 threads on "
                        "leaving out the few carried far from the others; all: every thread; "
                        "X0,X1,Y0,Y1: that region (m) in every frame")
    return p.parse_args(argv)


def _fmt_length(x):
    for unit, f in (("m", 1.0), ("mm", 1e-3), ("\u00b5m", 1e-6)):
        if abs(x) >= f:
            return "%.3g %s" % (x / f, unit)
    return "%.3g \u00b5m" % (x / 1e-6)


def _nice_length(x):
    """The largest 1, 2 or 5 times a power of ten that is at most x."""
    k = math.floor(math.log10(x))
    m = x / 10.0 ** k
    return (5 if m >= 5 else 2 if m >= 2 else 1) * 10.0 ** k


def run_layout(run):
    """``(pvd, names)``: names is the list of thread names of a run of several threads
    (the blocks of its first ``.vtm``), or None for a run of one thread; ``pvd`` is the
    run's ``frames.xdmf`` for a run written as XDMF (one thread)."""
    pvd = os.path.join(run, "frames.pvd")
    xdmf = os.path.join(run, "frames.xdmf")
    if not os.path.isfile(pvd) and os.path.isfile(xdmf):
        try:
            grids = [g for g in ET.parse(xdmf).getroot().iter("Grid") if g.get("GridType") == "Uniform"]
        except ET.ParseError as e:
            raise Refused("error: run: %s is not a readable .xdmf (%s)" % (xdmf, e))
        if not grids:
            raise Refused("error: run: %s lists no frames" % xdmf)
        return xdmf, None
    if not os.path.isfile(pvd):
        raise Refused("error: run: no frames.pvd or frames.xdmf in %r" % run)
    try:
        sets = list(ET.parse(pvd).getroot().iter("DataSet"))
    except ET.ParseError as e:
        raise Refused("error: run: %s is not a readable .pvd (%s)" % (pvd, e))
    if not sets:
        raise Refused("error: run: %s lists no frames" % pvd)
    first = sets[0].get("file", "")
    if not first.endswith(".vtm"):
        return pvd, None
    vtm = os.path.join(run, first)
    try:
        names = [b.get("name") for b in ET.parse(vtm).getroot().iter("Block")]
    except (OSError, ET.ParseError) as e:
        raise Refused("error: run: cannot read %s (%s)" % (vtm, e))
    if not names:
        raise Refused("error: run: %s holds no thread blocks" % vtm)
    return pvd, names


# ----------------------------------------------------------------------------- data
def _blocks(data, names):
    """``[(name, thread, skeins)]`` of a fetched frame: vtkPolyData (or None) per thread."""
    def child(mb, name):
        if mb is None or not mb.IsA("vtkMultiBlockDataSet"):
            return None
        for i in range(mb.GetNumberOfBlocks()):
            meta = mb.GetMetaData(i) if mb.HasMetaData(i) else None
            if meta is not None and meta.Get(mb.NAME()) == name:
                return mb.GetBlock(i)
        return None

    def leaf(obj):
        """The data set itself: the .pvd reader puts each part of a frame in a block of its own."""
        while obj is not None and obj.IsA("vtkMultiBlockDataSet") and obj.GetNumberOfBlocks() == 1:
            obj = obj.GetBlock(0)
        return obj if obj is not None and obj.IsA("vtkDataSet") else None   # (XDMF: unstructured)

    if names is None:   # one thread: named blocks; a run written before they were named: by place
        th, sk = child(data, "thread"), child(data, "skeins")
        if th is None and data is not None and data.GetNumberOfBlocks() >= 2:
            th, sk = data.GetBlock(0), data.GetBlock(1)
        return [(None, leaf(th), leaf(sk))]
    return [(n, leaf(child(child(data, n), "thread")), leaf(child(child(data, n), "skeins")))
            for n in names]


def _field(ds, name, default=float("nan")):
    fd = ds.GetFieldData() if ds is not None else None
    a = fd.GetArray(name) if fd is not None else None
    return a.GetValue(0) if a is not None and a.GetNumberOfTuples() else default


def _length(th):
    """A thread's length: its frame value ``L``, else the end of its ``arclength`` array
    (an XDMF series), else nan."""
    L = _field(th, "L")
    if L == L or th is None:
        return L
    s = th.GetPointData().GetArray("arclength")
    return s.GetRange(0)[1] if s is not None and s.GetNumberOfTuples() else L


def _skeins(sk):
    """``[(centre, radius)]`` of the live skeins (radius > 0) of a skeins block."""
    out = []
    if sk is None:
        return out
    r = sk.GetPointData().GetArray("radius")
    for j in range(sk.GetNumberOfPoints()):
        rad = r.GetValue(j) if r is not None else 0.0
        if rad > 0.0:
            out.append((sk.GetPoint(j), rad))
    return out


def _point_range(th, field):
    """The range of a point array (vectors: of their magnitude) or frame value of a thread."""
    if th is None or not th.GetNumberOfPoints():
        return None
    a = th.GetPointData().GetArray(field)
    if a is None:
        a = th.GetFieldData().GetArray(field)
        if a is None or not a.GetNumberOfTuples():
            return None
        return a.GetValue(0), a.GetValue(0)
    return a.GetRange(-1 if a.GetNumberOfComponents() > 1 else 0)


def _numbers(th):
    """The names of a thread's point arrays and of its numeric frame values (field data)."""
    pd, fd = th.GetPointData(), th.GetFieldData()
    have = {pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())}
    for i in range(fd.GetNumberOfArrays()):
        a = fd.GetArray(i)      # None for a string array
        if a is not None and a.GetNumberOfTuples() == 1:
            have.add(fd.GetArrayName(i))
    return have


def _colour_range(lo, hi, field):
    if not (lo <= hi):
        return 0.0, 1.0
    if field == "tension":
        zero = ROUND_OFF_TENSION * max(abs(lo), abs(hi))
        if -zero <= lo < 0.0:
            lo = 0.0
        if 0.0 < hi <= zero:
            hi = 0.0
        if lo < 0 < hi:
            lo, hi = -max(-lo, hi), max(-lo, hi)
    if not hi > lo:
        hi = lo + (abs(lo) if lo else 1.0)
    return lo, hi


#: from this many threads on, the fitted view leaves out threads far from the others
FIT_OUTLIERS_FROM = 10


def _box(th, sk):
    """Bounds [x0, x1, y0, y1, z0, z1] of a thread's points and live skein spheres, or None."""
    if th is None or not th.GetNumberOfPoints():
        return None
    b = list(th.GetBounds())
    for c, r in _skeins(sk):
        for i in range(3):
            b[2 * i], b[2 * i + 1] = min(b[2 * i], c[i] - r), max(b[2 * i + 1], c[i] + r)
    return b


def _quantile(values, q):
    v = sorted(values)
    x = q * (len(v) - 1)
    i = int(math.floor(x))
    return v[i] + (v[min(i + 1, len(v) - 1)] - v[i]) * (x - i)


def in_view(boxes, spread=1.0):
    """Which threads the fitted view holds: all for fewer than FIT_OUTLIERS_FROM; else those
    whose centre lies within ``spread`` times the box of the 10 %-90 % quantiles of the
    centres, around it (as ``filament.output.render.in_view``)."""
    have = [b is not None for b in boxes]
    if sum(have) < FIT_OUTLIERS_FROM:
        return have
    centres = [((b[0] + b[1]) / 2, (b[2] + b[3]) / 2) for b in boxes if b is not None]
    lo, hi = [], []
    for i in range(2):
        q0, q1 = _quantile([c[i] for c in centres], 0.1), _quantile([c[i] for c in centres], 0.9)
        lo.append(q0)
        hi.append(q1)
    size = [hi[i] - lo[i] for i in range(2)]
    big = max(size) if max(size) > 0 else 1.0
    size = [x if x > 0 else big for x in size]
    keep = []
    for b in boxes:
        if b is None:
            keep.append(False)
            continue
        c = ((b[0] + b[1]) / 2, (b[2] + b[3]) / 2)
        keep.append(all(lo[i] - spread * size[i] <= c[i] <= hi[i] + spread * size[i] for i in range(2)))
    return keep


def _fit(blocks, rule="fit"):
    """``(bounds, outside)``: the bounds (x0, x1, y0, y1, z0, z1) of the threads the view
    holds (None: no thread has points) and how many it leaves out."""
    boxes = [_box(th, sk) for _, th, sk in blocks]
    keep = in_view(boxes) if rule == "fit" else [b is not None for b in boxes]
    kept = [b for b, k in zip(boxes, keep) if k]
    if not kept:
        return None, 0
    b = [min(x[i] for x in kept) if i % 2 == 0 else max(x[i] for x in kept) for i in range(6)]
    return b, sum(1 for x, k in zip(boxes, keep) if x is not None and not k)


def _zoom_target(blocks, name):
    """``(centre, R, what)`` of the zoom: thread ``name``'s head skein (its last live skein),
    or its head end (last thread point) once its skeins are depleted."""
    for n, th, sk in blocks:
        if n != name:
            continue
        r_head = _field(th, "head_R", None)
        live = _skeins(sk)
        if live and (r_head is None or r_head > 0):
            c, r = live[-1]
            return c, r, "head skein"
        if th is not None and th.GetNumberOfPoints():
            return th.GetPoint(th.GetNumberOfPoints() - 1), 0.0, "head end"
    return None, 0.0, ""


# ----------------------------------------------------------------------------- drawing
# the part of the main view the threads are fitted into (fractions of its width and
# height): room above for the label line, below for the colour bar and the scale bar
FIT_LEFT, FIT_BOTTOM, FIT_TOP = 0.03, 0.15, 0.92


def fit_view(b, aspect, right=0.97, left=FIT_LEFT, bottom=FIT_BOTTOM, top=FIT_TOP):
    """``(centre, half_h)`` of a parallel camera on a view of width/height ``aspect`` that
    shows the bounds ``b`` inside the fractions [left, right] x [bottom, top] of the view."""
    w, h = max(b[1] - b[0], 0.0), max(b[3] - b[2], 0.0)
    half_h = 1.04 * max(h / (2 * (top - bottom)), w / (2 * aspect * (right - left)), 1e-12)
    half_w = half_h * aspect
    cx = 0.5 * (b[0] + b[1]) + half_w * (1 - (left + right))
    cy = 0.5 * (b[2] + b[3]) + half_h * (1 - (bottom + top))
    return (cx, cy, 0.5 * (b[4] + b[5])), half_h


def _camera(view, centre, half_h, aspect, size):
    cx, cy, cz = centre
    view.CameraFocalPoint = [cx, cy, cz]
    view.CameraPosition = [cx, cy, cz + 10 * size]
    view.CameraViewUp = [0, 1, 0]
    view.CameraParallelScale = half_h


def _white_view(CreateView, width, height):
    view = CreateView("RenderView")
    view.ViewSize = [width, height]
    view.Background = [1.0, 1.0, 1.0]
    try:  # 5.11 keeps a palette background unless told to use the view's own
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    view.OrientationAxesVisibility = 0   # 2-D scenes in the x-y plane; the scale bar says the size
    view.CameraParallelProjection = 1
    return view


def main(argv):
    a = _args(argv)
    pvd, names = run_layout(a.run)
    try:
        width, height = (int(v) for v in a.size.lower().split("x"))
        assert width > 0 and height > 0
    except (ValueError, AssertionError):
        raise Refused("error: --size: expected WxH, got %r" % a.size)
    if a.every < 1:
        raise Refused("error: --every: must be >= 1")
    fixed = None
    if a.view not in ("fit", "all"):
        try:
            fixed = [float(v) for v in a.view.split(",")]
            assert len(fixed) == 4 and fixed[1] > fixed[0] and fixed[3] > fixed[2]
        except (ValueError, AssertionError):
            raise Refused("error: --view: expected fit, all or X0,X1,Y0,Y1 in m with X0 < X1 and "
                          "Y0 < Y1, got %r" % a.view)
    wanted = None
    if a.times:
        try:
            wanted = [float(v) for v in a.times.split(",")]
        except ValueError:
            raise Refused("error: --times: expected T1,T2,... in s, got %r" % a.times)
    several = names is not None
    color = a.color or ("thread" if several else "tension")
    if a.zoom is not None and not several:
        raise Refused("error: --zoom: names a thread of a run of several threads; a run of one "
                      "thread zooms on its head skein unless --no-zoom")
    if a.zoom is not None and a.zoom not in names:
        raise Refused("error: --zoom: no thread %r in the run; threads: %s" % (a.zoom, ", ".join(names)))
    if a.zoom is not None and a.no_zoom:
        raise Refused("error: --zoom and --no-zoom: give one")
    # the thread whose head the zoom shows: None for no zoom; a run of one thread: its own
    zoom_name = a.zoom if several else (None if a.no_zoom else "")
    a.out = a.out or os.path.join(a.run, "pv")

    from paraview.simple import (AssignViewToLayout, ColorBy, CreateLayout, CreateView,
                                 ExtractBlock, GetColorTransferFunction, GetScalarBar, Glyph,
                                 ExtractSurface, Line, PVDReader, Render, SaveScreenshot, Show,
                                 Text, Threshold, TriangleStrips, Tube, XDMFReader, servermanager)

    reader = XDMFReader(FileNames=[pvd]) if pvd.endswith(".xdmf") else PVDReader(FileName=pvd)
    try:
        times = [float(t) for t in reader.TimestepValues] or [0.0]
    except TypeError:   # a single time step is given as a number
        times = [float(reader.TimestepValues)]

    # one pass over the run: what fields there are, and one colour range for all frames
    lo, hi, fields = math.inf, -math.inf, None
    for t in times:
        reader.UpdatePipeline(t)
        blocks = _blocks(servermanager.Fetch(reader), names)
        for _, th, _ in blocks:
            if th is None:
                continue
            have = _numbers(th)
            fields = have if fields is None else fields & have
            point_field = color in {th.GetPointData().GetArrayName(i)
                                    for i in range(th.GetPointData().GetNumberOfArrays())}
            if color != "thread" and color in have:
                r = _point_range(th, color)
                if r is not None:
                    lo, hi = min(lo, r[0]), max(hi, r[1])
    if fields is None:
        raise Refused("error: run: %s: no thread block in any frame (nothing to draw)" % pvd, 1)
    if color != "thread" and color not in fields:
        raise Refused("error: --color: %r is not a point array or frame value of the threads; use "
                      "thread or one of %s" % (color, ", ".join(sorted(fields))))
    if a.log and color == "thread":
        raise Refused("error: --log: needs --color FIELD (a colour per thread has no scale)")
    if a.log and not lo > 0:
        raise Refused("error: --log: the colour range of %s reaches %.3g, not above 0" % (color, lo))
    lo, hi = _colour_range(lo, hi, color)

    w_main = int(round(width * (1 - ZOOM_SHARE))) if zoom_name is not None else width
    view = _white_view(CreateView, w_main, height)
    zview = _white_view(CreateView, width - w_main, height) if zoom_name is not None else None
    if zview is not None:
        zview.Background = [0.95, 0.95, 0.95]
        layout = CreateLayout("render")
        layout.SplitHorizontal(0, (1 - ZOOM_SHARE))
        AssignViewToLayout(view=view, layout=layout, hint=1)
        AssignViewToLayout(view=zview, layout=layout, hint=2)
        layout.SetSize(width, height)
    views = [view] + ([zview] if zview is not None else [])

    selectors = ([["/Root/thread", "/Root/Block0"]] if not several
                 else [["/Root/%s/thread" % n] for n in names])
    sk_selectors = (["/Root/skeins", "/Root/Block1"] if not several
                    else ["/Root/%s/skeins" % n for n in names])
    legend_lut = None
    if color == "thread":
        legend_lut = GetColorTransferFunction("thread_name")
        legend_lut.InterpretValuesAsCategories = 1
        legend_lut.Annotations = [v for k, n in enumerate(names or ["thread"]) for v in (str(k), n)]
        legend_lut.IndexedColors = [c for k in range(len(names or [0]))
                                    for c in thread_colour(k, len(names or [0]))]
    else:
        lut = GetColorTransferFunction(color)
        lut.ApplyPreset("Cool to Warm" if color == "tension" else "Viridis (matplotlib)", True)
        lut.RescaleTransferFunction(lo, hi)
        lut.AutomaticRescaleRangeMode = "Never"
        lut.VectorMode = "Magnitude"   # velocity and drag by their magnitude

    # a tube per thread and view (the zoom's tubes are thinner in metres)
    tubes, ztubes = [], []
    for k, sel in enumerate(selectors):
        th = ExtractBlock(Input=reader, Selectors=sel)
        if pvd.endswith(".xdmf"):   # N - 1 segments of an unstructured grid: one polyline for Tube
            th = TriangleStrips(Input=ExtractSurface(Input=th))
        for v, into in ((view, tubes), (zview, ztubes)):
            if v is None:
                continue
            tube = Tube(Input=th)
            tube.NumberofSides = 12
            tube.Capping = 1
            into.append(tube)
            rep = Show(tube, v)
            if color == "thread":
                rep.ColorArrayName = ["POINTS", ""]
                rep.DiffuseColor = rep.AmbientColor = thread_colour(k, len(selectors))
            else:
                ColorBy(rep, ("POINTS" if point_field else "FIELD", color))
                rep.SetScalarBarVisibility(v, False)

    if color != "thread":   # ColorBy may have rescaled it to the data of the time it was called at
        lut.RescaleTransferFunction(lo, hi)
        if a.log:   # the preset's colours spread evenly over the decades
            lut.MapControlPointsToLogSpace()
            lut.UseLogScale = 1
    skeins = ExtractBlock(Input=reader, Selectors=sk_selectors)
    live = Threshold(Input=skeins)
    live.Scalars = ["POINTS", "radius"]
    try:
        live.LowerThreshold, live.UpperThreshold = 1e-300, 1e300
        live.ThresholdMethod = "Between"
    except AttributeError:   # ParaView < 5.10
        live.ThresholdRange = [1e-300, 1e300]
    glyph = Glyph(Input=live, GlyphType="Sphere")
    glyph.ScaleArray = ["POINTS", "radius"]
    glyph.ScaleFactor = 2.0  # the glyph sphere has radius 0.5: scaled by 2 * radius it has the skein radius
    glyph.GlyphMode = "All Points"
    glyph.OrientationArray = ["POINTS", "No orientation array"]
    glyph.GlyphType.ThetaResolution = 32
    glyph.GlyphType.PhiResolution = 32
    skein_rgb = [0.2, 0.55, 0.25] if color != "thread" else [0.35, 0.35, 0.35]
    for v in views:
        glyph_d = Show(glyph, v)
        glyph_d.ColorArrayName = ["POINTS", ""]  # ColorBy(rep, None) raises in 5.11
        glyph_d.DiffuseColor = glyph_d.AmbientColor = skein_rgb
        glyph_d.Opacity = 0.45
        dots = Show(live, v)  # a skein 1000x smaller than the thread is still visible
        dots.ColorArrayName = ["POINTS", ""]
        dots.SetRepresentationType("Points")
        dots.PointSize = 9 if len(selectors) <= 10 else 5
        dots.RenderPointsAsSpheres = 1
        dots.DiffuseColor = dots.AmbientColor = [c * 0.6 for c in skein_rgb]

    if not a.no_legend:
        bar = GetScalarBar(legend_lut if legend_lut is not None else GetColorTransferFunction(color), view)
        bar.TitleColor = bar.LabelColor = [0.1, 0.1, 0.1]
        bar.ComponentTitle = ""
        bar.WindowLocation = "Any Location"
        if legend_lut is not None:
            bar.Title = "thread"
            bar.Orientation = "Vertical"
            bar.Position = [1 - LEGEND_SHARE + 0.01, 0.06]
            bar.ScalarBarLength = 0.86
            bar.LabelFontSize = 12 if len(selectors) <= 20 else 9
            bar.ScalarBarThickness = 12
        else:
            unit = UNITS.get(color)
            bar.Title = "%s%s%s" % (color, " (%s)" % unit if unit else "",
                                    " magnitude" if color in ("velocity", "drag") else "")
            bar.RangeLabelFormat = "%-#.2e"
            bar.Orientation = "Horizontal"
            bar.Position = [BAR_X, BAR_Y]
            bar.ScalarBarLength = BAR_LENGTH
        bar.Visibility = 1

    scale_items = []
    for v in views:
        scale_line = Line()
        scale_d = Show(scale_line, v)
        scale_d.ColorArrayName = ["POINTS", ""]
        scale_d.DiffuseColor = scale_d.AmbientColor = [0.0, 0.0, 0.0]
        scale_d.LineWidth = 3
        scale_label = Text()
        scale_label_d = Show(scale_label, v)
        scale_label_d.WindowLocation = "Any Location"
        scale_label_d.Justification = "Left"
        scale_label_d.FontSize = 12
        scale_label_d.Color = [0.1, 0.1, 0.1]
        scale_items.append((scale_line, scale_label, scale_label_d))

    label = Text()
    label_d = Show(label, view)
    label_d.WindowLocation = "Upper Left Corner"
    label_d.FontSize = 14
    label_d.Color = [0.1, 0.1, 0.1]
    if zview is not None:
        zlabel = Text()
        zlabel_d = Show(zlabel, zview)
        zlabel_d.WindowLocation = "Upper Left Corner"
        zlabel_d.FontSize = 12
        zlabel_d.Color = [0.1, 0.1, 0.1]

    def place_scale(k, centre, half_h, aspect, size, right=0.97):
        """A bar of a round length, about a fifth of the view wide, ending at ``right``."""
        scale_line, scale_label, scale_label_d = scale_items[k]
        view_w = 2 * half_h * aspect
        bar_len = _nice_length(0.2 * view_w)
        cx, cy, cz = centre
        x1, y = cx + (right - 0.5) * view_w, cy - 0.88 * half_h
        scale_line.Point1 = [x1 - bar_len, y, cz + size]
        scale_line.Point2 = [x1, y, cz + size]
        scale_label.Text = _fmt_length(bar_len)
        scale_label_d.Position = [right - bar_len / view_w, 0.075]  # above the bar's left end

    os.makedirs(a.out, exist_ok=True)
    aspect = w_main / height
    legend_room = LEGEND_SHARE if (legend_lut is not None and not a.no_legend) else 0.0
    written = 0
    # paraview.simple.Render resets the camera on its first call: make that call here, so
    # that every frame is drawn with the camera set for it below
    for v in views:
        Render(v)
    if wanted is not None:
        chosen = sorted({min(range(len(times)), key=lambda i: abs(times[i] - w)) for w in wanted})
    else:
        chosen = list(range(0, len(times), a.every))
    for k, i in enumerate(chosen):
        t = times[i]
        reader.UpdatePipeline(t)
        blocks = _blocks(servermanager.Fetch(reader), names)
        b, outside = _fit(blocks, a.view if fixed is None else "all")
        if b is not None and fixed is not None:
            b = [fixed[0], fixed[1], fixed[2], fixed[3], b[4], b[5]]
        if b is None or not all(math.isfinite(x) for x in b):
            raise Refused("error: frame %d (t = %.6g s) has no thread points: nothing to draw "
                          "(blocks read: %s)" % (i, t, ", ".join(str(n) for n, _, _ in blocks)), 1)
        for v in views:
            v.ViewTime = t
        size = max(b[1] - b[0], b[3] - b[2], b[5] - b[4], 1e-12)
        (cx, cy, cz), half_h = fit_view(b, aspect, right=0.97 - legend_room)
        view_w = 2 * half_h * aspect
        _camera(view, (cx, cy, cz), half_h, aspect, size)
        for tube in tubes:
            tube.Radius = 0.004 * size if len(tubes) <= 10 else 0.002 * size
        place_scale(0, (cx, cy, cz), half_h, aspect, size, right=0.97 - legend_room)
        Ls = [_length(th) for _, th, _ in blocks]
        if several:
            what = "%d threads, total L = %s" % (len(names), _fmt_length(sum(x for x in Ls if x == x)))
            if outside:
                what += " (%d outside the view)" % outside
        else:
            what = "L = %s" % _fmt_length(Ls[0])
        label.Text = "t = %.4g s    %s    view %s wide" % (t, what, _fmt_length(view_w))
        if zview is not None:
            centre, r, what_z = _zoom_target(blocks, zoom_name if several else None)
            if centre is None:
                centre, r, what_z = (cx, cy, cz), 0.0, "head end"
            z_aspect = (width - w_main) / height
            widest = 0.5 * view_w * (width - w_main) / w_main
            zoom_w = min(12 * r, widest) if r > 0 else widest
            z_half = 0.5 * zoom_w / z_aspect
            _camera(zview, centre, z_half, z_aspect, size)
            place_scale(1, centre, z_half, z_aspect, size)
            for tube in ztubes:
                tube.Radius = 0.006 * 2 * z_half
            who = "%s %s" % (zoom_name, what_z) if several else what_z
            zlabel.Text = ("zoom: %s, R = %s" % (who, _fmt_length(r)) if r > 0
                           else "zoom: %s, skein depleted" % who)
        drawn = sum(tube.GetDataInformation().GetNumberOfPoints() for tube in tubes)
        if drawn == 0:
            raise Refused("error: frame %d (t = %.6g s): the thread tubes are empty, nothing to "
                          "draw" % (i, t), 1)
        path = os.path.join(a.out, "frame_%04d.png" % k)
        if zview is not None:
            Render(view)
            Render(zview)
            SaveScreenshot(path, layout, SaveAllViews=1, ImageResolution=[width, height])
        else:
            Render(view)
            SaveScreenshot(path, view, ImageResolution=[width, height])
        written += 1
    print("wrote %d PNG frames to %s" % (written, a.out))
    return 0


if __name__ == "__main__":
    # Only exit explicitly on failure, and then at once: with Debian's 5.11 under xvfb,
    # sys.exit from the script makes pvbatch's teardown hit "GLXBadContext" (and return 1
    # after good output, or print more lines after the one that says what failed).
    try:
        _rc = main(sys.argv[1:])
    except Refused as e:
        print(e, file=sys.stderr)
        _rc = e.code
    if _rc:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_rc)
