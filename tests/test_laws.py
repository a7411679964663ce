"""The physical laws have one home (filament/laws.py); tests/test_layers.py checks the imports.

The compiled laws (for the kernels) and their uncompiled ``_np`` twins (for the scene and
the reduced models, on floats or arrays) are the same source, so they agree to the last
bit or two; the tolerance 4e-16 relative allows numba's ``x ** 3`` (a product) against
``pow``, and numpy's vectorised ``pow`` against the C library's.  The paper's reference
values (SPEC section 2) pin the formulas themselves.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from filament import laws


rng = np.random.default_rng(3)
N = 200
R = 10.0 ** rng.uniform(-7, -5, N)        # thread radii, m
L = 10.0 ** rng.uniform(-4, 0, N)         # lengths, m
MU = 10.0 ** rng.uniform(-4, 0, N)        # viscosities, Pa s
R0 = 10.0 ** rng.uniform(-6, -3, N)       # skein radii, m
PACK = rng.uniform(0.1, 1.0, N)
M = rng.uniform(0.0, 1.0, N)
P = 10.0 ** rng.uniform(-2, 3, N)
V = 10.0 ** rng.uniform(-4, 1, N)

CASES = [
    ("slenderness", (R, L)),
    ("thread_drag", (MU, rng.uniform(0.05, 0.5, N))),
    ("sphere_drag", (MU, R0)),
    ("thread_drag_scale", (MU, L)),
    ("stored_length", (R0, R, PACK)),
    ("peel_coefficient", (P, M, R0 * MU, V)),
]


@pytest.mark.parametrize("name, args", CASES, ids=[c[0] for c in CASES])
def test_numpy_twin_agrees_with_the_compiled_law(name, args):
    compiled, twin = getattr(laws, name), getattr(laws, name + "_np")
    scalar = np.array([compiled(*a) for a in zip(*args)])
    vector = twin(*args)
    assert vector.shape == (N,)
    assert np.all(np.abs(vector - scalar) <= 4e-16 * np.abs(scalar)), name


def test_skein_radius_twin_agrees_and_is_zero_once_empty():
    stored = 10.0 ** rng.uniform(-3, 0, N)
    remaining = stored * rng.uniform(-0.2, 1.0, N)
    scalar = np.array([laws.skein_radius(a, b, c) for a, b, c in zip(R0, remaining, stored)])
    vector = laws.skein_radius_np(R0, remaining, stored)
    assert np.all(np.abs(vector - scalar) <= 4e-16 * scalar)
    assert np.all(vector[remaining <= 0.0] == 0.0) and np.any(remaining <= 0.0)
    assert laws.skein_radius(2e-5, 1.0, 1.0) == 2e-5


def test_paper_values():
    """SPEC section 2: r = 1 um, R0 = 50 um, eta_p = 1 -> l_stored = 16.67 cm; L0 = 100 um ->
    delta = -1/log(e 1e-4) = 0.1218; P = 10, m = 1/2, U = 1 m/s -> alpha = 6 pi mu R0 / 10."""
    assert laws.stored_length(50e-6, 1e-6, 1.0) == pytest.approx(4.0 / 3.0 * 0.125, rel=1e-14)
    assert laws.slenderness(1e-6, 1e-4) == pytest.approx(-1.0 / (1.0 + math.log(1e-4)), rel=1e-14)
    assert laws.slenderness(1e-6, 1e-4) == pytest.approx(0.1218, abs=1e-4)
    alpha = laws.peel_coefficient(10.0, 0.5, laws.sphere_drag(1e-3, 50e-6), 1.0)
    assert alpha == pytest.approx(6 * math.pi * 1e-3 * 50e-6 / 10.0, rel=1e-14)
    assert laws.thread_drag(1e-3, 0.25) == pytest.approx(2 * math.pi * 1e-3, rel=1e-14)
