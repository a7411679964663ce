"""The [hydrodynamics] scene table: parsing, effects, the refusals (exit 2, one line) of
what a model does not build, and the study command."""
import subprocess
import sys
from pathlib import Path

import pytest

from filament.scene import SceneError, load_scene, with_settings

ROOT = Path(__file__).resolve().parents[1]
PINNED = ROOT / "scenarios" / "paper" / "pinned_skein.toml"
PINNED_THREAD = ROOT / "scenarios" / "paper" / "pinned_thread.toml"


def test_defaults_off_and_not_in_effects():
    scene = load_scene(PINNED)
    assert not scene.hydrodynamics.skein_flow and not scene.hydrodynamics.nonlocal_sbt
    fx = scene.effects()
    assert "skein_flow" not in fx and "nonlocal" not in fx


@pytest.mark.parametrize("keys,names", [
    ({"hydrodynamics.skein_flow": True}, ["skein_flow"]),
    ({"hydrodynamics.nonlocal": True}, ["nonlocal"]),
    ({"hydrodynamics.skein_flow": True, "hydrodynamics.nonlocal": True}, ["skein_flow", "nonlocal"]),
    ({"hydrodynamics.skein_flow": False, "hydrodynamics.nonlocal": False}, []),
])
def test_effects_listed_when_on(keys, names):
    scene = with_settings(load_scene(PINNED), keys)
    fx = scene.effects()
    assert [f for f in fx if f in ("skein_flow", "nonlocal")] == names
    assert fx[-1] in ("planar", "3d")


def test_nonlocal_slenderness_limit():
    scene = load_scene(PINNED)
    r = scene.thread.radius
    ok = with_settings(scene, {"hydrodynamics.nonlocal": True, "thread.length": 10 * r})
    assert ok.hydrodynamics.nonlocal_sbt
    with pytest.raises(SceneError) as err:
        with_settings(scene, {"hydrodynamics.nonlocal": True, "thread.length": 9.9 * r})
    assert err.value.field == "hydrodynamics.nonlocal"


@pytest.mark.parametrize("scene,model,effect,text", [
    (PINNED, "reduced", "nonlocal", "is not part of the reduced model"),
    (PINNED_THREAD, "reduced", "skein_flow", "has an exact reduced model only for a held skein"),
])
def test_models_refuse_with_one_line(tmp_path, scene, model, effect, text):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-c", "import sys; from filament.cli import main; sys.exit(main())", "run", str(scene), "--model", model,
                        "--set", f"hydrodynamics.{effect}=true", "--out", str(out), "--quiet"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: hydrodynamics.{effect} ")
    assert text in lines[0]
    assert not out.exists()


def test_reduced_model_accepts_skein_flow_in_case_b():
    from filament.reduced.model import check_scene
    from filament.reduced.skein_flow import PinnedSkeinInSkeinFlow
    rs = check_scene(with_settings(load_scene(PINNED), {"hydrodynamics.skein_flow": True}))
    assert isinstance(rs.case, PinnedSkeinInSkeinFlow)


def test_research_hydrodynamics_runs_skein_flow_and_refuses_the_rest(tmp_path, capsys):
    import csv

    from filament.cli import main

    out = tmp_path / "study"
    rc = main(["research", "hydrodynamics", str(PINNED), "--out", str(out), "--quiet",
               "--set", "run.t_end=0.01", "--set", "run.stop=t_end"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "hydrodynamics.csv")))
    assert [r["variant"] for r in rows] == ["local", "skein_flow", "nonlocal", "both"]
    local = rows[0]
    assert local["status"] == "reached run.t_end" and float(local["steps"]) > 0
    assert float(local["rel_t50"] or 0.0) == 0.0
    by_variant = {r["variant"]: r for r in rows}
    for v in ("skein_flow", "nonlocal", "both"):
        r = by_variant[v]
        assert r["status"] == "reached run.t_end" and float(r["steps"]) == float(local["steps"])
        assert (out / "pinned_skein" / v / "history.csv").exists()
    assert (out / "hydrodynamics.png").stat().st_size > 0
    assert (out / "pinned_skein" / "local" / "history.csv").exists()
    # asking only for effects a scene cannot have (skein_flow without a sphere): exit 2,
    # one line, no files
    capsys.readouterr()
    bare = tmp_path / "bare.toml"
    text = PINNED.read_text().replace('kind = "skein"', 'kind = "pinned"')
    text = text.replace('stop = "depleted"', 'stop = "t_end"')
    bare.write_text("".join(line for line in text.splitlines(True)
                            if not line.startswith(("radius = 50e-6", "pinned = ", "peel = "))))
    rc = main(["research", "hydrodynamics", str(bare), "--out", str(tmp_path / "none"),
               "--variants", "skein_flow,both"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "needs a sphere on the thread" in err[0]
    assert not (tmp_path / "none").exists()


def test_full_model_p_min_matches_the_reduced_case_a():
    """P_min (t50 <= 0.4 s) of case A by the full model's bisection (bracket to 2 %) against
    the reduced model's exact bisection (docs/reduced.md: 0.641 at m = 1/2): within 3 %."""
    from filament.studies.hydro_study import p_min_full
    from filament.reduced.cases import paper_case
    from filament.reduced.grid import p_min

    exact = float(p_min(paper_case("A"), [0.5])[0])
    got = p_min_full(load_scene(PINNED_THREAD), "local", lo=0.3, hi=1.5, rtol=0.02)
    assert abs(got / exact - 1.0) < 0.03
