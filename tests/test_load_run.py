"""filament.load_run on real engine runs (both frame formats), and the executed example."""
from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import filament
from filament.runner import run_scene

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "docs" / "examples" / "load_and_plot.py"


@pytest.fixture(scope="module")
def engine_runs(tmp_path_factory):
    """Case A with the full model (32 nodes, a frame every 20 ms) written as .vtp and as XDMF."""
    root = tmp_path_factory.mktemp("engine_runs")
    scene = filament.with_settings(filament.load_scene(REPO / "scenarios" / "paper" / "pinned_thread.toml"),
                                   {"model": "filament", "output.every": 0.02})
    out = {}
    for fmt in ("vtp", "xdmf"):
        out[fmt] = root / fmt
        run_scene(filament.with_settings(scene, {"output.format": fmt}), out[fmt])
    return out


def test_history_summary_and_scene(engine_runs):
    run = filament.load_run(engine_runs["vtp"])
    with open(run.path / "history.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert list(run.history) == rows[0]
    for j, name in enumerate(rows[0]):
        np.testing.assert_array_equal(run.history[name], [float(r[j]) for r in rows[1:]])
    assert run.summary == json.loads((run.path / "summary.json").read_text())
    assert run.scene["thread"]["radius"] == 1e-6 and run.scene["head"]["kind"] == "skein"
    # the run stops at depletion; its last frame and history row are at that step
    assert run.summary["depleted"] and run.times[-1] == pytest.approx(run.summary["t_final"], rel=1e-12)
    assert run.history["t"][-1] == pytest.approx(run.summary["t_final"], rel=1e-12)
    assert run.history["L"][-1] == pytest.approx(run.summary["L_final"], rel=1e-15)


def test_frames_are_named_pyvista_blocks_matching_the_files(engine_runs):
    import pyvista as pv

    run = filament.load_run(engine_runs["vtp"])
    assert len(run.frames) == len(run.times) >= 10
    frame = run.frames[3]
    assert isinstance(frame, pv.MultiBlock)
    assert frame.keys() == ["thread", "skeins", "spheres"]     # as the files' parts
    thread = frame["thread"]
    assert thread.n_points == 32 and thread.n_cells == 1  # one polyline
    ref = pv.read(run.path / "frames" / "thread_000003.vtp")
    np.testing.assert_array_equal(thread.points, ref.points)
    for name in ("arclength", "material_age", "tension", "curvature", "velocity", "drag"):
        np.testing.assert_array_equal(thread[name], ref[name])
    # the skein sphere has the skein's radius around its centre
    sk = frame["skeins"]
    r = float(sk["radius"][0])
    d = np.linalg.norm(frame["spheres"].points - sk.points[0], axis=1)
    np.testing.assert_allclose(d, r, rtol=1e-12)
    assert thread.field_data["L"][0] == pytest.approx(run.history["L"][3], rel=1e-15)
    last = run.frames[-1]   # depleted: no skein left, the blocks are still there, empty
    assert last.keys() == ["thread", "skeins", "spheres"] and last["spheres"].n_points == 0
    with pytest.raises(IndexError):
        run.frames[len(run.frames)]


def test_xdmf_run_loads_the_same_as_the_vtp_run(engine_runs):
    a, b = filament.load_run(engine_runs["vtp"]), filament.load_run(engine_runs["xdmf"])
    assert sorted(p.name for p in b.path.iterdir() if p.name.startswith("frames")) == ["frames", "frames.xdmf"]
    files = sorted(p.name for p in (b.path / "frames").iterdir())
    assert files and all(re.fullmatch(r"frames-\d{6}\.h5", f) for f in files), files
    np.testing.assert_array_equal(a.times, b.times)
    for name in a.history:
        np.testing.assert_array_equal(a.history[name], b.history[name])
    for i in range(len(a.frames)):
        fa, fb = a.frames[i], b.frames[i]
        assert fa.keys() == fb.keys()
        np.testing.assert_array_equal(fa["thread"].points, fb["thread"].points)
        np.testing.assert_array_equal(fa["thread"]["tension"], fb["thread"]["tension"])


def test_load_run_refuses_a_folder_without_a_run(tmp_path):
    with pytest.raises(FileNotFoundError):
        filament.load_run(tmp_path / "nothing")
    with pytest.raises(FileNotFoundError):
        filament.load_run(tmp_path)


def test_example_notebook_runs_and_plots(tmp_path, engine_runs):
    """docs/examples/load_and_plot.py is a jupytext notebook; executed as a script from an
    empty folder (its scene comes from the bundled scenes) it writes a non-blank PNG."""
    import jupytext
    from PIL import Image

    nb = jupytext.read(EXAMPLE)
    kinds = [c.cell_type for c in nb.cells]
    assert kinds.count("markdown") >= 3 and kinds.count("code") >= 3
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, str(EXAMPLE)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "blocks: ['thread', 'skeins', 'spheres']" in r.stdout
    img = np.asarray(Image.open(tmp_path / "load_and_plot.png").convert("RGB"), float)
    assert img.shape[0] > 300 and img.std() > 20
