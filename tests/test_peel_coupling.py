"""The peel law coupled to the full model where the linearised end tension does not
fall with the peel speed (docs/theory.md, "Peel speeds").

A free skein whose thread is pushed against it and buckled by a planar extension
across the thread, then pulled straight when the flow reverses.  With a bending
modulus far below the compression times h^2 (a grid-scale zigzag is unstable) the
step's affine end tension ``T = a + b V`` has ``b >= 0`` in many steps; there the
implicit peel law has no root to take (the step used to stop with "non-finite peel
speed"), and the end is held or takes its speed from the peel law at the last step's
tension.  The checks: the run goes on, the peel law holds exactly wherever the step
solved it, the fallback speeds are the documented ones, the thread keeps its length.
"""
from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from filament.engine import Filament
import filament.kernels.layout as KL
from filament.kernels.skein import end_speeds, peel_root
from filament.scene import parse_scene

COIL_THEN_PULL = '''name = "coil_then_pull"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "extension"
rate = 50.0
axis = "90 deg"
time = { kind = "table", t = [0.0, 0.03, 0.04], factor = [1.0, 1.0, -1.0] }
[thread]
radius = 1.0e-6
length = 1.0e-4
bending_modulus = 1.0e-22
shape = "straight"
angle = 0.0
head_at = [5.0e-5, 0.0, 0.0]
perturbation = { amplitude = 0.01, mode = 3 }
[tail]
kind = "free"
[head]
kind = "skein"
radius = 50e-6
pinned = false
peel = { force_ratio = 10.0, exponent = 0.5, drag = "skein", velocity_scale = 1.0e-3 }
[run]
t_end = 0.1
[numerics]
nodes = 16
dt = 1.0e-4
# a probe of the peel coupling on a coarse grid, not a resolved coil: the grid stays
refine = false
max_turn = 3.0
[output]
every = 0.0
'''


@pytest.fixture(scope="module")
def coil_run():
    f = Filament(parse_scene(tomllib.loads(COIL_THEN_PULL)))
    es = f._work.ends
    alpha = float(f.par[KL.P_ALPHA + 1])
    m = float(f.par[KL.P_M + 1])
    rows = []
    T_last = 0.0
    while f.t < 0.1 - 0.5e-4:
        status = f.step()
        assert status == "running", f.message
        rows.append((f.t, es[KL.E_NEXPL], es[KL.E_A + 1], es[KL.E_B + 3], f.peel_speeds[1],
                     f.end_tensions[1], T_last, f.length, f.diag[KL.D_LENERR],
                     np.sum(np.linalg.norm(np.diff(f.positions, axis=0), axis=1))))
        T_last = f.end_tensions[1]
    return f, np.array(rows), alpha, m


def test_the_scene_meets_a_non_monotone_end_tension_and_runs_on(coil_run):
    f, R, _, _ = coil_run
    explicit = R[:, 1] > 0
    # b >= 0 happens (measured: 308 of the 1000 steps); before, the first such step stopped the run
    assert explicit.sum() >= 50
    assert np.all(R[explicit, 3] >= 0.0) and np.all(R[~explicit, 3] < 0.0)
    assert f.diag[KL.D_EXPLICIT] == explicit.sum()
    assert f.t == pytest.approx(0.1, abs=1e-12)


def test_the_peel_law_holds_where_the_step_solved_it(coil_run):
    _, R, alpha, m = coil_run
    implicit = R[:, 1] == 0
    peeling = implicit & (R[:, 4] > 0.0)
    assert peeling.sum() > 100
    # alpha V^m = T_end to round-off (the root of peel_speed_scalar, 1e-14 relative)
    T, V = R[peeling, 5], R[peeling, 4]
    assert np.allclose(alpha * V ** m, T, rtol=1e-9, atol=0.0)
    # and a held end is not pulled: V = 0 only with T <= alpha (0^m) = 0 up to round-off
    held = implicit & (R[:, 4] == 0.0)
    assert np.all(R[held, 5] <= 1e-12 * np.max(np.abs(R[:, 5])))


def test_the_fallback_speed_is_held_or_explicit_from_the_last_tension(coil_run):
    _, R, alpha, m = coil_run
    for t, _, a, b, V, T, T_last, *_ in R[R[:, 1] > 0]:
        # held while the thread pushes at rest, else alpha V^m = the last step's tension
        expected = 0.0 if (a <= 0.0 or T_last <= 0.0) else (T_last / alpha) ** (1.0 / m)
        assert V == pytest.approx(expected, rel=1e-12, abs=0.0), t
        # the end tension of such a step is the affine one at that speed
        assert T == pytest.approx(a + b * V, rel=1e-9, abs=1e-12 * abs(a))


def test_the_thread_keeps_its_length(coil_run):
    f, R, _, _ = coil_run
    # the segments stay within 1e-3 of L/(N-1) (measured 8.0e-5) and sum to L
    assert f.max_length_error < 1e-3
    assert np.allclose(R[:, 9], R[:, 7], rtol=1e-3)
    # the thread grows from L0 = 100 um (released, never respooled) and all stays finite
    assert np.all(np.diff(R[:, 7]) >= 0.0) and R[-1, 7] > 1e-4
    assert np.all(np.isfinite(f.positions)) and np.all(np.isfinite(f.tension))


def test_end_speeds_are_unchanged_where_the_tension_falls_with_release():
    """b < 0: the same root as before, bit for bit; b >= 0: held or explicit."""
    alpha = np.array([0.0, 3e-9])
    m = np.array([0.0, 0.5])
    Vlast = np.array([0.0, 0.2])
    Vexpl = np.array([0.0, 0.3])
    V = np.zeros(2)
    B = np.array([[0.0, 0.0], [0.0, -5e-8]])
    A = np.array([0.0, 2e-8])
    assert end_speeds((0, 1), np.zeros(2), A, B, alpha, m, Vlast, Vexpl, V) == 0
    assert V[1] == peel_root(3e-9, 0.5, 2e-8, -5e-8, True)
    B[1, 1] = 5.4e-8
    A[1] = -2.0e-8      # pushes at rest: held
    end_speeds((0, 1), np.zeros(2), A, B, alpha, m, Vlast, Vexpl, V)
    assert V[1] == 0.0
    A[1] = 1.1e-8       # pulls at rest, tension rises with release: no root; explicit
    end_speeds((0, 1), np.zeros(2), A, B, alpha, m, Vlast, Vexpl, V)
    assert V[1] == 0.3
    B[1, 1] = math.nan  # a non-finite solve still fails
    assert end_speeds((0, 1), np.zeros(2), A, B, alpha, m, Vlast, Vexpl, V) == -1
