"""Compiled flow evaluation: u(x, t) and grad u(x, t) for each flow family.

Pure functions of arrays; the parameter layouts (``params`` of the steady field,
``tpar`` of its time factor) are documented in :class:`filament.flows.FlowField`.

* :func:`evaluate_flow` ``(family, params, pts, u, jac)``: the steady field (the
  time-periodic cellular flow at phase 0, no time factor);
* :func:`evaluate_flow_at` ``(family, params, tpar, t, pts, u, jac)``: the field at time
  ``t``: the cellular cell boundaries shifted by ``b sin(omega t)`` and everything times
  :func:`time_factor` ``(tpar, t)``;
* :func:`evaluate_flow_on` ``(..., gradient)``: the same on points of two or three
  coordinates (a planar thread's nodes, z = 0), the gradient only where asked for.
"""
import math

import numpy as np
from numba import njit

AFFINE = 0
PROFILE = 1
SUCTION = 2
CELLULAR = 3

# time-factor kinds, ``tpar[0]`` (layouts in :class:`filament.flows.FlowField`)
TIME_STEADY = 0
TIME_RAMP = 1
TIME_PULSE = 2
TIME_PERIODIC = 3
TIME_TABLE = 4


@njit(cache=True, error_model="numpy")
def smoothstep(x):
    """0 for x <= 0, 3x^2 - 2x^3 on [0, 1], 1 for x >= 1 (C^1: slope 0 at both ends)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@njit(cache=True, error_model="numpy")
def _rise(t, t0, width):
    """smoothstep((t - t0) / width); a step at t0 when width = 0."""
    if width > 0.0:
        return smoothstep((t - t0) / width)
    return 1.0 if t >= t0 else 0.0


@njit(cache=True, error_model="numpy")
def time_factor(tpar, t):
    """f(t) multiplying the steady field.

    * steady ``[0]``: 1;
    * ramp ``[1, tau]``: ``min(1, t / tau)`` (0 for t < 0);
    * pulse ``[2, start, duration, rise]``:
      ``S((t - start)/rise) - S((t - start - duration)/rise)``, S the C^1 smoothstep,
      so f rises from 0 to 1 over ``[start, start + rise]``, stays 1, and falls back to
      0 over ``[start + duration, start + duration + rise]`` (``duration >= rise``; the
      width at half height is ``duration``; ``rise = 0`` is a rectangular pulse);
    * periodic ``[3, period, amplitude, mean]``: ``mean + amplitude sin(2 pi t / period)``;
    * table ``[4, n, t_1..t_n, f_1..f_n]``: linear between the samples, held at the first
      and last value outside them.
    """
    kind = int(tpar[0])
    if kind == TIME_STEADY:
        return 1.0
    if kind == TIME_RAMP:
        if t <= 0.0:
            return 0.0
        r = t / tpar[1]
        return r if r < 1.0 else 1.0
    if kind == TIME_PULSE:
        start, duration, rise = tpar[1], tpar[2], tpar[3]
        return _rise(t, start, rise) - _rise(t, start + duration, rise)
    if kind == TIME_PERIODIC:
        return tpar[3] + tpar[2] * math.sin(2.0 * math.pi * t / tpar[1])
    n = int(tpar[1])
    ts = tpar[2:2 + n]
    fs = tpar[2 + n:2 + 2 * n]
    if t <= ts[0]:
        return fs[0]
    if t >= ts[n - 1]:
        return fs[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ts[mid] <= t:
            lo = mid
        else:
            hi = mid
    w = (t - ts[lo]) / (ts[hi] - ts[lo])
    return fs[lo] + w * (fs[hi] - fs[lo])


@njit(cache=True, error_model="numpy")
def time_factors(tpar, ts):
    """:func:`time_factor` at each time of the 1-D array ``ts``."""
    out = np.empty(ts.shape[0])
    for i in range(ts.shape[0]):
        out[i] = time_factor(tpar, ts[i])
    return out


@njit(cache=True, error_model="numpy")
def _poly_and_slope(z, coef):
    p = 0.0
    dp = 0.0
    for i in range(coef.shape[0] - 1, -1, -1):
        dp = dp * z + p
        p = p * z + coef[i]
    return p, dp


@njit(cache=True, error_model="numpy")
def suction_profile(z, coef, x_max):
    """Speed (units of u0) and its z-derivative at z = distance / gape."""
    if z <= 0.0:
        return 1.0, 0.0
    if z >= x_max:
        p, _ = _poly_and_slope(x_max, coef)
        return p, 0.0
    return _poly_and_slope(z, coef)


@njit(cache=True, error_model="numpy")
def suction_speed(z, u0, coef, x_max):
    out = np.empty(z.shape)
    zf = z.ravel()
    of = out.ravel()
    for i in range(zf.shape[0]):
        p, _ = suction_profile(zf[i], coef, x_max)
        of[i] = u0 * p
    return out


@njit(cache=True, error_model="numpy")
def _spline_piece(x, params):
    n = int(params[0])
    xs = params[1:1 + n]
    if x <= xs[0]:
        return xs[0], 0, True
    if x >= xs[n - 1]:
        return xs[n - 1], n - 2, False
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    return x, lo, True


@njit(cache=True, error_model="numpy")
def evaluate_flow(family, params, pts, u, jac):
    """Fill ``u[i]`` and ``jac[i] = du/dx`` of the steady field at 3-D points ``pts[i]``."""
    _evaluate(family, params, 0.0, pts, u, jac, True)


@njit(cache=True, error_model="numpy")
def evaluate_flow_at(family, params, tpar, t, pts, u, jac):
    """Fill ``u[i]`` and ``jac[i] = du/dx`` at 3-D points ``pts[i]`` and time ``t``."""
    evaluate_flow_on(family, params, tpar, t, pts, u, jac, True)


@njit(cache=True, error_model="numpy")
def evaluate_flow_on(family, params, tpar, t, pts, u, jac, gradient):
    """Fill ``u[i]`` (three components) at points ``pts[i]`` of two or three coordinates
    (two: the plane z = 0) and time ``t``; with ``gradient``, also ``jac[i] = du/dx``
    (else ``jac`` is left as it is)."""
    _evaluate(family, params, t, pts, u, jac, gradient)
    f = time_factor(tpar, t)
    if f != 1.0:
        for i in range(pts.shape[0]):
            for a in range(3):
                u[i, a] *= f
                if gradient:
                    for b in range(3):
                        jac[i, a, b] *= f


@njit(cache=True, error_model="numpy")
def _evaluate(family, params, t, pts, u, jac, gradient):
    """The field of ``family`` at time ``t`` without the time factor (only the
    cellular family's oscillating cell boundaries depend on ``t``).  ``pts`` has two
    or three columns (z = 0 for two); ``jac`` is written only with ``gradient``."""
    npts = pts.shape[0]
    planar = pts.shape[1] == 2
    if family != AFFINE:  # the affine branch assigns every entry itself
        for i in range(npts):
            for a in range(3):
                u[i, a] = 0.0
                if gradient:
                    for b in range(3):
                        jac[i, a, b] = 0.0
    if family == AFFINE:
        if planar:
            # z = 0 (the same operations as three coordinates, in the same order)
            for a in range(3):
                g0 = params[6 + 3 * a]
                g1 = params[7 + 3 * a]
                uz = params[8 + 3 * a] * (0.0 - params[5])
                for i in range(npts):
                    u[i, a] = ((params[a] + g0 * (pts[i, 0] - params[3]))
                               + g1 * (pts[i, 1] - params[4])) + uz
        elif gradient:
            for i in range(npts):
                for a in range(3):
                    acc = params[a]
                    for b in range(3):
                        g = params[6 + 3 * a + b]
                        acc += g * (pts[i, b] - params[3 + b])
                        jac[i, a, b] = g
                    u[i, a] = acc
        else:
            for i in range(npts):
                for a in range(3):
                    acc = params[a]
                    for b in range(3):
                        acc += params[6 + 3 * a + b] * (pts[i, b] - params[3 + b])
                    u[i, a] = acc
        if planar and gradient:
            for i in range(npts):
                for a in range(3):
                    for b in range(3):
                        jac[i, a, b] = params[6 + 3 * a + b]
    elif family == PROFILE:
        n = int(params[0])
        xs = params[1:1 + n]
        c = params[1 + n:]
        for i in range(npts):
            x = pts[i, 0]
            # outside the samples the profile is held constant (f' = 0)
            if x <= xs[0]:
                f, fp, fpp = c[0], 0.0, 0.0
            elif x >= xs[n - 1]:
                k = n - 2
                d = xs[n - 1] - xs[k]
                f = c[4 * k] + d * (c[4 * k + 1] + d * (c[4 * k + 2] + d * c[4 * k + 3]))
                fp, fpp = 0.0, 0.0
            else:
                _, k, _ok = _spline_piece(x, params)
                d = x - xs[k]
                c0, c1, c2, c3 = c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]
                f = c0 + d * (c1 + d * (c2 + d * c3))
                fp = c1 + d * (2.0 * c2 + 3.0 * d * c3)
                fpp = 2.0 * c2 + 6.0 * d * c3
            y = pts[i, 1]
            u[i, 0] = f
            u[i, 1] = -y * fp
            if gradient:
                jac[i, 0, 0] = fp
                jac[i, 1, 0] = -y * fpp
                jac[i, 1, 1] = -fp
    elif family == SUCTION:
        u0 = params[0]
        gape = params[1]
        mx, my, mz = params[2], params[3], params[4]
        dx, dy, dz = params[5], params[6], params[7]
        x_max = params[8]
        ncoef = int(params[9])
        coef = params[10:10 + ncoef]
        # in-plane perpendicular of the axis; the lift keeps z untouched
        nrm = math.sqrt(dx * dx + dy * dy)
        px, py = -dy / nrm, dx / nrm
        for i in range(npts):
            rx = pts[i, 0] - mx
            ry = pts[i, 1] - my
            rz = (0.0 if planar else pts[i, 2]) - mz
            xi = rx * dx + ry * dy + rz * dz
            yp = rx * px + ry * py
            z = xi / gape
            p, dp = suction_profile(z, coef, x_max)
            s = u0 * p               # speed into the mouth, i.e. along -direction
            ds = u0 * dp / gape      # d s / d xi
            # d2s/dxi2 for the lift's gradient
            if z <= 0.0 or z >= x_max:
                dds = 0.0
            else:
                acc = 0.0
                for k in range(ncoef - 1, 1, -1):
                    acc = acc * z + k * (k - 1) * coef[k]
                dds = u0 * acc / (gape * gape)
            # along-axis component -s, perpendicular component +yp * s' (div u = 0)
            ua = -s
            up = yp * ds
            u[i, 0] = ua * dx + up * px
            u[i, 1] = ua * dy + up * py
            u[i, 2] = ua * dz
            # grad of ua: -ds * d_hat; grad of up: yp*dds*d_hat + ds*p_hat
            for a in range(3 if gradient else 0):
                da = dx if a == 0 else (dy if a == 1 else dz)
                pa = px if a == 0 else (py if a == 1 else 0.0)
                for b in range(3):
                    db = dx if b == 0 else (dy if b == 1 else dz)
                    pb = px if b == 0 else (py if b == 1 else 0.0)
                    g_ua = -ds * db
                    g_up = yp * dds * db + ds * pb
                    jac[i, a, b] = g_ua * da + g_up * pa
    elif family == CELLULAR:
        U = params[0]
        k = params[1]
        # Solomon & Gollub 1988: the cell boundaries oscillate, x -> x - b sin(omega t)
        shift = params[2] * math.sin(params[3] * t) if t != 0.0 else 0.0
        for i in range(npts):
            xs_ = k * (pts[i, 0] - shift)
            sx, cx = math.sin(xs_), math.cos(xs_)
            sy, cy = math.sin(k * pts[i, 1]), math.cos(k * pts[i, 1])
            u[i, 0] = U * sx * cy
            u[i, 1] = -U * cx * sy
            if gradient:
                jac[i, 0, 0] = U * k * cx * cy
                jac[i, 0, 1] = -U * k * sx * sy
                jac[i, 1, 0] = U * k * sx * sy
                jac[i, 1, 1] = -U * k * cx * cy
