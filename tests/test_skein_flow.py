"""hydrodynamics.skein_flow: the spheres' own Stokes flow on the thread (filament/kernels/sphere_flow.py).

* the exact reduction (case B in the skein's own flow, filament/reduced/skein_flow.py)
  against an independent integration of the same balance (its drag integral by quadrature,
  its peel root by brentq);
* the full model against that reduction, converging in N;
* a free bead and a straight thread carried by a uniform stream: the bead's slip is zero, so
  its flow is zero and the run is the run without the effect, to round-off;
* convergence in N and dt of the effect on a curved case (a held skein whose thread swings
  into a uniform stream).
"""
import math
import tomllib

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from filament.engine import Filament
from filament.reduced.cases import pinned_skein
from filament.reduced.skein_flow import sphere_shielding, with_skein_flow
from filament.reduced.times import unravel_times
from filament.scene import load_scene, parse_scene, with_settings
from scenes import PINNED_SKEIN

PAPER_B = "scenarios/paper/pinned_skein.toml"
ANGLE = "scenarios/curved/pinned_skein_angle.toml"


def test_shielding_integral_against_quadrature():
    """G(R, L) = int_R^(R+L) (3R/2r - R^3/2r^3) dr, closed form vs scipy quad, 1e-12."""
    for R, L in ((50e-6, 1e-4), (1e-6, 0.1), (3e-5, 1e-7)):
        g = lambda r: 1.5 * R / r - 0.5 * R ** 3 / r ** 3  # noqa: E731
        ref, _ = quad(g, R, R + L, epsabs=0.0, epsrel=1e-13, limit=200)
        assert abs(float(sphere_shielding(R, L)) - ref) <= 1e-12 * ref
    assert float(sphere_shielding(0.0, 1e-3)) == 0.0


def _independent_times(case):
    """t50 and t_dep of alpha V^m = T(0), T(0) = (eta/2) int_0^L (u(R+s) - V) ds with the
    axial flow of a sphere moving at V_c = R'(l) V in the stream, by solve_ivp in t."""
    mu, r, U = case.viscosity, case.thread_radius, case.speed
    R0, ls, L0 = case.skein_radius, case.stored_length, case.initial_length
    Lmax = L0 + ls

    def tension(L, V):
        l = max(Lmax - L, 1e-12 * ls)   # a trial stage of the integrator may pass Lmax
        R = R0 * (l / ls) ** (1.0 / 3.0)
        Vc = R / (3.0 * l) * V
        eta = 8.0 * math.pi * mu / (-(2.0 * math.log(r / L) + 1.0))
        u = lambda s: U + (Vc - U) * (1.5 * R / (R + s) - 0.5 * R ** 3 / (R + s) ** 3)  # noqa: E731
        drag, _ = quad(lambda s: u(s) - V, 0.0, L, epsabs=0.0, epsrel=1e-12, limit=200)
        return 0.5 * eta * drag

    def speed(L):
        return brentq(lambda V: case.alpha * V ** case.m - tension(L, V), 1e-300, U,
                      xtol=1e-300, rtol=1e-14)

    def half(t, y):
        return y[0] - 0.5 * Lmax
    half.terminal = False

    def near_full(t, y):
        return y[0] - (Lmax - 1e-9 * ls)
    near_full.terminal = True

    sol = solve_ivp(lambda t, y: [speed(y[0])], (0.0, 1.0), [L0], method="DOP853", rtol=1e-11,
                    atol=1e-16, events=(half, near_full))
    t50 = float(sol.t_events[0][0])
    # the last 1e-9 of the stored thread at the speed there (a finite speed: V(Lmax) > 0)
    t_dep = float(sol.t_events[1][0]) + 1e-9 * ls / speed(Lmax - 1e-9 * ls)
    return t50, t_dep


def test_reduction_against_independent_integration():
    """The reduced case B with skein_flow (closed-form c and W, quadrature in L) against a
    time integration of the balance written from the flow itself: 1e-8 relative (t50),
    1e-7 (t_dep, whose last 1e-9 of thread is taken at constant speed)."""
    case = with_skein_flow(pinned_skein())
    got = unravel_times(case)
    t50, t_dep = _independent_times(case)
    assert abs(got.t50 - t50) <= 1e-8 * t50
    assert abs(got.t_dep - t_dep) <= 1e-7 * t_dep
    # and the effect is large here: the skein's flow shields the short thread at the start
    plain = unravel_times(pinned_skein())
    assert got.t50 > 1.5 * plain.t50


def _full_b(nodes, dt=1e-4, t_end=0.4):
    sc = with_settings(load_scene(PAPER_B), {"model": "filament", "hydrodynamics.skein_flow": True,
                                             "numerics.nodes": nodes, "numerics.dt": dt,
                                             "run.t_end": t_end})
    f = Filament(sc)
    f.advance_to(t_end)
    return f


def test_full_model_against_the_reduction_converges_in_n():
    """Case B with skein_flow, full model (dt = 1e-4 s) against the exact reduction.

    Measured (docs/hydrodynamics.md): t50 error -1.19e-3, -7.47e-4, -4.07e-4 at N = 32, 64,
    128.  The error is the near field of the sphere, which varies on the scale R while the
    spacing L/(N-1) grows past R as the thread lengthens: it converges, but below second
    order on these grids.  Asserted: N = 128 within 6e-4 (t50) and 1e-3 (t_dep), every
    doubling at least 1.4 times closer."""
    ref = unravel_times(with_skein_flow(pinned_skein()))
    errs = []
    for n in (32, 64, 128):
        f = _full_b(n)
        assert f.t_dep is not None
        errs.append((abs(f.t50 / ref.t50 - 1.0), abs(f.t_dep / ref.t_dep - 1.0)))
    orders = [math.log2(a[0] / b[0]) for a, b in zip(errs, errs[1:])]
    print("t50 errors", [e[0] for e in errs], "t_dep errors", [e[1] for e in errs],
          "orders", orders)
    assert errs[-1][0] < 6e-4 and errs[-1][1] < 1e-3
    for a, b in zip(errs, errs[1:]):
        assert b[0] * 1.4 < a[0]


#: case B's stream with a bead in place of the skein
BEAD_STREAM = (PINNED_SKEIN.replace('model = "reduced"', 'model = "filament"')
               .replace('kind = "skein"', 'kind = "bead"')
               .replace('peel = { force_ratio = 0.5, exponent = 0.5, drag = "thread", '
                        'velocity_scale = 1.0 }\n', '')
               .replace('stop = "depleted"', 'stop = "t_end"'))


def _bead_scene(pinned: bool, skein_flow: bool):
    sc = parse_scene(tomllib.loads(BEAD_STREAM), "bead")
    return with_settings(sc, {"head.pinned": pinned, "thread.angle": 0.6,
                              "thread.bending_modulus": 5e-18,
                              "numerics.dt": 1e-6, "hydrodynamics.skein_flow": skein_flow})


def test_free_bead_carried_by_a_uniform_stream_sees_no_flow_of_its_own():
    """A straight thread with a free bead in a uniform stream is carried along unstrained:
    the bead's slip is zero, so its disturbance is zero and the run is the run without the
    effect, to round-off (1e-12 of L).  Held, the same bead slows the thread near it."""
    runs = {}
    for pinned in (False, True):
        for sf in (False, True):
            f = Filament(_bead_scene(pinned, sf))
            assert f.advance(200) == "running"
            runs[pinned, sf] = f.X.copy()
    L = 1e-4
    assert np.abs(runs[False, True] - runs[False, False]).max() <= 1e-12 * L
    assert np.abs(runs[True, True] - runs[True, False]).max() > 1e-3 * L


def _swing(nodes, dt, skein_flow, t_end=1e-4):
    sc = with_settings(load_scene(ANGLE), {"hydrodynamics.skein_flow": skein_flow,
                                           "numerics.nodes": nodes, "numerics.dt": dt,
                                           "thread.angle": math.pi / 4})
    f = Filament(sc)
    assert f.advance_to(t_end) == "running"
    return np.array([f.X[0, 0], f.X[0, 1], f.length])


def _effect(nodes, dt):
    return _swing(nodes, dt, True) - _swing(nodes, dt, False)


def _orders(values):
    diffs = [np.abs(a - b).max() for a, b in zip(values, values[1:])]
    return diffs, [math.log2(a / b) for a, b in zip(diffs, diffs[1:])]


def test_effect_converges_in_n_and_dt_on_a_curved_case():
    """The effect of skein_flow (with minus without) on the free end and the length of a
    held skein's thread swinging into a uniform stream from 45 degrees, after 0.1 ms.
    Successive differences must fall at order > 1.5 in N (dt = 2e-6 s) and in dt (N = 32);
    the orders are printed (docs/hydrodynamics.md gives them)."""
    in_n = [_effect(n, 2e-6) for n in (16, 32, 64, 128)]
    in_dt = [_effect(32, dt) for dt in (8e-6, 4e-6, 2e-6, 1e-6)]
    dn, on = _orders(in_n)
    dd, od = _orders(in_dt)
    print("effect", in_n[-1], "N differences", dn, "orders", on, "dt differences", dd, "orders", od)
    assert np.abs(in_n[-1]).max() > 1e2 * dn[-1]   # the effect is resolved, not noise
    assert min(on) > 1.5 and min(od) > 1.5


def test_summary_lists_the_effect(tmp_path):
    from filament.runner import run_scene
    sc = with_settings(load_scene(PAPER_B), {"model": "filament", "hydrodynamics.skein_flow": True,
                                             "run.t_end": 1e-3, "output.frames": False})
    s = run_scene(sc, tmp_path / "run", quiet=True)
    assert "skein_flow" in s["effects"]
    plain = run_scene(with_settings(sc, {"hydrodynamics.skein_flow": False}), tmp_path / "plain",
                      quiet=True)
    assert "skein_flow" not in plain["effects"]


@pytest.mark.parametrize("nodes", [32])
def test_held_sphere_centre_is_one_radius_upstream(nodes):
    """The sphere's centre is the held end plus R along the outward tangent (upstream in
    case B), and recedes towards the end as the skein shrinks."""
    f = _full_b(nodes, t_end=0.2)
    R = f.skein_radius("head")
    c = f.sphere_centre("head")
    assert np.allclose(c, [R, 0.0, 0.0], rtol=0, atol=1e-15)
    assert R < 50e-6


def test_error_controlled_steps_carry_the_effect():
    """Case B with skein_flow on error-controlled steps (rtol = 1e-4): t50 within 1e-5 and
    t_dep within 3e-5 of the fixed-step run (dt = 1e-4 s; measured 8e-7 and 8.3e-6), both
    within their N = 32 spatial error (1.2e-3) of the exact reduction."""
    fixed = _full_b(32, t_end=0.5)
    sc = with_settings(load_scene(PAPER_B), {"model": "filament", "hydrodynamics.skein_flow": True,
                                             "numerics.rtol": 1e-4, "numerics.dt": 1e-6,
                                             "run.t_end": 0.5})
    f = Filament(sc)
    assert f.advance_to(0.5) == "depleted"
    assert abs(f.t50 / fixed.t50 - 1.0) < 1e-5 and abs(f.t_dep / fixed.t_dep - 1.0) < 3e-5
    ref = unravel_times(with_skein_flow(pinned_skein()))
    assert abs(f.t50 / ref.t50 - 1.0) < 1.5e-3 and abs(f.t_dep / ref.t_dep - 1.0) < 1.5e-3


@pytest.mark.parametrize("effect", ["skein_flow", "nonlocal"])
def test_several_threads_build_the_effect_and_feel_each_other(tmp_path, effect):
    """With [[threads]] the effect is built for every thread and the threads act on each
    other (tests/test_interactions.py validates how): thread a, 0.5 mm upstream of b on
    the flow's axis, is in b's wake, so it unravels differently from b, and from a run
    without the effect."""
    import json

    from filament.cli import main

    # without contact: b's released thread reaches a's skein at t ~ 0.03 s (they are in
    # line), which is not what this is about
    text = (PINNED_SKEIN.replace('model = "reduced"', 'model = "filament"')
            + '\n[contact]\nenabled = false\n[[threads]]\nname = "a"\n[[threads]]\nname = "b"\n'
              'thread = { head_at = [5e-4, 0.0, 0.0] }\n')
    scene = tmp_path / "two.toml"
    scene.write_text(text)
    results = {}
    for on in (True, False):
        out = tmp_path / f"out_{on}"
        assert main(["run", str(scene), "--out", str(out), "--quiet", "--set",
                     f"hydrodynamics.{effect}={str(on).lower()}", "--set", "run.t_end=0.05",
                     "--set", "output.frames=false"]) == 0
        results[on] = json.loads((out / "summary.json").read_text())
    for fx in (effect, "threads:interact"):
        assert fx in results[True]["effects"] and fx not in results[False]["effects"]
    with_, without = results[True]["threads"], results[False]["threads"]
    # without the effect the two threads differ only by rounding (b's coordinates are
    # offset); with it, by far more
    rel = lambda x, y: abs(x / y - 1.0)   # noqa: E731
    assert rel(without["a"]["L_final"], without["b"]["L_final"]) < 1e-12   # no interaction
    assert rel(with_["a"]["L_final"], with_["b"]["L_final"]) > 1e-9
    assert rel(with_["a"]["L_final"], without["a"]["L_final"]) > 1e-9
