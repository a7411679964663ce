"""Real ParaView (Debian's pvpython/pvbatch 5.11) opens frames.pvd and renders it.

Skipped only when pvpython is not installed; .ci/run installs it, so CI runs these.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.paraview,
              pytest.mark.skipif(shutil.which("pvpython") is None, reason="pvpython not installed")]

PROBE = textwrap.dedent("""
    import json, sys
    from paraview.simple import PVDReader, ExtractBlock
    r = PVDReader(FileName=sys.argv[1])
    times = list(r.TimestepValues)
    out = {"times": times, "parts": {}}
    for part, name in ((0, "thread"), (1, "skeins"), (2, "spheres")):
        b = ExtractBlock(Input=r, Selectors=["/Root/" + name])
        b.UpdatePipeline(times[2])
        out["parts"][part] = {"points": b.GetDataInformation().GetNumberOfPoints(),
                              "point_arrays": sorted(b.PointData.keys()),
                              "field_arrays": sorted(b.FieldData.keys()),
                              "TimeValue": b.FieldData["TimeValue"].GetRange()[0]}
    print("JSON" + json.dumps(out))
""")


def _xvfb(cmd):
    # start the search for a free display at a number of this process's own: xvfb-run -a
    # alone starts at :99 for everyone and races other X servers started at the same moment
    start = ["-n", str(100 + os.getpid() % 800)]
    return (["xvfb-run", "-a", *start] if shutil.which("xvfb-run") else []) + cmd


def _pvbatch(args, timeout=300):
    """viz/paraview_render.py in pvbatch under xvfb-run; one retry for pvbatch aborting in
    its OpenGL start-up (status 134, an X server lost to another one starting)."""
    cmd = _xvfb(["pvbatch", str(REPO / "viz" / "paraview_render.py"), *map(str, args)])
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if r.returncode == 134:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return r


def _probe(pvd, tmp_path):
    """What Debian's pvpython sees in ``pvd``: times and, per part, points and arrays."""
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    r = subprocess.run(_xvfb(["pvpython", str(script), str(pvd)]),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.split("JSON", 1)[1])


def test_pvpython_sees_every_timestep_and_array(synthetic_run, tmp_path):
    info = _probe(synthetic_run / "frames.pvd", tmp_path)
    assert info["times"] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0], abs=1e-15)
    thread, skeins, spheres = (info["parts"][k] for k in ("0", "1", "2"))
    assert thread["points"] == 200 and skeins["points"] == 2 and spheres["points"] > 100
    assert {"arclength", "material_age", "tension", "curvature", "velocity", "drag"} <= set(thread["point_arrays"])
    assert {"TimeValue", "L", "head_R", "tail_R"} <= set(thread["field_arrays"])
    assert {"radius", "diameter", "velocity"} <= set(skeins["point_arrays"])
    assert thread["TimeValue"] == pytest.approx(0.4)


@pytest.mark.skipif(shutil.which("xvfb-run") is None or shutil.which("pvbatch") is None,
                    reason="pvbatch or xvfb-run not installed")
def test_pvbatch_renders_nonblank_png(synthetic_run, tmp_path):
    from PIL import Image

    out = tmp_path / "pv"
    r = _pvbatch([synthetic_run, "--out", out, "--every", "5", "--size", "480x270"], timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == 2
    img = np.asarray(Image.open(pngs[-1]).convert("RGB"), float)
    assert img.shape == (270, 480, 3)
    assert img.std() > 5  # not blank
    # the tension colours are there: some strongly red or blue pixels
    assert ((img[..., 0] - img[..., 2]) > 80).sum() + ((img[..., 2] - img[..., 0]) > 80).sum() > 50


def test_pvpython_opens_a_real_engine_run(tmp_path):
    """A run of the full engine (case A, 32 nodes) opens in ParaView as one time series:
    the frame times of frames.pvd, 32 thread points and the SPEC arrays, and the skein
    part with its radius."""
    from filament.runner import run_scene
    from filament.scene import load_scene, with_settings

    scene = with_settings(load_scene(REPO / "scenarios" / "paper" / "pinned_thread.toml"),
                          {"model": "filament", "output.every": 0.02})
    out = tmp_path / "run"
    run_scene(scene, out, quiet=True)
    import xml.etree.ElementTree as ET

    pvd_times = sorted({float(d.get("timestep")) for d in ET.parse(out / "frames.pvd").getroot().iter("DataSet")})
    info = _probe(out / "frames.pvd", tmp_path)
    assert info["times"] == pytest.approx(pvd_times, abs=1e-12) and len(pvd_times) >= 10
    thread, skeins = info["parts"]["0"], info["parts"]["1"]
    assert thread["points"] == 32 and skeins["points"] == 1
    assert {"arclength", "material_age", "tension", "curvature", "velocity", "drag"} <= set(thread["point_arrays"])
    assert "radius" in skeins["point_arrays"]
    assert thread["TimeValue"] == pytest.approx(pvd_times[2])


MULTI_PROBE = textwrap.dedent("""
    import json, sys
    from paraview.simple import OpenDataFile, servermanager
    r = OpenDataFile(sys.argv[1])
    r.UpdatePipelineInformation()
    times = list(r.TimestepValues)
    r.UpdatePipeline(times[-1])
    d = servermanager.Fetch(r)
    blocks = {}
    for i in range(d.GetNumberOfBlocks()):
        b = d.GetBlock(i)
        parts = {b.GetMetaData(j).Get(d.NAME()): b.GetBlock(j).GetNumberOfPoints()
                 for j in range(b.GetNumberOfBlocks())}
        blocks[d.GetMetaData(i).Get(d.NAME())] = parts
    print("JSON" + json.dumps({"times": times, "blocks": blocks}))
""")


def test_pvpython_animates_every_thread_of_a_scene_as_named_blocks(tmp_path):
    """The bundled five-skein scene: ParaView reads frames.pvd as one time series whose
    frames hold a block per thread, named as in the scene, each with its thread
    polyline (32 points), its skein and its sphere."""
    from filament.runner import run_scene
    from filament.scene import load_scene, with_settings

    scene = with_settings(load_scene(REPO / "scenarios" / "multi" / "skein_comb.toml"),
                          {"run.t_end": 0.02, "output.every": 0.005})
    out = tmp_path / "comb"
    run_scene(scene, out, quiet=True)
    script = tmp_path / "multi_probe.py"
    script.write_text(MULTI_PROBE)
    r = subprocess.run(_xvfb(["pvpython", str(script), str(out / "frames.pvd")]),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads(r.stdout.split("JSON", 1)[1])
    assert info["times"] == pytest.approx([0.0, 0.005, 0.01, 0.015, 0.02], abs=1e-12)
    names = list(json.loads((out / "summary.json").read_text())["threads"])
    assert list(info["blocks"]) == names and len(names) == 5
    for parts in info["blocks"].values():
        assert set(parts) == {"thread", "skeins", "spheres"}
        assert parts["thread"] == 32 and parts["skeins"] == 1 and parts["spheres"] > 100


needs_pvbatch = pytest.mark.skipif(shutil.which("xvfb-run") is None or shutil.which("pvbatch") is None,
                                   reason="pvbatch or xvfb-run not installed")


@pytest.fixture(scope="module")
def threads_run(tmp_path_factory):
    """Three synthetic threads t0, t1, t2 (one .vtm per frame), 0.25 of their final length
    apart in y, with point counts that differ between threads and change every frame."""
    from filament.output.vtk_synthetic import write_synthetic_threads_run

    return write_synthetic_threads_run(tmp_path_factory.mktemp("threads_run"), n_threads=3, n_frames=4)


def _image(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _coloured(img):
    """Pixels of a strong colour: the tubes and the legend, not grey text or skeins."""
    return (img.max(axis=2) - img.min(axis=2)) > 60


@needs_pvbatch
def test_pvbatch_draws_every_thread_of_a_threads_run(threads_run, tmp_path):
    """A run of several threads: every thread is drawn in its own colour as a band of its
    own (three bands of coloured rows left of the legend), the label gives the total
    length, not nan, and each frame is drawn although the point counts change."""
    out = tmp_path / "pv"
    r = _pvbatch([threads_run, "--out", out, "--size", "640x360"])
    assert r.returncode == 0, r.stderr[-2000:]
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == 4
    for png in pngs[2:]:      # (earlier, the threads are shorter than their dots)
        img = _image(png)
        picture = _coloured(img[:, : int(0.8 * img.shape[1])])     # left of the legend
        rows = picture.any(axis=1)
        bands = int(np.count_nonzero(rows[1:] & ~rows[:-1]) + rows[0])
        assert bands == 3, png
        assert picture.sum() > 150
        # each thread in its colour (tab10's first three)
        for rgb in ((31, 119, 180), (255, 127, 14), (44, 160, 44)):
            assert (np.abs(img - rgb).max(axis=2) < 40).sum() > 50, (png, rgb)
    # a frame drawn first (here alone) has the camera fitted to it, as it has in the series
    alone = tmp_path / "alone"
    r = _pvbatch([threads_run, "--out", alone, "--size", "640x360", "--times", "1"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert np.abs(_image(alone / "frame_0000.png") - _image(pngs[-1])).max() <= 2


@needs_pvbatch
def test_pvbatch_colours_by_a_field_and_zooms_on_a_named_thread(threads_run, tmp_path):
    out = tmp_path / "pv"
    r = _pvbatch([threads_run, "--out", out, "--size", "640x360", "--every", "3",
                  "--color", "tension", "--zoom", "t1"])
    assert r.returncode == 0, r.stderr[-2000:]
    img = _image(out / "frame_0001.png")
    main, zoom = img[:, : int(0.75 * 640) - 2], img[:, int(0.75 * 640) + 2:]
    # the tension's colours in the main view (blue and red), and the zoom's grey background
    # holds t1's head skein and thread end (coloured pixels)
    assert ((main[..., 0] - main[..., 2]) > 80).sum() > 30 and ((main[..., 2] - main[..., 0]) > 80).sum() > 30
    assert _coloured(zoom).sum() > 30
    assert np.median(zoom[:, :, 0]) < 250      # the zoom's own background


@needs_pvbatch
@pytest.mark.parametrize("args, code, message", [
    (["--zoom", "nobody"], 2, "error: --zoom: no thread 'nobody' in the run; threads: t0, t1, t2"),
    (["--color", "pressure"], 2, "error: --color: 'pressure' is not a point array or frame value of the threads"),
])
def test_pvbatch_refuses_bad_options_in_one_line(threads_run, tmp_path, args, code, message):
    r = _pvbatch([threads_run, "--out", tmp_path / "pv", *args])
    assert r.returncode == code
    assert r.stderr.strip().splitlines()[-1].startswith(message), r.stderr[-2000:]
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("error:")]) == 1


@needs_pvbatch
def test_pvbatch_fails_on_a_run_with_nothing_to_draw(tmp_path):
    """Frames whose blocks hold no thread points (here: block names the script does not
    know) give exit status 1 and one line, no blank pictures."""
    from filament.output.vtk_synthetic import write_synthetic_threads_run

    run = write_synthetic_threads_run(tmp_path / "run", n_threads=2, n_frames=2)
    for vtm in (run / "frames").glob("*.vtm"):
        vtm.write_text(vtm.read_text().replace('name="thread"', 'name="line"'))
    r = _pvbatch([run, "--out", tmp_path / "pv"])
    assert r.returncode == 1, r.stderr[-2000:]
    assert "nothing to draw" in r.stderr.strip().splitlines()[-1]
    assert not list((tmp_path / "pv").glob("*.png"))


NAMES_PROBE = textwrap.dedent("""
    import json, sys
    from paraview.simple import OpenDataFile, servermanager
    def tree(d):
        out = {}
        for i in range(d.GetNumberOfBlocks()):
            b = d.GetBlock(i)
            name = d.GetMetaData(i).Get(d.NAME())
            if b is not None and b.IsA("vtkMultiBlockDataSet") and b.GetNumberOfBlocks() == 1 \\
                    and not b.GetMetaData(0).Get(d.NAME()):
                b = b.GetBlock(0)       # the .pvd reader's wrapper around one part
            out[name] = tree(b) if b is not None and b.IsA("vtkMultiBlockDataSet") else b.GetNumberOfPoints()
        return out
    result = {}
    for path in sys.argv[1:]:
        r = OpenDataFile(path)
        r.UpdatePipelineInformation()
        times = list(r.TimestepValues) if path.endswith(".pvd") else []
        r.UpdatePipeline(times[-1]) if times else r.UpdatePipeline()
        result[path] = tree(servermanager.Fetch(r))
    print("JSON" + json.dumps(result))
""")


def test_block_names_are_the_same_in_paraview_pyvista_and_load_run(synthetic_run, threads_run, tmp_path):
    """One naming: ParaView shows the blocks thread, skeins, spheres (under the thread's name
    for a run of several threads), with the point counts load_run and pyvista read."""
    import pyvista as pv

    import filament

    script = tmp_path / "names.py"
    script.write_text(NAMES_PROBE)
    vtm = sorted((threads_run / "frames").glob("frame_*.vtm"))[-1]
    paths = [str(synthetic_run / "frames.pvd"), str(threads_run / "frames.pvd"), str(vtm)]
    r = subprocess.run(_xvfb(["pvpython", str(script), *paths]), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    seen = json.loads(r.stdout.split("JSON", 1)[1])
    parts = ["thread", "skeins", "spheres"]

    one = filament.load_run(synthetic_run).frames[-1]
    assert list(seen[paths[0]]) == one.keys() == parts
    assert [seen[paths[0]][k] for k in parts] == [one[k].n_points for k in parts]

    several = filament.load_run(threads_run).frames[-1]
    read = pv.read(vtm)
    for tree in (seen[paths[1]], seen[paths[2]]):
        assert list(tree) == several.keys() == read.keys() == ["t0", "t1", "t2"]
        for name in tree:
            assert list(tree[name]) == several[name].keys() == read[name].keys() == parts
            assert [tree[name][k] for k in parts] == [several[name][k].n_points for k in parts] \
                == [read[name][k].n_points for k in parts]
