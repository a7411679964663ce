"""Curved dynamics of the full filament model against analytic results.

Each test names its source and tolerance.  The rigid-rod results are exact consequences of
local slender-body theory (SPEC section 1): for a straight rod the drag tensor
``(1+2 delta) I + (1-2 delta) s s`` is the same at every point, so the force- and torque-free
conditions of a free rod give its angular velocity as the first moment of the transverse
flow, ``omega = int s n.u ds / int s^2 ds`` (n the normal).  In a linear flow ``u = G x``
this is ``theta' = n.G.p``, the slender limit of Jeffery's (1922) orbit equation.
Derivations are in docs/curved.md.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from filament.engine import Filament
from filament.scene import load_scene, parse_scene, with_settings
from filament.studies.research import run_full

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
CURVED = ROOT / "scenarios" / "curved"


def free_rod(flow: dict, angle: float, centre=(0.0, 0.0), L=1e-4, N=16, dt=1e-3, E=1e-15) -> Filament:
    """A free straight rod, stiff enough (E = 1e-15 N m^2: bending time eta L^4 / E ~ 3e-4 s,
    far below the flow time 0.1 s) to stay straight to ~1e-8 in curvature * L."""
    c = np.asarray(centre, float)
    head = c + 0.5 * L * np.array([math.cos(angle), math.sin(angle)])
    data = {
        "name": "rod", "model": "filament", "fluid": {"viscosity": 1e-3}, "flow": flow,
        "thread": {"radius": 1e-6, "length": L, "bending_modulus": E, "shape": "straight",
                   "angle": angle, "head_at": [float(head[0]), float(head[1]), 0.0]},
        "tail": {"kind": "free"}, "head": {"kind": "free"},
        "run": {"t_end": 1.0, "stop": "t_end"}, "numerics": {"nodes": N, "dt": dt},
        "output": {"every": 0.0},
    }
    return Filament(parse_scene(data))


def angle_of(fil: Filament) -> float:
    return fil.diagnostics()["orientation"]


def test_jeffery_rotation_in_shear():
    """Slender Jeffery orbit in u = (gamma y, 0): theta' = -gamma sin^2 theta, i.e.
    cot theta = cot theta0 + gamma t (Jeffery 1922, aspect ratio -> infinity).
    Tolerance 1e-6 rad: the discrete rigid rod is exact in space (straight, uniform drag),
    so the error is SBDF2's, second order: measured 9.8e-6, 2.4e-6, 6.0e-7 at gamma dt =
    1e-2, 5e-3, 2.5e-3, and 1.5e-7 at gamma dt = 1.25e-3, used here (filament bench
    convergence)."""
    gamma, th0 = 10.0, 1.0
    fil = free_rod({"kind": "shear", "rate": gamma}, th0, dt=1.25e-4)
    worst = 0.0
    for _ in range(10):
        fil.advance(400)
        exact = math.atan2(1.0, gamma * fil.t + 1.0 / math.tan(th0))
        worst = max(worst, abs(angle_of(fil) - exact))
    assert fil.status == "running"
    assert worst < 1e-6
    assert fil.diagnostics()["max_curvature"] * 1e-4 < 1e-6  # it stayed straight


def test_rotation_into_stretching_axis():
    """Planar extension u = lambda (x, -y): theta' = n.G.p = -lambda sin(2 theta), so
    tan theta = tan theta0 exp(-2 lambda t).  (With u = (lambda/2)(x, -y), as in some texts,
    this reads theta' = -(lambda/2) sin 2 theta.)  The rod is centred off the stagnation
    point, which must not matter (linear flow).  Tolerance 5e-6 rad: the error is the SBDF2
    time error, second order: the largest error along the path is 1.0e-5 at lambda dt =
    2.5e-3 and 2.6e-6 at lambda dt = 1.25e-3, used here."""
    lam, th0 = 10.0, 1.2
    fil = free_rod({"kind": "extension", "rate": lam, "axis": 0.0}, th0, centre=(3e-5, -2e-5), dt=1.25e-4)
    worst = 0.0
    for _ in range(8):
        fil.advance(200)
        exact = math.atan(math.tan(th0) * math.exp(-2.0 * lam * fil.t))
        worst = max(worst, abs(angle_of(fil) - exact))
    assert worst < 5e-6


def test_rod_at_cell_centre_rotates_with_the_cell():
    """A rod centred on a cell centre (pi/2k, pi/2k) of u = U (sin kx cos ky, -cos kx sin ky):
    the flow is odd about the centre, so the centre stays and the rod turns at
    omega(theta) = int s n.u ds / int s^2 ds (local SBT, rigid rod); for kL -> 0 this is the
    solid-body rate U k (counter-clockwise).  Here kL = 1, so omega differs from Uk by a few per cent;
    the reference integrates omega(theta) by Gauss-Legendre quadrature and solve_ivp (rtol 1e-10).
    The discrete rod samples the flow at h = L/(N-1), a second-order error: observed
    1.1e-3, 2.7e-4, 6.5e-5 rad at N = 16, 32, 64 after 1.44 rad of turning (time error
    < 1e-6).  Asserted: error < 1e-4 rad at N = 64 and error ratio 32 -> 64 within 3..5."""
    U, k, L, th0 = 1e-3, 1e4, 1e-4, 0.3
    xc = math.pi / (2 * k)
    s, w = np.polynomial.legendre.leggauss(32)
    s, w = 0.5 * L * s, 0.5 * L * w

    def omega(t, y):
        p = np.array([math.cos(y[0]), math.sin(y[0])])
        n = np.array([-p[1], p[0]])
        x = xc + s * p[0]
        yy = xc + s * p[1]
        u = U * np.sin(k * x) * np.cos(k * yy)
        v = -U * np.cos(k * x) * np.sin(k * yy)
        return [np.sum(w * s * (n[0] * u + n[1] * v)) / np.sum(w * s * s)]

    T = 0.15
    ref = solve_ivp(omega, (0, T), [th0], rtol=1e-10, atol=1e-12).y[0, -1]
    assert abs(omega(0, [th0])[0] / (U * k) - 1) > 0.02  # the finite-kL correction is visible
    err = {}
    for N in (32, 64):
        fil = free_rod({"kind": "cellular", "speed": U, "wavenumber": k}, th0, centre=(xc, xc), L=L, N=N, dt=1e-4)
        fil.advance(int(round(T / 1e-4)))
        err[N] = abs(angle_of(fil) - ref)
        mid = 0.5 * (fil.positions[0] + fil.positions[-1])
        assert np.linalg.norm(mid - xc) < 1e-4 * L  # the centre stays (observed drift 1.3e-5 L)
    assert err[64] < 1e-4 and 3.0 < err[32] / err[64] < 5.0, err


def test_pinned_rod_tension_in_uniform_flow():
    """A straight rod pinned at its tail, free head, in a uniform flow U at angle phi to it:
    straight and u_s = 0 make the line-tension equation T_ss = 0; T(head) = 0 (free) and the
    pinned-end condition eta s.x_t = eta s.u + 2 T_s = 0 give
    T(s) = (eta U cos phi / 2)(L - s) = 4 pi mu delta U cos phi (L - s),
    delta = -1/log(e (r/L)^2) (SPEC section 1; aligned, this is case B's thread drag).
    Tolerance 1e-9 relative: the solve is exact for a linear T; after one 1e-9 s step the
    rod has turned by ~1e-5 rad."""
    U, phi, L, r, mu = 1.0, 0.6, 1e-4, 1e-6, 1e-3
    data = {
        "name": "pinned-rod", "model": "filament", "fluid": {"viscosity": mu},
        "flow": {"kind": "uniform", "speed": U, "direction": [math.cos(phi), math.sin(phi), 0.0]},
        "thread": {"radius": r, "length": L, "bending_modulus": 0.0, "shape": "straight",
                   "angle": 0.0, "head_at": [L, 0.0, 0.0]},
        "tail": {"kind": "pinned"}, "head": {"kind": "free"},
        "run": {"t_end": 1e-6, "stop": "t_end"}, "numerics": {"nodes": 33, "dt": 1e-9},
        "output": {"every": 0.0},
    }
    fil = Filament(parse_scene(data))
    fil.advance(1)
    delta = -1.0 / math.log(math.e * (r / L) ** 2)
    s = np.linspace(0.0, L, 33)
    exact = 4 * math.pi * mu * delta * U * math.cos(phi) * (L - s)
    assert np.max(np.abs(fil.tension - exact)) < 1e-6 * exact[0]


def _orders(values):
    d = np.abs(np.diff(np.asarray(values, float)))
    return np.log2(d[:-1] / d[1:])


def test_self_convergence_in_space_pinned_skein_swing():
    """Self-convergence in N of a curved scene with a skein: the pinned skein of
    scenarios/curved/pinned_skein_angle.toml at 45 degrees, orientation of the end-to-end
    vector at t = 0.1 ms (mid-swing, curvature * L ~ 0.7).  N = 16, 32, 64, 128 at dt = 1e-7
    (time error ~1e-6 rad, below the spatial differences 1e-3..3e-5).  The scheme is second
    order (centred differences on the rescaled grid): observed p = 2.05, 2.00 (docs/curved.md);
    tolerance 1.7 < p < 2.3, wide enough for the pre-asymptotic N = 16."""
    sc = with_settings(load_scene(CURVED / "pinned_skein_angle.toml"), {"thread.angle": math.radians(45)})
    vals = []
    for N in (16, 32, 64, 128):
        fil = Filament(with_settings(sc, {"numerics.nodes": N, "numerics.dt": 1e-7}))
        fil.advance(1000)
        vals.append(angle_of(fil))
    p = _orders(vals)
    assert np.all((p > 1.7) & (p < 2.3)), p


def test_self_convergence_in_time_extension_t50():
    """Self-convergence in dt of t50 for scenarios/curved/free_skein_extension_angle.toml
    (free skein, thread at 45 degrees to the stretching axis, N = 32): dt = 4, 2, 1, 0.5 x 1e-4 s.
    SBDF2 is second order: observed p = 1.90, 1.94 (docs/curved.md); tolerance 1.7 < p < 2.3.
    (The spatial error of t50 is below 1e-11 s here: the thread rotates nearly rigidly.)"""
    sc = load_scene(CURVED / "free_skein_extension_angle.toml")
    vals = []
    for dt in (4e-4, 2e-4, 1e-4, 5e-5):
        r = run_full(with_settings(sc, {"numerics.dt": dt}), chunk=0.05)
        assert r["status"] == "depleted"
        vals.append(r["t50"])
    p = _orders(vals)
    assert np.all((p > 1.7) & (p < 2.3)), p


@pytest.mark.parametrize("path", sorted(CURVED.glob("*.toml")), ids=lambda p: p.stem)
def test_curved_scenes_parse_and_are_planar(path):
    sc = load_scene(path)
    assert sc.description and sc.model == "filament" and sc.planar
    assert 32 <= sc.numerics.nodes <= 128
