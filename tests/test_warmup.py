"""``filament warmup``: the kernels a scene's run calls, compiled (or loaded) ahead of it.

After a warm-up, the run of the same scene loads its kernels from numba's cache (no
compile notice); with no scene named, or a bad scene, the command refuses in one line.
"""
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "scenarios" / "paper" / "pinned_skein.toml"


def filament(*args, **kw):
    return subprocess.run([sys.executable, "-m", "filament.cli", *args], capture_output=True,
                          text=True, timeout=900, **kw)


def test_warmup_readies_the_kernels_a_run_then_loads(tmp_path):
    r = filament("warmup", str(SCENE), "--set", "numerics.nodes=16")
    assert r.returncode == 0, r.stderr
    assert "kernels ready in" in r.stderr and "1 scene(s)" in r.stderr
    out = tmp_path / "run"
    r = filament("run", str(SCENE), "--model", "filament", "--set", "numerics.nodes=16",
                 "--set", "run.t_end=0.002", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert "compiling kernels" not in r.stderr
    assert 0.0 < summary["compile_time_s"] < 30.0


def test_warmup_without_a_scene_refuses_in_one_line():
    r = filament("warmup")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "--all" in r.stderr


def test_warmup_of_a_bad_scene_names_the_field():
    r = filament("warmup", str(SCENE), "--set", "numerics.nodes=2")
    assert r.returncode == 2
    assert "numerics.nodes" in r.stderr and r.stderr.strip().count("\n") == 0
