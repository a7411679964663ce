"""``filament sweep``: the same numbers serially, in processes and on Dask; result folders
are never mixed (an existing one is refused without --force, which clears it)."""
from __future__ import annotations

import csv
from pathlib import Path

import pytest

from filament.cli import main as cli_main
from filament.reduced import pinned_skein, unravel_times
from filament.scene import SceneError, load_scene
from filament.studies.sweep import parse_param, run_sweep

SCENE = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "pinned_skein.toml"
PARAMS = [("head.peel.force_ratio", [0.5, 2.0, 8.0]), ("head.peel.exponent", [0.0, 0.5, 1.0])]


def _key(rows):
    return [(r["head.peel.force_ratio"], r["head.peel.exponent"], r["t50"], r["t_dep"], r["L_final"],
             r["status"]) for r in rows]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return out, run_sweep(load_scene(SCENE), PARAMS, out, jobs=1)


def test_serial_matches_solver(serial):
    """Each point equals the reduced solver called directly (case B, SPEC sec. 2)."""
    out, rows = serial
    assert (out / "sweep.csv").is_file() and (out / "sweep.png").stat().st_size > 1000
    for r in rows:
        P, m = r["head.peel.force_ratio"], r["head.peel.exponent"]
        times = unravel_times(pinned_skein(P, m))
        t_end = load_scene(SCENE).run.t_end
        expect = times.t_dep if (times.t_dep is not None and times.t_dep <= t_end) else None
        assert r["t_dep"] == expect
    # m = 0 below the start threshold P = 1/delta(L0) = 8.21: stalled
    r = next(r for r in rows if r["head.peel.force_ratio"] == 0.5 and r["head.peel.exponent"] == 0.0)
    assert r["status"] == "stalled" and r["t50"] is None
    with open(out / "sweep.csv") as fh:
        header = next(csv.reader(fh))
    assert header == ["head.peel.force_ratio", "head.peel.exponent", "t50", "t_dep", "L_final",
                      "max_length_error", "wall_time_s", "status", "run_dir"]
    assert all(r["wall_time_s"] > 0 and r["run_dir"] == "" for r in rows)  # reduced: no run folders


def test_processes_match_serial(serial, tmp_path):
    rows = run_sweep(load_scene(SCENE), PARAMS, tmp_path, jobs=2)
    assert _key(rows) == _key(serial[1])


def test_dask_matches_serial(serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        rows = run_sweep(load_scene(SCENE), PARAMS, tmp_path, scheduler=client)
    assert _key(rows) == _key(serial[1])


def test_param_ranges():
    assert parse_param("a.b=1:100:3:log") == ("a.b", [1.0, 10.0, 100.0])
    assert parse_param("a.b=0:1:3") == ("a.b", [0.0, 0.5, 1.0])
    assert parse_param("a.b=0,0.5,1") == ("a.b", [0.0, 0.5, 1.0])
    for bad in ("a.b=1:x:3", "a.b=0:1:3:cubic", "a.b", "a.b=-1:1:3:log", "a.b=1:2:0"):
        with pytest.raises(SceneError):
            parse_param(bad)


@pytest.mark.parametrize("param, field", [("head.peel.forse_ratio=1,2", "head.peel.forse_ratio"),
                                          ("head.peel.exponent=0.5,2", "head.peel.exponent"),
                                          ("head.peel.force_ratio=1:x:3", "head.peel.force_ratio")])
def test_bad_parameter_exit_2(param, field, tmp_path, capsys):
    """SPEC sec. 4: a bad name or value stops before any work, exit 2 and one line."""
    assert cli_main(["sweep", str(SCENE), "--param", param, "--out", str(tmp_path / "s"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and field in err
    assert not (tmp_path / "s" / "sweep.csv").exists()


def _sweep(out, *extra, param="head.peel.force_ratio=0.5,2"):
    return cli_main(["sweep", str(SCENE), "--param", param, "--out", str(out), "--quiet",
                     "--jobs", "1", *extra])


def test_existing_result_folder_needs_force(tmp_path, capsys):
    """A 2-point sweep into the folder of a 4-point one: refused, then --force leaves 2 rows."""
    out = tmp_path / "s"
    assert _sweep(out, param="head.peel.force_ratio=0.5,1,2,4") == 0
    capsys.readouterr()
    assert _sweep(out) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: --out '{out}' already holds results")
    assert _sweep(out, "--force") == 0
    with open(out / "sweep.csv") as fh:
        assert len(list(csv.reader(fh))) == 1 + 2


def test_force_never_clears_an_unrelated_folder(tmp_path, capsys):
    (tmp_path / "thesis.tex").write_text("precious")
    assert _sweep(tmp_path, "--force") == 2
    assert "--force clears only result folders" in capsys.readouterr().err
    assert (tmp_path / "thesis.tex").read_text() == "precious"


def test_filament_points_record_folder_and_length_error(tmp_path):
    rows = run_sweep(load_scene(SCENE), [("head.peel.force_ratio", [0.5, 2.0])], tmp_path / "f",
                     model="filament", jobs=1)
    for i, r in enumerate(rows):
        assert r["run_dir"] == str(tmp_path / "f" / "runs" / f"{i:04d}")
        assert (Path(r["run_dir"]) / "summary.json").is_file()
        assert r["max_length_error"] is not None and r["max_length_error"] < 1e-3
        assert r["status"] == "depleted", r["status"]


def test_scheduler_without_dask_is_one_line(tmp_path, capsys, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # import fails as if not installed
    assert _sweep(tmp_path / "s", "--scheduler", "tcp://127.0.0.1:1") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --scheduler needs dask.distributed")
    assert not (tmp_path / "s").exists()
