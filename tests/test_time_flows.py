"""Time-dependent flows: the factor f(t), the oscillating cellular flow, and the models.

* the compiled :func:`time_factor` against its definitions (ramp, pulse, periodic,
  table; the pulse's smoothstep edges are C^1);
* the time-periodic cellular flow (Solomon & Gollub 1988) against its closed form, its
  gradient against central differences, and ``evaluate_flow`` unchanged (phase 0);
* the reduced model of case B with a ramp against an independent ``solve_ivp``
  integration of SPEC section 2's equation, ``alpha V^m = 4 pi mu L delta(L) (f(t) U - V)``,
  with its own root finder (brentq); tolerance 1e-7 relative on t50 and t_dep (both
  integrations run at rtol <= 1e-10);
* the full model, which evaluates the flow at each step's new time, against the reduced
  model on case B with a ramp (two tau).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from filament.cli import main
from filament.flows import FlowField, pack_time
from filament.kernels.flow import evaluate_flow, evaluate_flow_at, evaluate_flow_on, time_factor
from filament.runner import run_scene
from filament.scene import FlowTime, load_scene, with_settings

REPO = Path(__file__).parent.parent
CASE_B = REPO / "scenarios" / "paper" / "pinned_skein.toml"
CELLULAR = REPO / "scenarios" / "curved" / "cellular.toml"


def f_of(time: FlowTime, t: float) -> float:
    return time_factor(pack_time(time), t)


# ---------------------------------------------------------------- the time factor
def test_ramp():
    ramp = FlowTime(kind="ramp", tau=0.2)
    for t, want in ((-1.0, 0.0), (0.0, 0.0), (0.05, 0.25), (0.2, 1.0), (3.0, 1.0)):
        assert f_of(ramp, t) == pytest.approx(want, abs=1e-15)


def test_pulse_values_and_smoothness():
    start, duration, rise = 0.1, 0.3, 0.05
    pulse = FlowTime(kind="pulse", start=start, duration=duration, rise=rise)
    assert f_of(pulse, start) == 0.0
    assert f_of(pulse, start + rise) == 1.0
    assert f_of(pulse, start + duration) == 1.0
    assert f_of(pulse, start + duration + rise) == 0.0
    # half height at the middle of each edge: the width at half height is `duration`
    assert f_of(pulse, start + 0.5 * rise) == pytest.approx(0.5, abs=1e-15)
    assert f_of(pulse, start + duration + 0.5 * rise) == pytest.approx(0.5, abs=1e-15)
    # C^1: continuous, and the slope (central differences) continuous at the four joints
    h = 1e-7
    for tj in (start, start + rise, start + duration, start + duration + rise):
        left = (f_of(pulse, tj - h) - f_of(pulse, tj - 2 * h)) / h
        right = (f_of(pulse, tj + 2 * h) - f_of(pulse, tj + h)) / h
        assert abs(left - right) < 1e-4 / rise, tj
        assert abs(f_of(pulse, tj + h) - f_of(pulse, tj - h)) < 1e-5
    ts = np.linspace(-0.1, 0.7, 2001)
    vals = np.array([f_of(pulse, t) for t in ts])
    assert vals.min() >= 0.0 and vals.max() <= 1.0
    # the integral of the pulse is its duration (the two edges are point-symmetric)
    assert np.trapezoid(vals, ts) == pytest.approx(duration, rel=1e-5)


def test_rectangular_pulse():
    pulse = FlowTime(kind="pulse", start=0.1, duration=0.2, rise=0.0)
    assert [f_of(pulse, t) for t in (0.05, 0.1, 0.2, 0.31, 0.35)] == [0.0, 1.0, 1.0, 0.0, 0.0]


def test_periodic():
    per = FlowTime(kind="periodic", period=0.4, amplitude=0.3, mean=1.0)
    for t in (0.0, 0.07, 0.1, 0.33, 1.9):
        assert f_of(per, t) == pytest.approx(1.0 + 0.3 * math.sin(2 * math.pi * t / 0.4), abs=1e-15)


def test_table():
    tab = FlowTime(kind="table", t=(0.0, 0.1, 0.3), factor=(0.0, 1.0, 0.5))
    ts = np.array([-1.0, 0.0, 0.05, 0.1, 0.2, 0.3, 0.9])
    got = [f_of(tab, t) for t in ts]
    assert got == pytest.approx(np.interp(ts, tab.t, tab.factor), abs=1e-15)


def test_flowfield_time_factor_vectorised():
    scene = with_settings(load_scene(CASE_B), {"flow.time": {"kind": "ramp", "tau": 0.1}})
    ff = FlowField(scene.flow)
    ts = np.linspace(0, 0.3, 7)
    assert ff.time_factor(ts) == pytest.approx(np.minimum(1, ts / 0.1))
    assert ff.time_factor(0.05) == pytest.approx(0.5)
    x = np.array([[1e-4, 0.0]])
    assert ff.velocity(x, 0.05) == pytest.approx(0.5 * ff.velocity(x))


# ---------------------------------------------------------------- oscillating cells
def test_oscillating_cellular_closed_form_and_gradient():
    U, k, b, freq = 1e-2, math.pi / 1e-3, 1e-4, 2.5
    scene = with_settings(load_scene(CELLULAR), {"flow.amplitude": b, "flow.frequency": freq})
    ff = FlowField(scene.flow)
    rng = np.random.default_rng(3)
    pts = rng.uniform(-2e-3, 2e-3, (20, 2))
    omega = 2 * math.pi * freq
    for t in (0.0, 0.013, 0.1, 0.37):
        xs = pts[:, 0] - b * math.sin(omega * t)
        want = U * np.stack([np.sin(k * xs) * np.cos(k * pts[:, 1]),
                             -np.cos(k * xs) * np.sin(k * pts[:, 1])], axis=1)
        u, J = ff.evaluate(pts, t)
        assert np.abs(u - want).max() < 1e-14
        assert np.abs(np.trace(J, axis1=1, axis2=2)).max() < 1e-10 * U * k  # div u = 0
        h = 1e-9
        for j in range(2):
            dx = np.zeros(2)
            dx[j] = h
            fd = (ff.velocity(pts + dx, t) - ff.velocity(pts - dx, t)) / (2 * h)
            assert np.abs(fd - J[:, :, j]).max() < 1e-5 * U * k
    # the steady evaluation is phase 0 without a time factor, as before
    steady = FlowField(load_scene(CELLULAR).flow)
    assert np.array_equal(ff.velocity(pts), steady.velocity(pts))
    assert np.array_equal(ff.velocity(pts, 0.0), steady.velocity(pts))


def _steady_scenes():
    """The bundled scenes whose flow does not change in time."""
    out = []
    for path in sorted((REPO / "scenarios").glob("*/*.toml")):
        flow = load_scene(path).flow
        if flow.time is None and not getattr(flow, "amplitude", 0.0):
            out.append(path)
    return out


@pytest.mark.parametrize("scene", _steady_scenes(), ids=lambda p: p.stem)
def test_evaluate_flow_at_without_time_is_evaluate_flow(scene):
    ff = FlowField(load_scene(scene).flow)
    fam, par = ff.pack()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1e-3, 1e-3, (16, 3))
    pts[:, 2] = 0.0
    u1, J1 = np.empty((16, 3)), np.empty((16, 3, 3))
    u2, J2 = np.empty((16, 3)), np.empty((16, 3, 3))
    evaluate_flow(fam, par, pts, u1, J1)
    evaluate_flow_at(fam, par, ff.time_params, 0.123, pts, u2, J2)
    assert np.array_equal(u1, u2) and np.array_equal(J1, J2)


def _every_flow_scene():
    """The bundled scenes, one per flow kind and time factor."""
    seen = {}
    for path in sorted((REPO / "scenarios").glob("*/*.toml")):
        flow = load_scene(path).flow
        key = (flow.kind, None if flow.time is None else flow.time.kind)
        seen.setdefault(key, path)
    return list(seen.values())


@pytest.mark.parametrize("scene", _every_flow_scene(), ids=lambda p: p.stem)
def test_planar_points_give_the_flow_at_z_zero(scene):
    """A planar thread's nodes (two coordinates) get the velocity of the same points with
    z = 0, to the bit (the step of a 2-D run uses them so); without ``gradient`` the
    gradient array is left as it was (a step with bending never reads it)."""
    ff = FlowField(load_scene(scene).flow)
    fam, par = ff.pack()
    rng = np.random.default_rng(1)
    pts2 = rng.uniform(-1e-3, 1e-3, (16, 2))
    pts3 = np.zeros((16, 3))
    pts3[:, :2] = pts2
    u3, J3 = np.empty((16, 3)), np.empty((16, 3, 3))
    evaluate_flow_at(fam, par, ff.time_params, 0.123, pts3, u3, J3)
    u2, J2 = np.empty((16, 3)), np.empty((16, 3, 3))
    evaluate_flow_on(fam, par, ff.time_params, 0.123, pts2, u2, J2, True)
    assert np.array_equal(u2, u3) and np.array_equal(J2, J3)
    u2[:] = np.nan
    J2[:] = 7.0
    evaluate_flow_on(fam, par, ff.time_params, 0.123, pts2, u2, J2, False)
    assert np.array_equal(u2, u3)
    assert np.all(J2 == 7.0)


# ---------------------------------------------------------------- reduced model, case B
def case_b_by_hand(scene, t_end):
    """t50, t_dep and L(t) of SPEC section 2's case B with the scene's time factor:
    ``alpha V^m = 4 pi mu L delta(L) (f(t) U - V)``, solved for V by brentq."""
    mu, r = scene.fluid.viscosity, scene.thread.radius
    U = scene.flow.speed
    head = scene.head
    alpha, m = head.peel.coefficient, head.peel.exponent
    L0, Lmax = scene.thread.length, scene.max_length
    tpar = pack_time(scene.flow.time)

    def V_of(t, L):
        delta = -1.0 / math.log(math.e * (r / L) ** 2)
        c = 4 * math.pi * mu * L * delta
        W = time_factor(tpar, t) * U
        if W <= 0:
            return 0.0
        return brentq(lambda V: alpha * V ** m - c * (W - V), 0.0, W, xtol=1e-16, rtol=1e-14)

    def half(t, y):
        return y[0] - 0.5 * Lmax

    def full(t, y):
        return y[0] - Lmax
    full.terminal = True
    sol = solve_ivp(lambda t, y: [V_of(t, y[0])], (0, t_end), [L0], method="RK45", rtol=1e-12,
                    atol=1e-16, events=(half, full), dense_output=True)
    return sol.t_events[0][0], sol.t_events[1][0], sol.sol


@pytest.mark.parametrize("tau", [0.02, 0.1])
def test_reduced_case_b_ramp_against_independent_ode(tau, tmp_path):
    scene = with_settings(load_scene(CASE_B), {"flow.time": {"kind": "ramp", "tau": tau},
                                               "run.t_end": 1.0})
    summary = run_scene(scene, tmp_path / "run")
    t50, t_dep, L_of_t = case_b_by_hand(scene, 1.0)
    assert summary["t50"] == pytest.approx(t50, rel=1e-7)
    assert summary["t_dep"] == pytest.approx(t_dep, rel=1e-7)
    hist = np.genfromtxt(tmp_path / "run" / "history.csv", delimiter=",", names=True)
    inside = hist["t"] < t_dep * (1 - 1e-6)
    assert inside.sum() > 20
    assert hist["L"][inside] == pytest.approx(L_of_t(hist["t"][inside])[0], rel=1e-7)
    # the ramp delays the unravelling compared with the steady flow, by less than tau
    steady = run_scene(load_scene(CASE_B), tmp_path / "steady")
    assert steady["t_dep"] < summary["t_dep"] < steady["t_dep"] + tau
    # the bound uses int f dt: L <= L0 + U (t - tau/2) after the ramp
    assert np.all(hist["L"] <= hist["L_bound"] * (1 + 1e-12))


def test_reduced_pulse_that_ends_stops_peeling(tmp_path):
    scene = with_settings(load_scene(CASE_B), {
        "flow.time": {"kind": "pulse", "start": 0.01, "duration": 0.05, "rise": 0.01},
        "run.t_end": 0.3, "run.stop": "t_end"})
    summary = run_scene(scene, tmp_path / "run")
    hist = np.genfromtxt(tmp_path / "run" / "history.csv", delimiter=",", names=True)
    # the pulse is over at t = 0.07 s; the row at 0.07 itself is the integrator's dense
    # output inside a step that spans the pulse's end, so it carries that step's error
    after = hist["t"] > 0.07
    # the flow is off: nothing peels (L = exp(log L) carries round-off only)
    assert np.ptp(hist["L"][after]) < 1e-14 * hist["L"][after][0]
    assert hist["L"][hist["t"] <= 0.01].max() == pytest.approx(scene.thread.length, rel=1e-14)
    assert not summary["depleted"] and summary["t50"] is None


def test_reduced_case_c_periodic_runs(tmp_path):
    """Case C (extension) in a periodic flow: the rate scales too; L grows monotonically."""
    scene = with_settings(load_scene(REPO / "scenarios/paper/free_skein_thread.toml"),
                          {"flow.time": {"kind": "periodic", "period": 0.5, "amplitude": 0.5,
                                         "mean": 1.0}})
    summary = run_scene(scene, tmp_path / "run")
    steady = run_scene(load_scene(REPO / "scenarios/paper/free_skein_thread.toml"), tmp_path / "s")
    assert summary["depleted"] and summary["t_dep"] != pytest.approx(steady["t_dep"], rel=1e-3)
    hist = np.genfromtxt(tmp_path / "run" / "history.csv", delimiter=",", names=True)
    assert np.all(np.diff(hist["L"]) >= 0.0)


def test_reduced_refuses_a_time_factor_on_a_tilted_thread(capsys, tmp_path):
    """The tilted cases C and D are solved for a steady flow: flow.time is refused (exit 2,
    one line) before any file is written."""
    out = tmp_path / "out"
    code = main(["run", str(REPO / "scenarios/curved/free_skein_extension_angle.toml"), "--model",
                 "reduced", "--out", str(out), "--set", 'flow.time={ kind = "ramp", tau = 0.05 }'])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: flow.time cannot be combined "), err
    assert not out.exists()


# ---------------------------------------------------------------- the full model
@pytest.mark.parametrize("tau", [0.02, 0.1])
def test_full_against_reduced_case_b_ramp(tau, tmp_path):
    """Case B with a ramp: the full model (E = 0, straight, aligned) against the reduced one.
    Tolerance: 2e-3 relative on t50 and t_dep (steady case B agrees to 3e-5 at N = 32,
    dt = 1e-4; the ramp's kink at tau costs the BDF2 steps some order)."""
    settings = {"flow.time": {"kind": "ramp", "tau": tau}, "run.t_end": 1.0}
    reduced = run_scene(with_settings(load_scene(CASE_B), settings), tmp_path / "reduced")
    full = run_scene(with_settings(load_scene(CASE_B), dict(settings, model="filament")),
                     tmp_path / "full")
    assert full["t50"] == pytest.approx(reduced["t50"], rel=2e-3)
    assert full["t_dep"] == pytest.approx(reduced["t_dep"], rel=2e-3)
