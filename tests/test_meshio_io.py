"""meshio where it serves: centrelines from mesh files, XDMF + HDF5 frames, ``filament convert``.

Every XDMF series is read back two ways: by meshio's own ``TimeSeriesReader`` and by
Debian's ParaView (pvpython, ``XDMF Reader``), and compared with the .vtp series of
the same frames, which is the reference (tests/test_vtk.py, tests/test_paraview.py).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import textwrap
from pathlib import Path

import meshio
import numpy as np
import pytest

import filament
from filament.cli import main
from filament.output.vtk_synthetic import synthetic_frame, write_synthetic_run
from filament.scene import SceneError, parse_scene

REPO = Path(__file__).resolve().parents[1]
TIMES = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
ARRAYS = ("arclength", "material_age", "tension", "curvature", "velocity", "drag")
needs_pvpython = pytest.mark.skipif(shutil.which("pvpython") is None, reason="pvpython not installed")


def _xvfb(cmd):
    return (["xvfb-run", "-a"] if shutil.which("xvfb-run") else []) + cmd


def _pvpython(script: str, *args, tmp_path: Path) -> dict:
    path = tmp_path / "probe.py"
    path.write_text(textwrap.dedent(script))
    r = subprocess.run(_xvfb(["pvpython", str(path), *map(str, args)]), capture_output=True, text=True,
                       timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.split("JSON", 1)[1])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same 6 synthetic frames (200 nodes, two skeins) as .vtp and as XDMF series."""
    root = tmp_path_factory.mktemp("series")
    return (write_synthetic_run(root / "vtp", n_frames=6, n=200),
            write_synthetic_run(root / "xdmf", n_frames=6, n=200, format="xdmf"))


# --------------------------------------------------------------------------- XDMF frames
def test_xdmf_series_is_an_index_and_a_few_hdf5_files_read_back_by_meshio(runs):
    _, xd = runs
    assert sorted(p.name for p in xd.iterdir()) == ["frames", "frames.xdmf", "history.csv"]
    # a new file after each rewrite of the index (frames 1, 2, 4) and none left being written
    assert sorted(p.name for p in (xd / "frames").iterdir()) == [
        "frames-000000.h5", "frames-000001.h5", "frames-000002.h5", "frames-000004.h5"]
    with meshio.xdmf.TimeSeriesReader(xd / "frames.xdmf") as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == 6
        assert cells[0].type == "line" and cells[0].data.shape == (199, 2)
        pts0, pd0, _, _ = synthetic_frame(200, 0.0)
        np.testing.assert_array_equal(points, pts0)
        for k in range(6):
            t, point_data, _ = reader.read_data(k)
            assert t == pytest.approx(TIMES[k], abs=1e-15)
            _, pd, _, _ = synthetic_frame(200, t)
            assert set(point_data) == set(ARRAYS)
            for name in ARRAYS:
                np.testing.assert_array_equal(point_data[name], pd[name])


def test_xdmf_and_vtp_series_load_to_the_same_frames(runs):
    vtp, xd = (filament.load_run(p) for p in runs)
    assert vtp.frames.format == "vtp" and xd.frames.format == "xdmf"
    np.testing.assert_array_equal(vtp.times, xd.times)
    for i in (0, 3, 5):
        a, b = vtp.frames[i], xd.frames[i]
        assert a.keys() == b.keys() == ["thread", "skeins", "spheres"]
        np.testing.assert_array_equal(a["spheres"]["skein_id"], b["spheres"]["skein_id"])
        np.testing.assert_array_equal(a["thread"].points, b["thread"].points)
        for name in ARRAYS:
            np.testing.assert_array_equal(a["thread"].point_data[name], b["thread"].point_data[name])
        np.testing.assert_array_equal(a["skeins"]["radius"], b["skeins"]["radius"])
        assert a["thread"].field_data["L"][0] == b["thread"].field_data["L"][0]


def test_xdmf_resume_keeps_earlier_frames_and_drops_later_ones(tmp_path):
    from filament.output.xdmf import XdmfFrameSeries

    with XdmfFrameSeries(tmp_path) as s:
        for t in TIMES:
            pts, pd, sk, fd = synthetic_frame(50, t)
            s.write(t, pts, pd, skeins=sk, field_data=fd)
    with XdmfFrameSeries(tmp_path, resume_at=0.4) as s:
        assert s.times == pytest.approx([0.0, 0.2, 0.4])
        for t in (0.5, 0.9):
            pts, pd, sk, fd = synthetic_frame(50, t)
            s.write(t, pts, pd, skeins=sk, field_data=fd)
    with meshio.xdmf.TimeSeriesReader(tmp_path / "frames.xdmf") as reader:
        reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
    assert times == pytest.approx([0.0, 0.2, 0.4, 0.5, 0.9])
    _, pd, _, _ = synthetic_frame(50, 0.9)
    np.testing.assert_array_equal(filament.load_run(tmp_path).frames[-1]["thread"]["tension"], pd["tension"])


PV_XDMF = """
    import json, sys
    from paraview.simple import XDMFReader, ExtractBlock
    from paraview import servermanager as sm
    from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet
    r = XDMFReader(FileNames=[sys.argv[1]])
    times = list(r.TimestepValues)
    out = {"times": times, "frames": []}
    for t in (times[0], times[-1]):
        r.UpdatePipeline(t)
        d = sm.Fetch(r)
        blocks = {}
        for i in range(d.GetNumberOfBlocks()):
            b = d.GetBlock(i)
            pd = b.GetPointData()
            blocks[d.GetMetaData(i).Get(vtkCompositeDataSet.NAME())] = {
                "points": b.GetNumberOfPoints(), "bounds": list(b.GetBounds()),
                "arrays": sorted(pd.GetArrayName(j) for j in range(pd.GetNumberOfArrays()))}
        out["frames"].append(blocks)
    print("JSON" + json.dumps(out))
"""


@needs_pvpython
def test_pvpython_reads_the_xdmf_series_with_named_moving_blocks(runs, tmp_path):
    info = _pvpython(PV_XDMF, runs[1] / "frames.xdmf", tmp_path=tmp_path)
    assert info["times"] == pytest.approx(TIMES, abs=1e-15)
    for frame, t in zip(info["frames"], (0.0, 1.0)):
        assert set(frame) == {"thread", "skeins"}
        thread, skeins = frame["thread"], frame["skeins"]
        assert thread["points"] == 200 and skeins["points"] == 2
        assert set(ARRAYS) <= set(thread["arrays"])
        assert {"radius", "diameter", "velocity", "skein_id"} <= set(skeins["arrays"])
        pts, _, _, _ = synthetic_frame(200, t)  # the geometry of that frame, not of frame 0
        want = [v for a in range(3) for v in (pts[:, a].min(), pts[:, a].max())]
        np.testing.assert_allclose(thread["bounds"], want, rtol=1e-12, atol=1e-18)


PV_PVD_NAMES = """
    import json, sys
    from paraview.simple import PVDReader, ExtractBlock
    r = PVDReader(FileName=sys.argv[1])
    out = {}
    for name in ("thread", "skeins", "spheres"):
        b = ExtractBlock(Input=r, Selectors=["/Root/" + name])
        b.UpdatePipeline(r.TimestepValues[1])
        out[name] = b.GetDataInformation().GetNumberOfPoints()
    print("JSON" + json.dumps(out))
"""


@needs_pvpython
def test_pvpython_selects_the_vtp_blocks_by_name(runs, tmp_path):
    info = _pvpython(PV_PVD_NAMES, runs[0] / "frames.pvd", tmp_path=tmp_path)
    assert info["thread"] == 200 and info["skeins"] == 2 and info["spheres"] > 100


# --------------------------------------------------------------------------- convert
def test_convert_vtp_to_xdmf_and_xdmf_to_vtu(runs, tmp_path, capsys):
    vtp = runs[0]
    assert main(["convert", str(vtp), "--to", "xdmf", "--out", str(tmp_path / "x"), "--quiet"]) == 0
    a, b = filament.load_run(vtp), filament.load_run(tmp_path / "x")
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.frames[4]["thread"].points, b.frames[4]["thread"].points)
    np.testing.assert_array_equal(a.frames[4]["skeins"]["velocity"], b.frames[4]["skeins"]["velocity"])
    assert b.frames[4].keys() == a.frames[4].keys()

    assert main(["convert", str(tmp_path / "x"), "--to", "vtu", "--quiet"]) == 0
    mesh = meshio.read(tmp_path / "x" / "vtu" / "thread_000004.vtu")
    np.testing.assert_array_equal(mesh.points, a.frames[4]["thread"].points)
    np.testing.assert_array_equal(mesh.point_data["tension"], a.frames[4]["thread"]["tension"])
    assert mesh.cells[0].type == "line" and len(mesh.cells[0].data) == 199
    assert meshio.read(tmp_path / "x" / "vtu" / "skeins_000004.vtu").points.shape == (2, 3)
    from filament.output.vtk import read_pvd

    entries = read_pvd(tmp_path / "x" / "frames_vtu.pvd")
    assert len(entries) == 12 and sorted({e["timestep"] for e in entries}) == pytest.approx(TIMES)

    capsys.readouterr()
    assert main(["convert", str(vtp), "--to", "xdmf", "--out", str(tmp_path / "x")]) == 2  # exists
    assert main(["convert", str(tmp_path / "x"), "--to", "xdmf"]) == 2                     # same format
    assert main(["convert", str(tmp_path / "nothing"), "--to", "vtu"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error: ") for line in err)


@needs_pvpython
def test_pvpython_opens_converted_vtu_series(runs, tmp_path):
    out = tmp_path / "c"
    assert main(["convert", str(runs[1]), "--to", "vtu", "--out", str(out), "--quiet"]) == 0
    info = _pvpython(PV_PVD_NAMES.replace('"spheres"', ""), out / "frames_vtu.pvd", tmp_path=tmp_path)
    assert info["thread"] == 200 and info["skeins"] == 2


# --------------------------------------------------------------------------- thread.shape = "file"
SCENE = {
    "name": "from_file", "model": "filament",
    "fluid": {"viscosity": 1e-3},
    "flow": {"kind": "uniform", "speed": 1.0, "direction": [-1.0, 0.0, 0.0]},
    "thread": {"radius": 1e-6, "shape": "file", "file": "line.vtu"},
    "head": {"kind": "skein", "radius": 2e-5, "pinned": True,
             "peel": {"force_ratio": 0.5, "exponent": 0.5, "drag": "thread", "velocity_scale": 1.0}},
    "run": {"t_end": 0.01}, "numerics": {"nodes": 16, "dt": 1e-4},
}
#: a bent 3-D polyline, tail first (m)
CURVE = np.column_stack([np.linspace(0, 1e-4, 9), 2e-5 * np.sin(np.linspace(0, 3, 9)),
                         1e-6 * np.linspace(0, 1, 9)])


def _scene_from(tmp_path: Path, name: str, **thread):
    data = json.loads(json.dumps(SCENE))
    data["thread"].update({"file": name, **thread})
    return parse_scene(data, base_dir=tmp_path)


@pytest.mark.parametrize("ext", ["vtu", "vtk", "xdmf", "ply"])
def test_centreline_from_a_meshio_file(tmp_path, ext):
    # segments stored in a shuffled order and direction: the file's chain is walked end to end
    seg = np.column_stack([np.arange(8), np.arange(1, 9)])[[3, 0, 7, 5, 1, 6, 2, 4]]
    seg[::2] = seg[::2, ::-1]
    meshio.write(tmp_path / f"line.{ext}", meshio.Mesh(CURVE, [("line", seg)]))
    scene = _scene_from(tmp_path, f"line.{ext}")
    np.testing.assert_allclose(scene.thread.points, CURVE, rtol=0, atol=1e-20)
    points_scene = parse_scene({**SCENE, "thread": {"radius": 1e-6, "shape": "points",
                                                    "points": CURVE.tolist()}})
    assert scene.thread == points_scene.thread  # the file becomes the points shape
    from filament.engine import initial_centreline

    np.testing.assert_array_equal(initial_centreline(scene, 16, 3), initial_centreline(points_scene, 16, 3))


def test_centreline_from_obj_vertices_and_from_a_frame_of_a_run(tmp_path, runs):
    (tmp_path / "line.obj").write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in CURVE) + "l 1 2 3 4 5 6 7 8 9\n")
    np.testing.assert_allclose(_scene_from(tmp_path, "line.obj").thread.points, CURVE, atol=1e-20)
    frame = runs[0] / "frames" / "thread_000003.vtp"  # VTK PolyData: read through pyvista
    want = filament.load_run(runs[0]).frames[3]["thread"].points
    np.testing.assert_array_equal(_scene_from(tmp_path, str(frame)).thread.points, want)


PV_LINE = """
    import json, sys
    from paraview.simple import PolyLineSource, SaveData, MergeBlocks
    src = PolyLineSource(Points=[0, 0, 0, 4e-5, 1e-5, 0, 8e-5, 0, 2e-6, 1.2e-4, 1e-5, 0])
    SaveData(sys.argv[1], proxy=MergeBlocks(Input=src))
    print("JSON" + json.dumps({"ok": True}))
"""


@needs_pvpython
def test_centreline_from_a_file_written_by_paraview(tmp_path):
    _pvpython(PV_LINE, tmp_path / "pv_line.vtu", tmp_path=tmp_path)
    scene = _scene_from(tmp_path, "pv_line.vtu")
    want = [[0, 0, 0], [4e-5, 1e-5, 0], [8e-5, 0, 2e-6], [1.2e-4, 1e-5, 0]]
    np.testing.assert_allclose(scene.thread.points, want, rtol=1e-6, atol=1e-12)  # ParaView: float32


def test_centreline_file_refusals_name_thread_file(tmp_path):
    meshio.write(tmp_path / "one.vtu", meshio.Mesh(np.zeros((3, 3)), [("line", np.array([[0, 1], [1, 2]]))]))
    meshio.write(tmp_path / "two.vtu", meshio.Mesh(CURVE[:4], [("line", np.array([[0, 1], [2, 3]]))]))
    cases = {"one.vtu": "at least 2 distinct points", "two.vtu": "connected", "none.vtu": "does not exist"}
    for name, words in cases.items():
        with pytest.raises(SceneError) as exc:
            _scene_from(tmp_path, name)
        assert exc.value.field == "thread.file" and words in str(exc.value)
    with pytest.raises(SceneError) as exc:
        _scene_from(tmp_path, "one.vtu", length=1e-4)  # length would have to agree; the file is read first
    assert exc.value.field == "thread.file"


def test_output_format_is_checked():
    data = json.loads(json.dumps(SCENE))
    data["thread"] = {"radius": 1e-6, "length": 1e-4}
    assert parse_scene(data).output.format == "vtp"
    data["output"] = {"format": "xdmf"}
    assert parse_scene(data).output.format == "xdmf"
    data["output"] = {"format": "vtk"}
    with pytest.raises(SceneError) as exc:
        parse_scene(data)
    assert exc.value.field == "output.format" and "vtp, xdmf" in str(exc.value)
