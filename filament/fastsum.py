"""Sums of regularised point Stokeslets: direct, or by the fast multipole method.

:func:`stokeslet_sum` gives the velocity at each target ``x_i`` of point forces ``F_k``
(the force on the fluid) at the sources ``y_k``::

    u(x_i) = 1/(8 pi mu) sum_k (I/rho + R R^T/rho^3) F_k,   R = x_i - y_k,
    rho = sqrt(|R|^2 + reg^2),

the kernel of the far field of :func:`filament.kernels.interactions.add_line_stokeslets`
(a line's force density on the thread ``f`` times its quadrature weights ``w`` gives the
forces on the fluid ``F = -w f``).  A source and a target at the same point add
``F / (8 pi mu reg)``; with ``reg = 0`` such a pair is left out.

Backends:

* ``"direct"``: every pair, O(n m), compiled (numba);
* ``"fmm"``: the Stokes FMM of FMM3D (``fmm3dpy.stfmm3d``, the optional extra
  ``hagfish-filament[fmm]``), O(n + m) to the requested relative precision ``eps``.  The FMM sums
  the singular Stokeslet (``rho = |R|``), which is the regularised one in the far field,
  where ``rho ~ |R|``: the two differ by less than ``2 (reg/|R|)^2`` of the pair's term.
  Pairs closer than ``cutoff`` are therefore corrected directly -- the FMM's singular term
  taken away and the regularised one added, the pairs found with scipy's cKDTree -- so
  that the result is the direct sum's.  The default cutoff, ``reg sqrt(2/eps)``, keeps
  every uncorrected pair within ``eps`` of its regularised term; a smaller one trades the
  regularisation of the pairs between it and that distance for fewer corrections.  At a
  thread's regularisation (3 um) and eps = 1e-6 the default is 4.2 mm, tens of thousands of
  pairs a point in a dense set of threads: such sums want a cutoff of a few node
  spacings, the regularisation beyond it given up (docs/performance.md measures both).
* ``"auto"``: ``"direct"`` for few pairs (``n m <= STOKESLET_CROSSOVER (n + m) / 2``,
  i.e. ``n = m <= STOKESLET_CROSSOVER``), ``"fmm"`` above if fmm3dpy imports.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: sources = targets = M points: ``"auto"`` sums directly up to this M and by the FMM
#: above it.  Measured by ``filament bench stokeslet`` (docs/performance.md, "The
#: Stokeslet sum: direct against FMM"): with fmm3dpy 2.1.0's wheel at eps = 1e-6 and its
#: near correction, the direct sum takes 0.67 of the FMM's time at M = 3e4 and 2.7 times
#: it at 1e5; the ratio, about linear in M, passes 1 near M = 4e4.  That is with a cutoff
#: of 8 node spacings, 16.5 corrected pairs a point; a cutoff taking in many more pairs
#: (the default, at a small eps and a regularisation near the spacing) costs more.
STOKESLET_CROSSOVER = 40_000

BACKENDS = ("auto", "direct", "fmm")


def fmm_available() -> bool:
    """Whether fmm3dpy (the ``fmm`` extra) imports."""
    try:
        import fmm3dpy  # noqa: F401
    except ImportError:
        return False
    return True


def choose_backend(n_sources: int, n_targets: int) -> str:
    """The backend ``"auto"`` takes for this many sources and targets."""
    if n_sources * n_targets <= STOKESLET_CROSSOVER * (n_sources + n_targets) / 2:
        return "direct"
    return "fmm" if fmm_available() else "direct"


def default_cutoff(reg: float, eps: float) -> float:
    """The distance beyond which the singular Stokeslet is within ``eps`` of the
    regularised one, pair by pair (``2 (reg/r)^2 <= eps``)."""
    return reg * math.sqrt(2.0 / eps)


def stokeslet_sum(sources, forces, targets, mu: float, reg: float, *, backend: str = "auto",
                  eps: float = 1e-6, cutoff: float | None = None) -> np.ndarray:
    """The velocities ``(m, 3)`` at ``targets (m, 3)`` of the point forces ``forces (n, 3)``
    on the fluid at ``sources (n, 3)`` in a fluid of viscosity ``mu``, each a Stokeslet
    regularised over ``reg`` (see the module docstring).

    ``eps``: the FMM's requested precision, relative to the largest velocity;
    ``cutoff``: the FMM's pairs nearer than this are summed directly (default
    :func:`default_cutoff`).  Raises ValueError for shapes that do not match, non-finite
    values, ``mu <= 0``, ``reg < 0``, an unknown backend, or ``"fmm"`` without fmm3dpy."""
    sources = _points(sources, "sources")
    targets = _points(targets, "targets")
    forces = _points(forces, "forces")
    if forces.shape != sources.shape:
        raise ValueError(f"forces has shape {forces.shape}, sources {sources.shape}: one force "
                         "per source")
    mu = float(mu)
    reg = float(reg)
    if not (math.isfinite(mu) and mu > 0.0):
        raise ValueError(f"mu must be finite and > 0, not {mu!r}")
    if not (math.isfinite(reg) and reg >= 0.0):
        raise ValueError(f"reg must be finite and >= 0, not {reg!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
    n, m = sources.shape[0], targets.shape[0]
    if backend == "auto":
        backend = choose_backend(n, m)
    out = np.zeros((m, 3))
    if n == 0 or m == 0:
        return out
    scale = 1.0 / (8.0 * math.pi * mu)
    if backend == "direct":
        _direct(targets, sources, forces, reg * reg, scale, out)
        return out
    eps = float(eps)
    if not (math.isfinite(eps) and 0.0 < eps < 1.0):
        raise ValueError(f"eps must be in (0, 1), not {eps!r}")
    if cutoff is None:
        cutoff = default_cutoff(reg, eps)
    cutoff = float(cutoff)
    if not (math.isfinite(cutoff) and cutoff >= 0.0):
        raise ValueError(f"cutoff must be finite and >= 0, not {cutoff!r}")
    try:
        import fmm3dpy
    except ImportError as exc:
        raise ValueError("backend 'fmm' needs fmm3dpy (pip install 'hagfish-filament[fmm]')") from exc
    # fmm3dpy's Stokeslet is (I/r + R R^T/r^3) / (8 pi) (checked against the direct sum in
    # tests/test_fastsum.py); it leaves out a target at a source's point.  Targets that are
    # the sources are evaluated as sources: one set of points in its tree instead of two
    src = np.ascontiguousarray(sources.T)
    if targets.shape == sources.shape and np.array_equal(targets, sources):
        res = fmm3dpy.stfmm3d(eps=eps, sources=src, stoklet=np.ascontiguousarray(forces.T),
                              ifppreg=1)
        out[:] = res.pot.reshape(3, m).T
    else:
        res = fmm3dpy.stfmm3d(eps=eps, sources=src, stoklet=np.ascontiguousarray(forces.T),
                              targets=np.ascontiguousarray(targets.T), ifppregtarg=1)
        out[:] = res.pottarg.reshape(3, m).T
    out *= 1.0 / mu
    out += near_correction(sources, forces, targets, mu, reg, cutoff)
    return out


def near_correction(sources: np.ndarray, forces: np.ndarray, targets: np.ndarray, mu: float,
                    reg: float, cutoff: float) -> np.ndarray:
    """What turns the singular Stokeslet sum into the regularised one over the pairs
    closer than ``cutoff``: their regularised terms less their singular ones (none for
    a coincident pair, which the singular sum leaves out).  Arrays as checked by
    :func:`stokeslet_sum`."""
    out = np.zeros((targets.shape[0], 3))
    if cutoff > 0.0 and reg > 0.0 and sources.shape[0] > 0 and targets.shape[0] > 0:
        near = near_pairs(targets, sources, cutoff)
        _regularise_pairs(targets, sources, forces, near["i"], near["j"], reg * reg,
                          1.0 / (8.0 * math.pi * mu), out)
    return out


def near_pairs(targets: np.ndarray, sources: np.ndarray, cutoff: float) -> np.ndarray:
    """Every (target i, source j) closer than ``cutoff``, coincident ones included: a
    record array with fields ``i``, ``j`` and the distance ``v``."""
    from scipy.spatial import cKDTree

    return cKDTree(targets).sparse_distance_matrix(cKDTree(sources), cutoff,
                                                    output_type="ndarray")


def _points(a, name: str) -> np.ndarray:
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers, shape (n, 3)") from exc
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), not {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} has non-finite values")
    return np.ascontiguousarray(a)


# fastmath: the reassociation lets the source loop vectorise; the sum is accurate to
# rounding either way
@njit(cache=True, fastmath=True, error_model="numpy")
def _direct(targets, sources, forces, reg2, scale, out):
    n = sources.shape[0]
    for i in range(targets.shape[0]):
        x0, x1, x2 = targets[i, 0], targets[i, 1], targets[i, 2]
        acc0 = 0.0
        acc1 = 0.0
        acc2 = 0.0
        for k in range(n):
            r0 = x0 - sources[k, 0]
            r1 = x1 - sources[k, 1]
            r2 = x2 - sources[k, 2]
            f0, f1, f2 = forces[k, 0], forces[k, 1], forces[k, 2]
            d2 = r0 * r0 + r1 * r1 + r2 * r2 + reg2
            # a coincident pair without regularisation is left out, as the FMM does
            ir = 1.0 / math.sqrt(d2) if d2 > 0.0 else 0.0
            rf = (r0 * f0 + r1 * f1 + r2 * f2) * ir * ir
            acc0 += ir * (f0 + rf * r0)
            acc1 += ir * (f1 + rf * r1)
            acc2 += ir * (f2 + rf * r2)
        out[i, 0] = scale * acc0
        out[i, 1] = scale * acc1
        out[i, 2] = scale * acc2


@njit(cache=True, error_model="numpy")
def _regularise_pairs(targets, sources, forces, ti, sj, reg2, scale, out):
    """For each pair (ti[p], sj[p]): the regularised Stokeslet added, the singular one the
    FMM summed taken away (none for a coincident pair, which the FMM leaves out)."""
    for p in range(ti.shape[0]):
        i = ti[p]
        k = sj[p]
        r0 = targets[i, 0] - sources[k, 0]
        r1 = targets[i, 1] - sources[k, 1]
        r2 = targets[i, 2] - sources[k, 2]
        f0, f1, f2 = forces[k, 0], forces[k, 1], forces[k, 2]
        rr = r0 * r0 + r1 * r1 + r2 * r2
        rf = r0 * f0 + r1 * f1 + r2 * f2
        ir = 1.0 / math.sqrt(rr + reg2)
        c = ir
        d = rf * ir * ir * ir
        if rr > 0.0:
            ir0 = 1.0 / math.sqrt(rr)
            c -= ir0
            d -= rf * ir0 * ir0 * ir0
        out[i, 0] += scale * (c * f0 + d * r0)
        out[i, 1] += scale * (c * f1 + d * r1)
        out[i, 2] += scale * (c * f2 + d * r2)
