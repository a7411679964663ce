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


def _xdmf_listed(run: Path) -> list[str]:
    """The thread frames frames.xdmf lists: their HDF5 group paths."""
    import xml.etree.ElementTree as ET

    root = ET.parse(run / "frames.xdmf").getroot()
    thread = [g for g in root.iter("Grid") if g.get("Name") == "thread" and g.get("GridType") == "Collection"]
    return [grid.find("Geometry/DataItem").text.split(":", 1)[1].rsplit("/", 1)[0]
            for grid in thread[0].findall("Grid")]


def _check_xdmf(run: Path, n: int) -> None:
    """Every frame the index lists is complete in frames.h5, read by h5py."""
    import h5py

    with h5py.File(run / "frames.h5", "r") as h5:
        for path in _xdmf_listed(run):
            g = h5[path]
            assert g["points"].shape == (n, 3)
            assert g["tension"][0] == g.attrs["t"]
            assert g.attrs["complete"]


def test_xdmf_sigkill_at_random_moments_then_resume(tmp_path):
    """SIGKILL while frames are written to frames.h5 (inside HDF5 writes and flushes
    too): a resume from the last checkpoint (or an earlier one) opens the killed file and
    keeps every frame up to it, only later ones are dropped, and the index then lists
    exactly those, each whole."""
    pytest.importorskip("h5py")
    from filament.output.xdmf import XdmfFrameSeries

    rng = random.Random(20260611)
    n = 2000
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    resume = None
    counts = []
    for kill in range(6):
        args = [sys.executable, "-c", XDMF_CHILD, str(tmp_path), str(n)]
        if resume is not None:
            args.append(repr(resume))
        child = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.05, 0.6))
        child.send_signal(signal.SIGKILL)
        child.wait()
        assert child.returncode == -signal.SIGKILL
        checkpoints = [float(x.split()[1]) for x in child.stdout.read().splitlines() if x.startswith("checkpoint")]
        if not checkpoints:  # killed before this part's first checkpoint: resume as before
            continue
        # every frame up to the checkpoint is kept by a resume from it, and listed
        resume = checkpoints[-1] if kill % 2 == 0 or len(checkpoints) < 2 else checkpoints[len(checkpoints) // 2]
        s = XdmfFrameSeries(tmp_path, resume_at=resume, fsync=False)
        assert s.times == [1e-3 * k for k in range(round(resume / 1e-3) + 1)], "frames lost"
        s.close()
        _check_xdmf(tmp_path, n)
        assert len(_xdmf_listed(tmp_path)) == s.frame_count
        counts.append(s.frame_count)
    assert counts and counts[-1] > 0
    print("frames kept after each kill:", counts)


OLD_FORMAT_CHILD = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import filament.output.xdmf as X
    from filament.output.vtk_synthetic import synthetic_frame
    X._LIBVER = "latest"   # the format earlier versions wrote: it flags an open file
    s = X.XdmfFrameSeries(Path(sys.argv[1]), fsync=False)
    pts, pd, sk, fd = synthetic_frame(50, 0.5)
    for k in range(7):
        pd["tension"][0] = 1e-3 * k
        s.write(1e-3 * k, pts, pd, skeins=sk, field_data=fd)
    s.flush()
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_xdmf_resume_opens_a_killed_file_of_the_newer_format(tmp_path):
    """A frames.h5 of HDF5's newer format, killed while open for writing (as earlier
    versions left it), is opened by a resume and keeps its frames."""
    h5py = pytest.importorskip("h5py")
    from filament.output.xdmf import XdmfFrameSeries

    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.run([sys.executable, "-c", OLD_FORMAT_CHILD, str(tmp_path)], env=env)
    assert child.returncode == -signal.SIGKILL
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(tmp_path / "frames.h5", "r")
    s = XdmfFrameSeries(tmp_path, resume_at=4e-3, fsync=False)
    assert s.times == [1e-3 * k for k in range(5)]
    s.close()
    _check_xdmf(tmp_path, 50)
    assert len(_xdmf_listed(tmp_path)) == 5
