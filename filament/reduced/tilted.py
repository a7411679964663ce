"""Case C tilted: a straight thread at an angle to the stretching axis of planar extension.

A free skein and a free thread, straight, at angle ``theta0`` to the stretching axis of
``u = G (x - origin)``, ``G = lambda (a a - b b)`` (``a`` the stretching axis, ``b`` normal to it).

Why this is exact.  Let the thread lie along the unit vector ``n`` (outward at the skein),
skein centre ``X``, thread points ``X - s n``.  If the line turns as a material line
element, ``n' = (I - n n) G n``, and ``X`` moves with the flow across the line, the normal
slip of every thread point and of the skein is ``(I - n n)(X' - u(X))``, the same
everywhere, because ``u`` is linear; force balance with positive drag coefficients makes
it zero.  So the pair carries no normal load and no torque: it turns rigidly,
``tan theta = tan theta0 exp(-2 lambda t)`` (the slender Jeffery rod; ``n(t) ~ exp(G t) n0``),
and along the line the flow is ``u.n = u(X).n + lambda cos(2 theta) (s-coordinate)``, case C's
flow with the rate ``lambda_eff(t) = n.G.n = lambda cos 2 theta(t)``.  The peel equation is
case C's (eq:dLfreefreestrain) with ``lambda_eff(t)``::

    alpha V^m = 6 pi mu R L / (L + 3R/(2 delta)) (lambda_eff(t) L / 2 - V)
    X' = u(X) + n 2 L delta (V - lambda_eff L / 2) / (2 L delta + 3 R)          (eq:dXfreefree)

Two equal free skeins with the thread's midpoint anywhere (case D tilted,
:class:`TiltedTwoSkeins`) reduce the same way: by symmetry the midpoint moves with the flow,
the line turns as above, and each half peels as D (eq:symmskeins) with ``lambda_eff(t)``.

The drive depends on ``t``, so the adaptive quadrature of the aligned cases does not apply:
:func:`tilted_times` integrates the ODE in ``t`` (DOP853) until ``theta`` is below
rounding (``tan^2 theta < 1e-17``, after which ``lambda_eff = lambda`` in double precision
and the problem is the aligned, autonomous case C, whose quadrature gives the rest exactly),
or until ``rho = R/R0 = 0.2`` if that comes first, and then in the depletion variable
``w = rho^a`` with ``t`` as a state (:mod:`.times`).  The kinematic bound is
``L <= L0 exp(int lambda_eff dt / 2)``, ``int_0^t lambda_eff = lambda t +
(1/2) ln((1 + tan^2 theta0 e^(-4 lambda t)) / (1 + tan^2 theta0))``; for ``t >> 1/lambda`` the
tilt costs ``ln(sec theta0) / lambda`` of stretching time (a lower bound on the delay,
not the delay: the peel law is nonlinear in the drive).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .cases import FreeSkeinThread, TwoSkeins
from .peel import peel_speed

__all__ = ["TiltedFreeSkeinThread", "TiltedTwoSkeins", "tilted_case", "tilted_times", "tilted_trajectory"]

#: tan^2 theta below which cos 2 theta = 1 in double precision
_SETTLED = 1e-17
_ODE = dict(method="DOP853", rtol=1e-11, atol=1e-14)
_RHO_SWITCH = 0.2


class _Tilted:
    """The rotation and the time-dependent peel equation, shared by the tilted cases.

    A subclass names its aligned case (``_base``) and the factor ``_drive_factor`` of its
    drive ``W = _drive_factor * lambda * L`` (1/2 for C, 1 for D).
    """
    _base = None
    _drive_factor = 0.5
    time_dependent = True

    # ---- the rotation -------------------------------------------------------------
    def _cs(self):
        return math.cos(self.tilt), math.sin(self.tilt)

    def cos2(self, t):
        """cos 2 theta(t), tan theta = tan theta0 exp(-2 lambda t)."""
        c, s = self._cs()
        q = s * s * np.exp(-4.0 * self.rate * np.asarray(t, float))
        return (c * c - q) / (c * c + q)

    def rate_at(self, t):
        """lambda_eff(t) = lambda cos 2 theta(t), 1/s."""
        return self.rate * self.cos2(t)

    def stretch(self, t):
        """int_0^t lambda_eff dt' (dimensionless)."""
        c, s = self._cs()
        t = np.asarray(t, float)
        q = s * s * np.exp(-4.0 * self.rate * t)
        return self.rate * t + 0.5 * np.log((c * c + q) / (c * c + s * s))

    @property
    def settle_time(self) -> float:
        """The time after which tan^2 theta < 1e-17 (lambda_eff = lambda to rounding), s."""
        c, s = self._cs()
        if s == 0.0:
            return 0.0
        if c == 0.0:
            return math.inf   # on the compressional axis: an equilibrium, never turns
        return max(0.0, math.log((s / c) ** 2 / _SETTLED) / (4.0 * self.rate))

    @property
    def aligned(self):
        """The same case on the stretching axis."""
        base = self._base
        return base(**{k: getattr(self, k) for k in base.__dataclass_fields__})

    # ---- the peel equation --------------------------------------------------------
    def drive(self, L):
        raise TypeError("the tilted case's drive depends on time: use drive_at(L, t)")

    def drive_at(self, L, t):
        return self._drive_factor * self.rate_at(t) * np.asarray(L, float)

    def peel_velocity_at(self, L, t, rho=None):
        L = np.asarray(L, float)
        V = peel_speed(self.alpha, self.m, self.drag(L, rho), self.drive_at(L, t))
        depleted = L >= self.max_length if rho is None else np.asarray(rho) <= 0.0
        return np.where(depleted, 0.0, V)

    def peel_velocity(self, L, rho=None):
        raise TypeError("the tilted case's peel speed depends on time: use peel_velocity_at(L, t)")

    def bound(self, t):
        return self.initial_length * np.exp(self._drive_factor * self.stretch(t))

    @property
    def t_bound(self) -> float:
        target = math.log(self.max_length / self.initial_length) / self._drive_factor
        if math.cos(self.tilt) == 0.0:
            return math.inf
        hi = (target + math.log(1.0 / math.cos(self.tilt))) / self.rate + 1.0 / self.rate
        return brentq(lambda t: float(self.stretch(t)) - target, 0.0, hi, xtol=1e-15, rtol=1e-14)

    def own_times(self):
        return tilted_times(self)


@dataclass(frozen=True)
class TiltedFreeSkeinThread(_Tilted, FreeSkeinThread):
    """Case C with the thread at ``tilt`` (rad, in [0, pi/2]) to the stretching axis.

    The reference point of its path is the skein centre X (eq:dXfreefree)."""
    tilt: float = 0.0
    name = "free_skein_thread_tilted"
    title = "free skein and thread, extension, tilted"
    _base = FreeSkeinThread
    _drive_factor = 0.5

    def drift(self, L, V, rho, rate):
        """X' - u(X) along n: 2 L delta (V - rate L/2) / (2 L delta + 3R)."""
        R = float(self.radius(L, rho))
        two_l_delta = 2.0 * L * float(self.slenderness(L))
        return two_l_delta * (V - 0.5 * rate * L) / (two_l_delta + 3.0 * R)


@dataclass(frozen=True)
class TiltedTwoSkeins(_Tilted, TwoSkeins):
    """Case D with the thread at ``tilt`` to the stretching axis; ``L`` is the half length L1.

    By symmetry the midpoint moves with the flow: it is the reference point (drift 0); the
    skeins sit at midpoint +- L1 n."""
    tilt: float = 0.0
    name = "two_skeins_tilted"
    title = "two free skeins, extension, tilted"
    _base = TwoSkeins
    _drive_factor = 1.0

    def drift(self, L, V, rho, rate):
        return 0.0


# --------------------------------------------------------------------------- the ODE
def _w_phase(case: TiltedFreeSkeinThread, t_sw: float, extra0, extra_rhs, w_eval):
    """Integrate from rho = 0.2 to depletion in w = rho^a: state (t, *extra)."""
    from .times import depletion_exponent

    a = depletion_exponent(case)
    span, Lmax = case.stored_length, case.max_length
    q = 3.0 / a
    w_sw = _RHO_SWITCH ** a

    def rhs(w, y):
        w = max(w, 1e-14 * w_sw)
        rho = w ** (1.0 / a)
        L = Lmax - span * rho ** 3
        V = float(case.peel_velocity_at(L, y[0], rho))
        dtdw = -span * q * w ** (q - 1.0) / V
        return [dtdw] + [v * dtdw for v in extra_rhs(y[0], L, V, rho, y[1:])]

    return solve_ivp(rhs, (w_sw, 0.0), [t_sw] + list(extra0), t_eval=w_eval,
                     **dict(_ODE, atol=[1e-14] + [1e-22] * len(extra0)))


def tilted_times(case: TiltedFreeSkeinThread):
    """t50 and t_dep of the tilted case (UnravelTimes; None = never)."""
    from .times import UnravelTimes, depletion_exponent, stall_length, time_to_length

    aligned = case.aligned
    Lh, Lmax, L0 = case.half_length, case.max_length, case.initial_length
    L_sw = Lmax - case.stored_length * _RHO_SWITCH ** 3
    t1 = case.settle_time
    if math.isinf(t1):
        # on the compressional axis the drive is negative for ever: nothing peels
        return UnravelTimes(t50=None, t_dep=None, L_stall=L0, L_final=L0)

    def rhs(t, y):
        L = math.exp(y[0])
        return [float(case.peel_velocity_at(L, t)) / L]

    def reach_half(t, y):
        return y[0] - math.log(Lh)

    def reach_switch(t, y):
        return y[0] - math.log(L_sw)
    reach_switch.terminal = True
    reach_switch.direction = 1
    reach_half.direction = 1

    t50 = t_dep = None
    if t1 > 0.0:
        sol = solve_ivp(rhs, (0.0, t1), [math.log(L0)], events=(reach_half, reach_switch), **_ODE)
        if sol.t_events[0].size:
            t50 = float(sol.t_events[0][0])
        L1 = math.exp(sol.y[0][-1])
        if sol.t_events[1].size:
            a = depletion_exponent(case)
            if a is not None:
                t_dep = float(_w_phase(case, float(sol.t_events[1][0]), [], lambda *args: [],
                                       None).y[0][-1])
            return UnravelTimes(t50=t50, t_dep=t_dep, L_stall=None, L_final=Lmax)
        t1 = float(sol.t[-1])
    else:
        L1 = L0
    # from t1 on, the aligned autonomous case C from L1: t(L) = t1 + tau(L) - tau(L1)
    L_stall = stall_length(aligned)
    if L_stall is not None and L_stall <= L1:
        return UnravelTimes(t50=t50, t_dep=None, L_stall=L1, L_final=L1)
    tau1 = time_to_length(aligned, L1, L_stall)
    if t50 is None:
        tau = time_to_length(aligned, Lh, L_stall)
        t50 = None if math.isinf(tau) else t1 + tau - tau1
    tau = time_to_length(aligned, Lmax, L_stall)
    t_dep = None if math.isinf(tau) else t1 + tau - tau1
    return UnravelTimes(t50=t50, t_dep=t_dep, L_stall=L_stall,
                        L_final=Lmax if L_stall is None else L_stall)


def tilted_trajectory(case: TiltedFreeSkeinThread, geometry, t_stop: float, every: float,
                      times=None, approach_rows: int = 40):
    """Rows ``(t, L, V, X)`` from 0 to ``t_stop``; ``X`` is the reference point (3-vector):
    the skein centre for C, the thread's midpoint for D.

    ``geometry`` gives ``axis`` (a, unit 3-vector), ``origin``, ``n0`` (C: the outward unit
    tangent at the skein; D: the tail -> head direction) and ``X0``.  Output at multiples of ``every``; a depleting run ends with a
    geometric approach in ``w`` and the row ``(t_dep, Lmax)``, as :func:`.model.trajectory`.
    """
    times = times or tilted_times(case)
    lam = case.rate
    a_ax = np.asarray(geometry["axis"], float)
    b_ax = np.array([-a_ax[1], a_ax[0], 0.0])
    origin = np.asarray(geometry["origin"], float)
    n0 = np.asarray(geometry["n0"], float)
    na, nb = float(n0 @ a_ax), float(n0 @ b_ax)
    X0 = np.asarray(geometry["X0"], float)

    def direction(t):
        if na == 0.0:
            return nb * b_ax
        q = math.exp(-2.0 * lam * t)
        v = na * a_ax + nb * q * b_ax
        return v / math.hypot(na, nb * q)

    def flow(X):
        d = X - origin
        return lam * (float(d @ a_ax) * a_ax - float(d @ b_ax) * b_ax)

    def skein_rhs(t, L, V, rho, X):
        X = np.array([X[0], X[1], X0[2]])
        n = direction(t)
        lam_eff = lam * float(n @ a_ax) ** 2 - lam * float(n @ b_ax) ** 2
        return list(flow(X)[:2] + n[:2] * case.drift(L, V, rho, lam_eff))

    depletes = times.t_dep is not None and times.t_dep <= t_stop * (1 + 1e-12)
    Lmax, span = case.max_length, case.stored_length
    L_sw = Lmax - span * _RHO_SWITCH ** 3
    if every <= 0.0:
        every = t_stop / 200.0

    def rhs(t, y):
        L = math.exp(y[0])
        V = float(case.peel_velocity_at(L, t))
        return [V / L] + skein_rhs(t, L, V, None, y[1:])

    def reach_switch(t, y):
        return y[0] - math.log(L_sw)
    # only a run that depletes by t_stop switches to w; otherwise t carries it to t_stop
    reach_switch.terminal = depletes
    reach_switch.direction = 1

    n_out = int(math.floor(t_stop / every * (1 + 1e-12)))
    t_out = every * np.arange(n_out + 1)
    t_out = np.append(t_out[t_out < t_stop * (1 - 1e-12)], t_stop)
    y0 = [math.log(case.initial_length), X0[0], X0[1]]
    # the skein's position drifts away along the stretching axis like exp(lambda t): an
    # unstable direction, so its error is held by rtol alone (atol far below the scale)
    sol = solve_ivp(rhs, (0.0, t_stop), y0, t_eval=t_out, events=reach_switch,
                    **dict(_ODE, atol=[1e-14, 1e-22, 1e-22]))
    rows = []
    for t, y in zip(sol.t, sol.y.T):
        L = math.exp(y[0])
        rows.append((float(t), L, float(case.peel_velocity_at(L, t)), np.array([y[1], y[2], X0[2]])))
    if sol.t_events[0].size and depletes:
        t_sw = float(sol.t_events[0][0])
        y_sw = sol.y_events[0][0]
        rows.append((t_sw, L_sw, float(case.peel_velocity_at(L_sw, t_sw)),
                     np.array([y_sw[1], y_sw[2], X0[2]])))
        from .times import depletion_exponent
        a = depletion_exponent(case)
        w_sw = _RHO_SWITCH ** a
        w_out = np.append(w_sw * np.geomspace(1.0, 1e-5, approach_rows)[1:], 0.0)
        solw = _w_phase(case, t_sw, list(y_sw[1:]), skein_rhs, w_out)
        for w, y in zip(solw.t[:-1], solw.y.T[:-1]):
            if y[0] >= times.t_dep * (1.0 - 1e-9):
                break
            rho = w ** (1.0 / a)
            L = Lmax - span * rho ** 3
            rows.append((float(y[0]), L, float(case.peel_velocity_at(L, y[0], rho)),
                         np.array([y[1], y[2], X0[2]])))
        yl = solw.y[:, -1]
        rows.append((times.t_dep, Lmax, 0.0, np.array([yl[1], yl[2], X0[2]])))
        # after depletion (stop = t_end): the free thread's midpoint moves with the flow
        if t_stop > times.t_dep * (1 + 1e-12):
            Xd = rows[-1][3]
            offset = 0.0 if isinstance(case, TiltedTwoSkeins) else 0.5 * Lmax
            mid = Xd - offset * direction(times.t_dep)
            for t in t_out[t_out > times.t_dep]:
                dt = t - times.t_dep
                d = mid - origin
                mid_t = origin + math.exp(lam * dt) * float(d @ a_ax) * a_ax \
                    + math.exp(-lam * dt) * float(d @ b_ax) * b_ax + float(d[2]) * np.array([0, 0, 1.0])
                rows.append((float(t), Lmax, 0.0, mid_t + offset * direction(t)))
    return rows


def tilted_case(base, tilt: float):
    """``base`` (case C or D) at ``tilt`` rad to the stretching axis."""
    cls = TiltedTwoSkeins if isinstance(base, TwoSkeins) else TiltedFreeSkeinThread
    fields = {k: getattr(base, k) for k in type(base).__dataclass_fields__}
    return cls(tilt=float(tilt), **fields)



def main(argv=None) -> int:
    """Print t50 and t_dep of case C tilted against the angle (paper parameters, P = 10, m = 1/2)."""
    import argparse

    from .cases import free_skein_thread
    from .times import unravel_times

    p = argparse.ArgumentParser(prog="python -m filament.reduced.tilted", description=main.__doc__,
                                allow_abbrev=False)
    p.add_argument("--angles-deg", default="0,15,30,45,60,75,89", metavar="DEGREES",
                   help="initial angles from the stretching axis, in DEGREES, comma-separated")
    p.add_argument("--P", type=float, default=10.0)
    p.add_argument("--m", type=float, default=0.5)
    args = p.parse_args(argv)
    base = free_skein_thread(args.P, args.m)
    aligned = unravel_times(base)
    print(f"{'angle':>6} {'t50 (s)':>12} {'t_dep (s)':>12} {'t50 delay (ms)':>15} {'ln(sec)/lambda (ms)':>20}")
    for deg in (float(a) for a in args.angles_deg.split(",")):
        t = tilted_times(tilted_case(base, math.radians(deg)))
        fmt = lambda v: "never" if v is None else f"{v:.9f}"  # noqa: E731
        delay = "-" if t.t50 is None else f"{1e3 * (t.t50 - aligned.t50):.3f}"
        est = 1e3 * math.log(1.0 / math.cos(math.radians(deg))) / base.rate
        print(f"{deg:6g} {fmt(t.t50):>12} {fmt(t.t_dep):>12} {delay:>15} {est:20.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
