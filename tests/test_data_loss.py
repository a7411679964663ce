"""Nothing a user or an earlier run wrote is lost, and nothing is mixed: one section
per promise of docs/output.md about run and result folders and ``--resume``.

Runs go through the CLI in-process (``filament.cli.main``) on small scenes: the reduced
model, or the full model at 16 nodes (under a second a run once the kernels are compiled).
"""
from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"
TWO_SKEINS = REPO / "scenarios" / "paper" / "two_skeins.toml"
COMB = REPO / "scenarios" / "multi" / "skein_comb.toml"
ENSEMBLE = REPO / "scenarios" / "ensemble" / "free_skein_force_ratio.toml"
SMALL = ["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4",
         "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.02", "--quiet"]


def run(capsys, *argv):
    code = main([*map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err


def snapshot(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (relative name -> bytes), the run lock left out."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != "run.lock"}


def summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def _pvd(d: Path) -> list[dict]:
    from filament.output.vtk import read_pvd

    return read_pvd(d / "frames.pvd")


# ---- filament run --force -------------------------------------------------------------
def _foreign_folder(d: Path) -> dict[str, bytes]:
    """A folder no filament run wrote, holding names a run also uses."""
    (d / "frames").mkdir(parents=True)
    (d / "checkpoints").mkdir()
    (d / "frames" / "wedding.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42 not a frame")
    (d / "checkpoints" / "model.pt").write_bytes(b"weights")
    (d / "run.log").write_text("my own log\n")
    (d / "scene.toml").write_text("# my scene, with my comments\n" + PINNED.read_text())
    return snapshot(d)


@pytest.mark.parametrize("extra", [[], ["--force"]], ids=["plain", "force"])
def test_run_refuses_a_folder_no_run_wrote(tmp_path, capsys, extra):
    d = tmp_path / "mine"
    before = _foreign_folder(d)
    code, out, err = run(capsys, "run", PINNED, "--out", d, "--quiet", *extra)
    assert code == 2 and out == "" and one_line(err), err
    assert "--out" in err and "run folder" in err, err
    assert snapshot(d) == before  # nothing deleted, nothing replaced, nothing added
    assert not (d / "summary.json").exists()


def test_run_force_removes_only_what_the_run_wrote(tmp_path, capsys):
    d = tmp_path / "run"
    code, _, err = run(capsys, "run", PINNED, "--out", d, *SMALL)
    assert code == 0, err
    # the user adds files beside the run's, and a stale frame of a longer run is there
    (d / "notes.txt").write_text("keep me")
    (d / "frames" / "wedding.mp4").write_bytes(b"keep me too")
    (d / "checkpoints" / "model.pt").write_bytes(b"and me")
    (d / "frames" / "thread_009999.vtp").write_bytes(b"a frame no run of this scene writes")
    mine = {k: v for k, v in snapshot(d).items()
            if k in ("notes.txt", "frames/wedding.mp4", "checkpoints/model.pt")}
    code, _, err = run(capsys, "run", PINNED, "--out", d, "--force", *SMALL,
                       "--set", "thread.length=1.1e-4")
    assert code == 0, err
    after = snapshot(d)
    assert {k: after.get(k) for k in mine} == mine
    assert not (d / "frames" / "thread_009999.vtp").exists()
    listed = [Path(e["file"]).name for e in _pvd(d)]
    assert listed and sorted(p.name for p in (d / "frames").iterdir()) == sorted(listed + ["wedding.mp4"])
    assert tomllib.loads((d / "scene.toml").read_text())["thread"]["length"] == 1.1e-4  # the new run's


def test_run_force_removes_the_xdmf_frame_files_and_keeps_the_users(tmp_path, capsys):
    """An XDMF run replaced by a .vtp run with --force: its index and HDF5 frame files go
    (also one a kill left under its temporary name), an HDF5 file of the user's stays."""
    d = tmp_path / "run"
    code, _, err = run(capsys, "run", PINNED, "--out", d, *SMALL, "--set", "output.format=xdmf")
    assert code == 0, err
    ours = sorted(p.name for p in (d / "frames").iterdir())
    assert ours and all(n.startswith("frames-") and n.endswith(".h5") for n in ours), ours
    (d / "frames" / ".frames-009999.h5.tmp4242").write_bytes(b"a file a kill left")
    (d / "frames" / "mine.h5").write_bytes(b"keep me")
    code, _, err = run(capsys, "run", PINNED, "--out", d, "--force", *SMALL)
    assert code == 0, err
    assert not (d / "frames.xdmf").exists()
    names = sorted(p.name for p in (d / "frames").iterdir())
    assert "mine.h5" in names and not [n for n in names if n.startswith(("frames-", ".frames-"))], names
    assert sorted(Path(e["file"]).name for e in _pvd(d)) == sorted(n for n in names if n != "mine.h5")


def test_study_force_keeps_files_the_user_added(tmp_path, capsys):
    out = tmp_path / "ens"
    argv = ["ensemble", ENSEMBLE, "--out", out, "--members", "2", "--quiet"]
    code, _, err = run(capsys, *argv)
    assert code == 0, err
    (out / "notes.txt").write_text("keep me")
    (out / "mine").mkdir()
    (out / "mine" / "plot.png").write_bytes(b"keep me too")
    code, _, err = run(capsys, *argv, "--force", "--seed", "3")
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "keep me"
    assert (out / "mine" / "plot.png").read_bytes() == b"keep me too"
    assert json.loads((out / "ensemble.json").read_text())["seed"] == 3


# ---- ensemble folders: the lock and the advice ------------------------------------------
def test_ensemble_folder_is_locked_while_an_ensemble_writes(tmp_path, capsys, monkeypatch):
    """While an ensemble runs, another ensemble into its folder (--force, another seed,
    --resume) is refused with exit 2 and one line naming the holder, and the running
    one's results are those of its own seed alone."""
    import os
    import socket

    import filament.studies.ensemble as ens

    out = tmp_path / "ens"
    argv = ["ensemble", str(ENSEMBLE), "--out", str(out), "--members", "4", "--batch", "1",
            "--quiet"]
    inner: list[tuple[list[str], int, str]] = []
    real_batch = ens.run_batch
    intruded = []

    def batch_then_intrude(*a, **kw):
        rows = real_batch(*a, **kw)
        if not intruded:  # once, while the first ensemble holds the folder
            intruded.append(True)
            for extra in (["--force"], ["--seed", "2", "--force"], ["--seed", "2"], ["--resume"]):
                code = main(argv + extra)
                inner.append((extra, code, capsys.readouterr().err))
        return rows

    monkeypatch.setattr(ens, "run_batch", batch_then_intrude)
    assert main(argv) == 0
    monkeypatch.setattr(ens, "run_batch", real_batch)
    assert len(inner) == 4
    for extra, code, err in inner:
        assert code == 2 and one_line(err), (extra, err)
        assert f"pid {os.getpid()} on host {socket.gethostname()}" in err, (extra, err)
    capsys.readouterr()
    ref = tmp_path / "ref"
    assert main(argv[:3] + [str(ref)] + argv[4:]) == 0
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    lines = [json.loads(x) for x in (out / "members.jsonl").read_text().splitlines()]
    ref_lines = [json.loads(x) for x in (ref / "members.jsonl").read_text().splitlines()]
    assert sorted(r["member"] for r in lines) == [0, 1, 2, 3]  # nobody ran twice
    assert drop(sorted(lines, key=lambda r: r["member"])) == drop(sorted(ref_lines, key=lambda r: r["member"]))
    assert json.loads((out / "ensemble.json").read_text())["seed"] == 1
    assert not (out / "run.lock").exists()  # released at the end


def test_existing_ensemble_advice_names_resume_first(tmp_path, capsys):
    """An ensemble folder (finished or killed) is refused pointing at --resume before
    --force, and --resume then continues it."""
    out = tmp_path / "ens"
    argv = ["ensemble", ENSEMBLE, "--out", out, "--members", "3", "--quiet"]
    code, _, err = run(capsys, *argv)
    assert code == 0, err
    for name in ("ensemble.csv", "ensemble.json"):  # as a kill before the end leaves it
        (out / name).unlink()
    code, _, err = run(capsys, *argv)
    assert code == 2 and one_line(err), err
    assert "--resume" in err, err
    if "--force" in err:
        assert err.index("--resume") < err.index("--force"), err
    code, _, err = run(capsys, *argv, "--resume")
    assert code == 0, err
    assert (out / "ensemble.csv").is_file()


# ---- --resume without frames.pvd ----------------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", str(PINNED), "--out", str(d), *SMALL]) == 0
    return d


def _killed_copy(reference: Path, d: Path) -> None:
    """The reference as if killed after its last-but-one checkpoint."""
    shutil.copytree(reference, d)
    (d / "summary.json").unlink()
    sorted((d / "checkpoints").glob("*.npz"))[-1].unlink()


def test_resume_without_frames_pvd_rebuilds_it(reference, tmp_path, capsys):
    d = tmp_path / "run"
    _killed_copy(reference, d)
    (d / "frames.pvd").unlink()
    code, _, err = run(capsys, "run", PINNED, "--out", d, "--resume", *SMALL)
    assert code == 0, err
    assert _pvd(d) == _pvd(reference)
    for e in _pvd(d):
        assert (d / e["file"]).read_bytes() == (reference / e["file"]).read_bytes()
    assert sorted(p.name for p in (d / "frames").iterdir()) == \
        sorted(p.name for p in (reference / "frames").iterdir())
    assert "frames.pvd" in err and one_line(err), err  # it says what it did


def test_resume_of_several_threads_without_frames_pvd_rebuilds_it(tmp_path, capsys):
    argv = ["--set", "numerics.nodes=16", "--set", "run.t_end=0.02", "--set", "output.every=2e-3",
            "--set", "numerics.checkpoint_every=5e-3", "--quiet"]
    ref = tmp_path / "ref"
    code, _, err = run(capsys, "run", COMB, "--out", ref, *argv)
    assert code == 0, err
    d = tmp_path / "cut"
    _killed_copy(ref, d)
    (d / "frames.pvd").unlink()
    code, _, err = run(capsys, "run", COMB, "--out", d, "--resume", *argv)
    assert code == 0, err
    assert _pvd(d) == _pvd(ref)
    got = sorted(str(p.relative_to(d)) for p in (d / "frames").rglob("*"))
    assert got == sorted(str(p.relative_to(ref)) for p in (ref / "frames").rglob("*"))
    assert "frames.pvd" in err and one_line(err), err


# ---- --resume keeps the events -------------------------------------------------------------
def _events_reference(tmp_path, scene, argv):
    """A finished run, and the same run with checkpoints close enough together that the
    last-but-one falls between its last two events."""
    ref = tmp_path / "ref"
    assert main(["run", str(scene), "--out", str(ref), *argv]) == 0
    events = summary(ref)["events"]
    assert len(events) >= 2, events
    gap = events[-1]["t"] - events[-2]["t"]
    assert gap > 0, events
    return ref, events, gap


def _same_results(got: dict, ref: dict) -> None:
    for key in ("events", "stop_reason", "status", "t_dep", "t50", "L_final", "steps", "depleted"):
        assert got[key] == ref[key], key


def test_resume_keeps_the_events_of_one_thread(tmp_path, capsys):
    # the tail skein smaller than the head's: the two deplete at different times
    argv = ["--model", "filament", "--set", "numerics.nodes=16", "--set", "tail.radius=40e-6",
            "--set", "output.every=0.05", "--quiet"]
    ref, events, gap = _events_reference(tmp_path, TWO_SKEINS, argv)
    # resuming the finished run changes nothing
    done = tmp_path / "done"
    shutil.copytree(ref, done)
    (done / "summary.json").unlink()
    code, _, err = run(capsys, "run", TWO_SKEINS, "--out", done, "--resume", *argv)
    assert code == 0, err
    _same_results(summary(done), summary(ref))
    assert (done / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    # resuming from a checkpoint between the last two events keeps the earlier ones
    every = ["--set", f"numerics.checkpoint_every={gap / 3!r}"]
    full = tmp_path / "full"
    assert main(["run", str(TWO_SKEINS), "--out", str(full), *argv, *every]) == 0
    _same_results(summary(full), summary(ref))
    cut = tmp_path / "cut"
    _killed_copy(full, cut)
    code, _, err = run(capsys, "run", TWO_SKEINS, "--out", cut, "--resume", *argv, *every)
    assert code == 0, err
    _same_results(summary(cut), summary(ref))


def test_resume_keeps_the_events_of_several_threads(tmp_path, capsys):
    argv = ["--set", "numerics.nodes=16", "--set", "output.every=0.02", "--quiet"]
    ref, events, gap = _events_reference(tmp_path, COMB, argv)
    assert len(events) == 5  # one per skein
    done = tmp_path / "done"
    shutil.copytree(ref, done)
    (done / "summary.json").unlink()
    code, _, err = run(capsys, "run", COMB, "--out", done, "--resume", *argv)
    assert code == 0, err
    _same_results(summary(done), summary(ref))
    assert (done / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    every = ["--set", f"numerics.checkpoint_every={gap / 3!r}"]
    full = tmp_path / "full"
    assert main(["run", str(COMB), "--out", str(full), *argv, *every]) == 0
    cut = tmp_path / "cut"
    _killed_copy(full, cut)
    code, _, err = run(capsys, "run", COMB, "--out", cut, "--resume", *argv, *every)
    assert code == 0, err
    _same_results(summary(cut), summary(full))
    assert summary(cut)["threads"] == {k: dict(v) for k, v in summary(full)["threads"].items()}


@pytest.mark.parametrize("scene, argv", [
    (TWO_SKEINS, ["--model", "filament", "--set", "tail.radius=40e-6"]),
    (COMB, []),
], ids=["one thread", "several threads"])
def test_resuming_a_finished_error_controlled_run_changes_nothing(tmp_path, capsys, scene, argv):
    argv = [*argv, "--set", "numerics.nodes=16", "--set", "numerics.rtol=1e-3",
            "--set", "output.every=0.05", "--quiet"]
    ref = tmp_path / "ref"
    assert main(["run", str(scene), "--out", str(ref), *argv]) == 0
    assert summary(ref)["stop_reason"] == "all skeins depleted"
    done = tmp_path / "done"
    shutil.copytree(ref, done)
    (done / "summary.json").unlink()
    code, _, err = run(capsys, "run", scene, "--out", done, "--resume", *argv)
    assert code == 0, err
    _same_results(summary(done), summary(ref))
    assert (done / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    assert _pvd(done) == _pvd(ref)
