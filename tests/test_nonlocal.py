"""The nonlocal slender-body operator (filament.kernels.nonlocal_sbt).

Spectrum: on the straight segment [-1, 1], int (P_n(s') - P_n(s))/|s - s'| ds' = -2 H_n P_n(s),
H_n = sum_{k<=n} 1/k (Götz 2000; Tornberg & Shelley 2004), so K[P_n e] = -2 H_n (1 + (e.t)^2) P_n e.
The quadrature is second order (module docstring); the tests assert the observed order.
"""
import math

import numpy as np
import pytest

from filament.kernels.nonlocal_sbt import (REGULARISATION, add_nonlocal_velocity, apply_nonlocal,
                                           curved_self_convergence, end_weight, legendre_errors,
                                           local_operator, straight_mobility_floor)

NODES = (33, 65, 129, 257)


@pytest.fixture(scope="module")
def spectrum():
    return legendre_errors(n_values=range(1, 7), nodes=NODES)


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("component", ["tangential", "normal"])
def test_legendre_eigenvalues(spectrum, n, component):
    errs = spectrum[(n, component)]
    print(n, component, ["%.2e" % e for e in errs])
    if n <= 2:
        # P_1, P_2: the one-sided branches are polynomials of degree <= 1, integrated exactly
        assert max(errs) < 1e-12
        return
    orders = [math.log2(a / b) for a, b in zip(errs[:-1], errs[1:])]
    # second order: the last halving gains at least 1.85 (observed 1.86-2.00)
    assert orders[-1] > 1.85
    scale = 2.0 * 2.0 * sum(1.0 / k for k in range(1, n + 1))   # |eigenvalue| bound on [-1, 1]
    assert errs[-1] < 2e-4 * scale


def test_tangential_is_twice_normal(spectrum):
    for n in range(3, 7):
        t, nn = spectrum[(n, "tangential")], spectrum[(n, "normal")]
        assert np.allclose(t, 2 * np.asarray(nn), rtol=1e-9)


def test_curved_thread_second_order():
    d = curved_self_convergence(nodes=(33, 65, 129, 257, 513))
    orders = [math.log2(a / b) for a, b in zip(d[:-1], d[1:])]
    print("helix differences", d, "orders", orders)
    assert min(orders) > 1.95


def test_several_threads_add_the_stokeslets_of_the_others():
    rng = np.random.default_rng(3)
    N1, N2 = 40, 25
    s1 = np.linspace(0, 1.0, N1)
    s2 = np.linspace(0, 0.6, N2)
    x1 = np.stack([s1, 0.1 * np.sin(2 * s1), 0 * s1], axis=1)
    # (the spacing passed need not be the exact arclength for this identity)
    x2 = np.stack([0.3 + 0 * s2, 0.5 + s2, 0.2 + 0 * s2], axis=1)
    f1, f2 = rng.normal(size=(N1, 3)), rng.normal(size=(N2, 3))
    h1, h2 = s1[1] - s1[0], s2[1] - s2[0]
    both = apply_nonlocal(np.vstack([x1, x2]), np.vstack([f1, f2]), [h1, h2],
                          offsets=np.array([0, N1, N1 + N2]))
    alone1 = apply_nonlocal(x1, f1, h1)
    alone2 = apply_nonlocal(x2, f2, h2)

    def stokeslet(targets, sources, forces, h):
        w = np.full(len(sources), h)
        w[0] = w[-1] = 0.5 * h
        out = np.zeros_like(targets)
        for k, x in enumerate(targets):
            R = x - sources
            r = np.linalg.norm(R, axis=1)
            out[k] = np.sum(w[:, None] * (forces / r[:, None]
                                          + R * (np.sum(R * forces, 1) / r ** 3)[:, None]), 0)
        return out

    assert np.allclose(both[:N1], alone1 + stokeslet(x1, x2, f2, h2), rtol=1e-12, atol=1e-12)
    assert np.allclose(both[N1:], alone2 + stokeslet(x2, x1, f1, h1), rtol=1e-12, atol=1e-12)


def test_local_operator_is_the_local_drag():
    """-Lambda[f] / (8 pi mu) = -(1/eta) [(1 + 2 delta) I + (1 - 2 delta) t t] f, eta = 8 pi mu delta."""
    rng = np.random.default_rng(5)
    t = rng.normal(size=(10, 3))
    t /= np.linalg.norm(t, axis=1)[:, None]
    f = rng.normal(size=(10, 3))
    eps = 0.01
    c = math.log(eps ** 2 * math.e)
    delta = -1.0 / c
    lam = np.empty_like(f)
    local_operator(t, f, c, lam)
    tf = np.sum(t * f, 1)[:, None]
    expect = ((1 + 2 * delta) * f + (1 - 2 * delta) * tf * t) / delta
    assert np.allclose(lam, expect, rtol=1e-13)


def test_velocity_is_minus_k_over_8_pi_mu():
    N = 30
    s = np.linspace(0, 1e-4, N)
    x = np.stack([s, 0 * s, 0 * s], axis=1)
    t = np.tile([1.0, 0, 0], (N, 1))
    f = np.stack([0 * s, np.cos(3e4 * s), 0 * s], axis=1)
    h = s[1]
    K = apply_nonlocal(x, f, h, tangents=t)
    out = np.ones_like(x)
    add_nonlocal_velocity(x, t, f, np.array([0, N]), np.array([h]), 0.0, 1e-3, np.empty_like(x),
                          out)
    assert np.allclose(out, 1.0 - K / (8 * math.pi * 1e-3), rtol=1e-13)


@pytest.mark.parametrize("length", [1e-4, 3e-4])
def test_operator_positive_only_on_grids_coarser_than_about_three_radii(length):
    """Lambda + K loses positivity on a grid that resolves modes past its sign change
    (H_n ~ |c|/2): measured, tangential at h < 2.9 r, normal at h < 1.05 r (r = 1 um)."""
    r = 1e-6

    def nodes(h_over_r):
        return int(round(length / (h_over_r * r))) + 1

    t, n = straight_mobility_floor(length, nodes(3.3), r)
    assert t > 0 and n > 0
    t, n = straight_mobility_floor(length, nodes(2.5), r)
    assert t < 0 < n
    t, n = straight_mobility_floor(length, nodes(0.9), r)
    assert t < 0 and n < 0


# --------------------------------------------------------------------------- regularised
def test_end_weight_limits():
    """The end node's weight: h/2 for the jump (no regularisation), tending to 0 once the
    regularised integrand is smooth on the grid; against a direct evaluation."""
    h = 0.01
    assert end_weight(h, 100, 0.0) == 0.5 * h
    for reg in (1e-4, 3e-3, 0.05):
        s = np.arange(101) * h
        phi = s / np.sqrt(s ** 2 + reg ** 2)
        trap = h * (phi[1:-1].sum() + 0.5 * phi[-1])
        exact = math.sqrt(1.0 + reg ** 2) - reg
        assert abs(end_weight(h, 100, reg) - (exact - trap)) < 1e-13
    assert abs(end_weight(h, 100, 1e-6) - (0.5 * h - 1e-6)) < 1e-7      # reg << h: h/2 - reg
    # reg >> h: the trapezoidal rule's own error for a smooth phi, -h^2 phi'(0) / 12 -> 0
    assert abs(end_weight(h, 100, 0.2) - h * h / (12 * 0.2)) < 0.01 * h * h / (12 * 0.2)


def test_regularisation_keeps_the_operator_positive_on_every_grid():
    """With the regularisation length reg = 3 r the discrete Lambda + K stays positive down to
    h = r/4, where the operator as written is far from it; the floor tends to the continuous
    one, 4 ln(reg/r) - 2 (tangential) and 1 + 2 ln(reg/r) (normal) (docs/hydrodynamics.md)."""
    r = 1e-6
    L = 3e-5
    reg = REGULARISATION * r
    t_floor = 4 * math.log(REGULARISATION) - 2
    n_floor = 1 + 2 * math.log(REGULARISATION)
    for N in (11, 31, 61, 121):           # h / r = 3, 1, 0.5, 0.25
        t, n = straight_mobility_floor(L, N, r, reg)
        assert t > 0.97 * t_floor and n > 0.97 * n_floor, (N, t, n)
    # (L / reg = 10 here: the finite length moves the floor by 2 % -- measured 2.355, 3.16)
    t, n = straight_mobility_floor(L, 121, r, reg)
    assert abs(t - t_floor) < 0.03 * t_floor and abs(n - n_floor) < 0.03 * n_floor
    t0, n0 = straight_mobility_floor(L, 121, r)
    assert t0 < -5 and n0 < -1           # as written: negative


def test_regularised_operator_tends_to_the_operator_on_smooth_modes():
    """K_reg[P_n] - K[P_n] on the straight segment [-1, 1] (N = 2049, h << reg): second order
    in reg times a logarithm, reg^2 ln(1/reg): each halving of reg divides it by more than
    2.8, and the ratio grows towards 4 (measured 2.93, 3.11 on P_1)."""
    from numpy.polynomial import legendre

    N = 2049
    s = np.linspace(-1.0, 1.0, N)
    pts = np.zeros((N, 3))
    pts[:, 0] = s
    tan = np.tile([1.0, 0, 0], (N, 1))
    for n in (1, 3):
        coef = np.zeros(n + 1)
        coef[n] = 1.0
        f = np.zeros((N, 3))
        f[:, 1] = legendre.legval(s, coef)
        base = apply_nonlocal(pts, f, 2.0 / (N - 1), tangents=tan)
        errs = []
        for reg in (0.08, 0.04, 0.02):
            K = apply_nonlocal(pts, f, 2.0 / (N - 1), tangents=tan, reg=reg)
            inner = np.abs(s) < 0.9          # away from the ends, where reg also moves the end term
            errs.append(float(np.abs(K - base)[inner].max()))
        ratios = [a / b for a, b in zip(errs[:-1], errs[1:])]
        print(n, errs, ratios)
        assert min(ratios) > 2.8 and ratios[1] > ratios[0]
        assert errs[-1] < 0.02 * 2 * sum(1.0 / k for k in range(1, n + 1))


def test_regularised_operator_second_order_in_n_on_a_curved_thread():
    """The helix arc of curved_self_convergence with reg = 0.03 (its length is 1): second
    order once h < reg / 3 (measured 1.89, 1.97 for N 257 -> 513 -> 1025); where the grid
    spacing meets reg the differences stay near those of the operator as written
    (reg = 0.01: at most 1.2e-3, against 2.8e-3 at N = 33 without regularisation)."""
    d = curved_self_convergence(nodes=(33, 65, 129, 257, 513, 1025), reg=0.03)
    orders = [math.log2(a / b) for a, b in zip(d[:-1], d[1:])]
    print("helix differences, reg = 0.03", d, "orders", orders)
    assert min(orders[-2:]) > 1.85
    d = curved_self_convergence(nodes=(33, 65, 129, 257, 513), reg=0.01)
    assert max(d) < 1.5e-3


# --------------------------------------------------------------------------- in the step
ROD_IN_EXTENSION = '''name = "free_rod_extension"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "extension"
rate = 10.0
axis = 0.0
origin = [0.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 1.0e-3
bending_modulus = 0.0
shape = "straight"
head_at = [5.0e-4, 0.0, 0.0]
[tail]
kind = "free"
[head]
kind = "free"
[run]
t_end = 0.1
stop = "t_end"
[numerics]
nodes = 33
dt = 1.0e-3
[hydrodynamics]
nonlocal = NONLOCAL
'''
PAPER = ("pinned_thread", "pinned_skein", "free_skein_thread", "two_skeins", "suction_x0.3")


def _filament(scene, reg=None):
    from filament.engine import Filament
    from filament.kernels import layout as KL

    fil = Filament(scene)
    if reg is not None:
        fil.par[KL.P_NL_REG] = reg
    return fil


def _rod(nonlocal_sbt):
    import tomllib

    from filament.scene import parse_scene

    return parse_scene(tomllib.loads(ROD_IN_EXTENSION.replace(
        "NONLOCAL", "true" if nonlocal_sbt else "false")))


@pytest.mark.parametrize("reg,tol", [(0.0, 1e-10), (None, 1e-4)])
def test_factor_free_rod_in_planar_extension(reg, tol):
    """A straight free thread on the stretching axis of u = lambda (x, -y), centred on the
    stagnation point: its tension is T = 2 pi mu lambda (L^2/4 - s^2) / |c| with local drag,
    |c| = -ln(eps^2 e) = 2 ln(L/r) - 1; the force f = -T_s t is P_1 along the thread, on which
    K has the eigenvalue -4 (Götz 2000), so with K the tension is |c| / (|c| - 2) times
    larger: ln(2a/r) - 3/2 in place of ln(2a/r) - 1/2 (a = L/2), the slender prolate
    spheroid's axial strain (Batchelor 1970).  This pins the velocity -K[f]/(8 pi mu) with f
    and the factor of the local drag eta = 8 pi mu delta.  The operator as written (reg = 0)
    integrates P_1 exactly: 1e-10; with the step's regularisation (reg = 3 r, 3e-3 L) the
    ratio moves by O((reg/L)^2 ln) (measured -3.2e-5): 1e-4."""
    c = 2 * math.log(1e-3 / 1e-6) - 1
    local = _filament(_rod(False))
    local.advance(40)
    nl = _filament(_rod(True), reg)
    nl.advance(40)
    mid = 16
    ratio = nl.tension[mid] / local.tension[mid]
    print("tension ratio", ratio, "closed form", c / (c - 2))
    assert abs(ratio / (c / (c - 2)) - 1) < tol
    # the whole profile, not only the middle
    inner = slice(2, -2)
    assert np.allclose(nl.tension[inner], local.tension[inner] * c / (c - 2), rtol=10 * tol)


def test_nothing_built_without_the_flag():
    from filament.kernels import layout as KL

    off = _filament(_rod(False))
    assert off.par[KL.P_NONLOCAL] == 0.0 and off._work.nl_f.shape == (0, 3)
    on = _filament(_rod(True))
    assert on.par[KL.P_NONLOCAL] == 1.0 and on._work.nl_f.shape == (33, 3)
    assert on.par[KL.P_NL_REG] == REGULARISATION * 1e-6
    assert "nonlocal" in on.effects and "nonlocal" not in off.effects


def _paper(name, nodes, nonlocal_sbt):
    from pathlib import Path

    from filament.scene import load_scene, with_settings

    path = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / f"{name}.toml"
    return with_settings(load_scene(path), {"model": "filament", "numerics.nodes": nodes,
                                            "hydrodynamics.nonlocal": nonlocal_sbt})


@pytest.mark.parametrize("name", PAPER)
def test_paper_cases_stable_at_default_dt_on_a_grid_finer_than_three_radii(name):
    """N = 64 at L0 = 100 um is h = 1.6 r, where the operator as written has negative
    tangential mobility (29 of 64 modes): with the regularisation every paper case runs at
    its default dt, and the released length stays within 1e-3 of local drag's over 300 steps
    (the straight thread's force is nearly uniform, on which K vanishes)."""
    local = _filament(_paper(name, 64, False))
    nl = _filament(_paper(name, 64, True))
    assert local.advance(300) == "running" and nl.advance(300) == "running"
    assert np.isfinite(nl.positions).all() and np.isfinite(nl.tension).all()
    assert abs(nl.length - local.length) < 1e-3 * (local.length - 0.0)
    T = np.abs(nl.tension).max()
    assert T < 2 * np.abs(local.tension).max()


def test_operator_as_written_is_unstable_where_the_grid_resolves_the_radius():
    """The same run of case C (tension linear along the thread) with reg = 0 at h = 1.6 r
    does not survive 300 steps, or its tension departs from local drag's by orders of
    magnitude: what the regularisation prevents."""
    local = _filament(_paper("free_skein_thread", 64, False))
    local.advance(300)
    bad = _filament(_paper("free_skein_thread", 64, True), reg=0.0)
    status = bad.advance(300)
    blown = status != "running" or not np.isfinite(bad.tension).all()
    assert blown or np.abs(bad.tension).max() > 1e3 * np.abs(local.tension).max()


def test_curved_case_effect_converges_in_n_and_dt():
    """scenarios/curved/pinned_skein_angle.toml (a held skein's thread at 90 degrees to a
    uniform flow swings into it, bending): the operator moves the free end by ~5 um at
    t = 0.1 ms.  That effect converges at second order in N (measured 2.46, 2.27 at
    dt = 1e-6) and in dt (2.50, 2.12 at N = 32), ``filament bench nonlocal_sbt``; here the
    cheaper ends of both sequences, asserted at 1.8."""
    from filament.benchmarks.nonlocal_sbt import convergence, effect_in_dt, effect_in_nodes

    values = effect_in_nodes(nodes=(16, 31, 61), dt=2e-6)
    diffs, orders = convergence(values)
    print("N:", [v * 1e6 for v in values], diffs, orders)
    assert 3e-6 < np.linalg.norm(values[-1]) < 8e-6
    assert orders[-1] > 1.8
    values = effect_in_dt(dts=(4e-6, 2e-6, 1e-6), nodes=32)
    diffs, orders = convergence(values)
    print("dt:", [v * 1e6 for v in values], diffs, orders)
    assert orders[-1] > 1.8 and diffs[-1] < 1e-3 * np.linalg.norm(values[-1])


def test_adaptive_steps_with_the_operator():
    """Error-controlled steps (rtol 1e-4) on case C with the operator at N = 64: they run, and
    the step grows, by at most the explicit part's bound (step_ratio_limit: 1.11 at L0,
    decreasing as the thread grows)."""
    from filament.kernels import layout as KL
    from filament.kernels.nonlocal_flow import step_ratio_limit
    from filament.scene import with_settings

    sc = with_settings(_paper("free_skein_thread", 64, True), {"numerics.rtol": 1e-4})
    fil = _filament(sc)
    bound = step_ratio_limit(fil.par, fil.length, 64)    # largest over these lengths
    ratios = []
    prev = None
    for _ in range(60):
        assert fil.advance(1) == "running"
        dt = float(fil.state.sc[KL.S_DTPREV])
        if prev is not None:
            ratios.append(dt / prev)
        prev = dt
    print("ratios", max(ratios), "bound", bound)
    assert 1.0 < bound < 2.0 and 1.0 < max(ratios) <= bound * (1 + 1e-9)
    assert np.isfinite(fil.tension).all()


def test_arc_with_free_ends_at_a_long_step():
    """A 100 um arc (2 rad) with free ends and bending in planar extension, dt = 1e-4 s,
    some 100 grid bending times: its initial shape has curvature where the free ends impose
    x_ss = 0, a grid-scale bending force the implicit part relaxes within the first step.
    Taken explicitly that force broke the first steps (segments 67 % off their length at
    t = 8e-4 s); with the first step's local-drag solve first, the run goes on like local
    drag's and stays within 1 % of its shape.  (At dt = 4e-4 s the first step leaves the
    segments 2.1e-3 off their length and is refused, advising dt <= 1.4e-4 s.)"""
    import tomllib

    from filament.scene import parse_scene

    text = ROD_IN_EXTENSION.replace('length = 1.0e-3', 'length = 1.0e-4').replace(
        'bending_modulus = 0.0', 'bending_modulus = 5.0e-18').replace(
        'shape = "straight"', 'shape = "arc"\narc_angle = 2.0').replace(
        'head_at = [5.0e-4, 0.0, 0.0]', 'head_at = [5.0e-5, 0.0, 0.0]').replace(
        'nodes = 33', 'nodes = 32').replace('dt = 1.0e-3', 'dt = 1.0e-4')
    runs = {}
    for nl in (False, True):
        fil = _filament(parse_scene(tomllib.loads(text.replace("NONLOCAL", str(nl).lower()))))
        assert fil.advance_to(0.02) == "running", fil.message
        runs[nl] = np.array(fil.positions)
    assert np.abs(runs[True] - runs[False]).max() < 1e-2 * 1e-4


def test_run_lists_the_effect_in_the_summary(tmp_path):
    """`filament run ... --set hydrodynamics.nonlocal=true` runs the full model with the
    operator and says so in summary.json's effects."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-c", "import sys; from filament.cli import main; "
                        "sys.exit(main())", "run", str(root / "scenarios/paper/pinned_skein.toml"),
                        "--model", "filament", "--set", "hydrodynamics.nonlocal=true",
                        "--set", "run.t_end=0.005", "--set", "run.stop=t_end", "--out", str(out),
                        "--quiet"], capture_output=True, text=True, cwd=root)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert "nonlocal" in summary["effects"] and summary["steps"] == 50
