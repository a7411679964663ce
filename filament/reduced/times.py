"""Unraveling times of a reduced case: t50 and t_dep (SPEC section 2, "Times").

The reduced equations are autonomous in ``L``, so ``t(L) = int_{L0}^{L} dL' / V(L')``.

* up to ``Lmax/2`` the integral is taken in ``y = log L`` (integrand ``L / V``), which is
  smooth for both the linear (A, B, S) and the exponential (C, D) growth regimes;
* from ``Lmax/2`` to ``Lmax`` it is taken in ``w = rho^a``, ``rho = R/R0 =
  ((Lmax-L)/(Lmax-L0))^(1/3)``.  Near depletion ``V ~ rho^(1/m)`` when the drag vanishes
  with the skein (A, C, D), so ``dL/V ~ rho^(2-1/m) drho``: integrable iff ``m > 1/3``.
  With ``a = 3 - 1/m`` the integrand in ``w`` tends to a finite constant, so ``quad``
  sees a bounded integrand at any ``m > 1/3``.  For ``m <= 1/3`` ``t_dep`` is infinite
  (reported as ``None``), never a resolution-dependent number.  In B and S the thread's
  drag does not vanish at depletion, so ``V`` stays finite and ``t_dep`` is finite for
  every ``m`` (``a = 3``: ``w`` is linear in ``L``).
* ``m = 0`` is a threshold law: the thread stalls where the drive ``c(L) W(L)`` falls to
  ``alpha`` (:func:`stall_length`); a target beyond the stall is never reached.

:func:`t50_by_ode` is the independent check: ``d(log L)/dt = V/L`` integrated with
``solve_ivp`` (DOP853) and an event at ``L = Lmax/2``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from .cases import ReducedCase

__all__ = ["UnravelTimes", "unravel_times", "time_to_length", "stall_length", "t50_by_ode",
           "depletion_exponent"]

_QUAD = dict(epsabs=0.0, epsrel=1e-12, limit=400)
#: relative margin of the m = 0 threshold below which a thread counts as stalled
_THRESHOLD = 1e-12


@dataclass(frozen=True)
class UnravelTimes:
    t50: float | None          # s, None if never reached
    t_dep: float | None        # s, None if never reached
    L_stall: float | None      # m, where an m = 0 thread stops for good (None: no stall)
    L_final: float             # m, the length approached as t -> infinity


def depletion_exponent(case: ReducedCase) -> float | None:
    """``a`` of the near-depletion variable ``w = rho^a``; None when t_dep is infinite."""
    if not case.drag_vanishes_at_depletion:
        return 3.0
    if case.m <= 1.0 / 3.0:
        return None
    return 3.0 - 1.0 / case.m


def _drive_margin(case: ReducedCase, L):
    """Positive where the thread peels: c W - alpha for m = 0, W for m > 0."""
    W = case.drive(L)
    if case.m == 0.0:
        # relative margin; within 1e-12 of the threshold counts as stalled, so a drive
        # that only equals alpha (V = 0 exactly, in exact arithmetic) is not rounded into
        # a spurious slow start
        return case.drag(L) * W / case.alpha - 1.0 - _THRESHOLD
    return np.where(case.drag(L) > 0.0, W, -1.0)


def stall_length(case: ReducedCase, samples: int = 2001) -> float | None:
    """The first length in [L0, Lmax) where the peel speed vanishes, or None.

    For m = 0 a drive within 1e-12 (relative) of alpha counts as a stall.
    Sampled in log L up to Lmax/2 and in rho beyond (a stall is a sign change of
    :func:`_drive_margin`), then refined with brentq.  For m > 0 a positive drive always
    peels, so only W <= 0 stalls.  Depletion itself (L = Lmax) is not a stall.
    """
    L0, Lh, Lmax = case.initial_length, case.half_length, case.max_length
    first = np.exp(np.linspace(math.log(L0), math.log(Lh), samples))
    rho_h = float(case.rho(Lh))
    rho = np.linspace(rho_h, 0.0, samples)[1:-1]
    grid = np.concatenate([first, Lmax - case.stored_length * rho ** 3])
    g = _drive_margin(case, grid)
    bad = np.flatnonzero(g <= 0.0)
    if bad.size == 0:
        return None
    i = int(bad[0])
    if i == 0:
        return L0
    f = lambda L: float(_drive_margin(case, L))  # noqa: E731
    return brentq(f, grid[i - 1], grid[i], xtol=1e-15 * grid[i], rtol=1e-15)


def _t_log(case: ReducedCase, L_a: float, L_b: float) -> float:
    """int_{L_a}^{L_b} dL / V in y = log L (requires V > 0 on the open interval)."""
    if L_b <= L_a:
        return 0.0
    if min(float(case.peel_velocity(L_a)), float(case.peel_velocity(L_b))) <= 0.0:
        # the peel speed underflows to zero (a peel exponent m of 1e-300: V ~ x^(1/m)):
        # the thread does not get there in any finite time
        return math.inf
    f = lambda y: math.exp(y) / max(float(case.peel_velocity(math.exp(y))), 1e-300)  # noqa: E731
    val, _ = quad(f, math.log(L_a), math.log(L_b), **_QUAD)
    return val


def _w_of_length(case: ReducedCase, L: float, a: float) -> float:
    return float(case.rho(L)) ** a


def _t_depletion_piece(case: ReducedCase, L_a: float, L_b: float, a: float) -> float:
    """int_{L_a}^{L_b} dL / V in w = rho^a, for Lmax/2 <= L_a < L_b <= Lmax."""
    w_a, w_b = _w_of_length(case, L_a, a), _w_of_length(case, L_b, a)
    if w_b >= w_a:
        return 0.0
    span = case.stored_length
    q = 3.0 / a

    def f(w):
        rho = w ** (1.0 / a)
        L = case.max_length - span * rho ** 3
        return span * q * w ** (q - 1.0) / float(case.peel_velocity(L, rho))

    val, _ = quad(f, w_b, w_a, **_QUAD)
    return val


def time_to_length(case: ReducedCase, L: float, L_stall: float | None = "auto") -> float:
    """Time (s) for the case variable to grow from L0 to ``L``; ``inf`` if never."""
    if L_stall == "auto":
        L_stall = stall_length(case)
    L0, Lh, Lmax = case.initial_length, case.half_length, case.max_length
    if L <= L0:
        return 0.0
    if L > Lmax or (L_stall is not None and L >= L_stall):
        return math.inf
    t = _t_log(case, L0, min(L, Lh))
    if L > Lh:
        a = depletion_exponent(case)
        if a is None:
            a_partial = 3.0  # a target short of Lmax is still reached in finite time
            if L >= Lmax:
                return math.inf
            t += _t_depletion_piece(case, Lh, L, a_partial)
        else:
            t += _t_depletion_piece(case, Lh, L, a)
    return t


def unravel_times(case: ReducedCase) -> UnravelTimes:
    """t50 (L = Lmax/2) and t_dep (L = Lmax) by adaptive quadrature; None = never.

    A case whose drive depends on time (the tilted case C) answers with its own ODE
    integration (``case.own_times()``, :mod:`.tilted`).
    """
    if getattr(case, "time_dependent", False):
        return case.own_times()
    L_stall = stall_length(case)
    t50 = time_to_length(case, case.half_length, L_stall)
    if L_stall is not None or depletion_exponent(case) is None:
        t_dep = math.inf
    else:
        t_dep = t50 + _t_depletion_piece(case, case.half_length, case.max_length,
                                         depletion_exponent(case))
    L_final = case.max_length if L_stall is None else L_stall
    return UnravelTimes(t50=None if math.isinf(t50) else t50,
                        t_dep=None if math.isinf(t_dep) else t_dep,
                        L_stall=L_stall, L_final=L_final)


def t50_by_ode(case: ReducedCase, rtol: float = 1e-13, t_max: float = 1e4) -> float | None:
    """t50 by integrating ``d(log L)/dt = V(L)/L`` (DOP853) to the event L = Lmax/2."""
    target = math.log(case.half_length)

    def rhs(t, y):
        L = math.exp(y[0])
        return [float(case.peel_velocity(L)) / L]

    def reach(t, y):
        return y[0] - target
    reach.terminal = True
    reach.direction = 1

    sol = solve_ivp(rhs, (0.0, t_max), [math.log(case.initial_length)], method="DOP853",
                    rtol=rtol, atol=1e-14, events=reach)
    if sol.t_events[0].size:
        return float(sol.t_events[0][0])
    return None
