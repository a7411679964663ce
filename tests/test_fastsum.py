"""The Stokeslet sum (filament/fastsum.py): the direct sum against the closed form, the
FMM with its near correction against the direct sum, the auto backend, bad input."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from filament import fastsum as FS

MU = 1.3e-3


def closed_form(target, source, force, mu, reg):
    """One regularised Stokeslet: (I/rho + R R^T/rho^3) F / (8 pi mu)."""
    R = np.asarray(target, float) - np.asarray(source, float)
    rho = math.sqrt(R @ R + reg * reg)
    return (np.eye(3) / rho + np.outer(R, R) / rho ** 3) @ force / (8.0 * math.pi * mu)


@pytest.mark.parametrize("reg", [0.0, 0.05])
def test_direct_is_the_closed_form_of_one_stokeslet(reg):
    rng = np.random.default_rng(3)
    source = rng.standard_normal((1, 3))
    force = rng.standard_normal((1, 3))
    targets = source + rng.standard_normal((7, 3)) * np.logspace(-2, 2, 7)[:, None]
    u = FS.stokeslet_sum(source, force, targets, MU, reg, backend="direct")
    for i, x in enumerate(targets):
        np.testing.assert_allclose(u[i], closed_form(x, source[0], force[0], MU, reg),
                                   rtol=1e-13, atol=0.0)


def test_direct_at_a_source_point():
    """Regularised, a target at the source gets F / (8 pi mu reg); singular, the pair is
    left out (as the FMM leaves it out)."""
    force = np.array([[0.3, -1.0, 2.0]])
    at = np.zeros((1, 3))
    np.testing.assert_allclose(FS.stokeslet_sum(at, force, at, MU, 0.1, backend="direct")[0],
                               force[0] / (8.0 * math.pi * MU * 0.1), rtol=1e-14)
    assert (FS.stokeslet_sum(at, force, at, MU, 0.0, backend="direct") == 0.0).all()


def test_direct_sums_the_sources():
    rng = np.random.default_rng(4)
    src, frc, tgt = rng.random((5, 3)), rng.standard_normal((5, 3)), rng.random((4, 3))
    u = FS.stokeslet_sum(src, frc, tgt, MU, 0.01, backend="direct")
    want = [sum(closed_form(x, y, f, MU, 0.01) for y, f in zip(src, frc)) for x in tgt]
    np.testing.assert_allclose(u, want, rtol=1e-12)


def assert_within(u, ref, eps):
    err = np.abs(u - ref).max() / np.abs(ref).max()
    assert err <= eps, f"FMM off the direct sum by {err:.2e} of the largest velocity (eps {eps:g})"


@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-9])
@pytest.mark.parametrize("same", [True, False], ids=["targets-are-sources", "other-targets"])
def test_fmm_matches_direct_on_a_point_cloud(eps, same):
    """With the near correction at its default cutoff (0.0045-0.14 of the box here: the
    regularisation matters for a fraction of the pairs only)."""
    pytest.importorskip("fmm3dpy")
    rng = np.random.default_rng(5)
    src = rng.random((700, 3))
    frc = rng.standard_normal((700, 3))
    tgt = src if same else rng.random((500, 3))
    reg = 1e-4
    ref = FS.stokeslet_sum(src, frc, tgt, MU, reg, backend="direct")
    assert_within(FS.stokeslet_sum(src, frc, tgt, MU, reg, backend="fmm", eps=eps), ref, eps)


def test_fmm_is_the_singular_sum_without_correction():
    """fmm3dpy's normalisation: with no pair corrected the FMM is the direct singular sum."""
    pytest.importorskip("fmm3dpy")
    rng = np.random.default_rng(6)
    src, frc, tgt = rng.random((300, 3)), rng.standard_normal((300, 3)), rng.random((200, 3))
    ref = FS.stokeslet_sum(src, frc, tgt, MU, 0.0, backend="direct")
    assert_within(FS.stokeslet_sum(src, frc, tgt, MU, 0.0, backend="fmm", eps=1e-9), ref, 1e-9)


@pytest.mark.parametrize("eps", [1e-4, 1e-7])
def test_fmm_matches_direct_on_two_close_parallel_lines(eps):
    """Two lines of 400 points 1/399 apart, 0.3 of the spacing from each other, the
    regularisation half the spacing: every target's nearest sources need the correction."""
    pytest.importorskip("fmm3dpy")
    n = 400
    s = np.linspace(0.0, 1.0, n)
    h = s[1] - s[0]
    a = np.stack([s, np.zeros(n), np.zeros(n)], axis=1)
    b = a + [0.0, 0.3 * h, 0.1 * h]
    pts = np.concatenate([a, b])
    frc = h * np.concatenate([np.stack([np.cos(3 * s), np.sin(2 * s), np.ones(n)], axis=1),
                              np.stack([-np.ones(n), np.cos(s), s], axis=1)])
    reg = 0.5 * h
    ref = FS.stokeslet_sum(pts, frc, pts, MU, reg, backend="direct")
    assert_within(FS.stokeslet_sum(pts, frc, pts, MU, reg, backend="fmm", eps=eps), ref, eps)
    # line a's flow on line b only
    ref = FS.stokeslet_sum(a, frc[:n], b, MU, reg, backend="direct")
    assert_within(FS.stokeslet_sum(a, frc[:n], b, MU, reg, backend="fmm", eps=eps), ref, eps)


def test_auto_picks_what_choose_backend_says(monkeypatch):
    pytest.importorskip("fmm3dpy")
    c = FS.STOKESLET_CROSSOVER
    assert FS.choose_backend(c, c) == "direct"
    assert FS.choose_backend(c + 1, c + 1) == "fmm"
    assert FS.choose_backend(10, 10 ** 9) == "direct"     # few sources: n m < C (n + m) / 2
    monkeypatch.setattr(FS, "fmm_available", lambda: False)
    assert FS.choose_backend(10 * c, 10 * c) == "direct"
    monkeypatch.undo()

    rng = np.random.default_rng(7)
    src, frc = rng.random((200, 3)), rng.standard_normal((200, 3))
    args = (src, frc, src, MU, 1e-3)
    direct = FS.stokeslet_sum(*args, backend="direct")
    fmm = FS.stokeslet_sum(*args, backend="fmm")
    assert np.array_equal(FS.stokeslet_sum(*args), direct)
    monkeypatch.setattr(FS, "STOKESLET_CROSSOVER", 100)
    assert np.array_equal(FS.stokeslet_sum(*args), fmm)


def test_fmm_without_fmm3dpy_is_refused(monkeypatch):
    monkeypatch.setitem(sys.modules, "fmm3dpy", None)
    assert not FS.fmm_available()
    assert FS.choose_backend(10 ** 5, 10 ** 5) == "direct"
    with pytest.raises(ValueError, match="fmm3dpy"):
        FS.stokeslet_sum(np.zeros((2, 3)), np.ones((2, 3)), np.ones((1, 3)), MU, 0.0,
                         backend="fmm")


def _good():
    return np.zeros((3, 3)), np.ones((3, 3)), np.full((2, 3), 0.5)


@pytest.mark.parametrize("change", [
    dict(sources=np.zeros((3, 2))),
    dict(forces=np.ones((4, 3))),
    dict(forces=np.ones((3, 2))),
    dict(targets=np.zeros(3)),
    dict(targets=np.zeros((2, 4))),
    dict(sources=[[0.0, 0.0, math.nan]] * 3),
    dict(forces=[[0.0, math.inf, 0.0]] * 3),
    dict(targets=[[-math.inf, 0.0, 0.0]] * 2),
    dict(targets=[["a", "b", "c"]]),
    dict(mu=0.0), dict(mu=math.nan), dict(reg=-1.0), dict(reg=math.inf),
    dict(backend="tree"),
    dict(backend="fmm", eps=0.0), dict(backend="fmm", eps=math.nan),
    dict(backend="fmm", cutoff=-1.0),
], ids=lambda c: ",".join(c))
def test_bad_input_is_refused(change):
    src, frc, tgt = _good()
    kw = dict(sources=src, forces=frc, targets=tgt, mu=MU, reg=0.01)
    kw.update(change)
    with pytest.raises(ValueError):
        FS.stokeslet_sum(**kw)
