"""Run records one can trust: the resolved scene, provenance, --resume checks, the run
lock, damaged checkpoints and full disks (docs/output.md).

Runs go through the CLI in-process (``filament.cli.main``) on a small full-model scene
(16 nodes, dt = 5e-4 s, ~450 steps, under a second once compiled) or the reduced model.
"""
from __future__ import annotations

import csv
import errno
import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "scenarios" / "paper" / "pinned_skein.toml"
SMALL = ["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4",
         "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.02", "--quiet"]


def run(capsys, *argv):
    code = main(["run", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def history(d: Path) -> list[list[str]]:
    with open(d / "history.csv", newline="") as fh:
        return list(csv.reader(fh))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", str(SCENE), "--out", str(d), *SMALL]) == 0
    return d


# ---- the resolved scene and provenance -----------------------------------------------
def test_run_folder_scene_reproduces_the_run(reference, tmp_path, capsys):
    """filament run DIR/scene.toml (no --set, no --model) gives the same summary."""
    code, _, err = run(capsys, reference / "scene.toml", "--out", tmp_path / "again", "--quiet")
    assert code == 0, err
    a, b = summary(reference), summary(tmp_path / "again")
    for k in ("t50", "t_dep", "L_final", "steps", "max_length_error", "model", "scene_hash"):
        assert a[k] == b[k], k
    assert history(reference) == history(tmp_path / "again")


def test_summary_records_provenance(reference):
    s = summary(reference)
    import numba
    import numpy

    import filament
    assert s["filament_version"] == filament.__version__
    assert s["numpy_version"] == numpy.__version__ and s["numba_version"] == numba.__version__
    assert s["python_version"].count(".") == 2
    assert s["command"].startswith("filament run ") and "numerics.nodes=16" in s["command"]
    assert s["started_utc"].endswith("+00:00")
    assert s["scene_hash"].startswith("sha256:") and len(s["scene_hash"]) == 7 + 64
    assert not (reference / "scene.json").exists()
    text = (reference / "scene.toml").read_text()
    assert 'model = "filament"' in text and "nodes = 16" in text and 'integrator = "bdf2"' in text


# ---- --resume compares the scene --------------------------------------------------------
@pytest.mark.parametrize("extra, key", [
    ([], "model"),  # the scene says reduced; the run was --model filament
    (["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4",
      "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.02",
      "--set", "head.peel.force_ratio=50"], "head.peel.force_ratio"),
])
def test_resume_refuses_a_different_scene(reference, capsys, extra, key):
    before = (reference / "summary.json").read_bytes(), (reference / "history.csv").read_bytes()
    code, out, err = run(capsys, SCENE, "--out", reference, "--resume", "--quiet", *extra)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: --resume differs from the run in ")
    assert f": {key} is " in err
    assert ((reference / "summary.json").read_bytes(), (reference / "history.csv").read_bytes()) == before


def test_resume_of_the_same_scene_is_accepted(reference, capsys):
    code, _, err = run(capsys, reference / "scene.toml", "--out", reference, "--resume", "--quiet")
    assert code == 0, err
    assert summary(reference)["resumed"] is True


# ---- the run lock -----------------------------------------------------------------------
def test_a_second_run_into_a_held_folder_is_refused(tmp_path, capsys):
    from filament.output.records import RunLock

    d = tmp_path / "busy"
    d.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from filament.output.records import RunLock; "
        f"l = RunLock({str(d)!r}); l.acquire(); print('held', flush=True); time.sleep(60)")],
        stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(REPO)))
    try:
        assert holder.stdout.readline().strip() == "held"
        for extra in ([], ["--force"]):
            code, out, err = run(capsys, SCENE, "--out", d, "--quiet", *extra)
            assert code == 2 and out == "" and err.count("\n") == 1, err
            assert f"pid {holder.pid} on host {socket.gethostname()}" in err
        assert not (d / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()
    # the killed holder's lock file is left behind; the kernel dropped its lock
    assert (d / RunLock.NAME).exists()
    code, _, err = run(capsys, SCENE, "--out", d, "--quiet")
    assert code == 0, err
    assert not (d / RunLock.NAME).exists()  # released at the end


def test_stale_lock_does_not_block_resume(reference, tmp_path, capsys):
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(reference, d)
    (d / "run.lock").write_text("pid 999999\nhost elsewhere\nstarted 2020-01-01T00:00:00+00:00\n")
    code, _, err = run(capsys, d / "scene.toml", "--out", d, "--resume", "--quiet")
    assert code == 0, err


# ---- damaged checkpoints ----------------------------------------------------------------
def _interrupted_copy(reference, d):
    """A run folder as if killed after its first two checkpoints (t = 0.02, 0.04 s)."""
    import shutil

    shutil.copytree(reference, d)
    (d / "summary.json").unlink()
    ck = sorted((d / "checkpoints").glob("*.npz"))
    return ck


def test_truncated_newest_checkpoint_falls_back_to_the_older(reference, tmp_path, capsys):
    d = tmp_path / "damaged"
    ck = _interrupted_copy(reference, d)
    assert len(ck) == 2
    data = ck[-1].read_bytes()
    ck[-1].write_bytes(data[:100])
    code, _, err = run(capsys, d / "scene.toml", "--out", d, "--resume", "--quiet")
    assert code == 0
    assert err.count("\n") == 1 and err.startswith(f"resume: skipped damaged checkpoint {ck[-1].name}")
    assert f"resuming from {ck[0].name}" in err
    a, b = summary(reference), summary(d)
    assert (a["t50"], a["t_dep"], a["steps"], a["L_final"]) == (b["t50"], b["t_dep"], b["steps"], b["L_final"])
    assert history(reference) == history(d)


def test_altered_checkpoint_fails_its_checksum(reference, tmp_path):
    """A bit flipped inside an array (the zip still reads) is caught by the sha256."""
    import numpy as np

    from filament.output.checkpoint import find_checkpoint
    d = tmp_path / "flipped"
    ck = _interrupted_copy(reference, d)
    with np.load(ck[-1]) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["X"] = arrays["X"].copy()
    arrays["X"].flat[3] += 1e-9
    np.savez(ck[-1], **arrays)
    path, _, _, bad = find_checkpoint(d / "checkpoints")
    assert path == ck[0] and bad == [(ck[-1], "checksum mismatch")]


def test_no_valid_checkpoint_is_one_line_exit_2(reference, tmp_path, capsys):
    d = tmp_path / "ruined"
    for p in _interrupted_copy(reference, d):
        p.write_bytes(p.read_bytes()[:100])
    code, out, err = run(capsys, d / "scene.toml", "--out", d, "--resume", "--quiet")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("error: --resume found no valid checkpoint in ") and "Traceback" not in err


# ---- a full disk -------------------------------------------------------------------------
class _FullFile:
    """An open file on a full disk: ``write`` raises ENOSPC without a file name, as a
    real ``write()`` does."""

    def __init__(self, fh):
        self.fh = fh

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name):
        return getattr(self.fh, name)


def test_disk_full_while_writing_a_frame(reference, tmp_path, capsys, monkeypatch):
    """ENOSPC from the write of the 13th frame's thread file: one line naming that file,
    exit 5, the rows so far in history.csv, an io_error summary; --resume once 'space is
    freed' ends as the reference."""
    from filament.output import vtk

    calls = {"n": 0}

    def full_disk(path, mode="r", *a, **k):
        fh = open(path, mode, *a, **k)
        if "w" in mode and Path(path).name.startswith(".thread_"):
            calls["n"] += 1
            if calls["n"] > 12:
                return _FullFile(fh)
        return fh

    monkeypatch.setattr(vtk, "open", full_disk, raising=False)   # vtk's own open() only
    d = tmp_path / "full"
    code, out, err = run(capsys, SCENE, "--out", d, *SMALL)
    assert code == 5 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("error: could not write frames/thread_000012.vtp (No space left on device) in "), err
    assert not [q for q in d.rglob("*") if ".tmp" in q.name]
    assert "at simulated time t = 0.06 s" in err
    assert "last checkpoint: checkpoint_0000000080.npz (t = 0.04 s)" in err and "--resume" in err
    s = summary(d)
    assert s["status"] == "io_error" and s["exit_status"] == 5 and s["t_failed"] == pytest.approx(0.06)
    rows = history(d)
    assert len(rows) - 1 == 13 and float(rows[-1][0]) == pytest.approx(0.06)  # t = 0 ... 0.06
    assert rows == history(reference)[:len(rows)]

    monkeypatch.delattr(vtk, "open")
    code, _, err = run(capsys, d / "scene.toml", "--out", d, "--resume", "--quiet")
    assert code == 0, err
    a, b = summary(reference), summary(d)
    assert (a["t50"], a["t_dep"], a["steps"], a["L_final"]) == (b["t50"], b["t_dep"], b["steps"], b["L_final"])
    assert history(reference) == history(d)


def test_disk_full_in_the_reduced_model(tmp_path, capsys, monkeypatch):
    from filament.output import records

    def full_disk(path, mode="r", *a, **k):
        fh = open(path, mode, *a, **k)
        return _FullFile(fh) if "w" in mode and Path(path).name == "history.csv" else fh

    monkeypatch.setattr(records, "open", full_disk, raising=False)   # records' own open() only
    code, out, err = run(capsys, SCENE, "--out", tmp_path / "r", "--quiet")
    assert code == 5 and err.count("\n") == 1
    assert err.startswith("error: could not write history.csv (No space left on device) in "), err
    assert "last checkpoint: none" in err
    assert summary(tmp_path / "r")["status"] == "io_error"


def _can_mount() -> bool:
    return sys.platform.startswith("linux") and hasattr(os, "geteuid") and os.geteuid() == 0


@pytest.mark.skipif(not _can_mount(), reason="mounting a tmpfs needs root")
def test_disk_full_on_a_small_tmpfs(reference, tmp_path, capsys):
    """A real full disk: 300 kB tmpfs (the run writes ~1.3 MB of frames)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("mount refused")
    try:
        d = mnt / "run"
        code, out, err = run(capsys, SCENE, "--out", d, *SMALL)
        assert code == 5 and err.count("\n") == 1 and "No space left on device" in err, err
        assert re.match(r"error: could not write [^ ]+\.(vtp|pvd|npz|csv|json) \(", err), err   # a file
        rows = history(d)
        assert len(rows) > 2 and rows == history(reference)[:len(rows)]
        assert "last checkpoint: checkpoint_" in err
        # free space: drop the frames written so far (the checkpoints stay), then resume
        # without frames is a different scene, so instead move the run to a roomy folder
        import shutil
        roomy = tmp_path / "roomy"
        shutil.copytree(d, roomy)
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
    code, _, err = run(capsys, roomy / "scene.toml", "--out", roomy, "--resume", "--quiet")
    assert code == 0, err
    assert summary(roomy)["t50"] == summary(reference)["t50"]
    assert history(roomy) == history(reference)


@pytest.mark.skipif(not _can_mount(), reason="mounting a tmpfs needs root")
@pytest.mark.parametrize("size", ["100k", "200k", "400k", "700k"])
def test_an_xdmf_run_on_a_small_tmpfs(tmp_path, capsys, size):
    """A real full disk under XDMF frames (HDF5 crashes the process once a write of its own
    fails): exit 5 and one line, no traceback, no temporary file left, an io_error summary;
    the run moved to a roomy folder resumes to the uninterrupted run's history and frames."""
    import shutil

    from filament.output.xdmf import stored_frames

    xdmf = [*SMALL, "--set", "output.format=xdmf"]
    ref = tmp_path / "ref"
    assert main(["run", str(SCENE), "--out", str(ref), *xdmf]) == 0
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("mount refused")
    try:
        d = mnt / "run"
        p = subprocess.run([sys.executable, "-m", "filament.cli", "run", str(SCENE), "--out", str(d),
                            *xdmf], env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True,
                           text=True, timeout=300)
        err = p.stderr
        assert p.returncode == 5 and err.count("\n") == 1 and "Traceback" not in err, (p.returncode, err)
        # names the file: a frame file or the index
        assert re.match(r"error: could not write (frames/frames-\d{6}\.h5|frames\.xdmf) "
                        r"\(No space left on device\) in ", err), err
        assert not [q for q in d.rglob("*") if ".tmp" in q.name]
        s = summary(d)
        assert s["status"] == "io_error" and s["exit_status"] == 5
        rows = history(d)
        assert len(rows) > 1 and rows == history(ref)[:len(rows)]
        resumable = "last checkpoint: checkpoint_" in err
        if resumable:
            name = err.split("last checkpoint: ")[1].split(" ")[0]
            assert (d / "checkpoints" / name).is_file(), err
        else:
            assert "last checkpoint: none" in err and "--force" in err, err
        roomy = tmp_path / "roomy"
        shutil.copytree(d, roomy)
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
    if not resumable:
        return
    code, _, err = run(capsys, roomy / "scene.toml", "--out", roomy, "--resume", "--quiet")
    assert code == 0, err
    assert summary(roomy)["t50"] == summary(ref)["t50"]
    assert history(roomy) == history(ref)
    assert [t for _, _, t in stored_frames(roomy)] == [t for _, _, t in stored_frames(ref)]


def _straddling_series(run: Path, n: int = 2000) -> bytes:
    """An XDMF series of 3 frames of ``n`` points (t = 0, 0.5, 1 s) whose frames 1 and 2
    are in one file, frames/frames-000001.h5, which a resume from t = 0.5 s copies (its
    frame 1 into a new file); returns that file's bytes."""
    from filament.output.series import open_frame_series
    from filament.output.vtk_synthetic import synthetic_frame

    series = open_frame_series(run, "xdmf", fsync=False)
    for t in (0.0, 0.5, 1.0):
        pts, pd, sk, fd = synthetic_frame(n, t)
        series.write(t, pts, pd, skeins=sk, field_data=fd)
        if t == 0.0:
            series._index_at = 10 ** 9      # frames 1 and 2 in one file
    series.close()
    assert sorted(p.name for p in (run / "frames").iterdir()) == ["frames-000000.h5", "frames-000001.h5"]
    return (run / "frames" / "frames-000001.h5").read_bytes()


def _frame_files(run: Path) -> list[str]:
    return sorted(p.name for p in (run / "frames").iterdir())


def test_an_xdmf_resume_copies_a_file_only_with_room_for_its_frames(tmp_path, monkeypatch):
    """The copy a resume makes of a frame file that holds frames on both sides of its
    time is under the free-space check of every frame write: a disk with room for
    HDF5's metadata but not for 4 times the frame copied stops the resume with ENOSPC
    naming the file before HDF5 writes the frame, the file copied from unchanged and no
    copy left; with room, the resume keeps frames 0 and 1."""
    import types

    from filament.output import xdmf
    from filament.output.series import open_frame_series

    run = tmp_path / "run"
    cut = _straddling_series(run)
    real = os.statvfs
    nearly_full = types.SimpleNamespace(f_blocks=1 << 30, f_frsize=1, f_bavail=xdmf._ROOM + (64 << 10))
    monkeypatch.setattr(os, "statvfs", lambda p: nearly_full if str(p).startswith(str(run)) else real(p))
    with pytest.raises(OSError) as got:
        open_frame_series(run, "xdmf", resume_at=0.5, fsync=False)
    assert got.value.errno == errno.ENOSPC, got.value
    assert got.value.filename == str(run / "frames" / "frames-000001.h5"), got.value
    assert _frame_files(run) == ["frames-000000.h5", "frames-000001.h5"]     # no copy left
    assert (run / "frames" / "frames-000001.h5").read_bytes() == cut
    monkeypatch.setattr(os, "statvfs", real)
    open_frame_series(run, "xdmf", resume_at=0.5, fsync=False).close()
    assert [t for _, _, t in xdmf.stored_frames(run)] == [0.0, 0.5]


RESUME_CHILD = """
import json, sys
from filament.output.series import open_frame_series
try:
    open_frame_series(sys.argv[1], "xdmf", resume_at=0.5, fsync=False).close()
except OSError as exc:
    print(json.dumps([exc.errno, exc.filename]))
else:
    print(json.dumps(None))
"""


@pytest.mark.skipif(not _can_mount(), reason="mounting a tmpfs needs root")
def test_an_xdmf_resume_copy_on_a_full_tmpfs(tmp_path):
    """A real full disk (a tmpfs filled but 32 kB) under the resume's copy of a frame file
    that straddles its time, in a subprocess so that a crash shows: ENOSPC naming the
    file, the file copied from unchanged, no copy left."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("mount refused")
    try:
        run = mnt / "run"
        cut = _straddling_series(run)
        st = os.statvfs(mnt)
        (mnt / "filler").write_bytes(bytes(st.f_bavail * st.f_frsize - (32 << 10)))
        p = subprocess.run([sys.executable, "-c", RESUME_CHILD, str(run)], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONPATH=str(REPO)), timeout=300)
        assert p.returncode == 0 and "Traceback" not in p.stderr, (p.returncode, p.stderr[-3000:])
        code, name = json.loads(p.stdout)
        assert code == errno.ENOSPC and name == str(run / "frames" / "frames-000001.h5"), p.stdout
        assert _frame_files(run) == ["frames-000000.h5", "frames-000001.h5"]
        assert (run / "frames" / "frames-000001.h5").read_bytes() == cut
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_two_runs_started_into_one_folder(tmp_path):
    """The second of two concurrent `filament run`s into one folder: exit 2, one line naming
    the first one's pid and host; the first finishes normally."""
    import time

    out = tmp_path / "both"
    cmd = [sys.executable, "-m", "filament.cli", "run", str(SCENE), "--out", str(out), *SMALL,
           "--set", "run.t_end=3", "--set", "run.stop=t_end"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    first = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "run.lock").exists() or not (out / "run.lock").read_text():
            assert first.poll() is None and time.monotonic() < deadline, first.communicate()
            time.sleep(0.05)
        second = subprocess.run(cmd + ["--force"], env=env, capture_output=True, text=True, timeout=120)
        finished_first = first.poll() is not None
    finally:
        out_first, err_first = first.communicate(timeout=300)
    assert first.returncode == 0, err_first
    if finished_first:
        pytest.skip("the first run ended before the second started")
    assert second.returncode == 2 and second.stdout == ""
    assert second.stderr.count("\n") == 1
    assert f"is in use by another run (pid {first.pid} on host {socket.gethostname()}" in second.stderr
    assert summary(out)["steps"] == 6000
