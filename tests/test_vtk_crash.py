"""Crash safety of FrameSeries: SIGKILL at random moments never leaves a listed frame broken."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from filament.output.vtk import FrameSeries, read_pvd  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
N = 3000  # nodes: a frame then takes long enough that kills land inside writes too

CHILD = textwrap.dedent("""
    import sys
    from pathlib import Path
    from filament.output.vtk import FrameSeries, read_pvd
    from filament.output.vtk_synthetic import synthetic_frame
    run, n = Path(sys.argv[1]), int(sys.argv[2])
    resume = float(sys.argv[3]) if len(sys.argv) > 3 else None
    s = FrameSeries(run, resume_at=resume)
    k = s.frame_count
    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    print("ready", flush=True)
    while True:
        t = 1e-3 * k
        pd["tension"][0] = t
        s.write(t, pts, pd, skeins=sk, field_data=fd)
        k += 1
""")


def _check_listed_frames(run: Path) -> list[float]:
    entries = read_pvd(run / "frames.pvd")
    times = []
    for e in entries:
        path = run / e["file"]
        assert path.exists(), f"{e['file']} listed but missing"
        mesh = pv.read(path)
        assert float(mesh.field_data["TimeValue"][0]) == e["timestep"]
        if e["part"] == 0:
            assert mesh.n_points == N and mesh.n_lines == 1
            assert mesh.point_data["tension"][0] == e["timestep"]
            assert mesh.point_data["velocity"].shape == (N, 3)
            times.append(e["timestep"])
        elif e["part"] == 1:
            assert mesh.n_points == 2
    assert times == [1e-3 * k for k in range(len(times))], "frames missing from the series"
    assert len(entries) == 3 * len(times)
    return times


def test_sigkill_at_random_moments_then_resume(tmp_path):
    rng = random.Random(20240611)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    resume = None
    counts = []
    for kill in range(5):
        args = [sys.executable, "-c", CHILD, str(tmp_path), str(N)]
        if resume is not None:
            args.append(repr(resume))
        child = subprocess.Popen(args, env=env, stdout=subprocess.PIPE)
        assert child.stdout.readline().strip() == b"ready"
        time.sleep(rng.uniform(0.05, 0.6))
        child.send_signal(signal.SIGKILL)
        child.wait()
        assert child.returncode == -signal.SIGKILL
        times = _check_listed_frames(tmp_path)
        counts.append(len(times))
        # alternate: resume from the last listed frame, or from one in the middle
        resume = times[-1] if kill % 2 == 0 or len(times) < 2 else times[len(times) // 2]
    assert counts[-1] > 0
    print("frames after each kill:", counts)

    # resume in this process from the middle and continue the numbering
    times = _check_listed_frames(tmp_path)
    t0 = times[len(times) // 2]
    s = FrameSeries(tmp_path, resume_at=t0)
    assert s.times == times[: len(times) // 2 + 1]
    k = s.frame_count
    s.write(1e-3 * k, np.zeros((N, 3)), {"tension": np.full(N, 1e-3 * k), "velocity": np.zeros((N, 3))},
            skeins=[{"name": "a", "center": (0, 0, 0), "radius": 1.0, "velocity": (0, 0, 0)}] * 2)
    assert _check_listed_frames(tmp_path)[-1] == 1e-3 * k
    listed = {Path(e["file"]).name for e in read_pvd(tmp_path / "frames.pvd")}
    assert set(os.listdir(tmp_path / "frames")) == listed  # no orphans or temp files left


# --------------------------------------------------------------------------- XDMF + HDF5
XDMF_CHILD = textwrap.dedent("""
    import sys
    from pathlib import Path
    from filament.output.xdmf import XdmfFrameSeries
    from filament.output.vtk_synthetic import synthetic_frame
    run, n = Path(sys.argv[1]), int(sys.argv[2])
    resume = float(sys.argv[3]) if len(sys.argv) > 3 else None
    s = XdmfFrameSeries(run, resume_at=resume, fsync=False)   # as a run writes them
    k = s.frame_count
    pts, pd, sk, fd = synthetic_frame(n, 0.5)
    print("ready", flush=True)
    while True:
        t = 1e-3 * k
        pd["tension"][0] = t
        s.write(t, pts, pd, skeins=sk, field_data=fd)
        k += 1
        if k % 3 == 0:           # a run's checkpoint: the frames so far are in the file
            s.flush()
            print(f"checkpoint {t!r}", flush=True)
""")


def _xdmf_listed(run: Path) -> list[tuple[str, str]]:
    """The thread frames frames.xdmf lists: (file, HDF5 group path) of each."""
    import xml.etree.ElementTree as ET

    root = ET.parse(run / "frames.xdmf").getroot()
    thread = [g for g in root.iter("Grid") if g.get("Name") == "thread" and g.get("GridType") == "Collection"]
    out = []
    for grid in thread[0].findall("Grid"):
        file, path = grid.find("Geometry/DataItem").text.split(":", 1)
        out.append((file, path.rsplit("/", 1)[0]))
    return out


def _check_xdmf(run: Path, n: int) -> None:
    """Every frame the index lists is complete in the file it names, read by h5py, and
    no listed file is one being written."""
    import h5py

    for file, path in _xdmf_listed(run):
        assert not Path(file).name.startswith("."), file
        with h5py.File(run / file, "r") as h5:
            g = h5[path]
            assert g["points"].shape == (n, 3)
            assert g["tension"][0] == g.attrs["t"]
            assert g.attrs["complete"]


def _check_closed_files(run: Path, n: int, upto: float) -> None:
    """What a kill left, before any resume: every closed frame file opens and holds whole
    frames, numbered on from file to file, and together they hold every frame up to the
    last checkpoint (``upto``); the index lists whole frames too."""
    import h5py

    from filament.output.xdmf import frame_files

    k = 0
    for path in frame_files(run):
        assert path.name == f"frames-{k:06d}.h5", path.name
        with h5py.File(path, "r") as h5:
            for key in sorted(h5["thread"]):
                g = h5["thread"][key]
                assert key == f"{k:06d}" and g.attrs["complete"] and g.attrs["t"] == 1e-3 * k
                assert g["points"].shape == (n, 3) and g["tension"][0] == g.attrs["t"]
                k += 1
    assert k >= round(upto / 1e-3) + 1, f"the closed files hold {k} frames, the checkpoint covers more"
    _check_xdmf(run, n)


def test_xdmf_sigkill_at_random_moments_then_resume(tmp_path):
    """SIGKILL at random moments while frames are written (inside HDF5 writes, closes and
    index rewrites too).  After each kill, before any resume, every closed frame file
    opens whole and they hold every frame up to the last checkpoint; a resume from it (or
    from an earlier one) keeps every frame up to it, only later ones are dropped, and the
    index then lists exactly those, each whole."""
    pytest.importorskip("h5py")
    from filament.output.xdmf import XdmfFrameSeries

    rng = random.Random(20260611)
    n = 2000
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    resume, last_checkpoint = None, None
    counts = []
    for kill in range(16):
        args = [sys.executable, "-c", XDMF_CHILD, str(tmp_path), str(n)]
        if resume is not None:
            args.append(repr(resume))
        child = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        # mostly short: a kill soon after the start lands in the first files and the index's
        # early rewrites (after frames 1, 2, 4, ...), where the file changes most often
        time.sleep(rng.uniform(0.0, 0.12) if kill % 4 else rng.uniform(0.1, 0.5))
        child.send_signal(signal.SIGKILL)
        child.wait()
        assert child.returncode == -signal.SIGKILL
        checkpoints = [float(x.split()[1]) for x in child.stdout.read().splitlines() if x.startswith("checkpoint")]
        if checkpoints:
            last_checkpoint = checkpoints[-1]
        if last_checkpoint is not None:
            _check_closed_files(tmp_path, n, last_checkpoint)
        if not checkpoints:  # killed before this part's first checkpoint: resume as before
            continue
        # every frame up to the checkpoint is kept by a resume from it, and listed
        resume = checkpoints[-1] if kill % 2 == 0 or len(checkpoints) < 2 else checkpoints[len(checkpoints) // 2]
        last_checkpoint = resume
        s = XdmfFrameSeries(tmp_path, resume_at=resume, fsync=False)
        assert s.times == [1e-3 * k for k in range(round(resume / 1e-3) + 1)], "frames lost"
        s.close()
        _check_xdmf(tmp_path, n)
        assert len(_xdmf_listed(tmp_path)) == s.frame_count
        assert not [p for p in os.listdir(tmp_path / "frames") if p.startswith(".")], "temporary files left"
        counts.append(s.frame_count)
    assert len(counts) >= 8 and counts[-1] > 0
    print("frames kept after each kill:", counts)


KILL_AT_CHILD = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import h5py
    from filament.output.xdmf import XdmfFrameSeries
    from filament.output.vtk_synthetic import synthetic_frame
    run, where, nth = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    seen = [0]
    def hit(name):
        if name == where:
            seen[0] += 1
            if seen[0] == nth:
                os.kill(os.getpid(), signal.SIGKILL)
    real_replace, real_close = os.replace, h5py.File.close
    def replace(src, dst):
        kind = "index" if str(dst).endswith(".xdmf") else "file"
        hit(f"before {kind} rename")
        real_replace(src, dst)
        hit(f"after {kind} rename")
    def close(self):
        hit("inside h5 close")
        real_close(self)
    os.replace, h5py.File.close = replace, close
    s = XdmfFrameSeries(run, fsync=False)
    pts, pd, sk, fd = synthetic_frame(200, 0.5)
    for k in range(1000):
        t = 1e-3 * k
        pd["tension"][0] = t
        s.write(t, pts, pd, skeins=sk, field_data=fd)
        if k % 3 == 2:
            s.flush()
            print(f"checkpoint {t!r}", flush=True)
""")


@pytest.mark.parametrize("where", ["inside h5 close", "before file rename", "after file rename",
                                   "before index rename"])
@pytest.mark.parametrize("nth", [1, 2, 5, 6])
def test_xdmf_sigkill_while_a_file_is_closed_or_the_index_written(tmp_path, where, nth):
    """SIGKILL at fixed moments of closing a frame file (inside HDF5's close, before and
    after the rename that gives it its name) and of rewriting the index (before its
    rename): the closed files hold every frame up to the last checkpoint, whole, and a
    resume from it keeps exactly those."""
    pytest.importorskip("h5py")
    from filament.output.xdmf import XdmfFrameSeries

    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.run([sys.executable, "-c", KILL_AT_CHILD, str(tmp_path), where, str(nth)],
                           env=env, capture_output=True, text=True)
    assert child.returncode == -signal.SIGKILL, child.stderr
    checkpoints = [float(x.split()[1]) for x in child.stdout.splitlines()]
    if checkpoints:
        _check_closed_files(tmp_path, 200, checkpoints[-1])
    resume = checkpoints[-1] if checkpoints else 0.0
    s = XdmfFrameSeries(tmp_path, resume_at=resume, fsync=False)
    assert s.times == [1e-3 * k for k in range(round(resume / 1e-3) + 1)][:len(s.times)]
    if checkpoints:
        assert len(s.times) == round(resume / 1e-3) + 1, "frames lost"
    s.close()
    _check_xdmf(tmp_path, 200)
    assert len(_xdmf_listed(tmp_path)) == s.frame_count
    assert not [p for p in os.listdir(tmp_path / "frames") if p.startswith(".")], "temporary files left"


SINGLE_FILE_CHILD = textwrap.dedent("""
    import os, signal, sys
    import h5py, numpy as np
    from filament.output.vtk_synthetic import synthetic_frame
    run, libver, kill = sys.argv[1], sys.argv[2], sys.argv[3] == "kill"
    with open(os.path.join(run, "frames.xdmf"), "w") as fh:
        fh.write('<?xml version="1.0"?><Xdmf Version="3.0"><Domain/></Xdmf>')
    h5 = h5py.File(os.path.join(run, "frames.h5"), "w", libver=libver)
    pts, pd, sk, fd = synthetic_frame(50, 0.5)
    h5["topology/line_50"] = np.column_stack([np.arange(49), np.arange(1, 50)])
    for k in range(7):
        t, key = 1e-3 * k, f"{k:06d}"
        pd["tension"][0] = t
        skeins = {"points": np.array([s["center"] for s in sk]), "radius": np.array([s["radius"] for s in sk])}
        for part, arrays in (("skeins", skeins), ("thread", {"points": pts, **pd})):
            g = h5.require_group(part).create_group(key, track_order=True)
            for name, a in arrays.items():
                g[name] = a
            g.attrs["t"] = t
            g.attrs["field_names"] = ["TimeValue", *fd]
            g.attrs["field_values"] = np.array([t, *fd.values()])
        h5["skeins"][key].attrs["skein_names"] = [s["name"] for s in sk]
        h5["thread"][key].attrs["complete"] = True
    h5.flush()
    if kill:
        os.kill(os.getpid(), signal.SIGKILL)
    h5.close()
""")


def _single_file_run(run: Path, libver: str, kill: bool) -> None:
    """A run of the single-file layout: 7 frames in one frames.h5; killed (SIGKILL) while
    the file is open for writing, or closed."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.run([sys.executable, "-c", SINGLE_FILE_CHILD, str(run), libver,
                            "kill" if kill else "close"], env=env)
    assert child.returncode == (-signal.SIGKILL if kill else 0)


def test_a_single_file_xdmf_run_is_read(tmp_path):
    """A run whose frames are all in one frames.h5 loads, frame by frame."""
    pytest.importorskip("h5py")
    import filament

    _single_file_run(tmp_path, "v108", kill=False)
    run = filament.load_run(tmp_path)
    assert run.frames.format == "xdmf"
    np.testing.assert_array_equal(run.times, [1e-3 * k for k in range(7)])
    frame = run.frames[3]
    assert frame["thread"].n_points == 50 and frame["thread"].point_data["tension"][0] == 3e-3
    assert frame["skeins"].n_points == 2


def test_a_killed_single_file_xdmf_run_resumes_into_frame_files(tmp_path):
    """A frames.h5 of HDF5's newer format killed while open for writing (it carries the
    "open for writing" flag): a resume repairs it, copies its frames up to the checkpoint
    into frames/frames-000000.h5, removes it, and the series goes on in new files."""
    h5py = pytest.importorskip("h5py")
    from filament.output.xdmf import XdmfFrameSeries

    _single_file_run(tmp_path, "latest", kill=True)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(tmp_path / "frames.h5", "r")
    s = XdmfFrameSeries(tmp_path, resume_at=4e-3, fsync=False)
    assert s.times == [1e-3 * k for k in range(5)]
    assert not (tmp_path / "frames.h5").exists()
    assert sorted(os.listdir(tmp_path / "frames")) == ["frames-000000.h5"]
    s.close()
    _check_closed_files(tmp_path, 50, 4e-3)
    assert len(_xdmf_listed(tmp_path)) == 5
    s = XdmfFrameSeries(tmp_path, resume_at=4e-3, fsync=False)
    pts = np.zeros((50, 3))
    s.write(5e-3, pts, {"tension": np.full(50, 5e-3)})
    s.close()
    assert sorted(os.listdir(tmp_path / "frames")) == ["frames-000000.h5", "frames-000005.h5"]
    _check_closed_files(tmp_path, 50, 5e-3)
