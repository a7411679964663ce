"""VTK frames and frames.pvd (SPEC section 4): every frame and array readable by pyvista."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from filament.output.vtk import FrameSeries, read_pvd, write_flow_grid  # noqa: E402
from filament.output.vtk_synthetic import synthetic_frame  # noqa: E402

THREAD_ARRAYS = {"arclength", "material_age", "tension", "curvature", "velocity", "drag"}


def test_every_frame_and_array_readable(synthetic_run):
    entries = read_pvd(synthetic_run / "frames.pvd")
    assert {e["part"] for e in entries} == {0, 1, 2}
    times = sorted({e["timestep"] for e in entries})
    assert len(times) == 6
    for e in entries:
        mesh = pv.read(synthetic_run / e["file"])
        assert float(mesh.field_data["TimeValue"][0]) == e["timestep"]
        if e["part"] == 0:
            assert mesh.n_points == 200 and mesh.n_lines == 1
            assert THREAD_ARRAYS <= set(mesh.point_data.keys())
            assert mesh.point_data["velocity"].shape == (200, 3)
            assert {"L", "t", "head_R", "tail_R"} <= set(mesh.field_data.keys())
            k = times.index(e["timestep"])
            pts, pd, _, fd = synthetic_frame(200, e["timestep"])
            np.testing.assert_array_equal(mesh.points, pts)
            np.testing.assert_array_equal(mesh.point_data["tension"], pd["tension"])
            assert mesh.field_data["L"][0] == fd["L"], k
        elif e["part"] == 1:
            assert mesh.n_points == 2 and mesh.n_verts == 2
            r = mesh.point_data["radius"]
            np.testing.assert_array_equal(mesh.point_data["diameter"], 2 * r)
            assert r[0] > 0 and r[1] > 0
        else:  # sphere surfaces: closed, and at the skein radius from their centre
            assert mesh.n_cells > 0 and mesh.is_manifold
            for j in (0, 1):
                p = mesh.points[mesh.point_data["skein_id"] == j]
                c = 0.5 * (p.max(0) + p.min(0))
                np.testing.assert_allclose(np.linalg.norm(p - c, axis=1),
                                           mesh.point_data["radius"][mesh.point_data["skein_id"] == j],
                                           rtol=1e-6)


def test_pvd_is_valid_xml_with_sorted_times(synthetic_run):
    root = ET.parse(synthetic_run / "frames.pvd").getroot()
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    ds = root.find("Collection").findall("DataSet")
    t = [float(d.get("timestep")) for d in ds]
    assert t == sorted(t) and len(ds) == 18
    assert [d.get("part") for d in ds[:3]] == ["0", "1", "2"]


def test_pyvista_time_series(synthetic_run):
    reader = pv.get_reader(str(synthetic_run / "frames.pvd"))
    assert len(reader.time_values) == 6
    reader.set_active_time_value(reader.time_values[3])
    blocks = reader.read()
    assert blocks.n_blocks == 3
    assert blocks[0].n_points == 200


def _write(series, t, n=50):
    pts, pd, sk, fd = synthetic_frame(n, t)
    series.write(t, pts, pd, skeins=sk, field_data=fd)


def test_resume_drops_later_frames_and_continues_numbering(tmp_path):
    s = FrameSeries(tmp_path, fsync=False)
    for t in (0.0, 0.1, 0.2, 0.3, 0.4):
        _write(s, t)
    s.close()
    (tmp_path / "frames" / "thread_000005.vtp").write_bytes(b"half a fra")  # an unfinished frame
    s = FrameSeries(tmp_path, resume_at=0.2 + 1e-12, fsync=False)
    assert s.times == [0.0, 0.1, 0.2] and s.frame_count == 3
    assert not (tmp_path / "frames" / "thread_000003.vtp").exists()
    assert not (tmp_path / "frames" / "thread_000005.vtp").exists()
    _write(s, 0.25)
    assert (tmp_path / "frames" / "thread_000003.vtp").exists()
    entries = read_pvd(tmp_path / "frames.pvd")
    assert sorted({e["timestep"] for e in entries}) == [0.0, 0.1, 0.2, 0.25]
    assert len(list((tmp_path / "frames").iterdir())) == 12


def test_new_series_clears_old_frames(tmp_path):
    s = FrameSeries(tmp_path, fsync=False)
    _write(s, 0.0)
    _write(s, 1.0)
    s = FrameSeries(tmp_path, sphere_mesh=False, fsync=False)
    assert s.frame_count == 0 and list((tmp_path / "frames").iterdir()) == []
    _write(s, 0.0)
    assert {e["part"] for e in read_pvd(tmp_path / "frames.pvd")} == {0, 1}


def test_two_d_points_and_no_skeins(tmp_path):
    s = FrameSeries(tmp_path, fsync=False)
    xy = np.column_stack([np.linspace(0, 1, 10), np.zeros(10)])
    s.write(0.5, xy, {"tension": np.ones(10)})
    m = pv.read(tmp_path / "frames" / "thread_000000.vtp")
    assert m.points.shape == (10, 3) and m.n_lines == 1
    assert pv.read(tmp_path / "frames" / "skeins_000000.vtp").n_points == 0


def test_bad_array_length_is_refused(tmp_path):
    s = FrameSeries(tmp_path, fsync=False)
    with pytest.raises(ValueError, match="tension"):
        s.write(0.0, np.zeros((5, 3)), {"tension": np.ones(4)})


def test_flow_grid(tmp_path):
    class Shear:
        def velocity(self, x):
            x = np.asarray(x)
            return np.column_stack([x[:, 1], np.zeros(len(x))])

    path = write_flow_grid(tmp_path, Shear(), (0, 1, -1, 1), (5, 9))
    g = pv.read(path)
    assert g.dimensions == (5, 9, 1)
    np.testing.assert_allclose(g.point_data["velocity"][:, 0], g.points[:, 1])
    np.testing.assert_allclose(g.point_data["speed"], np.abs(g.points[:, 1]))


def test_one_block_naming_in_the_files_pyvista_and_load_run(synthetic_run, tmp_path):
    """The parts are named thread, skeins, spheres in frames.pvd, in each .vtm of a run of
    several threads (under the thread's name), by filament.load_run and by pyvista reading
    a .vtm; the spheres block holds the same sphere surfaces as the files' spheres part."""
    import pyvista as pv

    import filament
    from filament.output.vtk_synthetic import write_synthetic_threads_run

    parts = ["thread", "skeins", "spheres"]
    pvd = read_pvd(synthetic_run / "frames.pvd")
    assert [ET.parse(synthetic_run / "frames.pvd").getroot().findall(".//DataSet")[k].get("name")
            for k in range(3)] == parts
    frame = filament.load_run(synthetic_run).frames[2]
    assert frame.keys() == parts
    files = {e["part"]: synthetic_run / e["file"] for e in pvd if e["timestep"] == pvd[6]["timestep"]}
    spheres = pv.read(files[2])
    np.testing.assert_array_equal(frame["spheres"].points, spheres.points)
    np.testing.assert_array_equal(frame["spheres"]["skein_id"], spheres["skein_id"])
    assert list(frame["spheres"].field_data["skein_names"]) == ["tail", "head"]
    # pyvista's own .pvd reader ignores the names: it numbers the parts in their order
    # (docs/output.md says so and points to load_run)
    assert pv.read(synthetic_run / "frames.pvd").keys() == ["Block-00", "Block-01", "Block-02"]

    run = write_synthetic_threads_run(tmp_path / "threads", n_threads=2, n_frames=2)
    vtm = sorted((run / "frames").glob("frame_*.vtm"))[-1]
    for mesh in (pv.read(vtm), filament.load_run(run).frames[-1], pv.read(run / "frames.pvd")[0]):
        assert mesh.keys() == ["t0", "t1"]
        assert all(mesh[n].keys() == parts for n in ("t0", "t1"))
