"""``filament render``: PNG frames, GIF animation and plots from a synthetic run (pyvista off-screen)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyvista")
from PIL import Image  # noqa: E402

from filament.cli import main as cli  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _nonblank(path: Path) -> float:
    img = np.asarray(Image.open(path).convert("RGB"), float)
    return float(img.std())


def test_render_png_and_plots(synthetic_run, tmp_path):
    out = tmp_path / "png"
    assert cli(["render", str(synthetic_run), "--out", str(out), "--every", "5", "--plots",
                "--reduced", str(synthetic_run), "--size", "480x240", "--quiet"]) == 0
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == 2  # frames 0 and 5
    assert Image.open(pngs[0]).size == (480, 240)
    assert all(_nonblank(p) > 5 for p in pngs)
    for name in ("length.png", "radius.png", "tension.png"):
        assert _nonblank(out / name) > 5


def test_render_gif_progress_without_terminal(synthetic_run, tmp_path):
    out = tmp_path / "gif"
    # a child whose stderr is a pipe (not a terminal): the progress bar must not break it
    r = subprocess.run([sys.executable, "-m", "filament.cli", "render", str(synthetic_run),
                        "--out", str(out), "--format", "gif", "--size", "320x160"],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    gif = Image.open(out / "frames.gif")
    assert gif.n_frames == 6 and gif.size == (320, 160)
    assert "frames.gif" in r.stderr


def test_render_mp4(synthetic_run, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "mp4"
    assert cli(["render", str(synthetic_run), "--out", str(out), "--format", "mp4",
                "--size", "320x160", "--quiet"]) == 0
    assert (out / "frames.mp4").stat().st_size > 1000


def test_render_bad_input(tmp_path, capsys):
    assert cli(["render", str(tmp_path)]) == 2
    assert "frames.pvd" in capsys.readouterr().err


def test_render_tension_range(synthetic_run, tmp_path):
    """--tension-range: fixed limits equal to the run's range reproduce the default image
    exactly; each frame's own range changes the colours of a frame whose range is not
    the run's; a malformed range is exit 2 with one line."""
    import pyvista as pv

    from filament.output.render import _tension_range, load_frames

    frames = load_frames(synthetic_run)
    run_lo, run_hi = _tension_range(frames, pv)
    first = _tension_range(frames[:1], pv)
    assert first != (run_lo, run_hi)     # the synthetic run's tension changes between frames

    def first_image(*extra):
        out = tmp_path / ("r" + "_".join(e.replace(",", "c") for e in extra))
        assert cli(["render", str(synthetic_run), "--out", str(out),
                    "--size", "320x160", "--quiet", *extra]) == 0
        return np.asarray(Image.open(out / "frame_0000.png").convert("RGB"))

    default = first_image()
    fixed = first_image("--tension-range", f"{float(run_lo)!r},{float(run_hi)!r}")
    own = first_image("--tension-range", "frame")
    assert np.array_equal(default, fixed)
    assert np.abs(default.astype(int) - own.astype(int)).max() > 50


def test_render_bad_tension_range(synthetic_run, capsys):
    assert cli(["render", str(synthetic_run), "--tension-range", "1,0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --color-range:")


# ----------------------------------------------------------------------------- the picture
def _pinned_run(path: Path) -> Path:
    """A straight 100 um thread held by a 50 um skein (a short thread: skein and thread the
    same size), then the same thread 3 mm long with a shrunk skein, then depleted: no skein
    left, head_R = 0, and only round-off tension (the engine's last frame of a depleting run)."""
    from filament.output.vtk import FrameSeries

    series = FrameSeries(path, fsync=False)
    for t, L, R, T in ((0.0, 1e-4, 50e-6, 1e-6), (0.1, 3e-3, 8.31e-6, 2.5e-6), (0.2, 3.1e-3, 0.0, 0.0)):
        x = np.linspace(-L, 0.0, 32)
        pts = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
        tension = T * (x - x[0]) / L
        if R == 0.0:
            tension = np.where(np.arange(32) % 2, -2.6e-18, 2.9e-19)
        skeins = [{"name": "head", "center": pts[-1], "radius": R, "velocity": np.zeros(3)}] if R else []
        series.write(t, pts, {"arclength": x - x[0], "tension": tension}, skeins=skeins,
                     field_data={"t": t, "L": L, "head_R": R})
    series.close()
    return path


def _scene_after(run: Path, upto: int, size=(960, 480)):
    import pyvista as pv

    from filament.output.render import _Scene, _setup_offscreen, _tension_range, load_frames

    _setup_offscreen()
    frames = load_frames(run)
    scene = _Scene(pv, size, _tension_range(frames, pv), zoom=True)
    for f in frames[: upto + 1]:
        img = scene.frame(f["thread"], f.get("skeins"), f["t"])
    return scene, img


def test_round_off_tension_does_not_make_the_range_symmetric():
    import pyvista as pv

    from filament.output.render import _tension_range

    def mesh(t):
        m = pv.PolyData(np.zeros((len(t), 3)))
        m.point_data["tension"] = np.asarray(t, float)
        return m

    assert _tension_range([mesh([-2.6e-18, 0.0, 2.48e-6])], pv) == (0.0, 2.48e-6)
    assert _tension_range([mesh([-1e-7, 2.48e-6])], pv) == (-2.48e-6, 2.48e-6)   # real compression
    assert _tension_range([mesh([-3e-6, 1e-20])], pv) == (-3e-6, 0.0)


def test_the_zoom_is_at_least_twice_as_magnified_as_the_overview(tmp_path):
    """Both panels have the window's height in pixels, so magnification is 1 / parallel scale."""
    run = _pinned_run(tmp_path / "run")
    for k in (0, 1, 2):
        scene, _ = _scene_after(run, k)
        main, zoom = (r.camera.parallel_scale for r in scene.pl.renderers)
        assert zoom <= 0.5 * main * (1 + 1e-9), (k, main, zoom)
        scene.close()


def test_a_depleted_skein_leaves_no_sphere_and_no_stale_radius_in_the_zoom(tmp_path):
    """After a frame with an 8.31 um skein and a taut (red) thread comes the depleted frame:
    the zoom shows no sphere, says R = 0, and the thread carries no tension (blue)."""
    run = _pinned_run(tmp_path / "run")

    def red_pixels(img, panel):
        h, w = img.shape[:2]
        # the main panel without its colour bar (bottom 15 %), whose red end is always there
        part = img[:, int(0.75 * w):] if panel == "zoom" else img[: int(0.85 * h), : int(0.75 * w)]
        r, g, b = (part[..., i].astype(int) for i in range(3))
        return int(((r > 150) & (g < 90) & (b < 90)).sum())

    scene, taut = _scene_after(run, 1)
    assert "skein1" in scene._names[1]
    assert "8.31 \u00b5m" in scene.pl.renderers[1].actors["zlabel"].GetText(2)
    assert red_pixels(taut, "zoom") > 50
    scene.close()
    scene, depleted = _scene_after(run, 2)
    assert not any(n.startswith(("skein", "dots")) for col in (0, 1) for n in scene._names[col])
    assert not any(n.startswith("skein") for n in scene.pl.renderers[1].actors)
    text = scene.pl.renderers[1].actors["zlabel"].GetText(2)
    assert "R = 0" in text and "\u00b5m" not in text
    assert red_pixels(depleted, "zoom") == 0 and red_pixels(depleted, "main") == 0
    scene.close()


def test_colour_bar_title_sits_clear_of_the_labels_and_a_scale_bar_is_drawn(tmp_path):
    run = _pinned_run(tmp_path / "run")
    scene, _ = _scene_after(run, 1, size=(1280, 640))
    ren = scene.pl.renderers[0]
    box = [0.0] * 4
    ren.actors["bartitle"].GetBoundingBox(ren, box)        # x0, x1, y0, y1 in pixels
    bar = scene.pl.scalar_bars[""]
    bar_left = bar.GetPositionCoordinate().GetValue()[0] * 960
    # the bar's end labels are centred on its ends; "0.00e+00" reaches ~30 px to the left
    assert box[1] < bar_left - 30, (box, bar_left)
    for col in (0, 1):
        assert {"scale%d" % col, "scalelabel%d" % col} <= scene._names[col]
    scene.close()


def test_nice_scale_lengths():
    from filament.output.render import _nice_length

    assert [_nice_length(x) for x in (9.9e-5, 2e-5, 4.99e-3, 0.7)] == [5e-5, 2e-5, 2e-3, 0.5]


def test_plots_do_not_import_the_renderer():
    code = ("import sys, filament.output.plots; "
            "assert 'filament.output.render' not in sys.modules, 'import circle'")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_radius_plot_leaves_out_ends_without_a_skein(tmp_path, monkeypatch):
    import matplotlib.figure

    from filament.output.plots import plot_radii

    (tmp_path / "history.csv").write_text("t,tail_R,head_R\n0,0,5e-5\n0.1,0,3e-5\n0.2,0,0\n")
    drawn = {}
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda fig, *a, **k: drawn.setdefault("labels", [ln.get_label() for ln in fig.axes[0].lines]))
    plot_radii(tmp_path, tmp_path / "radius.png")
    assert drawn["labels"] == ["head"]


# ----------------------------------------------------------------------------- several threads
@pytest.fixture(scope="module")
def threads_run(tmp_path_factory):
    """Three synthetic threads t0, t1, t2 side by side (one .vtm per frame), each with a point
    count of its own that changes from frame to frame."""
    from filament.output.vtk_synthetic import write_synthetic_threads_run

    return write_synthetic_threads_run(tmp_path_factory.mktemp("threads_run"), n_threads=3, n_frames=4)


def _coloured(img):
    """Pixels of a strong colour (tubes, legend squares), not the grey of text and skeins."""
    img = img.astype(int)
    return (img.max(axis=2) - img.min(axis=2)) > 60


def test_several_threads_fill_the_view_and_each_has_its_colour_and_name(threads_run, tmp_path):
    """The view is fitted to the threads (they span most of the picture's width), each thread
    is drawn in its own colour, and the legend names them in those colours."""
    out = tmp_path / "r"
    assert cli(["render", str(threads_run), "--out", str(out), "--size", "960x480", "--quiet"]) == 0
    img = np.asarray(Image.open(out / "frame_0003.png").convert("RGB"))
    from filament.output.render import _Scene, thread_colour

    picture = img[:, : int(0.85 * img.shape[1])]
    cols = np.flatnonzero(_coloured(picture).any(axis=0))
    rows = np.flatnonzero(_coloured(picture).any(axis=1))
    # fitted: in one direction the threads span most of the picture
    assert (cols.max() - cols.min() > 0.7 * picture.shape[1]
            or rows.max() - rows.min() > 0.65 * picture.shape[0]), (cols.min(), cols.max(), rows.min(), rows.max())
    for k in range(3):
        rgb = 255 * np.array(thread_colour(k, 3))
        near = (np.abs(picture.astype(int) - rgb).max(axis=2) < 40).sum()
        assert near > 200, k      # thread k's tube, in its colour
    legend = img[:, int(0.9 * img.shape[1]):]
    assert _coloured(legend).sum() > 100
    scene_names = None
    import pyvista as pv
    from filament.output.render import _setup_offscreen, load_frames

    _setup_offscreen()
    frames = load_frames(threads_run)
    scene = _Scene(pv, (960, 480), (0.0, 1.0), False, names=frames[0]["names"], color="thread")
    scene.frame(frames[0]["thread"], frames[0]["skeins"], 0.0)
    scene_names = [scene.pl.renderer.actors["legend0"].GetEntryString(i) for i in range(3)]
    scene.close()
    assert scene_names == ["t0", "t1", "t2"]


def test_zoom_on_a_named_thread_and_colour_by_a_field(threads_run, tmp_path):
    import pyvista as pv

    from filament.output.render import _Scene, _field_range, _setup_offscreen, load_frames

    _setup_offscreen()
    frames = load_frames(threads_run)
    names = frames[0]["names"]
    clim = _field_range(frames, pv, "curvature")
    scene = _Scene(pv, (960, 480), clim, "t2", names=names, color="curvature")
    f = frames[2]
    scene.frame(f["thread"], f["skeins"], f["t"])
    zoom = scene.pl.renderers[1]
    head = pv.read(f["skeins"][2]).points[-1]     # t2's head skein
    assert np.allclose(zoom.camera.focal_point, head)
    assert zoom.actors["zlabel"].GetText(2).startswith("zoom: t2 head skein, R = ")
    assert "\u00b5m" in zoom.actors["zlabel"].GetText(2)
    assert scene.pl.renderers[0].actors["bartitle"].GetInput() == "curvature (1/m)"
    scene.close()


@pytest.mark.parametrize("args, message", [
    (["--zoom", "t9"], "error: --zoom: no thread 't9' in the run; threads: t0, t1, t2"),
    (["--color", "pressure"], "error: --color: 'pressure' is not a point array or frame value of the threads"),
    (["--view", "1,0,0,1"], "error: --view: expected fit, all or X0,X1,Y0,Y1"),
    (["--zoom", "t1", "--no-zoom"], "error: --zoom and --no-zoom: give one"),
])
def test_render_of_threads_refuses_bad_options_in_one_line(threads_run, tmp_path, capsys, args, message):
    assert cli(["render", str(threads_run), "--out", str(tmp_path / "x"), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message), err


def test_render_times_and_a_fixed_view(threads_run, tmp_path):
    """--times picks the frames nearest those times; --view fixes the region: the same
    camera in every frame."""
    out = tmp_path / "t"
    assert cli(["render", str(threads_run), "--out", str(out), "--times", "0.3,1", "--size", "480x240",
                "--view=-0.1,0.1,-0.05,0.1", "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("frame_*.png")) == ["frame_0000.png", "frame_0001.png"]


def test_a_frame_with_nothing_to_draw_fails_in_one_line(tmp_path, capsys):
    """A frame whose thread has no points gives exit status 1 and one line, not a blank
    picture."""
    from filament.output.vtk import FrameSeries

    series = FrameSeries(tmp_path / "run", fsync=False)
    series.write(0.0, np.zeros((0, 3)), {}, skeins=[])
    series.close()
    assert cli(["render", str(tmp_path / "run"), "--out", str(tmp_path / "png"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing to draw" in err[0]
    assert not list((tmp_path / "png").glob("*.png"))
