"""Crash-safe runs and resume: SIGKILL at several moments, then --resume.

A killed run must leave every frame listed in frames.pvd readable, and
``filament run --resume`` must then give exactly (bit for bit) the history and the
times of an uninterrupted run.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenarios" / "paper" / "pinned_thread.toml"
# long enough (~2 s) to be killed mid-run; checkpoints every 5 ms of simulated time
SETTINGS = ["--model", "filament", "--set", "numerics.nodes=64", "--set", "numerics.dt=2e-5",
            "--set", "output.every=2e-3", "--set", "numerics.checkpoint_every=5e-3",
            "--set", "thread.bending_modulus=1e-18", "--set", "thread.angle=0.05"]


def _cmd(out, *extra):
    return [sys.executable, "-m", "filament.cli", "run", str(SCENE), "--out", str(out),
            "--quiet", *SETTINGS, *extra]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    subprocess.run(_cmd(out), check=True, env=_env(), cwd=ROOT)
    return out


def _listed_frames(run: Path) -> list[Path]:
    root = ET.parse(run / "frames.pvd").getroot()
    return [run / ds.get("file") for ds in root.iter("DataSet")]


def test_refuses_to_overwrite_an_existing_run(reference, tmp_path):
    """An existing run directory is never overwritten silently: exit 2 and one line."""
    p = subprocess.run(_cmd(reference), env=_env(), cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "--resume" in p.stderr and "--force" in p.stderr


@pytest.mark.parametrize("delay", [0.3, 1.0, 1.2, 1.4, 1.7])
def test_sigkill_then_resume_gives_the_uninterrupted_result(reference, tmp_path, delay):
    """Kill -9 after ``delay`` seconds (start-up included): every frame listed in
    frames.pvd is readable; then --resume reproduces history.csv byte for byte and
    t50/t_dep exactly."""
    import pyvista as pv

    out = tmp_path / "run"
    proc = subprocess.Popen(_cmd(out), env=_env(), cwd=ROOT)
    time.sleep(delay)
    killed = proc.poll() is None
    if killed:
        proc.send_signal(signal.SIGKILL)
    proc.wait()
    if (out / "frames.pvd").exists():
        for f in _listed_frames(out):
            mesh = pv.read(f)  # raises on a damaged file
            if f.name.startswith("thread_"):
                assert mesh.n_points == 64  # skein parts are empty once depleted

    if (out / "summary.json").exists():
        # the kill came after the run had finished writing (summary.json is written
        # last and atomically): it must be complete
        assert json.loads((out / "summary.json").read_text())["steps"] > 0
    if not (out / "checkpoints").is_dir() or not any((out / "checkpoints").glob("*.npz")):
        # killed before the first checkpoint: resuming is refused cleanly
        p = subprocess.run(_cmd(out, "--resume"), env=_env(), cwd=ROOT, capture_output=True, text=True)
        assert p.returncode == 2 and "checkpoint" in p.stderr
        return
    subprocess.run(_cmd(out, "--resume"), check=True, env=_env(), cwd=ROOT)
    assert (out / "history.csv").read_bytes() == (reference / "history.csv").read_bytes()
    got = json.loads((out / "summary.json").read_text())
    ref = json.loads((reference / "summary.json").read_text())
    for key in ("t50", "t_dep", "L_final", "steps", "max_length_error"):
        assert got[key] == ref[key], key
    times = [float(ds.get("timestep")) for ds in ET.parse(out / "frames.pvd").getroot().iter("DataSet")]
    ref_times = [float(ds.get("timestep")) for ds in ET.parse(reference / "frames.pvd").getroot().iter("DataSet")]
    assert times == ref_times
    for f in _listed_frames(out):
        assert f.exists()


# a run killed (SIGKILL, from inside) after frame 3 past its second checkpoint
KILL_AFTER_CHECKPOINT = """
import os, signal, sys
import filament.output.checkpoint as C
import filament.output.xdmf as X
from filament.cli import main
seen = {"checkpoints": 0, "frames": 0}
save, write = C.save_checkpoint, X.XdmfFrameSeries.write
def save_counting(*a, **kw):
    path = save(*a, **kw)
    seen["checkpoints"] += 1
    return path
def write_then_die(self, *a, **kw):
    out = write(self, *a, **kw)
    if seen["checkpoints"] >= 2:
        seen["frames"] += 1
        if seen["frames"] == 3:
            os.kill(os.getpid(), signal.SIGKILL)
    return out
C.save_checkpoint, X.XdmfFrameSeries.write = save_counting, write_then_die
sys.exit(main(sys.argv[1:]))
"""


def test_xdmf_run_killed_after_a_checkpoint_resumes_every_frame(tmp_path):
    """output.format = "xdmf": a run killed between checkpoints keeps, on --resume, every
    frame up to its checkpoint (its closed frame files are kept) and ends with the frames,
    history and results of the uninterrupted run."""
    h5py = pytest.importorskip("h5py")
    xdmf = ["--set", "output.format=xdmf"]
    ref = tmp_path / "ref"
    subprocess.run(_cmd(ref, *xdmf), check=True, env=_env(), cwd=ROOT)
    out = tmp_path / "run"
    argv = _cmd(out, *xdmf)[3:]  # after "python -m filament.cli"
    p = subprocess.run([sys.executable, "-c", KILL_AFTER_CHECKPOINT, *argv], env=_env(), cwd=ROOT)
    assert p.returncode == -signal.SIGKILL
    from filament.output.xdmf import frame_files, stored_frames

    # what the kill left: closed files that open, one left under its temporary name
    before = {k: t for _, k, t in stored_frames(out)}
    assert [p.name for p in (out / "frames").iterdir() if p.name.startswith(".")], "no file was being written"
    p = subprocess.run(_cmd(out, *xdmf, "--resume"), env=_env(), cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "new frame series" not in p.stderr, p.stderr
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    got = json.loads((out / "summary.json").read_text())
    want = json.loads((ref / "summary.json").read_text())
    for key in ("t50", "t_dep", "L_final", "steps", "events", "stop_reason"):
        assert got[key] == want[key], key
    # the same files, each with the same frames: the resumed run began its files where the
    # uninterrupted one did
    assert [p.name for p in frame_files(out)] == [p.name for p in frame_files(ref)]
    assert sorted(os.listdir(out / "frames")) == sorted(os.listdir(ref / "frames"))
    for pa, pb in zip(frame_files(out), frame_files(ref)):
        with h5py.File(pa, "r") as a, h5py.File(pb, "r") as b:
            assert sorted(a["thread"]) == sorted(b["thread"])
            for k in b["thread"]:
                assert a["thread"][k].attrs["t"] == b["thread"][k].attrs["t"]
                for name in b["thread"][k]:
                    assert (a["thread"][k][name][()] == b["thread"][k][name][()]).all(), (k, name)
    assert (out / "frames.xdmf").read_text() == (ref / "frames.xdmf").read_text()
    # the resumed series kept the frames written before the kill up to the checkpoint
    assert len(before) > 3
