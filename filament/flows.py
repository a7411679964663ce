"""Background flows u(x, t) and their gradients (SPEC section 1, "Flows").

Each scene flow kind is packed into one of four compiled families so the time
loop can evaluate it without Python calls:

=========  ============================================================
family     kinds
=========  ============================================================
AFFINE     uniform, extension, shear, linear: ``u = u0 + G (x - origin)``
PROFILE    profile: ``(f(x), -y f'(x), 0)``, f a cubic spline of samples
SUCTION    suction (eq:suctionprofile) lifted to 2-D like ``profile``
CELLULAR   ``U (sin kx' cos ky, -cos kx' sin ky, 0)``, ``x' = x - b sin(omega t)``
           (Young & Shelley 2007; oscillating cells: Solomon & Gollub 1988)
=========  ============================================================

A time-dependent flow is the field above times a factor ``f(t)`` (``flow.time``:
ramp, pulse, periodic or table; formulas in
:func:`filament.kernels.flow.time_factor`).  The cellular flow's oscillation is given
by ``flow.amplitude`` (b, m) and ``flow.frequency`` (Hz; ``omega = 2 pi frequency``).

The formulas live once, in :mod:`filament.kernels.flow`; :class:`FlowField` is
the Python face used by the reduced models, tests and plots.
"""
from __future__ import annotations

import math

import numpy as np

from .kernels.flow import (AFFINE, CELLULAR, PROFILE, SUCTION, TIME_PERIODIC, TIME_PULSE,
                           TIME_RAMP, TIME_STEADY, TIME_TABLE, evaluate_flow, evaluate_flow_at,
                           suction_speed, time_factors)
from .scene import Flow, FlowTime

__all__ = ["FlowField", "AFFINE", "PROFILE", "SUCTION", "CELLULAR", "pack_time"]


def pack_time(time: FlowTime | None) -> np.ndarray:
    """``tpar`` of :func:`filament.kernels.flow.time_factor` for a ``flow.time`` table.

    * no time factor: ``[0]``
    * ramp: ``[1, tau]``
    * pulse: ``[2, start, duration, rise]``
    * periodic: ``[3, period, amplitude, mean]``
    * table: ``[4, n, t_1..t_n, factor_1..factor_n]``
    """
    if time is None:
        return np.array([float(TIME_STEADY)])
    if time.kind == "ramp":
        return np.array([float(TIME_RAMP), time.tau])
    if time.kind == "pulse":
        return np.array([float(TIME_PULSE), time.start, time.duration, time.rise])
    if time.kind == "periodic":
        return np.array([float(TIME_PERIODIC), time.period, time.amplitude, time.mean])
    if time.kind == "table":
        return np.concatenate([[float(TIME_TABLE), len(time.t)], time.t, time.factor])
    raise ValueError(f"unknown time kind {time.kind!r}")  # pragma: no cover - validated


def _extension_gradient(rate: float, axis: float) -> np.ndarray:
    c, s = math.cos(2.0 * axis), math.sin(2.0 * axis)
    g = np.zeros((3, 3))
    g[:2, :2] = rate * np.array([[c, s], [s, -c]])
    return g


class FlowField:
    """u(x, t) and grad u(x, t) for a scene flow (SI units).

    ``pack()`` gives ``(family, params)`` for the compiled kernels, ``time_params``
    the packed time factor (:func:`pack_time`).  Parameter layout:

    * AFFINE: ``[u0(3), origin(3), G(9, row-major)]``
    * PROFILE: ``[n, x(n), c(4*(n-1))]`` spline pieces ``c0 + c1 d + c2 d^2 + c3 d^3``
    * SUCTION: ``[u0, gape, mouth(3), direction(3), x_max, ncoef, coef(ncoef)]``
    * CELLULAR: ``[U, k, b, omega]`` (``omega`` in rad/s)

    Without ``t`` the methods give the steady field (no time factor, cellular cells
    at phase 0); with ``t`` the field at that time.
    """

    def __init__(self, flow: Flow):
        self.flow = flow
        k = flow.kind
        if k in ("uniform", "extension", "shear", "linear"):
            u0 = np.zeros(3)
            g = np.zeros((3, 3))
            origin = np.asarray(flow.origin, float)
            if k == "uniform":
                u0 = flow.speed * np.asarray(flow.direction, float)
            elif k == "extension":
                g = _extension_gradient(flow.rate, flow.axis)
            elif k == "shear":
                g[0, 1] = flow.rate
            else:
                g = np.asarray(flow.gradient, float)
            self.family = AFFINE
            self.params = np.concatenate([u0, origin, g.ravel()])
        elif k == "profile":
            from scipy.interpolate import CubicSpline

            xs = np.asarray(flow.samples_x, float)
            us = np.asarray(flow.samples_u, float)
            spl = CubicSpline(xs, us, bc_type="natural")
            c = spl.c[::-1].T.ravel()  # per piece: c0, c1, c2, c3 in powers of (x - x_i)
            self.family = PROFILE
            self.params = np.concatenate([[len(xs)], xs, c])
        elif k == "suction":
            coef = np.asarray(flow.coefficients, float)
            self.family = SUCTION
            self.params = np.concatenate([[flow.speed, flow.gape], flow.mouth, flow.direction,
                                          [flow.x_max, len(coef)], coef])
        elif k == "cellular":
            self.family = CELLULAR
            self.params = np.array([flow.speed, flow.wavenumber, flow.amplitude,
                                    2.0 * math.pi * flow.frequency])
        else:  # pragma: no cover - the scene validator refuses other kinds
            raise ValueError(f"unknown flow kind {k!r}")
        self.time_params = pack_time(flow.time)
        self.time_dependent = flow.time_dependent

    def pack(self) -> tuple[int, np.ndarray]:
        return self.family, self.params

    def time_factor(self, t):
        """f(t) (scalar or array of times); 1 for a flow without ``flow.time``."""
        ts = np.asarray(t, float)
        out = time_factors(self.time_params, np.ascontiguousarray(ts.ravel()))
        return float(out[0]) if ts.ndim == 0 else out.reshape(ts.shape)

    def velocity(self, x, t=None) -> np.ndarray:
        """u at points ``x`` (shape (..., 2 or 3)); returns the same shape."""
        u, _ = self.evaluate(x, t)
        return u

    def gradient(self, x, t=None) -> np.ndarray:
        """grad u, ``J[..., i, j] = du_i/dx_j``, at points ``x``."""
        _, j = self.evaluate(x, t)
        return j

    def evaluate(self, x, t=None) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, float)
        shape = x.shape
        d = shape[-1]
        pts = np.zeros((int(np.prod(shape[:-1], dtype=int)), 3))
        pts[:, :d] = x.reshape(-1, d)
        u = np.empty_like(pts)
        jac = np.empty((pts.shape[0], 3, 3))
        if t is None:
            evaluate_flow(self.family, self.params, pts, u, jac)
        else:
            evaluate_flow_at(self.family, self.params, self.time_params, float(t), pts, u, jac)
        return (u[:, :d].reshape(shape),
                jac[:, :d, :d].reshape(shape[:-1] + (d, d)))

    def strain_rate_scale(self, points, t_end: float) -> float:
        """The largest strain rate the flow applies (1/s): the largest eigenvalue
        magnitude of the symmetric part of grad u -- everywhere for a linear flow, the
        cells' corner rate U k for the cellular flow, at ``points`` (the thread's nodes)
        for the others -- times the largest time factor over [0, t_end]."""
        f = self.flow
        if self.family == AFFINE:
            grads = self.params[6:15].reshape(1, 3, 3)
        elif self.family == CELLULAR:
            grads = np.array([[[f.speed * f.wavenumber, 0.0, 0.0], [0.0, -f.speed * f.wavenumber, 0.0],
                               [0.0, 0.0, 0.0]]])
        else:
            pts = np.asarray(points, float)
            grads = np.zeros((len(pts), 3, 3))
            d = pts.shape[1]
            grads[:, :d, :d] = self.gradient(pts)
        sym = 0.5 * (grads + np.swapaxes(grads, 1, 2))
        rate = float(np.abs(np.linalg.eigvalsh(sym)).max()) if len(sym) else 0.0
        if self.time_dependent:
            rate *= float(np.abs(self.time_factor(np.linspace(0.0, t_end, 2001))).max())
        return rate

    # ---- 1-D views used by the reduced models ---------------------------------------
    def suction_speed(self, xi) -> np.ndarray:
        """Speed into the mouth at distance ``xi`` (m) from it along ``direction`` (steady)."""
        f = self.flow
        return suction_speed(np.asarray(xi, float) / f.gape, f.speed,
                             np.asarray(f.coefficients, float), f.x_max)

    def suction_mean_speed(self, xi_near, xi_far) -> np.ndarray:
        """Mean speed into the mouth over distances ``[xi_near, xi_far]`` (m), exactly
        (steady field; times :meth:`time_factor` for a time-dependent one).

        The profile is a polynomial between the mouth and ``x_max`` gapes and constant
        outside, so the mean is a sum of closed-form pieces.
        """
        f = self.flow
        a = np.asarray(xi_near, float) / f.gape
        b = np.asarray(xi_far, float) / f.gape
        coef = np.asarray(f.coefficients, float)
        anti = np.concatenate([[0.0], coef / np.arange(1, len(coef) + 1)])  # int of poly
        p_end = np.polynomial.polynomial.polyval(f.x_max, coef)

        def primitive(z):
            z = np.asarray(z, float)
            inside = np.minimum(z, 0.0)                       # speed 1 (units of u0)
            mid = np.clip(z, 0.0, f.x_max)
            beyond = np.maximum(z - f.x_max, 0.0)
            return inside + np.polynomial.polynomial.polyval(mid, anti) + p_end * beyond

        width = b - a
        return f.speed * (primitive(b) - primitive(a)) / width
