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
    assert len(err) == 1 and err[0].startswith("error: --tension-range:")
