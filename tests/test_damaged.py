"""Damaged or foreign files met on resume, and messages that must lead somewhere: each
case is one line (exit 2) that names the file or the value and says what to do, or a
resume that repairs what it can; never a traceback.

Runs go through the CLI in-process (``filament.cli.main``): the reduced model, or the
full model at 16 nodes.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"
ENSEMBLE = REPO / "scenarios" / "ensemble" / "free_skein_force_ratio.toml"
COMB = REPO / "scenarios" / "multi" / "skein_comb.toml"
SMALL = ["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4",
         "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.02", "--quiet"]


def run(capsys, *argv):
    code = main([*map(str, argv)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def one_line(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A finished full-model run (16 nodes, 47 frames, checkpoints every 0.02 s)."""
    d = tmp_path_factory.mktemp("ref") / "run"
    assert main(["run", str(PINNED), *SMALL, "--out", str(d)]) == 0
    return d


def _unfinished(reference: Path, d: Path) -> Path:
    """``reference`` as a kill after its first checkpoint would leave it."""
    shutil.copytree(reference, d)
    (d / "summary.json").unlink()
    return d


# ---- a run killed before its first checkpoint ------------------------------------------
def test_a_run_killed_before_its_first_checkpoint_is_offered_force(tmp_path, capsys):
    d = tmp_path / "killed"
    d.mkdir()
    (d / ".filament-run").write_text("filament run\n")
    (d / "scene.toml").write_text("name = 'x'\n")
    (d / "history.csv").write_text("t,L\n0.0,1e-4\n")
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d)
    assert code == 2 and one_line(err) and "--force" in err and "use --resume" not in err, err
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 2 and one_line(err) and "--force" in err, err
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--force")
    assert code == 0, err


def test_a_finished_reduced_run_is_not_offered_resume(tmp_path, capsys):
    d = tmp_path / "r"
    assert run(capsys, "run", PINNED, "--out", d, "--quiet")[0] == 0
    code, _, err = run(capsys, "run", PINNED, "--out", d, "--quiet")
    assert code == 2 and one_line(err) and "--force" in err and "--resume" not in err, err


def test_a_reduced_summary_says_how_the_run_ended(tmp_path, capsys):
    d = tmp_path / "r"
    assert run(capsys, "run", PINNED, "--out", d, "--quiet")[0] == 0
    s = json.loads((d / "summary.json").read_text())
    assert s["status"] == "completed" and s["exit_status"] == 0
    assert s["stop_reason"] == "all skeins depleted"


# ---- damaged run files on resume --------------------------------------------------------
@pytest.mark.parametrize("content", [bytes(range(256)) * 8, b"t,L\x00\x00\n"], ids=["binary", "nul"])
def test_a_damaged_history_is_one_line(reference, tmp_path, capsys, content):
    d = _unfinished(reference, tmp_path / "d")
    (d / "history.csv").write_bytes(content)
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 2 and one_line(err) and "history.csv" in err, err


@pytest.mark.parametrize("content", [b"garbage", bytes(range(256)),
                                     b'<VTKFile><Collection><DataSet timestep="abc" file="x"/>'
                                     b"</Collection></VTKFile>"], ids=["text", "binary", "bad-time"])
def test_a_damaged_frames_pvd_is_rebuilt_from_the_frames(reference, tmp_path, capsys, content):
    from filament.output.vtk import read_pvd

    d = _unfinished(reference, tmp_path / "d")
    (d / "frames.pvd").write_bytes(content)
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 0 and one_line(err) and "damaged" in err, err
    assert read_pvd(d / "frames.pvd") == read_pvd(reference / "frames.pvd")


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != "run.lock"}


def test_a_deleted_history_is_refused_and_nothing_changes(reference, tmp_path, capsys):
    d = _unfinished(reference, tmp_path / "d")
    (d / "history.csv").unlink()
    before = _snapshot(d)
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 2 and one_line(err) and "history.csv" in err and "--force" in err, err
    assert _snapshot(d) == before and not (d / "history.csv").exists()


def test_deleted_frame_files_are_refused_and_nothing_changes(reference, tmp_path, capsys):
    from filament.output.vtk import read_pvd

    d = _unfinished(reference, tmp_path / "d")
    (d / "frames" / "thread_000005.vtp").unlink()
    (d / "frames" / "skeins_000007.vtp").unlink()
    before = _snapshot(d)
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 2 and one_line(err), err
    assert "thread_000005.vtp" in err and "frames.pvd" in err and "--force" in err, err
    assert _snapshot(d) == before


@pytest.mark.parametrize("lost", ["vtm", "thread"])
def test_deleted_frame_files_of_several_threads_are_refused(tmp_path, capsys, lost):
    argv = ["--set", "numerics.nodes=16", "--set", "run.t_end=0.02", "--set", "output.every=2e-3",
            "--set", "numerics.checkpoint_every=5e-3", "--quiet"]
    ref = tmp_path / "ref"
    code, _, err = run(capsys, "run", COMB, "--out", ref, *argv)
    assert code == 0, err
    d = _unfinished(ref, tmp_path / "d")
    gone = d / "frames" / "frame_000001.vtm" if lost == "vtm" else \
        sorted((d / "frames").glob("*/thread_000001.vtp"))[0]
    gone.unlink()
    before = _snapshot(d)
    code, _, err = run(capsys, "run", COMB, "--out", d, "--resume", *argv)
    assert code == 2 and one_line(err) and gone.name in err and "--force" in err, err
    assert _snapshot(d) == before


def test_deleting_frames_pvd_resumes_with_the_frames_still_there(reference, tmp_path, capsys):
    """The way out the refusal names: the rebuilt frames.pvd lists only files that exist."""
    from filament.output.vtk import read_pvd

    d = _unfinished(reference, tmp_path / "d")
    (d / "frames" / "thread_000005.vtp").unlink()
    (d / "frames.pvd").unlink()
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 0 and one_line(err) and "missing" in err, err
    entries = read_pvd(d / "frames.pvd")
    assert entries and all((d / e["file"]).is_file() for e in entries)
    names = {Path(e["file"]).name for e in entries}
    assert "thread_000005.vtp" not in names and "skeins_000005.vtp" not in names
    assert len(entries) == len(read_pvd(reference / "frames.pvd")) - 3


def test_a_checkpoint_of_another_grid_is_refused(reference, tmp_path, capsys):
    other = tmp_path / "n20"
    assert main(["run", str(PINNED), *SMALL, "--set", "numerics.nodes=20", "--set", "run.t_end=0.05",
                 "--out", str(other)]) == 0
    d = _unfinished(reference, tmp_path / "d")
    for p in (d / "checkpoints").iterdir():
        p.unlink()
    newest = sorted((other / "checkpoints").iterdir())[-1]
    shutil.copy(newest, d / "checkpoints" / newest.name)
    code, _, err = run(capsys, "run", PINNED, *SMALL, "--out", d, "--resume")
    assert code == 2 and one_line(err) and newest.name in err and "--force" in err, err


# ---- ensembles ---------------------------------------------------------------------------
def _ensemble(tmp_path, capsys, *extra):
    out = tmp_path / "e"
    return out, run(capsys, "ensemble", ENSEMBLE, "--members", "6", "--seed", "3", "--out", out,
                    "--batch", "1", "--quiet", *extra)


def test_an_ensemble_resume_names_the_changed_scene_value(tmp_path, capsys):
    out, (code, _, err) = _ensemble(tmp_path, capsys)
    assert code == 0, err
    code, _, err = run(capsys, "ensemble", ENSEMBLE, "--members", "6", "--seed", "3", "--out", out,
                       "--quiet", "--resume", "--set", "thread.length=2e-4")
    assert code == 2 and one_line(err), err
    assert "thread.length" in err and "scene_raw" not in err, err


@pytest.mark.parametrize("garbage", ['[1, 2]\n', '"text"\n', '{"member": "x"}\n', '{"member": 2}\n',
                                     '\x00\xff garbage\n'], ids=["list", "string", "bad-member",
                                                                 "no-results", "binary"])
def test_garbage_in_members_jsonl_runs_those_members_again(tmp_path, capsys, garbage):
    import csv

    out, (code, _, err) = _ensemble(tmp_path, capsys)
    assert code == 0, err
    whole = (out / "ensemble.csv").read_text()
    log = out / "members.jsonl"
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:2]) + garbage + "".join(lines[4:]))   # members 2, 3 lost
    (out / "ensemble.csv").unlink()
    (out / "ensemble.json").unlink()
    code, _, err = run(capsys, "ensemble", ENSEMBLE, "--members", "6", "--seed", "3", "--out", out,
                       "--quiet", "--resume")
    assert code == 0, err

    def rows(text):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(text.splitlines())]

    assert rows((out / "ensemble.csv").read_text()) == rows(whole)
    assert json.loads((out / "ensemble.json").read_text())["run"]["members_run"] == 2


@pytest.mark.parametrize("content", [b"{not json", b"[]", bytes(range(256))], ids=["cut", "list", "binary"])
def test_a_damaged_ensemble_spec_is_one_line(tmp_path, capsys, content):
    out, (code, _, err) = _ensemble(tmp_path, capsys)
    assert code == 0, err
    (out / "ensemble_spec.json").write_bytes(content)
    code, _, err = run(capsys, "ensemble", ENSEMBLE, "--members", "6", "--seed", "3", "--out", out,
                       "--quiet", "--resume")
    assert code == 2 and one_line(err) and "ensemble_spec.json" in err and "--force" in err, err


# ---- other commands ----------------------------------------------------------------------
def test_render_out_naming_a_file(synthetic_run, tmp_path, capsys):
    f = tmp_path / "picture.png"
    f.write_bytes(b"mine")
    code, _, err = run(capsys, "render", synthetic_run, "--out", f)
    assert code == 2 and one_line(err) and "must be a folder" in err, err
    assert f.read_bytes() == b"mine"


def test_out_of_memory_says_how_much_was_asked(tmp_path, capsys, monkeypatch):
    import filament.runner

    def huge(*args, **kwargs):
        return np.zeros((1 << 20, 1 << 20, 1 << 10))   # 8 PiB

    monkeypatch.setattr(filament.runner, "run_scene", huge)
    code, _, err = run(capsys, "run", PINNED, "--out", tmp_path / "o", "--quiet")
    assert code == 2 and one_line(err), err
    assert "out of memory" in err and "PiB" in err
