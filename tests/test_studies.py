"""Result folders of compare and research, and research angle in flows without a fixed
stretching axis (alignment with the local principal stretching direction).

Reference for the shear case: a slender rod in simple shear u = (gamma y, 0) turns as
theta' = -gamma sin^2 theta (Jeffery 1922, infinite aspect ratio), so it takes
(cot theta_1 - cot theta_0) / gamma to turn from theta_0 to theta_1.  The study counts
the thread aligned within ALIGN_TOL = 0.1 rad of the principal stretching direction
(45 deg), i.e. at theta_1 = 45 deg + 0.1 rad; tolerance: one sampling chunk plus 10 %
(the skein at the head and the thread's own aspect ratio make it no ideal rod).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from filament.cli import main
from filament.studies.research import ALIGN_TOL, _plot, alignment_axis, stretching_direction
from filament.scene import SceneError, load_scene

REPO = Path(__file__).resolve().parents[1]
SHEAR = REPO / "scenarios" / "curved" / "shear_skein.toml"
CELLULAR = REPO / "scenarios" / "curved" / "cellular.toml"
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"


def test_principal_stretching_direction():
    shear = load_scene(SHEAR).flow
    assert math.degrees(stretching_direction(shear, (0.0, 0.0, 0.0))) == pytest.approx(45.0, abs=1e-12)
    cell = load_scene(CELLULAR).flow
    k = cell.wavenumber
    assert stretching_direction(cell, (0.0, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)  # du/dx = Uk > 0
    assert stretching_direction(cell, (math.pi / 2 / k, math.pi / 2 / k, 0.0)) is None  # vortex centre


def test_shear_angle_study_measures_against_the_stretching_direction(tmp_path, capsys):
    out = tmp_path / "shear"
    code = main(["research", "angle", str(SHEAR), "--angles-deg", "60,120", "--pivot", "mid", "--out",
                 str(out), "--jobs", "1", "--quiet", "--set", "run.t_end=0.3"])
    assert code == 0, capsys.readouterr().err
    with open(out / "angle.csv") as fh:
        rows = list(csv.DictReader(fh))
    gamma = load_scene(SHEAR).flow.rate
    chunk = round(0.3 / 400 / 1e-4) * 1e-4  # run_full samples every t_end / 400
    t_align = []
    for r in rows:
        assert float(r["axis_deg"]) == pytest.approx(45.0)
        theta0 = math.radians(45.0 + float(r["angle_deg"]))
        theta1 = math.radians(45.0) + ALIGN_TOL
        expect = (1 / math.tan(theta1) - 1 / math.tan(theta0)) / gamma
        t_align.append(float(r["t_align"]))
        assert float(r["t_align"]) == pytest.approx(expect, rel=0.1, abs=chunk)
    assert t_align[0] < t_align[1]  # each angle aligns in its own time
    assert (out / "angle.png").stat().st_size > 1000


def test_angle_study_refuses_a_flow_that_does_not_stretch_at_the_pivot(tmp_path, capsys):
    k = load_scene(CELLULAR).flow.wavenumber
    c = math.pi / 2 / k
    code = main(["research", "angle", str(CELLULAR), "--angles-deg", "0,30", "--pivot", "head",
                 "--out", str(tmp_path / "c"), "--quiet", "--set", f"thread.head_at=[{c!r}, {c!r}, 0.0]"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: flow.kind 'cellular' has no stretching at the pivot (head)")
    assert not (tmp_path / "c").exists()


def test_no_empty_figure(tmp_path):
    rows = [dict(angle_deg=a, t50=None, t_dep=None, t_align=None, reduced_t50=None, reduced_t_dep=None)
            for a in (0.0, 30.0)]
    assert _plot(tmp_path / "a.png", rows, "angle_deg", "x", "t", log=False) is False
    assert not (tmp_path / "a.png").exists()


def test_research_angles_are_degrees_by_name():
    from filament.studies.research import _angles
    assert _angles("--angles-deg", "0,15,90") == [0.0, 15.0, 90.0]
    assert _angles("--angles-deg", " 0.5, -30 ,") == [0.5, -30.0]
    for bad in ("ten", "0.5rad", "30deg", "nan", ","):
        with pytest.raises(SceneError, match="^--angles-deg .*degrees"):
            _angles("--angles-deg", bad)


def test_research_angle_help_gives_the_unit_and_refuses_an_option_without_it(tmp_path, capsys):
    """--angles-deg says degrees (and that thread.angle is radians); --angles, which argparse
    would otherwise take as an abbreviation of --angles-deg, is refused in one line."""
    assert main(["research", "angle", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--angles-deg DEGREES" in help_text and "in DEGREES" in help_text
    assert "thread.angle=... is in radians" in help_text
    out = tmp_path / "a"
    assert main(["research", "angle", str(SHEAR), "--angles", "0,15,30", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --angles has no unit in its name")
    assert "--angles-deg" in err and "radians" in err
    assert not out.exists()


def test_turned_angles_stay_within_a_turn():
    from filament.studies.research import turned
    s = load_scene(PINNED)
    t = turned(s, alignment_axis(s) + math.radians(270))
    assert abs(t.thread.angle) <= math.pi


def test_research_result_folder_needs_force(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "angle.csv").write_text("stale\n")
    argv = ["research", "angle", str(SHEAR), "--angles-deg", "60", "--out", str(out), "--jobs", "1",
            "--quiet", "--set", "run.t_end=0.02"]
    assert main(argv) == 2
    assert "already holds results (angle.csv)" in capsys.readouterr().err
    assert main(argv + ["--force"]) == 0
    assert (out / "angle.csv").read_text().startswith("angle_deg,")


def test_compare_result_folder_needs_force(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", str(PINNED), "--out", str(out), "--quiet", "--set", "numerics.nodes=16",
            "--set", "numerics.dt=5e-4"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds results" in err and "--force" in err
    stale = out / "filament" / "frames" / "stale.vtp"
    stale.write_text("x")
    assert main(argv + ["--force"]) == 0
    assert not stale.exists() and (out / "compare.json").is_file()
