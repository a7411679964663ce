"""Scenes that load but cannot be run sensibly are refused when the run starts, before
any file is written: exit 2, one line naming the field, no output folder.

Runs go through the CLI in-process (``filament.cli.main``); a refused case never reaches
the model's stepping, so no kernels are compiled here.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"
FULL = ["--model", "filament", "--set", "numerics.nodes=16"]


def refused(capsys, tmp_path, argv, field, out=None):
    out = out if out is not None else tmp_path / "out"
    code = main([*map(str, argv), "--out", str(out), "--quiet"])
    cap = capsys.readouterr()
    assert code == 2, cap.err
    assert "Traceback" not in cap.err and cap.err.count("\n") == 1, cap.err
    assert cap.err.startswith(f"error: {field} "), cap.err
    assert not os.path.exists(out) or os.path.isfile(out)
    return cap.err


# ---- runs too long to finish ------------------------------------------------------------
@pytest.mark.parametrize("sets", [["run.t_end=1e6", "run.stop=t_end"], ["numerics.dt=1e-300"],
                                  ["run.t_end=1e308"]], ids=" ".join)
def test_too_many_fixed_steps_are_refused(capsys, tmp_path, sets):
    argv = ["run", PINNED, *FULL]
    for s in sets:
        argv += ["--set", s]
    err = refused(capsys, tmp_path, argv, "numerics.dt")
    assert "run.t_end" in err and "1e+09 steps" in err


def test_too_many_rows_of_error_controlled_steps_are_refused(capsys, tmp_path):
    argv = ["run", PINNED, *FULL, "--set", "numerics.rtol=1e-4", "--set",
            "output.history_every=1e-300", "--set", "run.t_end=0.01"]
    assert "rows" in refused(capsys, tmp_path, argv, "output.history_every")


def test_a_long_run_under_the_step_limit_is_not_refused():
    from filament.scene import load_scene
    from filament.simulation import MAX_STEPS, check_scene

    scene = load_scene(PINNED, ["model=filament", "run.stop=t_end", "numerics.dt=1e-4",
                                f"run.t_end={0.9 * MAX_STEPS * 1e-4}"])
    check_scene(scene)   # 0.9e9 steps: allowed


def test_too_many_reduced_rows_are_refused(capsys, tmp_path):
    err = refused(capsys, tmp_path, ["run", PINNED, "--set", "run.t_end=1e6", "--set",
                                     "run.stop=t_end"], "output.every")
    assert "rows" in err


def test_a_reduced_run_stopping_at_depletion_may_have_a_long_t_end(capsys, tmp_path):
    code = main(["run", str(PINNED), "--set", "run.t_end=1e6", "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 0, capsys.readouterr().err


# ---- scene files ------------------------------------------------------------------------
def test_a_byte_order_mark_is_accepted(tmp_path):
    from filament.scene import load_scene

    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + PINNED.read_bytes())
    assert load_scene(p).name == "pinned_skein"


@pytest.mark.parametrize("nest, field", [("[" * 2000 + "]" * 2000, "scene"),
                                         ("{a=" * 2000 + "1" + "}" * 2000, "scene"),
                                         ("[" * 50 + "]" * 50, "ensemble.x")])
def test_deeply_nested_values_are_refused(capsys, tmp_path, nest, field):
    p = tmp_path / "deep.toml"
    p.write_text(PINNED.read_text() + f"\n[ensemble]\nx = {nest}\n")
    err = refused(capsys, tmp_path, ["run", p], field)
    assert "too deeply" in err


# ---- output folders ---------------------------------------------------------------------
def test_out_naming_a_file_or_a_path_under_one(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("mine")
    assert "must be a folder" in refused(capsys, tmp_path, ["run", PINNED], "--out", out=f)
    assert "under the file" in refused(capsys, tmp_path, ["run", PINNED], "--out", out=f / "sub")
    assert f.read_text() == "mine"


def test_out_that_cannot_be_made(capsys, tmp_path):
    err = refused(capsys, tmp_path, ["run", PINNED], "--out", out="/proc/filament-test/x")
    assert "/proc/filament-test/x" in err and "could not write ." not in err


def test_out_with_an_overlong_name(capsys, tmp_path):
    err = refused(capsys, tmp_path, ["run", PINNED], "--out", out=tmp_path / ("x" * 5000))
    assert "5000 bytes" in err and len(err) < 400


def test_output_dir_with_an_overlong_name(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["run", str(PINNED), "--set", f'output.dir="{"y" * 5000}"', "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: output.dir ") and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


# ---- scenes the full model cannot resolve ----------------------------------------------
TWO_SKEINS = REPO / "scenarios" / "paper" / "two_skeins.toml"


@pytest.mark.parametrize("scene, sets, field, words", [
    # the skein empties in 1.7e-7 s: inside the first of the 1e-4 s steps
    (PINNED, ["flow.speed=1e6"], "numerics.dt", "1.67e-07 s"),
    # a 3 um thread on a 5 um skein: its store goes in about 0.1 ms, a tenth of a step
    (TWO_SKEINS, ["thread.radius=3e-6", "head.radius=5e-6"], "numerics.dt", "first depletion"),
    # bending cannot act on a straight thread; at E dt / (mu h^4) ~ 1e18 round-off does
    (PINNED, ["thread.bending_modulus=1e-3"], "thread.bending_modulus", "round-off"),
    # a skein storing 1e102 m: the peeled length is below the stored one's round-off
    (PINNED, ["head.radius=1e30"], "head.radius", "round-off"),
], ids=["speed", "thin-thread-small-skein", "bending", "huge-skein"])
def test_unresolvable_scenes_are_refused(capsys, tmp_path, scene, sets, field, words):
    argv = ["run", scene, *FULL]
    for s in sets:
        argv += ["--set", s]
    assert words in refused(capsys, tmp_path, argv, field)


def test_the_same_scenes_resolved_are_accepted():
    """Each refusal has a way out: a smaller step, an error-controlled one, a sane value."""
    from filament.scene import load_scene
    from filament.simulation import check_scene

    for scene, sets in [(PINNED, ["flow.speed=1e6", "numerics.dt=1e-9", "run.t_end=1e-6"]),
                        (PINNED, ["flow.speed=1e6", "numerics.rtol=1e-4"]),
                        (TWO_SKEINS, ["thread.radius=3e-6", "head.radius=5e-6", "numerics.dt=1e-6"]),
                        (PINNED, ["thread.bending_modulus=1e-12"]),
                        (PINNED, ["head.radius=1e-3"])]:
        check_scene(load_scene(scene, ["model=filament", "numerics.nodes=16", *sets]))


def test_every_bundled_scene_passes_the_full_model_checks():
    from filament.scene import load_scene, with_settings
    from filament.simulation import check_scene

    paths = sorted((REPO / "scenarios").rglob("*.toml"))
    assert len(paths) >= 20
    for p in paths:
        check_scene(with_settings(load_scene(p), {"model": "filament"}))
