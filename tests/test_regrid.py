"""Resolution that follows the thread: the redrawn grid, the monitor, the unresolved status.

References: the interpolation's order is that of degree-5 Lagrange interpolation (error
O(h^6) for a smooth curve); the projection restores |x_(j+1) - x_j| = L / (N - 1) to
round-off (Gauss-Newton on the constraint, quadratic convergence).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from filament import regrid as RG
from filament.engine import Filament
from filament.kernels import layout as KL
from filament.kernels.step import RELINEARISE_DEFECT
from filament.scene import SceneError, load_scene, parse_scene

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _helix(nodes: int, turns: float = 1.5, length: float = 1e-3) -> np.ndarray:
    """A helix of the given arclength (pitch angle 30 degrees), uniform in arclength."""
    s = np.linspace(0.0, length, nodes)
    rise = math.cos(math.radians(60.0))
    a = 2 * math.pi * turns / length           # angle per arclength
    r = math.sqrt(1.0 - rise ** 2) / a
    return np.stack([r * np.cos(a * s), r * np.sin(a * s), rise * s], axis=1)


def _segment_error(X: np.ndarray, h: float) -> float:
    return float(np.abs(np.linalg.norm(np.diff(X, axis=0), axis=1) / h - 1.0).max())


def test_a_regrid_keeps_the_length_to_round_off():
    X = _helix(65)
    L = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())
    for nodes in (97, 200, 40):
        Y = RG.project_onto_lengths(RG.resample_nodes(X, nodes), L / (nodes - 1))
        assert _segment_error(Y, L / (nodes - 1)) < 1e-12


def test_a_regrid_reproduces_a_smooth_curve_at_the_interpolants_order():
    """Resampling a circle's polyline from N to 2N - 1 nodes: the new nodes lie on the
    curve to O(h^6) (Lagrange degree 5), so the error falls ~64-fold per halving of h.
    Required: an observed order of at least 4 (the issue's minimum) on every halving."""
    errors = []
    for n in (17, 33, 65, 129):
        theta = np.linspace(0.0, 2.0, n)
        X = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        Y = RG.resample_nodes(X, 2 * n - 1)
        errors.append(float(np.abs(np.linalg.norm(Y, axis=1) - 1.0).max()))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert min(orders) >= 4.0, (errors, orders)


def test_segment_values_are_interpolated_at_the_midpoints():
    n = 40
    mid = (np.arange(n - 1) + 0.5) / (n - 1)
    f = np.sin(3 * mid)
    g = RG.resample_segments(f, 81)
    mid2 = (np.arange(80) + 0.5) / 80
    assert np.abs(g - np.sin(3 * mid2)).max() < 1e-7


def test_a_pinned_end_stays_put_in_the_projection():
    X = _helix(33) * (1 + 1e-3 * np.linspace(0, 1, 33))[:, None]
    L = 1e-3
    Y = RG.project_onto_lengths(X, L / 32, fixed=(True, False))
    assert np.array_equal(Y[0], X[0])
    assert _segment_error(Y, L / 32) < 1e-12


def test_new_node_counts_keep_their_limits_and_hysteresis():
    # refine: the turn to TARGET of the limit, at least MIN_GROWTH more segments
    n = RG.new_node_count(65, 0.09, 1e-6, 0.1, 0.0, 65, 10_000)
    assert (n - 1) >= 1.5 * 64 and (n - 1) >= 64 * 0.09 / 0.05
    # the cap
    assert RG.new_node_count(65, 0.09, 1e-6, 0.1, 0.0, 65, 80) == 80
    # in the band between COARSEN_AT and REFINE_AT: no change
    assert RG.new_node_count(200, 0.05, 1e-6, 0.1, 0.0, 65, 10_000) == 200
    # far inside: coarser, never below nodes_min
    assert RG.new_node_count(200, 0.01, 1e-6, 0.1, 0.0, 65, 10_000) == 65
    # spacing alone
    n = RG.new_node_count(65, 0.0, 2e-5, 0.1, 1e-5, 65, 10_000)
    assert 1e-5 * 0.5 * 0.99 <= 2e-5 * 64 / (n - 1) <= 1e-5


def test_the_default_spacing_is_the_bending_length():
    # (E / (mu gamma))^(1/4): E = 5e-18 N m^2, mu = 1e-3 Pa s, gamma = 63 1/s -> 94 um
    assert RG.default_max_spacing(5e-18, 1e-3, 20 * math.pi) == pytest.approx(9.44e-5, rel=1e-3)
    assert RG.default_max_spacing(0.0, 1e-3, 10.0) == 0.0
    assert RG.default_max_spacing(5e-18, 1e-3, 0.0) == 0.0


def _arc_scene(**numerics):
    """A curved E > 0 arc in planar extension, compressed along its chord at first (so it
    bends): it needs more nodes as it curls."""
    return parse_scene(_arc_data(**numerics))


def _arc_data(**numerics) -> dict:
    return {
        "name": "arc_regrid", "model": "filament",
        "fluid": {"viscosity": 1e-3},
        "flow": {"kind": "extension", "rate": 10.0, "axis": math.pi / 2},
        "thread": {"radius": 1e-6, "length": 2e-4, "bending_modulus": 1e-18, "shape": "arc",
                   "arc_angle": 2.5, "angle": 0.0, "head_at": [1e-4, 0.0, 0.0]},
        "tail": {"kind": "free"}, "head": {"kind": "free"},
        "run": {"t_end": 0.05, "stop": "t_end"},
        "numerics": {"nodes": 17, "dt": 2.5e-4, **numerics},
        "output": {"every": 0.0},
    }


def _run(fil, t):
    """Step to ``t`` (a multiple of the fixed step), through depletions."""
    while fil.status == "running" and fil.t < t - 1e-12:
        before = fil.steps
        st = fil.advance_to(t)
        if st == "depleted":
            fil.status = "running"
        assert fil.steps > before or fil.status != "running"
    return fil


def test_the_initial_grid_is_refined_to_the_turn_limit():
    fil = Filament(_arc_scene())
    assert RG.largest_turn(fil.X) > 0.1       # 2.5 rad over 16 segments
    _run(fil, 1e-3)
    assert fil.status == "running"
    assert fil.nodes > 17
    assert float(fil.diag[KL.D_MAXTURN]) <= 0.1
    # the steps' own constraint defect, which they keep below RELINEARISE_DEFECT
    assert fil.max_length_error < RELINEARISE_DEFECT


def test_without_refinement_an_unresolved_shape_stops_the_run():
    fil = Filament(_arc_scene(refine=False))
    _run(fil, 1e-3)
    assert fil.status == "unresolved"
    assert "numerics.max_turn" in fil.message and "numerics.refine = true" in fil.message
    assert fil.nodes == 17 and fil.steps == 0


def test_the_cap_stops_the_run_naming_max_nodes():
    fil = Filament(_arc_scene(max_nodes=20))
    _run(fil, 1e-3)
    assert fil.status == "unresolved"
    assert "numerics.max_nodes = 20" in fil.message


def test_a_run_that_regrids_keeps_its_length_and_its_turn_limit():
    fil = _run(Filament(_arc_scene(max_turn=0.05)), 0.05)
    assert fil.status == "running"
    r = fil.resolution_summary
    assert r["regrids"] >= 1 and r["nodes_max"] > 17
    assert r["max_turn_angle"] <= 0.05
    assert fil.max_length_error < RELINEARISE_DEFECT
    assert fil.resolution_problem() == ""


def test_regrids_add_no_time_error():
    """A curved, growing E > 0 thread (an arc peeling from a skein in extension) redrawn at
    the same times in every run (17 -> 33 -> 49 -> 65 nodes at t = 0.01, 0.02, 0.03 s), so
    that the runs differ only in dt; its end positions at t = 0.05 s over dt = 1e-3 ..
    2.5e-4 against dt / 8, and the same without the redraws.  The redraw carries the BDF
    history at sixth order in space, so the time errors with and without redraws agree
    (measured within 10 %; asserted within 25 %) and fall with dt at the scheme's own
    rate (measured down to dt = 1.25e-4: 1.65, 2.04, 0.97 with redraws, 1.68, 2.05, 1.14
    without, the stiff curved thread's pre-asymptotic range, docs/resolution.md)."""
    data = _arc_data(max_turn=3.0, refine=False)
    data["thread"]["head_at"] = [0.0, 0.0, 0.0]
    data["flow"]["axis"] = 0.0   # along the chord: the thread is pulled and peels
    data["head"] = {"kind": "skein", "radius": 2e-5, "pinned": True,
                    "peel": {"force_ratio": 10.0, "exponent": 0.5, "drag": "skein",
                             "velocity_scale": 1e-3}}
    sc = parse_scene(data)
    plans = {"redrawn": ((0.01, 33), (0.02, 49), (0.03, 65), (0.05, None)),
             "kept": ((0.05, None),)}

    def ends(dt, plan):
        fil = Filament(replace(sc, numerics=replace(sc.numerics, dt=dt)))
        for t, nodes in plan:
            _run(fil, t)
            assert fil.status == "running", fil.message
            if nodes:
                fil.regrid(nodes)
        assert fil.length > 1.002 * 2e-4   # it grew
        return np.concatenate([fil.X[0], fil.X[-1]])

    errs = {}
    for name, plan in plans.items():
        ref = ends(2.5e-4 / 8, plan)
        errs[name] = np.array([float(np.abs(ends(dt, plan) - ref).max())
                               for dt in (1e-3, 5e-4, 2.5e-4)])
    ratio = errs["redrawn"] / errs["kept"]
    assert np.all((ratio > 0.8) & (ratio < 1.25)), errs
    assert np.all(np.diff(errs["redrawn"]) < 0), errs


@pytest.mark.parametrize("key, value, field", [
    ("max_turn", 0.0, "numerics.max_turn"),
    ("max_turn", 3.2, "numerics.max_turn"),
    ("max_nodes", 10, "numerics.max_nodes"),
    ("max_spacing", -1e-6, "numerics.max_spacing"),
])
def test_bad_monitor_values_are_refused_naming_the_field(key, value, field):
    with pytest.raises(SceneError) as exc:
        _arc_scene(**{key: value})
    assert exc.value.field == field


def test_bad_values_exit_2_in_one_line(tmp_path):
    scene = (ROOT / "scenarios" / "paper" / "pinned_skein.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(scene.replace("[numerics]", "[numerics]\nmax_turn = 4.0"))
    p = subprocess.run([sys.executable, "-m", "filament.cli", "run", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "numerics.max_turn" in p.stderr
    assert not (tmp_path / "o" / "summary.json").exists()


def test_refinement_off_stops_with_status_unresolved_exit_1(tmp_path):
    """The CLI on a curved scene with refinement off: exit 1, one line of advice naming
    the key, summary status unresolved, the last good state and checkpoint kept."""
    scene = tmp_path / "arc.toml"
    scene.write_text("""
name = "arc_unresolved"
model = "filament"
[fluid]
viscosity = 1e-3
[flow]
kind = "extension"
rate = 10.0
axis = 1.5707963267948966
[thread]
radius = 1e-6
length = 2e-4
bending_modulus = 1e-18
shape = "arc"
arc_angle = 2.5
head_at = [1e-4, 0.0, 0.0]
[tail]
kind = "free"
[head]
kind = "free"
[run]
t_end = 0.01
stop = "t_end"
[numerics]
nodes = 17
dt = 2.5e-4
refine = false
[output]
every = 0.0
""")
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "filament.cli", "run", str(scene), "--out", str(out), "--quiet"],
                       capture_output=True, text=True)
    assert p.returncode == 1, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "unresolved" and summary["resolved"] is False
    assert "numerics.refine = true" in summary["stop_reason"]
    assert "numerics.refine = true" in p.stderr and "Traceback" not in p.stderr
    # the advice works when followed
    scene.write_text(scene.read_text().replace("refine = false", "refine = true"))
    p = subprocess.run([sys.executable, "-m", "filament.cli", "run", str(scene), "--out", str(out),
                        "--quiet", "--force"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["resolved"] is True
    assert summary["max_turn_angle"] <= 0.1 and summary["nodes_max"] > 17


def test_resume_across_a_regrid_is_bit_identical():
    sc = _arc_scene(max_turn=0.05)
    whole = _run(Filament(sc), 0.02)
    part = _run(Filament(sc), 0.01)
    assert part.resolution_summary["regrids"] >= 1
    saved = {k: np.array(v, copy=True) for k, v in part.state_dict().items()}
    fresh = Filament(sc)
    fresh.load_state_dict(saved)
    assert fresh.nodes == part.nodes
    _run(fresh, 0.02)
    assert fresh.nodes == whole.nodes
    assert np.array_equal(fresh.X, whole.X)
    assert np.array_equal(fresh.tension, whole.tension)


def test_straight_aligned_threads_keep_their_grid():
    """The paper's pinned-skein case (straight, aligned, E = 0): no regrid at all."""
    sc = load_scene(ROOT / "scenarios" / "paper" / "pinned_skein.toml")
    fil = _run(Filament(replace(sc, run=replace(sc.run, t_end=0.05))), 0.05)
    assert fil.resolution_summary["regrids"] == 0 and fil.nodes == sc.numerics.nodes
