"""Case C tilted (filament.reduced.tilted): a straight thread at an angle to the stretching axis.

Reference: the exact reduction (module docstring) -- the pair turns rigidly,
tan theta = tan theta0 exp(-2 lambda t), and peels as case C (SPEC section 2,
eq:dLfreefreestrain) with lambda cos 2 theta(t).  Checked against an ODE integration written
here from the SPEC's equation (its own peel root by brentq), against case C at theta0 = 0,
and the full model against it.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from filament.reduced import free_skein_thread, unravel_times
from filament.reduced.model import reduced_case, trajectory
from filament.reduced.tilted import tilted_case, tilted_times, tilted_trajectory
from filament.engine import Filament
from filament.scene import SceneError, load_scene, with_settings

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenarios" / "curved" / "free_skein_extension_angle.toml"


def independent_t50_and_L(case, theta0, t_samples):
    """solve_ivp on dL/dt = V, alpha V^m = 6 pi mu R L/(L + 3R/(2 delta)) (lambda cos2theta L/2 - V)."""
    lam, mu, r = case.rate, case.viscosity, case.thread_radius
    R0, Lmax, L0 = case.skein_radius, case.max_length, case.initial_length

    def V_of(L, t):
        theta = math.atan(math.tan(theta0) * math.exp(-2 * lam * t))
        W = lam * math.cos(2 * theta) * L / 2
        if W <= 0:
            return 0.0
        R = R0 * ((Lmax - L) / (Lmax - L0)) ** (1 / 3)
        delta = -1 / math.log((r / L) ** 2 * math.e)
        c = 6 * math.pi * mu * R * L / (L + 1.5 * R / delta)
        return brentq(lambda V: case.alpha * V ** case.m - c * (W - V), 0.0, W, xtol=1e-300, rtol=1e-15)

    def half(t, y):
        return y[0] - Lmax / 2
    half.terminal = True
    sol = solve_ivp(lambda t, y: [V_of(y[0], t)], (0, 10), [L0], method="LSODA", rtol=1e-12,
                    atol=1e-14 * Lmax, events=half, dense_output=True)
    return float(sol.t_events[0][0]), sol.sol(t_samples)[0]


@pytest.mark.parametrize("deg", [20.0, 45.0, 60.0])
@pytest.mark.parametrize("m", [0.5, 1.0])
def test_against_an_independent_ode(deg, m):
    base = free_skein_thread(10.0, m)
    case = tilted_case(base, math.radians(deg))
    ts = np.array([0.1, 0.4, 0.9, 1.2])
    t50_ref, L_ref = independent_t50_and_L(case, math.radians(deg), ts)
    t50 = tilted_times(case).t50
    assert t50 == pytest.approx(t50_ref, rel=1e-8)
    rows = tilted_trajectory(case, dict(axis=[1, 0, 0], origin=[0, 0, 0],
                                        n0=[math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0],
                                        X0=[0, 0, 0]), 1.2, 0.1)
    got = {round(t, 9): L for t, L, _, _ in rows}
    for t, L in zip(ts, L_ref):
        assert got[round(t, 9)] == pytest.approx(L, rel=1e-8)


@pytest.mark.parametrize("m", [0.5, 0.75, 1.0])
def test_zero_tilt_is_case_c(m):
    base = free_skein_thread(10.0, m)
    aligned = unravel_times(base)
    tilted = tilted_times(tilted_case(base, 0.0))
    assert tilted.t50 == pytest.approx(aligned.t50, rel=1e-10)
    assert tilted.t_dep == pytest.approx(aligned.t_dep, rel=1e-10)
    # and a tilt below rounding (settles at once) through the ODE path
    tiny = tilted_times(tilted_case(base, 1e-9))
    assert tiny.t50 == pytest.approx(aligned.t50, rel=1e-9)
    assert tiny.t_dep == pytest.approx(aligned.t_dep, rel=1e-9)


def test_zero_tilt_trajectory_is_case_c():
    """L(t) and the skein's path Q(t) along the axis equal case C's (model.trajectory)."""
    base = free_skein_thread(10.0, 0.5)
    Q0 = 5.532862e-06
    ref = trajectory(base, 1.8, 0.05, Q0=Q0)
    rows = tilted_trajectory(tilted_case(base, 0.0), dict(axis=[1, 0, 0], origin=[0, 0, 0],
                                                           n0=[1, 0, 0], X0=[Q0, 0, 0]), 1.8, 0.05)
    dep = next(r for r in rows if r[1] >= base.max_length)
    assert dep[0] == pytest.approx(ref[-1][0], rel=1e-10)       # t_dep
    assert rows[-1][0] == 1.8                                   # carried on to t_stop
    by_t = {round(r[0], 9): r for r in rows}
    n = 0
    for t, L, V, Q in ref:
        r = by_t.get(round(t, 9))
        if r is None:
            continue
        n += 1
        assert r[1] == pytest.approx(L, rel=1e-9)
        # case C's own Q carries up to ~8e-7 relative error (measured against rtol 1e-13):
        # the skein drifts along the stretching axis, an unstable direction
        assert r[3][0] == pytest.approx(Q, rel=2e-6)
        assert abs(r[3][1]) < 1e-15
    assert n >= 30


def test_rotation_and_bound():
    case = tilted_case(free_skein_thread(10.0, 0.5), math.radians(50))
    lam = case.rate
    for t in (0.0, 0.03, 0.2, 1.0):
        theta = math.atan(math.tan(math.radians(50)) * math.exp(-2 * lam * t))
        assert case.cos2(t) == pytest.approx(math.cos(2 * theta), rel=1e-13, abs=1e-15)
        integral = quad(lambda s: lam * case.cos2(s), 0, t, epsabs=0, epsrel=1e-13)[0]
        assert case.stretch(t) == pytest.approx(integral, rel=1e-11, abs=1e-14)
    # long-time stretching deficit: ln(sec theta0)
    assert lam * 5.0 - case.stretch(5.0) == pytest.approx(math.log(1 / math.cos(math.radians(50))), rel=1e-12)
    assert case.bound(case.t_bound) == pytest.approx(case.max_length, rel=1e-12)


def test_scene_routes_tilted_and_refuses_the_rest():
    scene = load_scene(SCENE)
    rs = reduced_case(with_settings(scene, {"model": "reduced"}))
    assert rs.case.name == "free_skein_thread_tilted"
    assert rs.case.tilt == pytest.approx(math.pi / 4, rel=1e-14)
    # off the axis but aligned: also the tilted model (tilt 0)
    off = reduced_case(with_settings(scene, {"thread.angle": 0.0, "thread.head_at": [0.0, 2e-5, 0.0]}))
    assert off.case.name == "free_skein_thread_tilted" and off.case.tilt == 0.0
    # the aligned scene on the axis stays case C
    on = reduced_case(with_settings(scene, {"thread.angle": 0.0}))
    assert on.case.name == "free_skein_thread"
    assert reduced_case(load_scene(ROOT / "scenarios" / "curved" / "two_skeins_angle.toml")).case.name \
        == "two_skeins_tilted"
    # a tilted thread in uniform flow has no exact reduction: still refused
    with pytest.raises(SceneError, match="thread.angle"):
        reduced_case(load_scene(ROOT / "scenarios" / "curved" / "pinned_skein_angle.toml"))
    # nor a pinned skein in extension
    with pytest.raises(SceneError, match="thread.angle"):
        reduced_case(with_settings(scene, {"head.pinned": True}))


def test_compressional_axis():
    """pi/2 in double precision is 6e-17 rad short of the compressional axis: the thread
    waits ln(tan theta0)/(2 lambda) = 1.87 s in compression (no peeling), then turns and peels
    (the full model's thread, there broken off the axis by round-off, turns at 1.27 s)."""
    base = free_skein_thread(10.0, 0.5)
    case = tilted_case(base, math.pi / 2)
    times = tilted_times(case)
    wait = math.log(math.tan(math.pi / 2)) / (2 * case.rate)
    assert times.t50 > wait + unravel_times(base).t50 * 0.5
    assert float(case.peel_velocity_at(1e-4, 0.5 * wait)) == 0.0


def test_reduced_run_of_the_tilted_scene(tmp_path):
    from filament.runner import run_scene

    scene = with_settings(load_scene(SCENE), {"model": "reduced", "output.every": 0.05})
    s = run_scene(scene, tmp_path / "r")
    assert s["case_name"] == "free_skein_thread_tilted"
    assert s["t50"] == pytest.approx(tilted_times(reduced_case(scene).case).t50, rel=1e-14)
    hist = np.genfromtxt(tmp_path / "r" / "history.csv", delimiter=",", names=True)
    assert np.all(np.diff(hist["L"]) >= 0)
    assert hist["L"][-1] == pytest.approx(s["Lmax"], rel=1e-12)


def test_full_model_against_the_tilted_reduction(tmp_path):
    """The current full model (N = 32, dt = 1e-4, the scene's defaults) on case C at 45 deg.

    Measured: t50 1.63119715 s against 1.63119704 s
    (7.0e-8 relative, the full model's dt error), t_dep 1.77082655 s against 1.77082555 s
    (5.7e-7).  Tolerances: 1e-6 (t50), 1e-5 (t_dep)."""
    from filament.runner import run_scene

    scene = with_settings(load_scene(SCENE), {"output.frames": False, "output.every": 0.0})
    full = run_scene(scene, tmp_path / "full")
    ref = tilted_times(reduced_case(scene).case)
    print("t50", full["t50"], ref.t50, "t_dep", full["t_dep"], ref.t_dep)
    assert full["t50"] == pytest.approx(ref.t50, rel=1e-6)
    assert full["t_dep"] == pytest.approx(ref.t_dep, rel=1e-5)


# ---- case D tilted: two equal free skeins, the midpoint moving with the flow ------------
def test_two_skeins_tilted_against_an_independent_ode():
    """alpha V^m = 6 pi mu R1 (lambda cos 2theta(t) L1 - V) (eq:symmskeins with lambda_eff)."""
    from filament.reduced import two_skeins

    base = two_skeins(10.0, 0.5)
    theta0 = math.radians(60)
    case = tilted_case(base, theta0)
    assert case.name == "two_skeins_tilted"
    lam, mu, R0 = base.rate, base.viscosity, base.skein_radius
    L1max, L10 = base.max_length, base.initial_length

    def V_of(L, t):
        theta = math.atan(math.tan(theta0) * math.exp(-2 * lam * t))
        W = lam * math.cos(2 * theta) * L
        if W <= 0:
            return 0.0
        c = 6 * math.pi * mu * R0 * ((L1max - L) / (L1max - L10)) ** (1 / 3)
        return brentq(lambda V: base.alpha * V ** base.m - c * (W - V), 0.0, W, xtol=1e-300, rtol=1e-15)

    def half(t, y):
        return y[0] - L1max / 2
    half.terminal = True
    sol = solve_ivp(lambda t, y: [V_of(y[0], t)], (0, 10), [L10], method="LSODA", rtol=1e-12,
                    atol=1e-14 * L1max, events=half)
    assert tilted_times(case).t50 == pytest.approx(float(sol.t_events[0][0]), rel=1e-8)
    zero = tilted_times(tilted_case(base, 0.0))
    aligned = unravel_times(base)
    assert zero.t50 == pytest.approx(aligned.t50, rel=1e-10)
    assert zero.t_dep == pytest.approx(aligned.t_dep, rel=1e-10)


def test_two_skeins_tilted_scene_and_full_model(tmp_path):
    """The current full model on two_skeins_angle (60 deg, N = 32, dt = 1e-4) against case D
    tilted.  Measured: t50 0.74953890 s against
    0.74953842 s (6.4e-7 relative), t_dep 0.81910221 s against 0.81910026 s (2.4e-6).
    Tolerances 5e-6 and 2e-5.
    The skeins stay symmetric about the midpoint, which moves with the flow."""
    from filament.runner import run_scene

    path = ROOT / "scenarios" / "curved" / "two_skeins_angle.toml"
    scene = with_settings(load_scene(path), {"output.frames": False, "output.every": 0.0})
    red = run_scene(with_settings(scene, {"model": "reduced", "output.every": 0.01}), tmp_path / "r")
    assert red["case_name"] == "two_skeins_tilted"
    # the path: the same pair with its midpoint off the stagnation point
    sc = with_settings(scene, {"model": "reduced", "output.every": 0.01,
                               "thread.head_at": [6.0e-5, 6.660254037844386e-05, 0.0]})
    shifted = run_scene(sc, tmp_path / "shifted")
    assert shifted["t50"] == pytest.approx(red["t50"], rel=1e-12)
    h = np.genfromtxt(tmp_path / "shifted" / "history.csv", delimiter=",", names=True)
    mid = 0.5 * (h["head_X_x"] + h["tail_X_x"]), 0.5 * (h["head_X_y"] + h["tail_X_y"])
    mid0 = np.asarray(sc.thread.head_at[:2]) - 0.5 * sc.thread.length * np.array(
        [math.cos(sc.thread.angle), math.sin(sc.thread.angle)])
    lam = sc.flow.rate
    # u = lambda (x, -y) about the origin (the scene's axis is x)
    assert abs(mid0[0]) > 1e-6 and abs(mid0[1]) > 1e-6
    assert np.allclose(mid[0], mid0[0] * np.exp(lam * h["t"]), rtol=1e-9)
    assert np.allclose(mid[1], mid0[1] * np.exp(-lam * h["t"]), rtol=1e-9)
    span = np.hypot(h["head_X_x"] - h["tail_X_x"], h["head_X_y"] - h["tail_X_y"])
    assert np.allclose(span, h["L"], rtol=1e-12)
    full = run_scene(scene, tmp_path / "full")
    print("t50", full["t50"], red["t50"], "t_dep", full["t_dep"], red["t_dep"])
    assert full["t50"] == pytest.approx(red["t50"], rel=5e-6)
    assert full["t_dep"] == pytest.approx(red["t_dep"], rel=2e-5)


@pytest.mark.parametrize("settings", [{"run.t_end": 1.75},                       # before t_dep
                                      {"head.peel.exponent": 0.0,               # threshold law:
                                       "head.peel.force_ratio": 100.0}])        # stalls near Lmax
def test_history_reaches_t_end_when_the_run_does_not_deplete(tmp_path, settings):
    from filament.runner import run_scene

    scene = with_settings(load_scene(SCENE), dict(settings, model="reduced"))
    s = run_scene(scene, tmp_path / "r")
    assert not s["depleted"]
    h = np.genfromtxt(tmp_path / "r" / "history.csv", delimiter=",", names=True)
    assert h["t"][-1] == pytest.approx(scene.run.t_end, rel=1e-12)
    assert np.all(np.diff(h["L"]) >= 0)
    # the aligned scene ends at the same length once the tilt has settled (here L(t_end)
    # differs only by the tilt's time shift: compare lengths at the threshold stall)
    if "head.peel.exponent" in settings:
        aligned = run_scene(with_settings(scene, {"thread.angle": 0.0}), tmp_path / "a")
        assert s["L_final"] == pytest.approx(aligned["L_final"], rel=1e-9)


@pytest.mark.parametrize("rtol", [1e-4, 1e-5])
def test_tight_tolerance_reaches_depletion_within_ten_rtol(rtol):
    """Tilted case C at 45 deg under error control reaches depletion, with t50 and t_dep
    within 10 rtol of the exact tilted reduction (tolerance: 10 rtol, the delivered error
    asked of error control over a whole run).

    Near depletion the tilted thread keeps peeling at a finite speed, so the stored thread
    falls linearly, where its variable q = l^(1/p) has a singular slope; the error norm
    judges the stored thread in the variable whose rate is the steadier over the step.
    Measured (``filament bench tolerance``): 0.24 and 0.25 rtol at 1e-4, 0.28 and 0.26
    rtol at 1e-5."""
    scene = with_settings(load_scene(SCENE), {"numerics.rtol": rtol, "output.every": 0.0})
    f = Filament(scene)
    assert f.advance_to(scene.run.t_end) == "depleted", f.message
    ref = tilted_times(reduced_case(scene).case)
    assert abs(f.t50 / ref.t50 - 1.0) <= 10 * rtol
    assert abs(f.t_dep / ref.t_dep - 1.0) <= 10 * rtol


def test_too_tight_a_tolerance_stops_with_advice_that_carries_it():
    """At rtol = 1e-6 the 45-degree case C stops within a microsecond of its depletion
    (t = 1.770826 s), where the last 0.1 um of thread leaves a sphere below 1 % of its
    radius and the peel speed no longer follows a smooth path.  The stop names a looser
    rtol; following it, the run depletes."""
    import re

    scene = with_settings(load_scene(SCENE), {"numerics.rtol": 1e-6, "output.every": 0.0})
    f = Filament(scene)
    assert f.advance_to(scene.run.t_end) == "blowup"
    assert "more numerics.nodes" not in f.message
    advised = float(re.search(r"numerics\.rtol = ([0-9.e+-]+)\)", f.message).group(1))
    assert advised == pytest.approx(1e-5)
    g = Filament(with_settings(scene, {"numerics.rtol": advised}))
    assert g.advance_to(scene.run.t_end) == "depleted", g.message
