"""The mixing scenes of docs/mixing.md: what their comparison rests on.

* the steady and time-periodic cellular scenes differ only by the oscillation of the
  cell boundaries (and their names, descriptions and output folders), so the two
  ensembles isolate the time dependence;
* the 50-skein scene holds members of the time-periodic ensemble: thread ``s<i>`` has
  the release point and direction ``filament ensemble`` draws for member i (seed 1);
* docs/examples/threads_from_ensemble.py writes such a scene.
"""
import dataclasses
import importlib.util
from pathlib import Path

import pytest

import filament
from filament.studies.ensemble import draw_members, parse_ensemble

REPO = Path(__file__).resolve().parents[1]
MIXING = REPO / "scenarios" / "mixing"


def _example(name):
    spec = importlib.util.spec_from_file_location(name, REPO / "docs" / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_steady_and_periodic_scenes_differ_only_by_the_oscillation():
    steady = filament.load_scene(MIXING / "cellular_steady.toml")
    periodic = filament.load_scene(MIXING / "cellular_periodic.toml")
    assert steady.flow.amplitude == 0.0 and periodic.flow.amplitude == pytest.approx(5e-3)
    assert periodic.flow.frequency == pytest.approx(10.0)
    # omega = U k: the oscillation at the rotation rate of a cell centre
    assert 2 * 3.141592653589793 * periodic.flow.frequency == pytest.approx(
        periodic.flow.speed * periodic.flow.wavenumber, rel=1e-12)
    same_flow = dataclasses.replace(periodic.flow, amplitude=0.0, frequency=0.0)
    assert same_flow == steady.flow
    for table in ("fluid", "thread", "tail", "head", "run", "numerics"):
        assert getattr(steady, table) == getattr(periodic, table), table
    assert steady.raw["ensemble"] == periodic.raw["ensemble"]


def test_fifty_skein_scene_holds_ensemble_members():
    periodic = filament.load_scene(MIXING / "cellular_periodic.toml")
    fifty = filament.load_scene(MIXING / "cellular_periodic_50.toml")
    assert len(fifty.threads) == 50
    members = [int(t.name[1:]) for t in fifty.threads]
    draws = draw_members(parse_ensemble(periodic, max(members) + 1))
    for entry, i in zip(fifty.threads, members):
        x, y = draws[i]["thread.head_at"]
        assert entry.thread.head_at[:2] == (x, y)
        assert entry.thread.angle == draws[i]["thread.angle"]
        assert entry.head == periodic.head and entry.thread.length == periodic.thread.length
    assert fifty.flow == periodic.flow and fifty.numerics == periodic.numerics


def test_threads_from_ensemble_writes_a_scene_of_the_drawn_members(tmp_path):
    mod = _example("threads_from_ensemble")
    text = mod.threads_scene(str(MIXING / "cellular_periodic.toml"), 3, "three", 0.05, "three skeins")
    path = tmp_path / "three.toml"
    path.write_text(text)
    scene = filament.load_scene(path)
    assert [t.name for t in scene.threads] == ["s0", "s1", "s2"]
    draws = draw_members(parse_ensemble(filament.load_scene(MIXING / "cellular_periodic.toml"), 3))
    assert [t.thread.angle for t in scene.threads] == [d["thread.angle"] for d in draws]
    assert scene.output.every == 0.05 and "ensemble" not in scene.raw
