"""Error-controlled steps (numerics.rtol): coefficients, delivered accuracy, hard cases.

Sources and tolerances:
* variable-step BDF2 is exact for quadratics (its defining property), checked on the
  coefficients the kernel uses, to 1e-12 relative, for step ratios 0.3 .. 2;
* delivered accuracy: t50 and t_dep of case B (against the reduced model) within
  10 rtol at rtol = 1e-5, and the 45-degree swing's orientation at 0.1 ms against a
  fixed-step reference (dt = 1.25e-7 s) within 10 rtol (docs/accuracy.md has the table);
* hard cases: the buckling thread between held ends runs with no dt; a free skein with
  m = 1/4 never depletes; an m = 0 stall is approached with few rejected steps.
"""

import numpy as np
import pytest

from filament.engine import Filament
from filament.kernels.bdf import bdf_coefficients, bdf_update
from filament.runner import run_scene
from filament.scene import load_scene, with_settings
from filament.benchmarks import stability as S
from filament.benchmarks.adaptive import swing_orientation, swing_scene

from pathlib import Path

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper"


@pytest.mark.parametrize("ratio", [0.3, 0.7, 1.0, 1.5, 2.0])
def test_variable_step_bdf2_is_exact_for_quadratics(ratio):
    dt_prev, dt = 1e-3, ratio * 1e-3
    tm, t0 = 0.1, 0.1 + dt_prev
    t1 = t0 + dt
    x = lambda t: 3.0 * t * t - 2.0 * t + 0.5
    xdot = lambda t: 6.0 * t - 2.0
    c0dt, ha, hb, ea, eb = bdf_coefficients(dt, dt_prev, False)
    # c0 x^(n+1) - (ha x^n - hb x^(n-1)) / dt = x'(t^(n+1))
    lhs = (c0dt * x(t1) - (ha * x(t0) - hb * x(tm))) / dt
    assert lhs == pytest.approx(xdot(t1), rel=1e-12)
    # the extrapolation is exact for straight lines
    lin = lambda t: 4.0 * t - 1.0
    assert ea * lin(t0) - eb * lin(tm) == pytest.approx(lin(t1), rel=1e-12)
    # the same BDF advancing a quantity from its rate
    assert bdf_update(x(t0), x(tm), xdot(t1), dt, False, dt / dt_prev) == pytest.approx(x(t1), rel=1e-12)
    # equal steps: the fixed-step coefficients exactly
    assert bdf_coefficients(dt, dt, False) == (1.5, 2.0, 0.5, 2.0, 1.0)


def test_case_b_meets_the_tolerance(tmp_path):
    rtol = 1e-5
    scene = load_scene(PAPER / "pinned_skein.toml")
    ref = run_scene(with_settings(scene, {"model": "reduced"}), tmp_path / "r", quiet=True)
    s = with_settings(scene, {"model": "filament", "numerics.rtol": rtol, "output.every": 0.0,
                              "output.history_every": 1e-3})
    out = run_scene(s, tmp_path / "f", quiet=True)
    assert abs(out["t50"] / ref["t50"] - 1) <= 10 * rtol
    assert abs(out["t_dep"] / ref["t_dep"] - 1) <= 10 * rtol
    assert out["rtol"] == rtol and out["rejected_steps"] >= 0
    assert 0 < out["dt_min"] <= out["dt_max"]
    # rows land on the requested times, whatever the steps were
    import csv
    rows = list(csv.DictReader(open(tmp_path / "f" / "history.csv")))
    times = [float(r["t"]) for r in rows[1:20]]
    assert np.allclose(times, 1e-3 * np.arange(1, 20), rtol=0, atol=1e-12)
    assert "dt" in rows[0]


def test_swing_meets_the_tolerance():
    rtol = 1e-5
    ref, _, _ = swing_orientation(swing_scene(**{"numerics.dt": 1.25e-7}))
    v, f, _ = swing_orientation(swing_scene(**{"numerics.rtol": rtol}))
    assert abs(v / ref - 1) <= 10 * rtol
    assert f.steps < 400


def test_buckling_between_held_ends_without_dt():
    """The held-skein/pinned-end buckling case of tests/test_stability.py with no dt
    (the default tolerance): it runs to the steady buckled shape."""
    fixed = Filament(S.held_ends_buckling_scene(1e-5))
    assert fixed.advance(300) == "running"
    f = Filament(S.held_ends_buckling_scene(None))
    assert f.adaptive and f.scene.numerics.rtol == 1e-4
    assert f.advance_to(3e-3) == "running"
    assert np.abs(f.at(3e-3).positions - fixed.positions).max() < 1e-2 * fixed.length


def test_free_skein_m_quarter_never_depletes():
    f = Filament(S.paper_scene("free_skein_thread", {"head.peel.exponent": 0.25,
                                                      "numerics.rtol": 1e-4, "run.t_end": 3.0}))
    assert f.advance_to(3.0) == "running"
    assert f.t_dep is None and f.lrem[1] > 0.0


def test_threshold_stall_without_a_rejection_storm():
    """Case A with a threshold law (m = 0, P = 2) stalls where R = R0/2: at rtol = 1e-5
    the controller gets there without a storm of rejected steps (at most 10 %), and the
    peel speed at run.t_end = 2 s (flow speed U = 1 m/s, peak V = U/2) is below what
    the run resolves: the stored thread is controlled to a local tolerance of about
    1.5e-7 of its length per step (:func:`filament.kernels.control.local_tolerance`),
    so speeds under 1e-7 U are within the error control.  Measured: 5.3e-9 U on the
    last step, shortened onto t_end, and 3.5e-10 U at the step the controller takes
    when t_end lies beyond (t = 2.06 s)."""
    f = Filament(S.paper_scene("pinned_thread", {"head.peel.exponent": 0.0,
                                                 "head.peel.force_ratio": 2.0,
                                                 "numerics.rtol": 1e-5, "run.t_end": 2.0}))
    assert f.advance_to(2.0) == "running"
    rejected = int(f.state.sc[7])
    assert rejected <= 0.1 * f.steps, (rejected, f.steps)
    assert f.t == 2.0
    assert f.peel_speeds[1] < 1e-7 * f.scene.flow.speed


def test_stiff_wavy_thread_with_a_tolerance():
    """scenarios/hard/stiff_wave.toml (1 mm, 1.5 sine waves of 10 um, E = 1e-12, N = 256)
    at rtol = 1e-4: the controller grows the step from its tiny first one to far beyond
    the bending relaxation (3.4 us) with the energy falling to round-off and never
    rising (1e-12 of the initial: round-off), no rejections storm; measured 136 steps,
    0 rejected, largest step 8.4e-3 s."""
    root = Path(__file__).resolve().parents[1]
    f = Filament(load_scene(root / "scenarios" / "hard" / "stiff_wave.toml", ["numerics.rtol=1e-4"]))
    e = [f.diagnostics()["bending_energy"]]
    while f.t < 0.999 * f.scene.run.t_end:
        assert f.advance(1) == "running", f.message
        e.append(f.diagnostics()["bending_energy"])
    e = np.array(e)
    assert e[-1] < 1e-12 * e[0]
    assert (np.diff(e) / e[0]).max() <= 1e-12
    assert int(f.state.sc[7]) <= 0.1 * f.steps
    assert f.state.sc[10] > 1e3 * 3.4e-6


def test_stiff_adaptive_run_lands_on_t_end():
    """An error-controlled run's last step is shortened onto run.t_end: the stiff wave
    (scenarios/hard/stiff_wave.toml, t_end = 0.02 s) at rtol = 1e-4 ends at t_end to
    round-off, with every step inside it, and its last state is that time's."""
    root = Path(__file__).resolve().parents[1]
    f = Filament(load_scene(root / "scenarios" / "hard" / "stiff_wave.toml", ["numerics.rtol=1e-4"]))
    t_end = f.scene.run.t_end
    ts = [f.t]
    while f.t < t_end:
        assert f.advance(1) == "running", f.message
        ts.append(f.t)
    assert f.t == t_end
    assert max(ts) == t_end
    assert np.all(np.diff(ts) > 0)


def test_many_threads_adaptive_run_lands_on_t_end(tmp_path):
    """The same for several threads with one error-controlled clock
    (scenarios/multi/skein_pair.toml at rtol = 1e-4, cut at t_end = 0.01 s): the
    summary's final time is run.t_end exactly."""
    import json
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "pair"
    r = subprocess.run([sys.executable, "-m", "filament.cli", "run",
                        str(root / "scenarios" / "multi" / "skein_pair.toml"), "--out", str(out),
                        "--set", "numerics.rtol=1e-4", "--set", "run.t_end=0.01",
                        "--set", "run.stop=t_end", "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["t_final"] == 0.01
