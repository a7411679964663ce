"""Bad scenes are refused before any work (SPEC section 4).

Every case goes through the real CLI (``filament run``): exit status 2, exactly one
line on stderr, ``error: <field> ...`` naming the field in dotted form, no traceback,
and no output directory.  ``filament.runner.run_scene`` is replaced by a tripwire so
a case passes only if the refusal happens while *loading* the scene, before a model
is imported or a directory is made.

Cases: the files in ``tests/bad_scenes/*.toml`` (the first line says ``# expect: <field>``,
the second what is wrong) and the ``--set`` table below, applied to a valid scene.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import filament.runner
from filament.cli import main

_RUN_SCENE = filament.runner.run_scene  # the real one, for the run-folder cases of the doc
from filament.scene import SceneError, load_scene, parse_scene, with_settings

HERE = Path(__file__).parent
BAD = HERE / "bad_scenes"
REPO = HERE.parent

from scenes import PINNED_SKEIN  # noqa: E402  (a valid scene: case B, reduced model)

#: the same case in a quiescent-flow form that --set can turn into another flow kind
QUIET_FLOW = PINNED_SKEIN.replace('speed = 1.0\ndirection = [-1.0, 0.0, 0.0]\n', "").replace(
    'model = "reduced"', 'model = "filament"')

#: (scene text, --set items, expected field)
SET_CASES = [
    (PINNED_SKEIN, ["foo"], "--set"),
    (PINNED_SKEIN, ["=3"], "--set"),
    (PINNED_SKEIN, ["thread.=3"], "--set"),
    (PINNED_SKEIN, ["thread.radius=abc"], "thread.radius"),
    (PINNED_SKEIN, ["thread.radius="], "thread.radius"),
    (PINNED_SKEIN, ["thread.radius.x=1"], "thread.radius"),
    (PINNED_SKEIN, ["thread.radus=1e-6"], "thread.radus"),
    (PINNED_SKEIN, ["nosuch.key=1"], "nosuch"),
    (PINNED_SKEIN, ["name=3"], "name"),
    (PINNED_SKEIN, ["fluid.viscosity=nan"], "fluid.viscosity"),
    (PINNED_SKEIN, ["fluid.viscosity=-inf"], "fluid.viscosity"),
    (PINNED_SKEIN, ["fluid.viscosity=0"], "fluid.viscosity"),
    (PINNED_SKEIN, ["contact.tolerance=0"], "contact.tolerance"),
    (PINNED_SKEIN, ["contact.tolerance=0.7"], "contact.tolerance"),
    (PINNED_SKEIN, ["contact.enabled=\"yes\""], "contact.enabled"),
    (PINNED_SKEIN, ["head.peel.exponent=1.5"], "head.peel.exponent"),
    (PINNED_SKEIN, ["head.peel.force_ratio=0"], "head.peel.force_ratio"),
    (PINNED_SKEIN, ["head.peel.coefficient=1e-6"], "head.peel.force_ratio"),
    (PINNED_SKEIN, ["head.peel.drag=bead"], "head.peel.drag"),
    (PINNED_SKEIN, ["head.packing=2"], "head.packing"),
    (PINNED_SKEIN, ["head.kind=bead"], "head.peel"),
    (PINNED_SKEIN, ["head.kind=free"], "head.peel"),
    (PINNED_SKEIN, ["tail.kind=skein"], "tail.radius"),
    (PINNED_SKEIN, ["numerics.nodes=true"], "numerics.nodes"),
    (PINNED_SKEIN, ["numerics.nodes=7"], "numerics.nodes"),
    (PINNED_SKEIN, ['numerics.nodes="64"'], "numerics.nodes"),
    (PINNED_SKEIN, ["numerics.dt=1"], "numerics.dt"),
    (PINNED_SKEIN, ["numerics.integrator=rk4"], "numerics.integrator"),
    (PINNED_SKEIN, ["numerics.rtol=0"], "numerics.rtol"),
    (PINNED_SKEIN, ["numerics.rtol=1"], "numerics.rtol"),
    (PINNED_SKEIN, ["numerics.rtol=-1e-3"], "numerics.rtol"),
    (PINNED_SKEIN, ["numerics.rtol=1e-4", "numerics.atol=-1e-9"], "numerics.atol"),
    (PINNED_SKEIN, ["numerics.rtol=1e-4", "numerics.dt_min=1e-3", "numerics.dt_max=1e-4"],
     "numerics.dt_min"),
    (PINNED_SKEIN, ["numerics.rtol=1e-4", "numerics.dt=1e-3", "numerics.dt_max=1e-4"],
     "numerics.dt"),
    (PINNED_SKEIN, ["numerics.sawtooth_damping=1.5"], "numerics.sawtooth_damping is not a known setting"),
    (PINNED_SKEIN, ["output.every=1e-6"], "output.every"),
    (PINNED_SKEIN, ["flow.direction=[0, 0]"], "flow.direction"),
    (PINNED_SKEIN, ["flow.direction=[1, 0, 0, 0]"], "flow.direction"),
    (PINNED_SKEIN, ["flow.kind=vortex"], "flow.kind"),
    (PINNED_SKEIN, ["flow.kind=extension", "flow.rate=10"], "flow.direction"),
    (QUIET_FLOW, ["flow.kind=extension"], "flow.rate"),
    (QUIET_FLOW, ["flow.kind=cellular", "flow.speed=1", "flow.wavenumber=-1"], "flow.wavenumber"),
    (PINNED_SKEIN, ["thread.length=1e-6"], "thread.length"),
    (PINNED_SKEIN, ["thread.perturbation={ amplitude = 1e-3, mode = 0 }"], "thread.perturbation.mode"),
    (PINNED_SKEIN, ["thread.perturbation={ amplitude = 2.0 }"], "thread.perturbation.amplitude"),
    (PINNED_SKEIN, ["run.t_end=0"], "run.t_end"),
    (PINNED_SKEIN, ["numerics.dimensions=2", "thread.head_at=[0, 0, 1e-5]"], "numerics.dimensions"),
    (PINNED_SKEIN, ["thread.angle=45"], "thread.angle"),
    (PINNED_SKEIN, ['thread.angle="45 grad"'], "thread.angle"),
    (PINNED_SKEIN, ["thread.shape=arc", "thread.arc_angle=400deg"], "thread.arc_angle"),
    (PINNED_SKEIN, ["output.every=1e308"], "output.every"),
    (PINNED_SKEIN, ["output.history_every=1e308"], "output.history_every"),
    (PINNED_SKEIN, ["numerics.checkpoint_every=1e308"], "numerics.checkpoint_every"),
    (PINNED_SKEIN, ["fluid.viscosity=1e308"], "fluid.viscosity"),
    (PINNED_SKEIN, ['output.dir=""'], "output.dir"),
    (PINNED_SKEIN, ['output.dir="out/a\\u0000b"'], "output.dir"),
    (PINNED_SKEIN, ['output.dir="out/' + "x" * 300 + '"'], "output.dir"),
    (PINNED_SKEIN, ['name=" "'], "name"),
    (PINNED_SKEIN, ['name=".."'], "name"),
    (PINNED_SKEIN, ["thread.points=" + "[" * 2000 + "]" * 2000], "thread.points"),
    (PINNED_SKEIN, ["thread.points=" + "[" * 40 + "]" * 40], "thread.points"),
    (PINNED_SKEIN, ["thread.head_at=[1e300, 0, 0]"], "thread.head_at"),
    (PINNED_SKEIN, ["numerics.nodes=" + "9" * 40], "numerics.nodes"),
    (PINNED_SKEIN, ['run.stop="' + "x" * 5000 + '"'], "run.stop"),
]


def bad_files() -> list[Path]:
    return sorted(BAD.glob("*.toml"))


def expected_field(path: Path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# expect: "), f"{path.name} has no '# expect: <field>' first line"
    return first[len("# expect: "):].strip()


@pytest.fixture(autouse=True)
def no_run(monkeypatch):
    """A refused scene must never reach the model."""
    def tripwire(*args, **kwargs):
        raise AssertionError("a bad scene reached run_scene")
    monkeypatch.setattr(filament.runner, "run_scene", tripwire)


def run_cli(capsys, tmp_path, scene_path, sets=()):
    out = tmp_path / "out"
    argv = ["run", str(scene_path), "--out", str(out)]
    for item in sets:
        argv += ["--set", item]
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured, out


def assert_refused(code, captured, out, field):
    err = captured.err
    assert code == 2, err
    assert "Traceback" not in err and "Traceback" not in captured.out
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert err.startswith(f"error: {field} "), f"expected field {field!r}: {err!r}"
    assert captured.out == ""
    assert not out.exists()


def test_cases_cover_every_table_and_none_is_counted_twice():
    """At least 100 distinct refusals, and each table of the scene has some of its own."""
    from filament.scene import _TABLES

    fields = [expected_field(p) for p in bad_files()] + [field for _, _, field in SET_CASES]
    covered = {f.split(".")[0] for f in fields}
    assert [t.name for t in _TABLES if t.name not in covered] == []
    texts = {p.read_bytes() for p in bad_files()}
    sets = {(text, tuple(items)) for text, items, _ in SET_CASES}
    assert len(texts) == len(bad_files()) and len(sets) == len(SET_CASES)
    assert len(texts) + len(sets) >= 100


def test_base_scenes_are_the_valid_scenes_the_cases_start_from(tmp_path):
    """A --set case must be refused for its setting, not for its base scene: both bases
    load, and QUIET_FLOW really is the quiescent full-model variant of PINNED_SKEIN."""
    scenes = []
    for text in (PINNED_SKEIN, QUIET_FLOW):
        p = tmp_path / "base.toml"
        p.write_text(text)
        scenes.append(load_scene(p))
    pinned, quiet = scenes
    assert pinned.model == "reduced" and pinned.head.kind == "skein" and pinned.flow.speed > 0.0
    assert quiet.model == "filament" and quiet.flow.speed == 0.0
    assert quiet.head == pinned.head and quiet.thread == pinned.thread


@pytest.mark.parametrize("path", bad_files(), ids=lambda p: p.stem)
def test_bad_scene_file(path, capsys, tmp_path):
    assert_refused(*run_cli(capsys, tmp_path, path), expected_field(path))


@pytest.mark.parametrize("text, sets, field", SET_CASES,
                         ids=[" ".join(c[1])[:60] for c in SET_CASES])
def test_bad_setting(text, sets, field, capsys, tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    assert_refused(*run_cli(capsys, tmp_path, scene, sets), field)


def test_missing_scene_file(capsys, tmp_path):
    assert_refused(*run_cli(capsys, tmp_path, tmp_path / "nope.toml"), "scene")


def test_scene_is_a_directory(capsys, tmp_path):
    (tmp_path / "dir.toml").mkdir()
    assert_refused(*run_cli(capsys, tmp_path, tmp_path / "dir.toml"), "scene")


def test_subprocess_no_traceback(tmp_path):
    """The installed entry point path: nothing but one line escapes the process."""
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run(
        [sys.executable, "-m", "filament.cli", "run", str(BAD / "peel_exponent_high.toml"),
         "--out", str(out), "--set", "numerics.nodes=16"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr == "error: head.peel.exponent must be in [0, 1], got 1.5\n"
    assert not out.exists()


# ---- the Python API raises the same SceneError, with the field as an attribute
def test_api_error_carries_field():
    with pytest.raises(SceneError) as info:
        parse_scene({"fluid": {"viscosity": float("nan")}})
    assert info.value.field == "fluid.viscosity"
    assert str(info.value) == "fluid.viscosity must be finite, got nan"


def test_api_not_a_table():
    with pytest.raises(SceneError, match="^scene must be a table"):
        parse_scene([])  # type: ignore[arg-type]


def test_with_settings_refuses_like_set(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(PINNED_SKEIN)
    scene = load_scene(p)
    for settings, field in (({"thread.radius.x": 1.0}, "thread.radius"),
                            ({"head.peel.exponent": 2.0}, "head.peel.exponent"),
                            ({"numerics.nodes": True}, "numerics.nodes"),
                            (["head.peel.exponent=-1"], "head.peel.exponent")):
        with pytest.raises(SceneError) as info:
            with_settings(scene, settings)
        assert info.value.field == field


def test_messages_are_one_line():
    """A library message with a newline in it is folded into one line."""
    assert "\n" not in str(SceneError("scene", "line one\nline two"))


# ---- docs/input-errors.md is generated from these cases --------------------------------
DOC = REPO / "docs" / "input-errors.md"
DOC_HEAD = """# Refused inputs

A scene is checked completely before any work: `filament run` stops with exit status 2
and prints one line, `error: <field> <problem>, got <value>`, naming the field in the
dotted form `--set` uses. No output directory is made. The Python API raises
`filament.scene.SceneError` with the same text (`.field` holds the field name).

Every message below was produced by running the case (the files in `tests/bad_scenes/`,
the `--set` table and the two file cases in `tests/test_bad_input.py`); regenerate with

    python tests/test_bad_input.py > docs/input-errors.md

(`tests/test_bad_input.py::test_doc_is_current` fails when this page is stale).
The last section lists the refusals about output folders, `--resume` and studies, checked
when a run or study starts (exit status 2 and one line as well; docs/output.md describes
the run lock and the exit status 5 of a failed write).
"""


def _message(argv: list[str]) -> str:
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    assert code == 2, argv
    return err.getvalue().strip()


def doc_text() -> str:
    """The markdown page; cases run from the repository root so paths read relative."""
    import tempfile
    here = os.getcwd()
    os.chdir(REPO)
    groups: dict[str, list[tuple[str, str]]] = {}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = str(Path(tmp) / "out")
            groups["scene file unreadable"] = [
                ("file does not exist", _message(["run", "no_such_scene.toml", "--out", out])),
                ("a directory", _message(["run", "tests/bad_scenes/data", "--out", out]))]
            for path in bad_files():
                klass, what = path.read_bytes().split(b"\n")[1].decode("ascii")[2:].split(" | ")
                rel = path.relative_to(REPO).as_posix()
                groups.setdefault(klass, []).append(
                    (f"{what} (`{path.name}`)", _message(["run", rel, "--out", out])))
            base = Path(tmp) / "scene.toml"
            rows = []
            for text, sets, _ in SET_CASES:
                base.write_text(text)
                argv = ["run", str(base), "--out", out]
                for item in sets:
                    argv += ["--set", item]
                rows.append((" ".join(f"`--set {s}`" for s in sets), _message(argv)))
            groups["`--set` overrides (on a valid scene)"] = rows
        groups[RUN_GROUP] = run_folder_cases()
    finally:
        os.chdir(here)
    order = ["scene file unreadable", "unknown or misplaced key", "missing section or field",
             "wrong type", "not finite", "out of range", "unknown choice", "bad vector or matrix",
             "bad initial centreline", "inconsistent geometry or ends", "inconsistent run settings",
             "bad thread entry"]
    assert set(groups) - set(order) == {"`--set` overrides (on a valid scene)", RUN_GROUP}, set(groups)
    lines = [DOC_HEAD]
    for klass, rows in sorted(groups.items(), key=lambda kv: (order + [kv[0]]).index(kv[0])):
        lines += [f"## {klass[0].upper() + klass[1:]}", "", "| case | message |", "|---|---|"]
        lines += [f"| {case} | `{msg.replace('|', '&#124;')}` |" for case, msg in rows]
        lines.append("")
    return "\n".join(lines)


RUN_GROUP = "run folders, `--resume` and studies (checked when the run starts)"


def run_folder_cases() -> list[tuple[str, str]]:
    """Refusals about output folders and resuming, made in a scratch folder (relative
    names, so the messages read the same on every machine)."""
    import tempfile

    from filament.scene import load_scene, resolved_toml
    scene = str(REPO / "scenarios" / "paper" / "pinned_skein.toml")
    cellular = str(REPO / "scenarios" / "curved" / "cellular.toml")
    here = os.getcwd()
    saved = filament.runner.run_scene
    filament.runner.run_scene = _RUN_SCENE
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            os.chdir(tmp)
            Path("held").mkdir()
            Path("held/summary.json").write_text("{}")
            Path("held/.filament-run").write_text("filament run\n")
            Path("mine/frames").mkdir(parents=True)
            Path("mine/frames/wedding.mp4").write_bytes(b"x")
            full = resolved_toml(load_scene(scene, ["model=filament"]))
            for name in ("other", "ruined"):
                Path(name, "checkpoints").mkdir(parents=True)
                Path(name, "scene.toml").write_text(full)
            Path("ruined/checkpoints/checkpoint_0000000100.npz").write_bytes(b"PK\x03\x04 cut short")
            Path("notes").mkdir()
            Path("notes/thesis.tex").write_text("x")
            cases = [
                ("a folder that holds a run, without `--resume` or `--force`", ["run", scene, "--out", "held"]),
                ("`--force` on a folder no run wrote", ["run", scene, "--out", "mine", "--force"]),
                ("`--resume` where there is no checkpoint", ["run", scene, "--out", "empty", "--resume"]),
                ("`--resume` with another model than the run's", ["run", scene, "--out", "other", "--resume"]),
                ("`--resume` with a changed value",
                 ["run", scene, "--out", "other", "--resume", "--model", "filament",
                  "--set", "head.peel.force_ratio=50"]),
                ("`--resume` with no valid checkpoint left",
                 ["run", scene, "--out", "ruined", "--resume", "--model", "filament", "--quiet"]),
                ("`sweep` into a folder that holds results", ["sweep", scene, "--param",
                                                              "head.peel.exponent=0.5", "--out", "held"]),
                ("`sweep --force` on a folder no study wrote", ["sweep", scene, "--param",
                                                                "head.peel.exponent=0.5", "--out", "notes",
                                                                "--force"]),
                ("`research angle` where the flow does not stretch at the pivot",
                 ["research", "angle", cellular, "--pivot", "head", "--out", "angles", "--set",
                  "thread.head_at=[5e-4, 5e-4, 0]"]),
                ("`research angle --angles` (degrees or radians? the unit goes in the name)",
                 ["research", "angle", cellular, "--angles", "0,15,30", "--out", "angles"]),
            ]
            for what, argv in cases:
                rows.append((what, _message(argv)))
            real = sys.modules.get("dask.distributed", rows)  # rows: a stand-in for "absent"
            sys.modules["dask.distributed"] = None  # import fails as if dask were not installed
            try:
                rows.append(("`sweep --scheduler` without dask installed",
                             _message(["sweep", scene, "--param", "head.peel.exponent=0.5", "--out",
                                       "s", "--scheduler", "tcp://localhost:8786"])))
            finally:
                if real is rows:
                    del sys.modules["dask.distributed"]
                else:
                    sys.modules["dask.distributed"] = real
    finally:
        filament.runner.run_scene = saved
        os.chdir(here)
    return rows


def test_doc_is_current():
    assert DOC.read_text(encoding="utf-8") == doc_text(), \
        "docs/input-errors.md is stale: python tests/test_bad_input.py > docs/input-errors.md"


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.stdout.write(doc_text())
