"""Frames whose point count changes from frame to frame, per thread, on every output path.

A thread's node count may change between the frames of one run (re-gridding). The series
here are written through the writers' own calls, as the engine makes them
(``open_frame_series(...).write(t, points, point_data, skeins=..., field_data=...)``, one
thread) and as a scene of several threads does (``ThreadFrameSeries.write(frames)``), with
20, 37 and 80 points in successive frames, and read back by pyvista, ``load_run``,
``filament convert``, ``filament render``, Debian's ParaView (pvpython) and
viz/paraview_render.py (pvbatch); also resumed, killed and rebuilt series, skeins depleted
one by one, and ``filament run`` with the engine's frames re-gridded between frames.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

import filament
from filament.cli import main as cli
from filament.output.series import open_frame_series
from filament.output.vtk import ThreadFrameSeries
from filament.output.vtk_synthetic import synthetic_frame

REPO = Path(__file__).resolve().parents[1]
TIMES = [0.0, 0.5, 1.0]
COUNTS = [20, 37, 80]                  # one thread: its points in frames 0, 1, 2
#: several threads: each one's points in frames 0, 1, 2 (c's does not change)
THREAD_COUNTS = {"a": [20, 37, 80], "b": [80, 20, 37], "c": [37, 37, 37]}
ARRAYS = ("arclength", "material_age", "tension", "curvature", "velocity", "drag")


def _paraview(*tools):
    """Marks a test of Debian's ParaView: skipped, saying why, without one of ``tools``
    (.ci/run installs them, so CI runs these)."""
    missing = [t for t in tools if shutil.which(t) is None]
    return lambda f: pytest.mark.paraview(pytest.mark.skipif(
        bool(missing), reason=f"{', '.join(missing)} not installed")(f))


needs_pvpython = _paraview("pvpython")
needs_pvbatch = _paraview("pvbatch", "xvfb-run")


def _frame(n: int, t: float, k: int = 0) -> dict:
    """Frame of ``n`` points at ``t`` as the engine's ``Filament.frame()`` gives it
    (thread ``k`` of several: moved up in y by ``k`` times 0.4 of its length, so that the
    threads lie apart in every frame)."""
    pts, pd, sk, fd = synthetic_frame(n, t)
    shift = np.array([0.0, 0.4 * fd["L"] * k, 0.0])
    sk = [dict(s, center=np.asarray(s["center"]) + shift) for s in sk]
    return {"t": t, "points": pts + shift, "point_data": pd, "skeins": sk, "field_data": fd}


def write_one_thread(run: Path, format: str, counts=COUNTS, times=TIMES, resume_at=None) -> Path:
    """The calls of ``engine._simulate``: one ``open_frame_series`` and a ``write`` per frame."""
    series = open_frame_series(run, format, resume_at=resume_at, fsync=False)
    for t, n in zip(times, counts):
        fr = _frame(n, t)
        series.write(fr["t"], fr["points"], fr["point_data"], skeins=fr["skeins"],
                     field_data=fr["field_data"])
    series.close()
    return run


def write_threads(run: Path, counts=THREAD_COUNTS, times=TIMES, resume_at=None) -> Path:
    """The calls of ``multi._simulate``: one ``ThreadFrameSeries`` and a ``write`` of every
    thread's frame per frame."""
    names = list(counts)
    series = ThreadFrameSeries(run, names, fsync=False, resume_at=resume_at)
    for i, t in enumerate(times):
        series.write([_frame(counts[name][i], t, k) for k, name in enumerate(names)])
    series.close()
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``{"vtp", "xdmf", "threads"}``: the run folders (read only)."""
    root = tmp_path_factory.mktemp("changing")
    return {"vtp": write_one_thread(root / "vtp", "vtp"),
            "xdmf": write_one_thread(root / "xdmf", "xdmf"),
            "threads": write_threads(root / "threads")}


def _check_thread(mesh, n: int, t: float, k: int = 0) -> None:
    """``mesh`` is the polyline of ``n`` points written at ``t`` (thread ``k``), arrays and all."""
    want = _frame(n, t, k)
    assert mesh.n_points == n
    assert mesh.n_cells == 1 or mesh.n_cells == n - 1       # one polyline, or n - 1 segments
    np.testing.assert_allclose(mesh.points, want["points"], rtol=0, atol=0)
    for name in ARRAYS:
        np.testing.assert_array_equal(mesh.point_data[name], want["point_data"][name], err_msg=name)


# --------------------------------------------------------------------------- pyvista
def test_pyvista_reads_every_vtp_frame_with_its_point_count(runs):
    import pyvista as pv

    reader = pv.get_reader(runs["vtp"] / "frames.pvd")
    assert reader.time_values == pytest.approx(TIMES)
    for t, n in zip(TIMES, COUNTS):
        reader.set_active_time_value(t)
        frame = reader.read()
        _check_thread(frame[0], n, t)          # the parts in .pvd order: thread, skeins, spheres
        assert frame[1].n_points == 2
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        _check_thread(pv.read(runs["vtp"] / "frames" / f"thread_{i:06d}.vtp"), n, t)


def test_pyvista_reads_every_xdmf_frame_with_its_point_count(runs):
    import pyvista as pv

    reader = pv.get_reader(runs["xdmf"] / "frames.xdmf")
    assert reader.time_values == pytest.approx(TIMES)
    for t, n in zip(TIMES, COUNTS):
        reader.set_active_time_value(t)
        frame = reader.read()
        assert frame.keys() == ["skeins", "thread"]
        _check_thread(frame["thread"], n, t)
        assert frame["thread"].n_cells == n - 1
        assert frame["skeins"].n_points == 2


def _topologies_by_file(run: Path) -> dict[str, list[str]]:
    """Each frame file of an XDMF run -> the topologies stored in it."""
    import h5py

    from filament.output.xdmf import frame_files

    out = {}
    for path in frame_files(run):
        with h5py.File(path, "r") as h5:
            out[f"frames/{path.name}"] = sorted(h5["topology"])
    return out


def _assert_topologies_fit_their_counts(run):
    """Every stored topology of an XDMF run is the polyline (``line_N``) or the vertex
    list of the point count N its name gives."""
    import h5py

    from filament.output.xdmf import frame_files

    for path in frame_files(run):
        with h5py.File(path, "r") as h5:
            for name, conn in h5["topology"].items():
                n = int(name.split("_")[1])
                want = (np.column_stack([np.arange(n - 1), np.arange(1, n)]) if name.startswith("line")
                        else np.arange(n).reshape(-1, 1))
                np.testing.assert_array_equal(conn[()], want, err_msg=name)


def _grid_counts_by_file(run: Path) -> dict[str, list[int]]:
    """Each frame file the index names -> the point counts of its thread grids, in order."""
    import xml.etree.ElementTree as ET

    root = ET.parse(run / "frames.xdmf").getroot()
    thread = [g for g in root.iter("Grid") if g.get("Name") == "thread" and g.get("GridType") == "Collection"][0]
    out: dict[str, list[int]] = {}
    for grid in thread.findall("Grid"):
        file, path = grid.find("Topology/DataItem").text.split(":", 1)
        n = int(path.rsplit("_", 1)[1])
        assert grid.find("Geometry/DataItem").text.startswith(f"{file}:"), "a grid's arrays in another file"
        out.setdefault(file, []).append(n)
    return out


def test_xdmf_stores_one_topology_per_point_count(runs, tmp_path):
    """Each frame's grid names the polyline topology of its own point count, in its own
    file; a count that comes back in the same file, or does not change, shares the one
    stored for it there."""
    _assert_topologies_fit_their_counts(runs["xdmf"])
    assert [n for ns in _grid_counts_by_file(runs["xdmf"]).values() for n in ns] == COUNTS
    # 5 frames: 20, 37, 20, 20, 37 points, one file (a checkpoint after the last): two line topologies
    run = tmp_path / "again"
    series = open_frame_series(run, "xdmf", fsync=False)
    series._index_at = 10 ** 9      # no index rewrite, so no new file, before the end
    for t, n in zip([0.0, 0.25, 0.5, 0.75, 1.0], [20, 37, 20, 20, 37]):
        fr = _frame(n, t)
        series.write(fr["t"], fr["points"], fr["point_data"], skeins=fr["skeins"], field_data=fr["field_data"])
    series.close()
    assert _topologies_by_file(run) == {"frames/frames-000000.h5": ["line_20", "line_37", "vertex_2"]}
    text = (run / "frames.xdmf").read_text()
    assert text.count("frames/frames-000000.h5:/topology/line_20<") == 3
    assert text.count("frames/frames-000000.h5:/topology/line_37<") == 2


def test_pyvista_reads_every_thread_of_every_vtm_frame_with_its_point_count(runs):
    import pyvista as pv

    run = runs["threads"]
    for i, t in enumerate(TIMES):
        frame = pv.read(run / "frames" / f"frame_{i:06d}.vtm")
        assert frame.keys() == list(THREAD_COUNTS)
        for k, (name, counts) in enumerate(THREAD_COUNTS.items()):
            assert frame[name].keys() == ["thread", "skeins", "spheres"]
            _check_thread(frame[name]["thread"], counts[i], t, k)
    reader = pv.get_reader(run / "frames.pvd")
    assert reader.time_values == pytest.approx(TIMES)
    reader.set_active_time_value(TIMES[1])
    frame = reader.read()[0]                # the .pvd reader's one block: the frame's .vtm
    assert [frame[name]["thread"].n_points for name in THREAD_COUNTS] == [37, 20, 37]


# --------------------------------------------------------------------------- load_run
@pytest.mark.parametrize("kind", ["vtp", "xdmf"])
def test_load_run_gives_each_frame_its_points_and_arrays(runs, kind):
    run = filament.load_run(runs[kind])
    np.testing.assert_allclose(run.times, TIMES)
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        frame = run.frames[i]
        assert frame.keys() == ["thread", "skeins", "spheres"]
        _check_thread(frame["thread"], n, t)
        assert frame["skeins"].n_points == 2 and frame["spheres"].n_points > 100
        assert frame["thread"].field_data["L"][0] == pytest.approx(_frame(n, t)["field_data"]["L"])
    arrays = filament.runs.read_frame_arrays(runs[kind], 2)
    assert arrays["thread"]["points"].shape == (80, 3)
    assert all(len(v) == 80 for v in arrays["thread"]["point_data"].values())


def test_load_run_gives_each_thread_of_each_frame_its_points_and_arrays(runs):
    run = filament.load_run(runs["threads"])
    np.testing.assert_allclose(run.times, TIMES)
    for i, t in enumerate(TIMES):
        frame = run.frames[i]
        assert frame.keys() == list(THREAD_COUNTS)
        for k, (name, counts) in enumerate(THREAD_COUNTS.items()):
            _check_thread(frame[name]["thread"], counts[i], t, k)


def write_depleting(run: Path, format: str) -> Path:
    """One thread of 20, 37, 80 points whose skeins are depleted one by one: 2, 1, 0 skeins
    (a depleted one left out, its radius 0 in the frame values, as the engine does)."""
    series = open_frame_series(run, format, fsync=False)
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        fr = _frame(n, t)
        for end in ("tail", "head")[: i]:
            fr["field_data"][f"{end}_R"] = 0.0
        series.write(t, fr["points"], fr["point_data"], skeins=fr["skeins"][i:],
                     field_data=fr["field_data"])
    series.close()
    return run


@pytest.fixture(scope="module")
def depleting(tmp_path_factory):
    root = tmp_path_factory.mktemp("depleting")
    return {kind: write_depleting(root / kind, kind) for kind in ("vtp", "xdmf")}


@pytest.mark.parametrize("kind", ["vtp", "xdmf"])
def test_skeins_depleted_one_by_one_as_the_thread_count_changes(depleting, tmp_path, kind):
    """The skeins part changes its point count too (2, 1, 0): load_run, pyvista and
    filament render take each frame as it is, with no stale skein."""
    import pyvista as pv

    run = depleting[kind]
    got = filament.load_run(run)
    reader = pv.get_reader(run / ("frames.pvd" if kind == "vtp" else "frames.xdmf"))
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        frame = got.frames[i]
        _check_thread(frame["thread"], n, t)
        assert frame["skeins"].n_points == 2 - i
        assert (frame["spheres"].n_points > 0) == (i < 2)
        reader.set_active_time_value(t)
        read = reader.read()
        skeins = read[1] if kind == "vtp" else read["skeins"]
        assert (skeins.n_points if skeins is not None else 0) == 2 - i    # (XDMF: no block at all)
    assert cli(["render", str(run), "--out", str(tmp_path / "png"), "--size", "480x240", "--quiet"]) == 0
    assert len(list((tmp_path / "png").glob("frame_*.png"))) == 3


# --------------------------------------------------------------------------- resume
@pytest.mark.parametrize("kind", ["vtp", "xdmf"])
def test_a_resumed_series_keeps_the_earlier_counts_and_takes_a_new_one(tmp_path, kind):
    """Resumed after frame 1 (37 points), the series goes on with 55 points: frames 0 and 1
    as first written, frame 2 the new one, in every reader."""
    import pyvista as pv

    run = write_one_thread(tmp_path / "run", kind)
    write_one_thread(run, kind, counts=[55], times=[1.0], resume_at=0.5)
    got = filament.load_run(run)
    np.testing.assert_allclose(got.times, TIMES)
    for i, (t, n) in enumerate(zip(TIMES, [20, 37, 55])):
        _check_thread(got.frames[i]["thread"], n, t)
    reader = pv.get_reader(run / ("frames.pvd" if kind == "vtp" else "frames.xdmf"))
    reader.set_active_time_value(1.0)
    frame = reader.read()
    _check_thread(frame[0] if kind == "vtp" else frame["thread"], 55, 1.0)
    if kind == "xdmf":    # the dropped frame's file (80 points) is gone; the new one has 55
        assert _topologies_by_file(run) == {"frames/frames-000000.h5": ["line_20", "vertex_2"],
                                            "frames/frames-000001.h5": ["line_37", "vertex_2"],
                                            "frames/frames-000002.h5": ["line_55", "vertex_2"]}


def test_a_resume_drops_the_file_a_kill_left_open_and_copies_a_cut_one(tmp_path):
    """A run killed while it wrote a file leaves it under its temporary name, unfinished
    (here: garbage); a resume removes it unread.  A resume from a time inside a closed
    file copies that file's frames up to it into a new file (its segments made anew) and
    leaves the old one unchanged until the new one replaces it."""
    import pyvista as pv

    run = write_one_thread(tmp_path / "run", "xdmf")
    (run / "frames" / ".frames-000003.h5.tmp4242").write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(300))
    write_one_thread(run, "xdmf", counts=[80], times=[1.0], resume_at=0.5)
    assert sorted(p.name for p in (run / "frames").iterdir()) == [
        "frames-000000.h5", "frames-000001.h5", "frames-000002.h5"]
    # a file of two frames (37 and 80 points), resumed between them
    run = tmp_path / "cut"
    series = open_frame_series(run, "xdmf", fsync=False)
    for t, n in zip(TIMES, COUNTS):
        fr = _frame(n, t)
        series.write(fr["t"], fr["points"], fr["point_data"], skeins=fr["skeins"], field_data=fr["field_data"])
        if t == 0.0:
            series._index_at = 10 ** 9      # frames 1 and 2 in one file
    series.close()
    assert _grid_counts_by_file(run) == {"frames/frames-000000.h5": [20], "frames/frames-000001.h5": [37, 80]}
    write_one_thread(run, "xdmf", counts=[80], times=[1.0], resume_at=0.5)
    assert _topologies_by_file(run) == {"frames/frames-000000.h5": ["line_20", "vertex_2"],
                                        "frames/frames-000001.h5": ["line_37", "vertex_2"],
                                        "frames/frames-000002.h5": ["line_80", "vertex_2"]}
    reader = pv.get_reader(run / "frames.xdmf")
    for t, n in zip(TIMES, COUNTS):
        reader.set_active_time_value(t)
        thread = reader.read()["thread"]
        _check_thread(thread, n, t)
        assert thread.compute_cell_sizes(length=True)["Length"].min() > 0      # no collapsed segment


@pytest.mark.parametrize("threads", [False, True])
def test_a_lost_frames_pvd_is_rebuilt_with_each_frames_count(tmp_path, threads, capsys):
    """frames.pvd deleted: a resume rebuilds it from the frame files, each frame with its
    own point count."""
    run = write_threads(tmp_path / "run") if threads else write_one_thread(tmp_path / "run", "vtp")
    (run / "frames.pvd").unlink()
    if threads:
        write_threads(run, counts={"a": [55], "b": [21], "c": [37]}, times=[1.0], resume_at=0.5)
    else:
        write_one_thread(run, "vtp", counts=[55], times=[1.0], resume_at=0.5)
    assert "was missing; rebuilt it" in capsys.readouterr().err
    got = filament.load_run(run)
    np.testing.assert_allclose(got.times, TIMES)
    for i, t in enumerate(TIMES):
        if threads:
            want = [THREAD_COUNTS[name][i] for name in THREAD_COUNTS] if i < 2 else [55, 21, 37]
            for k, name in enumerate(THREAD_COUNTS):
                _check_thread(got.frames[i][name]["thread"], want[k], t, k)
        else:
            _check_thread(got.frames[i]["thread"], [20, 37, 55][i], t)


KILLED_CHILD = textwrap.dedent("""
    import sys
    from pathlib import Path
    from filament.output.xdmf import XdmfFrameSeries
    from filament.output.vtk_synthetic import synthetic_frame
    run = Path(sys.argv[1])
    resume = float(sys.argv[2]) if len(sys.argv) > 2 else None
    s = XdmfFrameSeries(run, resume_at=resume, fsync=False)
    k = s.frame_count
    print("ready", flush=True)
    while True:
        t = 1e-3 * k
        pts, pd, sk, fd = synthetic_frame(1000 + 7 * (k % 50), t)    # a new count most frames
        pd["tension"][0] = t
        s.write(t, pts, pd, skeins=sk, field_data=fd)
        k += 1
        if k % 3 == 0:           # a run's checkpoint: the frames so far are in the file
            s.flush()
            print(f"checkpoint {t!r}", flush=True)
""")


def test_xdmf_killed_while_the_point_count_changes_resumes_whole(tmp_path):
    """SIGKILL at random moments of an XDMF series whose point count changes from frame to
    frame (so kills land while new segments are stored too): each resume keeps every frame
    up to the checkpoint, each read by pyvista with its own count and whole segments."""
    import os
    import random
    import signal
    import sys
    import time

    import pyvista as pv

    rng = random.Random(20261224)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    resume, kept = None, []
    for kill in range(5):
        child = subprocess.Popen([sys.executable, "-c", KILLED_CHILD, str(tmp_path)]
                                 + ([repr(resume)] if resume is not None else []),
                                 env=env, stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.05, 0.5))
        child.send_signal(signal.SIGKILL)
        child.wait()
        checkpoints = [float(x.split()[1]) for x in child.stdout.read().splitlines()
                       if x.startswith("checkpoint")]
        if not checkpoints:
            continue
        # from the last checkpoint, or from one in the middle
        middle = kill % 2 == 1 and len(checkpoints) >= 2
        resume = checkpoints[len(checkpoints) // 2] if middle else checkpoints[-1]
        series = open_frame_series(tmp_path, "xdmf", resume_at=resume, fsync=False)
        assert series.times == [1e-3 * k for k in range(round(resume / 1e-3) + 1)], "frames lost"
        series.close()
        kept.append(series.frame_count)
        _assert_topologies_fit_their_counts(tmp_path)
        reader = pv.get_reader(tmp_path / "frames.xdmf")
        assert len(reader.time_values) == series.frame_count
        for k in sorted({0, series.frame_count // 2, series.frame_count - 1}):
            reader.set_active_time_value(reader.time_values[k])
            thread = reader.read()["thread"]
            assert thread.n_points == 1000 + 7 * (k % 50) and thread.n_cells == thread.n_points - 1
            assert thread.point_data["tension"][0] == pytest.approx(1e-3 * k)
    assert kept and kept[-1] > 0
    print("frames kept after each kill:", kept)


def test_a_resumed_threads_series_keeps_the_earlier_counts_and_takes_new_ones(tmp_path):
    run = write_threads(tmp_path / "run")
    write_threads(run, counts={"a": [55], "b": [21], "c": [37]}, times=[1.0], resume_at=0.5)
    got = filament.load_run(run)
    np.testing.assert_allclose(got.times, TIMES)
    last = got.frames[-1]
    assert [last[name]["thread"].n_points for name in THREAD_COUNTS] == [55, 21, 37]
    for k, name in enumerate(THREAD_COUNTS):
        _check_thread(got.frames[1][name]["thread"], THREAD_COUNTS[name][1], 0.5, k)
        _check_thread(last[name]["thread"], [55, 21, 37][k], 1.0, k)


# --------------------------------------------------------------------------- convert
def test_convert_carries_each_frames_point_count(runs, tmp_path):
    """vtp -> xdmf, xdmf -> vtu and vtp -> vtu: every frame with its own points, read by
    load_run, pyvista and meshio."""
    import meshio
    import pyvista as pv

    assert cli(["convert", str(runs["vtp"]), "--to", "xdmf", "--out", str(tmp_path / "x"), "--quiet"]) == 0
    assert cli(["convert", str(runs["xdmf"]), "--to", "vtu", "--out", str(tmp_path / "u"), "--quiet"]) == 0
    assert cli(["convert", str(runs["vtp"]), "--to", "vtu", "--out", str(tmp_path / "v"), "--quiet"]) == 0
    converted = filament.load_run(tmp_path / "x")
    reader = pv.get_reader(tmp_path / "x" / "frames.xdmf")
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        _check_thread(converted.frames[i]["thread"], n, t)
        reader.set_active_time_value(t)
        _check_thread(reader.read()["thread"], n, t)
        for folder in ("u", "v"):
            mesh = meshio.read(tmp_path / folder / "vtu" / f"thread_{i:06d}.vtu")
            assert mesh.points.shape == (n, 3) and len(mesh.cells[0].data) == n - 1
            np.testing.assert_array_equal(mesh.point_data["tension"], _frame(n, t)["point_data"]["tension"])
    reader = pv.get_reader(tmp_path / "u" / "frames_vtu.pvd")
    reader.set_active_time_value(TIMES[1])
    assert reader.read()[0].n_points == 37


def test_convert_of_several_threads_to_vtu_keeps_each_threads_point_count(runs, tmp_path):
    """A run of several threads -> .vtu: a .vtm per frame with a block per thread, by name,
    each thread's files with its own point count in every frame."""
    import meshio
    import pyvista as pv

    assert cli(["convert", str(runs["threads"]), "--to", "vtu", "--out", str(tmp_path / "u"), "--quiet"]) == 0
    from filament.output.vtk import read_pvd

    entries = read_pvd(tmp_path / "u" / "frames_vtu.pvd")
    assert [e["timestep"] for e in entries] == pytest.approx(TIMES)
    for i, (e, t) in enumerate(zip(entries, TIMES)):
        frame = pv.read(tmp_path / "u" / e["file"])
        assert frame.keys() == list(THREAD_COUNTS)
        for k, (name, counts) in enumerate(THREAD_COUNTS.items()):
            assert frame[name].keys() == ["thread", "skeins"]
            _check_thread(frame[name]["thread"], counts[i], t, k)
            assert frame[name]["thread"].n_cells == counts[i] - 1
            assert frame[name]["skeins"].n_points == 2
            mesh = meshio.read(tmp_path / "u" / "vtu" / name / f"thread_{i:06d}.vtu")
            assert mesh.points.shape == (counts[i], 3)
    reader = pv.get_reader(tmp_path / "u" / "frames_vtu.pvd")
    reader.set_active_time_value(TIMES[1])
    assert [reader.read()[0][name]["thread"].n_points for name in THREAD_COUNTS] == [37, 20, 37]


def test_convert_of_several_threads_to_xdmf_is_refused_in_one_line(runs, tmp_path, capsys):
    assert cli(["convert", str(runs["threads"]), "--to", "xdmf", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --to xdmf takes a run of one thread")
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- filament render
def _image(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _coloured(img: np.ndarray) -> np.ndarray:
    return (img.max(axis=2) - img.min(axis=2)) > 60


def _bands(mask: np.ndarray) -> int:
    """How many bands of rows hold a pixel of ``mask``."""
    rows = mask.any(axis=1)
    return int(np.count_nonzero(rows[1:] & ~rows[:-1]) + rows[0])


@pytest.mark.parametrize("kind", ["vtp", "xdmf", "threads"])
def test_filament_render_draws_every_frame(runs, tmp_path, kind):
    """A PNG per frame with the thread(s) in colour; one thread: also the tension plot, a
    curve per frame, each of its own length (an XDMF series the same as a .vtp one)."""
    out = tmp_path / "png"
    plots = ["--plots"] if kind != "threads" else []
    assert cli(["render", str(runs[kind]), "--out", str(out), "--size", "480x240", "--quiet", *plots]) == 0
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == 3
    for png in pngs:
        img = _image(png)
        assert img.shape == (240, 480, 3) and _coloured(img).sum() > 100, png
        if kind == "threads":
            assert _bands(_coloured(img[:, : int(0.8 * 480)])) == 3, png      # left of the legend
    if plots:
        assert _coloured(_image(out / "tension.png")).sum() > 100


def test_filament_render_of_an_xdmf_series_is_that_of_the_vtp_series(runs, tmp_path):
    for kind in ("vtp", "xdmf"):
        assert cli(["render", str(runs[kind]), "--out", str(tmp_path / kind), "--size", "480x240",
                    "--quiet"]) == 0
    for i in range(3):
        a, b = (_image(tmp_path / kind / f"frame_{i:04d}.png") for kind in ("vtp", "xdmf"))
        assert np.abs(a - b).max() <= 2, i


# --------------------------------------------------------------------------- ParaView
PROBE = textwrap.dedent("""
    import json, sys
    from paraview.simple import OpenDataFile, XDMFReader, Xdmf3ReaderT, servermanager

    def tree(d):
        if d is None:
            return None
        if not d.IsA("vtkMultiBlockDataSet"):
            pd = d.GetPointData()
            t = pd.GetArray("tension")
            return {"points": d.GetNumberOfPoints(), "cells": d.GetNumberOfCells(),
                    "arrays": sorted(pd.GetArrayName(j) for j in range(pd.GetNumberOfArrays())),
                    "tension": [t.GetValue(j) for j in range(t.GetNumberOfTuples())] if t else None}
        out = {}
        for i in range(d.GetNumberOfBlocks()):
            b = d.GetBlock(i)
            name = d.GetMetaData(i).Get(d.NAME()) if d.HasMetaData(i) else None
            if b is not None and b.IsA("vtkMultiBlockDataSet") and b.GetNumberOfBlocks() == 1 \\
                    and not (b.HasMetaData(0) and b.GetMetaData(0).Get(d.NAME())):
                b = b.GetBlock(0)       # the .pvd reader's wrapper around one part
            out[name or str(i)] = tree(b)
        return out

    result = {}
    for path in sys.argv[1:]:
        readers = {"": XDMFReader(FileNames=[path]) if path.endswith(".xdmf") else OpenDataFile(path)}
        if path.endswith(".xdmf"):      # also ParaView's default reader for .xdmf
            readers["xdmf3"] = Xdmf3ReaderT(FileName=[path])
        for label, r in readers.items():
            r.UpdatePipelineInformation()
            times = list(r.TimestepValues)
            frames = []
            for t in times:
                r.UpdatePipeline(t)
                frames.append(tree(servermanager.Fetch(r)))
            result[path + label] = {"times": times, "frames": frames}
    print("JSON" + json.dumps(result))
""")


def _xvfb(cmd):
    start = ["-n", str(100 + __import__("os").getpid() % 800)]
    return (["xvfb-run", "-a", *start] if shutil.which("xvfb-run") else []) + cmd


def _check_seen(seen: dict, n: int, t: float, k: int = 0) -> None:
    assert seen["points"] == n and seen["cells"] in (1, n - 1)
    assert set(ARRAYS) <= set(seen["arrays"])
    np.testing.assert_array_equal(seen["tension"], _frame(n, t, k)["point_data"]["tension"])


@needs_pvpython
def test_pvpython_reads_every_frame_with_its_point_count(runs, tmp_path):
    """Debian's ParaView: the .pvd of one thread (blocks thread, skeins, spheres), the
    XDMF series (XDMF Reader: blocks thread, skeins; the Xdmf3 reader: unnamed blocks,
    skeins first), the .pvd of several threads (a
    block per thread, each with those three) and those converted to .vtu, every frame with
    its own point count."""
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    for kind in ("xdmf", "threads"):
        assert cli(["convert", str(runs[kind]), "--to", "vtu", "--out", str(tmp_path / kind), "--quiet"]) == 0
    paths = [str(runs["vtp"] / "frames.pvd"), str(runs["xdmf"] / "frames.xdmf"),
             str(runs["threads"] / "frames.pvd"), str(tmp_path / "xdmf" / "frames_vtu.pvd"),
             str(tmp_path / "threads" / "frames_vtu.pvd")]
    r = subprocess.run(_xvfb(["pvpython", str(script), *paths]), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    seen = json.loads(r.stdout.split("JSON", 1)[1])
    for path in paths + [paths[1] + "xdmf3"]:
        assert seen[path]["times"] == pytest.approx(TIMES)
    for i, (t, n) in enumerate(zip(TIMES, COUNTS)):
        vtp, xdmf = seen[paths[0]]["frames"][i], seen[paths[1]]["frames"][i]
        assert list(vtp) == ["thread", "skeins", "spheres"] and sorted(xdmf) == ["skeins", "thread"]
        for frame in (vtp, xdmf):
            _check_seen(frame["thread"], n, t)
            assert frame["skeins"]["points"] == 2
        xdmf3 = seen[paths[1] + "xdmf3"]["frames"][i]
        assert len(xdmf3) == 2
        _check_seen(list(xdmf3.values())[1], n, t)
        vtu = seen[paths[3]]["frames"][i]
        assert list(vtu) == ["thread", "skeins"]
        _check_seen(vtu["thread"], n, t)
        for path, parts in ((paths[2], ["thread", "skeins", "spheres"]), (paths[4], ["thread", "skeins"])):
            threads = seen[path]["frames"][i]
            assert list(threads) == list(THREAD_COUNTS)
            for k, (name, counts) in enumerate(THREAD_COUNTS.items()):
                assert list(threads[name]) == parts
                _check_seen(threads[name]["thread"], counts[i], t, k)


def _pvbatch(args, timeout=300):
    cmd = _xvfb(["pvbatch", str(REPO / "viz" / "paraview_render.py"), *map(str, args)])
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if r.returncode and not any(line.startswith("error:") for line in r.stderr.splitlines()):
        # not the script's own refusal: pvbatch lost its X server to another one starting
        # (status 134), or xvfb-run could not start one; once more
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return r


@pytest.fixture(scope="module")
def paraview_pngs(runs, depleting, tmp_path_factory):
    """viz/paraview_render.py (pvbatch) of each run: ``{kind: [PNG paths]}``."""
    root = tmp_path_factory.mktemp("pv")
    out = {}
    for kind in ("vtp", "xdmf", "threads", "depleting vtp", "depleting xdmf"):
        run = depleting[kind.split()[1]] if kind.startswith("depleting") else runs[kind]
        r = _pvbatch([run, "--out", root / kind.replace(" ", "_"), "--size", "640x360"])
        assert r.returncode == 0, r.stderr[-2000:]
        out[kind] = sorted((root / kind.replace(" ", "_")).glob("frame_*.png"))
    return out


@needs_pvbatch
@pytest.mark.parametrize("kind", ["vtp", "xdmf", "threads"])
def test_paraview_render_draws_every_frame(paraview_pngs, kind):
    """viz/paraview_render.py: a PNG per frame, each with the thread(s) drawn in colour
    (one thread coloured by tension, several a colour each, three bands)."""
    pngs = paraview_pngs[kind]
    assert len(pngs) == 3
    for png in pngs:
        img = _image(png)
        assert img.shape == (360, 640, 3)
        if kind == "threads":
            assert _bands(_coloured(img[:, : int(0.8 * 640)])) == 3, png     # left of the legend
        else:
            main = img[:, : int(0.75 * 640) - 2]
            assert ((main[..., 0] - main[..., 2]) > 80).sum() > 30, png     # tension's red
            assert ((main[..., 2] - main[..., 0]) > 80).sum() > 30, png     # and blue


@needs_pvbatch
def test_paraview_render_of_an_xdmf_series_is_that_of_the_vtp_series(paraview_pngs):
    """The XDMF Reader's frames drawn as the .vtp frames are: the same pictures, the label's
    length (from the arclength array) included; also as the skeins are depleted (a frame
    without skeins has no skeins block in the XDMF series)."""
    for vtp, xdmf in (("vtp", "xdmf"), ("depleting vtp", "depleting xdmf")):
        assert len(paraview_pngs[vtp]) == len(paraview_pngs[xdmf]) == 3
        for a, b in zip(paraview_pngs[vtp], paraview_pngs[xdmf]):
            assert np.abs(_image(a) - _image(b)).max() <= 2, (a, b)
    last = _image(paraview_pngs["depleting xdmf"][-1])      # no skein left: no green sphere
    assert not ((last[..., 1] - np.maximum(last[..., 0], last[..., 2])) > 40).any()


# --------------------------------------------------------------------------- the engine's own calls
ENGINE_SCENE = """\
name = "regrid"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "uniform"
speed = 1.0
direction = [-1.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 1.0e-4
[head]
kind = "skein"
radius = 50e-6
pinned = true
peel = { force_ratio = 0.5, exponent = 0.5, drag = "thread", velocity_scale = 1.0 }
[run]
t_end = 0.003
[numerics]
nodes = 16
dt = 5.0e-4
[output]
every = 0.001
"""
ENGINE_THREADS = """
[[threads]]
name = "a"
[[threads]]
name = "b"
thread = { head_at = [5e-4, 0.0] }
"""
#: the point count the patched Filament.frame gives frame i (of t = i ms)
ENGINE_COUNTS = [16, 23, 40, 9]


def _regridded(frame):
    """``Filament.frame`` as it will be once the thread is re-gridded between frames: its
    points and point arrays resampled to ``ENGINE_COUNTS[i]`` nodes at frame i."""
    def patched(self):
        fr = frame(self)
        n = ENGINE_COUNTS[round(fr["t"] / 1e-3) % len(ENGINE_COUNTS)]
        u0, u = np.linspace(0, 1, len(fr["points"])), np.linspace(0, 1, n)
        resample = lambda a: (np.interp(u, u0, a) if a.ndim == 1 else      # noqa: E731
                              np.column_stack([np.interp(u, u0, c) for c in a.T]))
        return dict(fr, points=resample(fr["points"]),
                    point_data={k: resample(np.asarray(v, float)) for k, v in fr["point_data"].items()})
    return patched


@pytest.mark.parametrize("scene", ["one vtp", "one xdmf", "threads"])
def test_runs_of_the_engine_write_frames_of_changing_point_count(tmp_path, monkeypatch, scene):
    """``filament run`` with the engine's frames re-gridded between frames (one thread, as
    .vtp and as XDMF; two threads): every frame is read back with its own point count, and
    the run renders."""
    from filament.engine import Filament

    monkeypatch.setattr(Filament, "frame", _regridded(Filament.frame))
    text = ENGINE_SCENE + ('\nformat = "xdmf"\n' if scene == "one xdmf" else "") \
        + (ENGINE_THREADS if scene == "threads" else "")
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "run"
    assert cli(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "frames.xdmf").is_file() == (scene == "one xdmf") != (out / "frames.pvd").is_file()
    run = filament.load_run(out)
    np.testing.assert_allclose(run.times, [0.0, 1e-3, 2e-3, 3e-3], atol=1e-12)
    for i, frame in enumerate(run.frames):
        threads = [frame[name] for name in ("a", "b")] if scene == "threads" else [frame]
        for blocks in threads:
            assert blocks["thread"].n_points == ENGINE_COUNTS[i]
            assert blocks["thread"].point_data["tension"].shape == (ENGINE_COUNTS[i],)
            assert blocks["skeins"].n_points == 1
    assert cli(["render", str(out), "--out", str(tmp_path / "png"), "--size", "320x160", "--quiet"]) == 0
    assert len(list((tmp_path / "png").glob("frame_*.png"))) == 4
