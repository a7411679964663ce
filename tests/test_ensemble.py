"""``filament ensemble``: draws, reproducibility, resume, Dask, bad input.

* the same seed gives the same ``ensemble.csv`` (every column but ``wall_time_s``)
  serially, in two local processes, and on a Dask cluster of a ``dask scheduler`` and two
  ``dask worker`` processes started here on 127.0.0.1 (their working directory is not the
  repository, so a relative path would fail);
* a killed ensemble continues with ``--resume`` and runs only the unfinished members;
* draws are refused before anything runs: a key that is not a scene value, a bound the
  scene or the model refuses, a malformed distribution; ``--scheduler`` without dask.
"""
from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from filament.cli import main
from filament.studies.ensemble import draw_members, parse_ensemble, run_ensemble
from filament.output.records import MARKER
from filament.scene import load_scene, with_settings

REPO = Path(__file__).parent.parent
SCENE = REPO / "scenarios" / "ensemble" / "free_skein_force_ratio.toml"


def read_csv(path: Path, drop=("wall_time_s",)) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(fh)]


def scene_with(tmp_path: Path, ensemble: str, extra: str = "") -> Path:
    text = SCENE.read_text().split("[ensemble]")[0] + extra + "[ensemble]\n" + ensemble
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


# ---------------------------------------------------------------- draws
def test_draws_are_reproducible_and_independent_of_the_count():
    scene = load_scene(SCENE)
    a = draw_members(parse_ensemble(scene, members=40, seed=7))
    b = draw_members(parse_ensemble(scene, members=40, seed=7))
    c = draw_members(parse_ensemble(scene, members=10, seed=7))
    d = draw_members(parse_ensemble(scene, members=10, seed=8))
    assert a == b and a[:10] == c and c != d
    P = np.array([m["head.peel.force_ratio"] for m in a])
    assert P.min() >= 1.0 and P.max() <= 100.0
    assert {m["head.peel.exponent"] for m in a} == {0.5, 1.0}


def test_every_distribution(tmp_path):
    p = scene_with(tmp_path, '''members = 400
seed = 3
[ensemble.draw]
"head.peel.force_ratio" = { loguniform = [2.0, 50.0] }
"head.peel.exponent" = { uniform = [0.4, 0.6] }
"fluid.viscosity" = { normal = [1.0e-3, 1.0e-4] }
"head.packing" = { choice = [0.5, 1.0] }
"thread.head_at" = { box = [[5.0e-6, -1.0e-6], [6.0e-6, 1.0e-6]] }
''')
    scene = load_scene(p)
    spec = parse_ensemble(scene, model="filament")
    assert spec.columns() == ["head.peel.force_ratio", "head.peel.exponent", "fluid.viscosity",
                              "head.packing", "thread.head_at[0]", "thread.head_at[1]"]
    draws = draw_members(spec)
    logP = np.log([m["head.peel.force_ratio"] for m in draws])
    # log-uniform: log P uniform on [log 2, log 50], mean in the middle (5 sigma of 400 draws)
    mid, width = 0.5 * (np.log(2) + np.log(50)), np.log(50) - np.log(2)
    assert abs(logP.mean() - mid) < 5 * width / np.sqrt(12 * 400)
    mu = np.array([m["fluid.viscosity"] for m in draws])
    assert abs(mu.mean() - 1e-3) < 5 * 1e-4 / np.sqrt(400) and abs(mu.std() / 1e-4 - 1) < 0.2
    box = np.array([m["thread.head_at"] for m in draws])
    assert box.shape == (400, 2) and box[:, 0].min() >= 5e-6 and box[:, 1].max() <= 1e-6
    # unquoted keys (nested TOML tables) name the same values
    q = scene_with(tmp_path, '[ensemble.draw]\nhead.peel.force_ratio = { uniform = [2.0, 5.0] }\n')
    assert [d.key for d in parse_ensemble(load_scene(q)).draws] == ["head.peel.force_ratio"]


# ---------------------------------------------------------------- same seed, same results
def test_serial_equals_processes_and_frames_only_when_asked(tmp_path):
    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=12, seed=5)
    run_ensemble(scene, spec, tmp_path / "serial", model="filament", jobs=1)
    run_ensemble(scene, spec, tmp_path / "two", model="filament", jobs=2, batch=2)
    serial = read_csv(tmp_path / "serial" / "ensemble.csv")
    assert serial == read_csv(tmp_path / "two" / "ensemble.csv")
    # every member done, or stopped as unresolved where a step would have left its
    # segments more than 1e-3 off their length
    assert len(serial) == 12 and all(
        r["status"] in ("depleted", "t_end")
        or (r["status"].startswith("unresolved: the shape moved too far")
            and "off their length" in r["status"]) for r in serial)
    names = sorted(p.name for p in (tmp_path / "serial").iterdir())
    assert names == sorted([MARKER, "ensemble.csv", "ensemble.json", "ensemble_spec.json", "members.jsonl",
                            "t50_cdf.png", "t50_vs_input.png", "unravelled.png"])
    summary = json.loads((tmp_path / "serial" / "ensemble.json").read_text())
    assert summary["seed"] == 5 and summary["members"] == 12 and summary["failed"] == 0
    assert "numpy" in summary["versions"] and 0.0 <= summary["t50"]["fraction_reached"] <= 1.0
    # with frames: each member's run directory, and the same results
    small = parse_ensemble(scene, members=2, seed=5)
    run_ensemble(scene, small, tmp_path / "frames", model="filament", frames=True)
    assert (tmp_path / "frames" / "members" / "000001" / "frames.pvd").is_file()
    with_frames = read_csv(tmp_path / "frames" / "ensemble.csv", drop=("wall_time_s", "max_length_error"))
    assert [r["t50"] for r in with_frames] == [r["t50"] for r in serial[:2]]


def test_reduced_members_agree_with_the_quadrature(tmp_path):
    """The ensemble's reduced members integrate the ODE; t50 and t_dep as `filament run`."""
    from filament.runner import run_scene

    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=4, seed=2)
    rows = run_ensemble(scene, spec, tmp_path / "e", model="reduced")
    for r in rows:
        s = run_scene(with_settings(scene, r["settings"]), tmp_path / f"r{r['member']}")
        for key in ("t50", "t_dep"):
            assert (r[key] is None) == (s[key] is None)
            if s[key] is not None:
                assert r[key] == pytest.approx(s[key], rel=1e-8)


def _start(cmd, cwd, log):
    return subprocess.Popen(cmd, cwd=cwd, stdout=log, stderr=subprocess.STDOUT)


def test_dask_cluster_equals_serial(tmp_path):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client

    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=10, seed=11)
    run_ensemble(scene, spec, tmp_path / "serial", model="filament")
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs = [_start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                     "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
                    elsewhere, log)]
    try:
        for _ in range(300):
            if sched_file.is_file() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(_start([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                 "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                                 "--no-dashboard"], elsewhere, log))
        with Client(address) as client:
            client.wait_for_workers(2, timeout=120)
        run_ensemble(scene, spec, tmp_path / "dask", model="filament", scheduler=address, batch=2)
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        log.close()
    assert read_csv(tmp_path / "dask" / "ensemble.csv") == read_csv(tmp_path / "serial" / "ensemble.csv")
    summary = json.loads((tmp_path / "dask" / "ensemble.json").read_text())
    assert summary["run"]["scheduler"] == address


def test_resume_after_a_kill(tmp_path):
    members = 40
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "filament.cli", "ensemble", str(SCENE), "--members", str(members),
           "--seed", "4", "--out", str(out), "--batch", "1", "--model", "filament", "--quiet"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    log = out / "members.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if log.is_file() and len(log.read_text().splitlines()) >= 5:
            break
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    before = len(log.read_text().splitlines())
    assert 5 <= before < members, "the ensemble finished before it could be killed"
    assert not (out / "ensemble.csv").exists()
    # the killed directory is refused without --resume or --force
    assert main(cmd[3:-1] + ["--quiet"]) == 2
    assert main(cmd[3:] + ["--resume"]) == 0
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert sorted(r["member"] for r in lines) == list(range(members))  # nobody ran twice
    summary = json.loads((out / "ensemble.json").read_text())
    assert summary["run"]["members_run"] == members - before
    assert main(["ensemble", str(SCENE), "--members", str(members), "--seed", "4", "--quiet",
                 "--out", str(tmp_path / "whole"), "--model", "filament"]) == 0
    assert read_csv(out / "ensemble.csv") == read_csv(tmp_path / "whole" / "ensemble.csv")


# ---------------------------------------------------------------- bad input
BAD = [
    ('[ensemble.draw]\n"thread.angel" = { uniform = [0.0, 0.1] }\n', 'ensemble.draw."thread.angel"'),
    ('[ensemble.draw]\n"thread.radius.x" = { uniform = [0.0, 0.1] }\n', 'ensemble.draw."thread.radius.x"'),
    ('[ensemble.draw]\n"head.peel.exponent" = { uniform = [0.5, 1.5] }\n', 'ensemble.draw."head.peel.exponent"'),
    ('[ensemble.draw]\n"head.radius" = { loguniform = [1e-7, 1e-4] }\n', 'ensemble.draw."head.radius"'),
    ('[ensemble.draw]\n"fluid.viscosity" = { normal = [1e-3, 1e-3] }\n', 'ensemble.draw."fluid.viscosity"'),
    ('[ensemble.draw]\n"head.peel.exponent" = { choice = [0.5, 2] }\n', 'ensemble.draw."head.peel.exponent"'),
    ('[ensemble.draw]\n"thread.head_at" = { box = [[0.0, 1.0], [1.0]] }\n', 'ensemble.draw."thread.head_at".box'),
    ('[ensemble.draw]\n"head.peel.force_ratio" = { loguniform = [0.0, 10.0] }\n',
     'ensemble.draw."head.peel.force_ratio".loguniform'),
    ('[ensemble.draw]\n"head.peel.force_ratio" = { uniform = [10.0, 1.0] }\n',
     'ensemble.draw."head.peel.force_ratio".uniform'),
    ('[ensemble.draw]\n"head.peel.force_ratio" = { poisson = [1.0] }\n', 'ensemble.draw."head.peel.force_ratio"'),
    ('[ensemble.draw]\n"thread.angle" = { uniform = [0.0, 0.1] }\n', 'ensemble.draw."thread.angle"'),  # reduced: off-axis
    ('membres = 3\n', "ensemble.membres"),
    ('members = 0\n', "ensemble.members"),
    ('times = [0.5, 0.2]\n', "ensemble.times"),
    ('main = "flow.rate"\n[ensemble.draw]\n"head.peel.force_ratio" = { uniform = [2.0, 5.0] }\n',
     "ensemble.main"),
]


def assert_refused(capsys, argv, field):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: {field} "), err


@pytest.mark.parametrize("table, field", BAD, ids=[f for _, f in BAD])
def test_bad_ensemble(table, field, capsys, tmp_path):
    p = scene_with(tmp_path, table)
    out = tmp_path / "out"
    assert_refused(capsys, ["ensemble", str(p), "--out", str(out), "--members", "3"], field)
    assert not out.exists()


def test_scheduler_without_dask(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert_refused(capsys, ["ensemble", str(SCENE), "--out", str(tmp_path / "o"), "--scheduler", "local"],
                   "--scheduler")
    assert not (tmp_path / "o").exists()


def test_existing_out_needs_force(capsys, tmp_path):
    argv = ["ensemble", str(SCENE), "--out", str(tmp_path / "o"), "--members", "2", "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    assert_refused(capsys, argv, "--out")
    assert main(argv + ["--force"]) == 0
    # --force clears only a folder filament wrote
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    capsys.readouterr()
    assert_refused(capsys, argv[:3] + [str(other)] + argv[4:] + ["--force"], "--out")
    assert (other / "notes.txt").read_text() == "keep me"


def test_error_controlled_members_agree_with_fixed_steps(tmp_path):
    """Members of a scene with numerics.rtol (no fixed step) run and read L at the chosen
    times from the dense output.  At rtol = 1e-5 their t50 agree with the fixed-step
    (dt = 1 ms) members to 1e-4 relative (measured: <= 8.5e-6 for these 3 members) and L to
    5e-4 (measured <= 8.5e-5; a fixed-step member takes L at the step nearest each time)."""
    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=3, seed=2, model="filament")
    fixed = run_ensemble(scene, spec, tmp_path / "fixed", model="filament")
    adaptive = run_ensemble(with_settings(scene, {"numerics.rtol": 1e-5}), spec, tmp_path / "rtol",
                            model="filament")
    for a, b in zip(adaptive, fixed):
        assert a["status"] == b["status"] == "depleted"
        assert a["t50"] == pytest.approx(b["t50"], rel=1e-4)
        assert np.all(np.diff(a["L"]) >= 0.0)
        assert a["L"] == pytest.approx(b["L"], rel=5e-4)


def test_resume_drops_a_line_cut_by_the_kill(tmp_path):
    scene = load_scene(SCENE)
    spec = parse_ensemble(scene, members=6, seed=9)
    out = tmp_path / "e"
    run_ensemble(scene, spec, out, model="reduced", batch=1)
    whole = read_csv(out / "ensemble.csv")
    log = out / "members.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:3]) + "\n" + lines[3][:25])  # killed while writing member 3
    (out / "ensemble.csv").unlink()
    run_ensemble(scene, spec, out, model="reduced", resume=True)
    assert read_csv(out / "ensemble.csv") == whole
    members = [json.loads(x)["member"] for x in log.read_text().splitlines()]
    assert sorted(members) == list(range(6))
