"""Stability of the full filament model on the hard cases.

Each test says what "stable" means for its case and asserts the measured numbers;
the measurements live in :mod:`filament.benchmarks.stability` (``filament bench
stability`` prints them as the table of docs/stability.md).  References: the
reduced models of SPEC section 2 (``filament.reduced``) and the paper's
near-depletion analysis (sec. "Pinned thread", "a mathematical oddity": for a
skein whose drag vanishes with it, ``t_dep`` is finite iff m > 1/3).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from filament.benchmarks import stability as S
from filament.engine import Filament
from filament.kernels import step as K

REPO = Path(__file__).resolve().parents[1]


def finite_state(f: Filament) -> bool:
    return bool(np.isfinite(f.X).all() and np.isfinite(f.lrem).all())


# ----------------------------------------------------------------------------- near depletion
@pytest.mark.parametrize("key", ["A", "C"])
def test_slow_depletion_m_below_one_third(key):
    """m = 1/4, sphere-limited drag (A, C): depletion takes infinite time.

    Stable means: no NaN; t_dep reported as None (never a resolution-dependent
    number); t50 the same for N = 32, 64 and dt, dt/2 to 1e-4 relative and within
    1e-4 of the reduced model's; the skein still holds (a tiny amount of) thread.
    """
    r = S.measure_near_depletion_slow(key, m=0.25)
    assert r["t_dep_ref"] is None
    for row in r["rows"]:
        assert row["finite"], row
        assert row["status"] == "running", row
        assert row["t_dep"] is None, row
        assert 0.0 < row["remaining"] < 1e-9, row
    assert r["t50_spread"] < 1e-4
    assert r["t50_error"] < 1e-4


@pytest.mark.parametrize("key, tol", [("A", 5e-4), ("C", 1e-3)])
def test_depletion_time_converges_m_above_one_third(key, tol):
    """m = 1/2 (A, C): t_dep is finite and converges as dt is halved twice.

    Stable means: every run reports t_dep; the differences between successive
    refinements shrink (by at least 2x); the finest is within ``tol`` (relative) of
    the reduced model (for C the full model's 3R/(2 delta) drag term is the same as
    the reduced equation's, so the residual is discretisation).
    """
    r = S.measure_depletion_convergence(key, m=0.5)
    assert all(row["t_dep"] is not None for row in r["rows"]), r
    d = r["differences"]
    assert d[1] < 0.5 * d[0], d
    assert r["error_finest"] < tol, r


# ----------------------------------------------------------------------------- m = 0 threshold
def test_threshold_below_alpha_stalls_exactly():
    """m = 0, case A with P = 0.99: the drive 6 pi mu R0 U is below alpha from the start.

    Stable means: L stays L0 exactly and V is exactly 0 at every step.
    """
    r = S.measure_threshold(0.99, t_end=0.05)
    assert r["L_final"] == r["L0"]
    assert r["V_max"] == 0.0
    assert r["finite"]


def test_threshold_crossed_during_run_stops_without_chatter():
    """m = 0, case A with P = 2: peels until R = R0/2, where the drive falls to alpha.

    Near the stall V = U - alpha/(6 pi mu R(L)) is proportional to L_stall - L, so L
    approaches the stall exponentially (V -> 0, never exactly 0 in finite time).
    Stable means: after its peak V only decays (never negative, peeling/stalled
    switches at most once: no chatter; no rise above the round-off of the end
    tension, 2e-11 U: the coupled solve works in absolute positions of a 15 cm thread,
    and the end tension it gives carries ~1e-12 relative noise, measured rises up to
    8.4e-12 U); after 2 s (about 40 decay times) V < 1e-9 U and L is the reduced
    model's stall length to 1e-9 relative without overshooting it.
    """
    r = S.measure_threshold(2.0, t_end=2.0)
    assert r["finite"]
    assert r["switches"] <= 1, r
    assert not r["V_negative"]
    assert r["V_rise_after_peak"] <= 2e-11 * S.U, r
    assert r["V_final"] < 1e-9 * S.U, r
    assert r["L_final"] <= r["L_stall_ref"] * (1 + 1e-12), r
    assert abs(r["L_final"] - r["L_stall_ref"]) < 1e-9 * r["L_stall_ref"], r
    assert 0.0 < r["V_max"] <= S.U


# ----------------------------------------------------------------------------- force ratio
@pytest.mark.parametrize("key", ["A", "B"])
@pytest.mark.parametrize("P", [1e-2, 1e-1, 1.0, 10.0, 1e2, 1e3])
def test_force_ratio_range(key, P):
    """P from 1e-2 to 1e3, m = 1/2, 32 nodes, dt = t50/2000.

    Stable means: no NaN; t50 within 1e-3 (relative) of the reduced model; the peel
    speed never exceeds the kinematic limit U (V <= U (1 + 1e-9)), and at P = 1e3 it
    comes within 1e-2 of it.
    """
    r = S.measure_force_ratio(key, P)
    assert r["finite"] and r["status"] == "running", r
    assert r["t50_error"] < 1e-3, r
    assert r["V_over_U"] <= 1.0 + 1e-9, r
    if P >= 1e3:
        assert r["V_over_U"] > 0.99, r


# ----------------------------------------------------------------------------- bending at depletion
def test_depletion_with_bending_no_spike():
    """Case A, m = 1/2, E = 1e-17 N m^2, slightly curved: the skein radius goes to 0.

    Stable means: the run depletes (the head becomes a free end) and the head node's
    speed |X_t| over the 50 steps before and the 50 after depletion stays below U
    (no spike from the vanishing sphere); the state stays finite.
    """
    r = S.measure_bending_depletion(E=1e-17)
    assert r["t_dep"] is not None
    assert r["head_code"] == K.END_FREE
    assert r["finite"] and r["status"] == "running"
    assert r["max_speed_before"] < 1.0, r
    assert r["max_speed_after"] < 1.0, r


def test_stiff_bending_huge_dt_relaxes_monotonically():
    """A free arc (1 rad) relaxing in still fluid, E = 1e-15, N = 512, dt = 1e6 dt_explicit.

    dt_explicit = eta h^4 / (E (1 + 2 delta)); at N = 512 this dt is 7e-3 of the
    slowest mode's relaxation time, so 300 steps cover about two of them.  Stable
    means: finite; the bending energy never rises (by more than 1e-12 of its initial
    value) and falls by at least 20x; the segment lengths stay within 1e-3 (measured
    7.2e-5: a step whose segments come out more than 1e-4 off is relinearised).
    """
    r = S.measure_stiff_bending(E=1e-15, ratio=1e6)
    assert r["dt_ratio"] >= 1e6 * (1 - 1e-12)
    assert r["finite"] and r["status"] == "running"
    assert r["max_relative_rise"] <= 1e-12, r
    assert r["energy_final"] < 0.05 * r["energy_initial"], r
    assert r["max_length_error"] < 1e-3, r


@pytest.mark.parametrize("relaxation_times", [1e2, 1e3])
def test_step_far_longer_than_the_relaxation_straightens_the_thread(relaxation_times):
    """Same arc at N = 32, with dt = 1e2 and 1e3 slowest bending relaxation times
    (tau_1 = eta L^4 / (E (1+2 delta) beta^4), beta L = 4.73).

    Stable means: no refusal; the first step takes the shape to straight (bending
    energy below 1e-2 of the initial), and the energy never rises (up to round-off,
    1e-12 of the initial) over 30 steps."""
    r = S.measure_stiff_bending(E=1e-15, tau_ratio=relaxation_times, nodes=32, steps=30)
    assert r["status"] == "running" and r["finite"], r
    assert r["energy_after_one_step"] < 1e-2 * r["energy_initial"], r
    assert r["max_relative_rise"] <= 1e-12, r


# ----------------------------------------------------------------------------- growth
def test_sixteen_hundred_fold_growth():
    """Case A (paper numbers, m = 1/2) to depletion: 100 um -> 16.7 cm.

    Stable means: growth >= 1,600x, max length error < 1e-6, and the wall time per
    step in the last fifth of the run is < 3x that of the first fifth (a fixed grid:
    cost must not grow with L; a generous sanity bound, not a benchmark).
    """
    r = S.measure_growth(nodes=128, dt=2.5e-5)
    assert r["t_dep"] is not None
    assert r["growth"] > 1600
    assert r["max_length_error"] < 1e-6, r
    assert r["ratio"] < 3.0, r


# ----------------------------------------------------------------------------- ill-posed
ARC_IN_COMPRESSION = dict(
    flow={"kind": "extension", "rate": 10.0},
    thread={"radius": 1e-6, "length": 1e-4, "shape": "arc", "arc_angle": 0.5,
            "angle": math.pi / 2, "head_at": [0.0, 5e-5, 0.0]},
    numerics={"nodes": 32, "dt": 1e-3})

ARC_TOML = textwrap.dedent("""\
    name = "arc_in_compression"
    model = "filament"
    [fluid]
    viscosity = 1.0e-3
    [flow]
    kind = "extension"
    rate = 10.0
    [thread]
    radius = 1.0e-6
    length = 1.0e-4
    shape = "arc"
    arc_angle = 0.5
    angle = 1.5707963267948966
    head_at = [0.0, 5.0e-5, 0.0]
    [tail]
    kind = "free"
    [head]
    kind = "free"
    [run]
    t_end = 0.1
    stop = "t_end"
    [numerics]
    nodes = 32
    dt = 1.0e-3
    [output]
    every = 0.01
    """)


def test_compressed_arc_without_bending_is_ill_posed():
    """E = 0, an arc along the compressional axis of an extension: negative tension.

    Stable means: ``advance`` returns "ill-posed" instead of stepping into the
    ill-posed problem; the message is one line naming the negative tension and
    suggesting bending; the state is the last good one (here the initial one: t
    and steps unchanged, finite).
    """
    f = Filament(S.synthetic_scene(**ARC_IN_COMPRESSION))
    X0 = f.X.copy()
    assert f.advance(100) == "ill-posed"
    assert "\n" not in f.message
    assert "tension" in f.message and "< 0" in f.message and "bending_modulus" in f.message
    assert f.steps == 0 and f.t == 0.0
    assert finite_state(f) and np.array_equal(f.X, X0)
    # with bending the same scene runs
    g = Filament(S.synthetic_scene(**{**ARC_IN_COMPRESSION, "thread": {
        **ARC_IN_COMPRESSION["thread"], "bending_modulus": 1e-17}}))
    assert g.advance(100) == "running" and finite_state(g)


def test_compressed_arc_cli_exit_status_4(tmp_path):
    """The same scene through ``filament run``: exit status 4, one line on stderr."""
    scene = tmp_path / "arc.toml"
    scene.write_text(ARC_TOML)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "filament.cli", "run", str(scene), "--out", str(out),
                        "--quiet"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 4, p.stderr
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "tension" in err[0] and "bending_modulus" in err[0], p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_status"] == 4 and summary["status"] == "ill-posed"


# ----------------------------------------------------------------------------- extremes
def test_very_slender_thread():
    """r = 1e-9 m (eps = 1e-5, Lmax = 1.7e5 m) in case A for 200 steps: finite, growing."""
    f = Filament(S.paper_scene("pinned_thread", {"thread.radius": 1e-9, "run.t_end": 0.02}))
    assert S.run_to(f, 0.02) == "running"
    assert finite_state(f)
    assert f.length > 100 * f.par[K.P_L0]
    assert f.max_length_error < 1e-6


def test_tiny_initial_length():
    """L0 = 3 r (the thread 17x shorter than the skein's radius), case B at the paper's alpha.

    Stable means: finite; t_dep reported and within 1e-3 (relative) of the reduced
    model with the same L0 and alpha (the thread drag, proportional to L, starts 33x
    weaker than in the paper, so t_dep is longer: 0.37 s, not 0.23 s).
    """
    from filament.reduced.cases import pinned_skein
    from filament.reduced.times import unravel_times

    alpha = S.paper_scene("pinned_skein").head.peel.coefficient
    f = Filament(S.paper_scene("pinned_skein", {"thread.length": 3e-6, "run.t_end": 0.6,
                                                "head.peel": {"coefficient": alpha, "exponent": 0.5}}))
    S.run_to(f, 0.6, stop_at_depletion=True)
    assert finite_state(f) and f.t_dep is not None
    assert f.max_length_error < 1e-6
    ref = unravel_times(pinned_skein(coefficient=alpha, exponent=0.5, initial_length=3e-6))
    assert abs(f.t_dep - ref.t_dep) < 1e-3 * ref.t_dep, (f.t_dep, ref.t_dep)


def test_huge_initial_length():
    """L0 = 1e3 R0 = 5 cm in case A: depletes, finite, length kept."""
    f = Filament(S.paper_scene("pinned_thread", {"thread.length": 5e-2, "thread.head_at": [5e-2, 0, 0]}))
    S.run_to(f, 0.25, stop_at_depletion=True)
    assert finite_state(f) and f.t_dep is not None
    assert f.length == pytest.approx(f.scene.max_length, rel=1e-12)
    assert f.max_length_error < 1e-6


def test_skein_at_stagnation_point():
    """Case C with the thread centred on the stagnation point (head at L0/2).

    Stable means: finite; t_dep agrees to 1e-6 with the paper scene's (the reduced
    model is translation invariant along the axis); length error < 1e-6.
    """
    ref = Filament(S.paper_scene("free_skein_thread"))
    S.run_to(ref, 2.0, stop_at_depletion=True)
    f = Filament(S.paper_scene("free_skein_thread", {"thread.head_at": [5e-5, 0, 0]}))
    S.run_to(f, 2.0, stop_at_depletion=True)
    assert finite_state(f) and f.t_dep is not None
    assert abs(f.t_dep - ref.t_dep) < 1e-6 * ref.t_dep
    assert f.max_length_error < 1e-6


def test_long_run_1e5_steps():
    """1e5 steps of case A (N = 16, dt = 1e-5, m = 1/4: never depletes).

    Stable means: finite; t = 1e5 dt to 1e-9; t_dep None; length error < 1e-9.
    """
    f = Filament(S.paper_scene("pinned_thread", {"numerics.nodes": 16, "numerics.dt": 1e-5,
                                                 "head.peel.exponent": 0.25, "run.t_end": 1.0}))
    assert S.run_to(f, 1.0) == "running"
    assert f.steps == 100_000
    assert abs(f.t - 1.0) < 1e-9
    assert finite_state(f) and f.t_dep is None
    assert f.max_length_error < 1e-9


def _held_skein_towards_pinned_end(dt):
    return Filament(S.held_ends_buckling_scene(dt))


def test_held_skein_towards_pinned_end():
    """Held skein at the tail, pinned head, shear 10 1/s, E = 1e-16, arc 0.125 rad, N = 24
    (the combination tests/test_properties.py leaves out).  The thread, held at both
    ends, is compressed (T ~ -1e-7 N, the Euler load pi^2 E / L^2) and buckles; the
    buckling grows in about 25 us.

    Stable means: at dt = 1e-5 s, 300 steps run to a steady buckled shape (finite,
    peel speed 0: a compressed skein does not peel); at dt = 1e-4 s, four times the
    growth time, the coupled step still runs (no refusal) to the same steady shape,
    within 1e-2 of the thread length."""
    f = _held_skein_towards_pinned_end(1e-5)
    assert f.advance(300) == "running" and finite_state(f)
    assert f.peel_speeds.tolist() == [0.0, 0.0] and f.end_tensions[0] < 0
    g = _held_skein_towards_pinned_end(1e-4)
    assert g.advance(150) == "running" and finite_state(g) and np.isfinite(g.tension).all()
    assert np.abs(g.positions - f.positions).max() < 1e-2 * f.length


# ----------------------------------------------------------------------------- NaN guard
def _injecting(f: Filament, at_step: int, node: int = 3):
    """Make ``f`` meet a NaN at ``node`` once it has taken ``at_step`` steps."""
    orig = f.advance

    def advance(n):
        if f.steps < at_step:
            return orig(min(n, at_step - f.steps))
        f.X[node, 0] = np.nan
        return orig(n)
    f.advance = advance
    return f


def test_nan_guard_stops_with_blowup():
    """A NaN injected into the position of node 3 after 10 steps (case A).

    Stable means: ``advance`` returns "blowup" and does not step (t, steps kept);
    the message names the time, the quantity, a node and what to change.
    """
    f = Filament(S.paper_scene("pinned_thread"))
    assert f.advance(10) == "running"
    f.X[3, 0] = np.nan
    assert f.advance(5) == "blowup"
    assert f.steps == 10 and f.t == pytest.approx(10 * f.dt)
    msg = f.message
    assert "non-finite" in msg and "t = 0.001 s" in msg and "node" in msg
    assert "numerics.dt" in msg and "last good state" in msg and "\n" not in msg
    with pytest.raises(RuntimeError):
        f.advance(1)


def test_nan_guard_keeps_last_good_tension():
    """After "blowup" the reported tension is the last good step's (finite)."""
    f = Filament(S.paper_scene("pinned_thread"))
    f.advance(10)
    T_good = f.tension.copy()
    f.X[3, 0] = np.nan
    assert f.advance(1) == "blowup"
    assert np.array_equal(f.tension, T_good)


def test_absurd_dt_returns_blowup():
    """Free thread in extension, dt = 1 s (lambda dt = 10): the explicit flow term diverges.

    Stable means: ``advance`` returns "blowup", "singular" or "unresolved" (a step that
    leaves the segments more than 1e-3 off their length is not accepted) -- not an
    exception -- with a finite last state: no ZeroDivisionError escapes the compiled
    kernel when end nodes coincide.
    """
    f = Filament(S.synthetic_scene(flow={"kind": "extension", "rate": 10.0},
                                   numerics={"nodes": 16, "dt": 1.0},
                                   run={"t_end": 1e6, "stop": "t_end"}))
    st = f.advance(2000)
    assert st in ("blowup", "singular", "unresolved"), st
    assert finite_state(f)


def test_straight_thread_held_at_both_ends_is_reported_as_such():
    """Case B with its tail pinned too: the ends fix the length of the straight thread.

    The linear system is singular (a uniform tension moves nothing); the message must say
    why instead of blaming collapsed nodes, and the state stays the initial one.
    """
    f = Filament(S.paper_scene("pinned_skein", {"tail.kind": "pinned"}))
    X0 = f.positions.copy()
    assert f.advance(5) == "singular"
    assert "held at both ends" in f.message and "coinciding" not in f.message
    assert np.array_equal(f.positions, X0)


def test_nan_guard_through_the_cli(tmp_path, monkeypatch, capsys):
    """``filament run`` on case A with a NaN injected at step 200: exit status 3.

    Stable means: the summary says blowup (exit_status 3, the message as stop_reason,
    200 steps); frames.pvd and a checkpoint exist and the checkpoint is at step 200
    (the last good step) with finite stored thread.
    """
    from filament import cli, engine
    from filament.output.checkpoint import load_checkpoint

    orig_init = engine.Filament.__init__

    def init(self, scene):
        orig_init(self, scene)
        _injecting(self, 200)
    monkeypatch.setattr(engine.Filament, "__init__", init)
    out = tmp_path / "out"
    code = cli.main(["run", str(S.PAPER / "pinned_thread.toml"), "--model", "filament",
                     "--out", str(out), "--quiet"])
    assert code == 3
    err = capsys.readouterr().err
    assert "non-finite" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_status"] == 3 and summary["status"] == "blowup"
    assert summary["steps"] == 200 and "non-finite" in summary["stop_reason"]
    assert (out / "frames.pvd").is_file()
    assert any((out / "checkpoints").iterdir())
    state, _ = load_checkpoint(out / "checkpoints")
    assert int(state["sc"][K.S_STEPS]) == 200
    assert np.isfinite(state["lrem"]).all()


def held_skein_in_shear():
    """Straight thread at 1 rad in shear 10 1/s, E = 0, held skein (R0 = 20 um, P = 7, m = 1)
    at the head, free tail, N = 16, dt = 1e-4 s: a scene of the property-test family in
    which an odd-even pattern of segment lengths next to the skein is invisible to node
    tensions (a collocated grid)."""
    return Filament(S.held_skein_in_shear_scene(16))


def sawtooth_part(f):
    """Largest high-pass part (2 c_j - c_(j-1) - c_(j+1))/4 of the segment errors c_j."""
    seg = np.linalg.norm(np.diff(f.positions, axis=0), axis=1) / (f.length / (f.nodes - 1)) - 1.0
    return float(np.abs(0.25 * (2.0 * seg[1:-1] - seg[:-2] - seg[2:])).max())


def test_held_skein_without_bending_keeps_its_segments():
    """A held skein without bending, where tensions on the nodes would let an odd-even
    (sawtooth) pattern of segment lengths grow unseen.  With the
    tension on the segments and the constraint imposed at the new time level, and no
    damping: the first step's linearisation leaves at most 1e-4 (the relinearisation
    bound; measured 1.1e-5), after which every segment keeps its length (final error
    below 1e-9, measured 3.2e-11) and no sawtooth part is above 1e-10 (7e-12)."""
    from filament.kernels import layout as KL
    f = held_skein_in_shear()
    assert f.advance(150) == "running"
    assert f.max_length_error < 1e-4, f.max_length_error
    assert f.diag[KL.D_LENERR] < 1e-9, f.diag[KL.D_LENERR]
    assert sawtooth_part(f) < 1e-10


# ----------------------------------------------------------------------------- given shapes
def test_coarse_polyline_on_a_fine_grid_runs(tmp_path):
    """scenarios/hard/polyline_4096.toml through ``filament run``: a nearly straight 1 mm
    thread given as 201 points (a half sine wave of amplitude 2 um), E = 1e-17 N m^2,
    N = 4096 (20 nodes per given segment), dt = 1e-4 s, free ends at 0.5 rad in shear
    10 1/s, 1000 steps.

    Stable means: exit 0 after all 1000 steps; no kink from the resampling (the
    initial max curvature is the sine's A (pi/L)^2 to 1e-3; measured 2e-5); the
    bending energy never rises (measured: falls 22-fold, no rise); the tension stays
    positive (the thread is in the extensional quadrant); length error below 1e-6
    (measured 4.0e-8, in the first step); orientation the rigid Jeffery rod's
    cot theta = cot 0.5 + gamma t to 1e-3 rad (measured 6e-7: the thread is nearly
    straight)."""
    import csv

    from filament import cli

    out = tmp_path / "run"
    code = cli.main(["run", str(S.HARD / "polyline_4096.toml"), "--out", str(out), "--quiet",
                     "--set", "output.every=0.05"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == 1000, summary
    assert summary["max_length_error"] < 1e-6, summary
    assert summary["min_tension"] > 0.0, summary
    with open(out / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    energy = np.array([float(r["bending_energy"]) for r in rows])
    A, L = 2e-6, 1e-3
    assert abs(float(rows[0]["max_curvature"]) / (A * (math.pi / L) ** 2) - 1.0) < 1e-3
    assert np.all(np.diff(energy) <= 1e-12 * energy[0]), np.diff(energy).max()
    assert energy[-1] < 0.1 * energy[0]
    jeffery = math.atan(1.0 / (1.0 / math.tan(0.5) + 10.0 * float(rows[-1]["t"])))
    assert abs(float(rows[-1]["orientation"]) - jeffery) < 1e-3


def test_stiff_wavy_thread_relaxes_with_steps_far_longer_than_its_relaxation():
    """scenarios/hard/stiff_wave.toml: 1 mm, 1.5 sine waves of amplitude 10 um,
    E = 1e-12 N m^2, N = 256, dt = 1e-3 s = 290 slowest relaxation times
    (tau_1 = 3.4 us), free ends, quiescent fluid, 20 steps.

    Stable means: no refusal; the first step takes the shape nearly straight (bending
    energy below 1e-6 of the initial; measured 1.7e-7), the energy never rises above
    round-off (1e-12 of the initial; measured 6e-20) and the length error stays below
    the relinearisation bound 1e-4 (measured 3.3e-6)."""
    r = S.measure_bending_history(S.HARD / "stiff_wave.toml")
    e = np.array(r["energy"])
    assert r["status"] == "running" and r["steps"] == 20 and r["finite"], r["message"]
    assert e[1] < 1e-6 * e[0], e[:3]
    assert r["max_relative_rise"] <= 1e-12, r["max_relative_rise"]
    assert r["max_length_error"] < 1e-4, r["max_length_error"]


def test_error_control_stops_at_its_floor_with_advice(tmp_path, capsys):
    """A skein of the time-periodic cellular flow whose long thread folds back against it at
    the grid scale (docs/mixing.md, member 3): with error control and no numerics.dt_min the
    controller asks for ever smaller steps there.  It stops at the floor, 1e-14 of run.t_end,
    with exit 3 and advice, instead of driving dt to 1e-84 s into a singular solve (the
    grid held at its 128 nodes, the turn limit just below pi: the fold turns by 3.04 rad)."""
    from filament.cli import main

    out = tmp_path / "fold"
    rc = main(["run", str(REPO / "scenarios" / "mixing" / "cellular_periodic.toml"),
               "--set", "thread.head_at=[0.0057062,0.0426682,0]", "--set", "thread.angle=3.46246",
               "--set", "numerics.rtol=1e-4", "--set", "output.frames=false",
               # on its own 128 nodes (with refinement, the grid follows the fold until
               # numerics.max_nodes and the run stops unresolved; docs/resolution.md)
               "--set", "numerics.refine=false", "--set", "numerics.max_turn=3.14159",
               "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 3 and summary["status"] == "blowup"
    assert "needs a step below 1e-14 s" in summary["stop_reason"]
    assert "more numerics.nodes" in summary["stop_reason"] and "singular" not in err
    assert summary["dt_min"] >= 1e-14


# ----------------------------------------------------------------------------- start-up
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 1e-2, 1e-1])
def test_stiff_start_does_not_move_the_thread(dt):
    """scenarios/hard/stiff_wave.toml (1 mm, E = 1e-12, free ends, quiescent fluid) at
    fixed steps 30 to 30,000 times its slowest bending relaxation (3.4 us), to 0.2 s.

    Free in a fluid at rest, the thread straightens about where it is: a resolved run
    (error control at rtol = 1e-7) moves its centroid by 0.0099 um.  Asserted: the
    centroid moves by at most 0.1 um at every step size (linearising the second step
    about the linear extrapolation through the first, backward-Euler one moves it by
    0.16, 1.6, 16 and 107 um, in proportion to dt; the backward-Euler prediction by
    0.03-0.04 um), and the bending energy never rises from one step to the next by more
    than 1e-12 of its initial value (round-off)."""
    from filament.benchmarks.stiff_start import drift_row

    r = drift_row(dt)
    assert r["status"] == "running"
    assert r["drift_um"] <= 0.1, r
    assert r["rise"] <= 1e-12, r
