"""Resolution that follows the thread: the monitor's limits and a redrawn grid.

A thread's nodes are uniform in the rescaled coordinate ``sigma`` (:mod:`filament.grid`),
so a grid is its node count.  After accepted steps the step kernel compares the shape
with two limits (:func:`filament.kernels.step.regrid_wanted`):

* the turn between neighbouring segments, at most ``numerics.max_turn`` (rad): a shape
  that turns by more is not accepted (the grid is redrawn from the last good state and the
  step is taken again), and above ``REFINE_AT`` of it the grid is refined ahead;
* the spacing ``h = L / (N - 1)``, at most ``numerics.max_spacing`` (m;
  :func:`default_max_spacing`).

The new node count puts the largest turn and the spacing at ``TARGET`` of their limits
(the turn of a resolved curve falls in proportion to h); a refinement adds at least
half the nodes, so that a growing thread is redrawn a few times per doubling of its
length, not at every step.  Where both are below ``COARSEN_AT`` of their limits the grid
is coarsened to the same target, never below ``numerics.nodes``: the gap between
``COARSEN_AT`` and ``TARGET`` is the hysteresis, and a grid refined for a step that
was refused is not coarsened for ``HOLD_AFTER_REFUSAL`` steps.

The refinement is uniform: the whole thread is redrawn with the new count.  The step's
system stays block-banded with uniform stencils (a local refinement would need
non-uniform stencils in every row of :mod:`filament.kernels.core`), and the cost of the
nodes placed where the thread is straight is bounded by the ratio of the largest turn
to the mean turn, which :func:`local_nodes_needed` measures for a shape.

:func:`redraw` moves a state to a new count: every history level of the positions by
Lagrange interpolation of degree 5 in sigma (sixth order for a smooth curve), then put
back on the inextensibility constraint at its own length by the nearest polyline with
equal segments (:func:`project_onto_lengths`), so the length is kept to round-off; the
segment tensions (and their history) by the same interpolation at the segments'
midpoints; the velocities and the other fields the next step reads likewise.  The BDF
history and the error controller's memory go on unchanged.
"""
from __future__ import annotations

import math

import numpy as np

from .kernels import layout as KL
from .kernels.derivatives import largest_turn as _largest_turn

#: the grid is refined ahead when the turn passes this fraction of numerics.max_turn
REFINE_AT = 0.8
#: ... and coarsened when turn and spacing are both below this fraction of their limits
COARSEN_AT = 0.25
#: a new grid puts the turn and the spacing at this fraction of their limits
TARGET = 0.5
#: a refinement multiplies the segment count by at least this
MIN_GROWTH = 1.5
#: ... and by at most this (a shape far beyond the limit is refined again if need be)
MAX_GROWTH = 4.0
#: a coarsening divides it by at least this
MIN_SHRINK = 1.5
#: after a step refused for its turn, the grid is not coarsened for this many steps (the
#: refused shape needed the nodes, whatever the accepted ones show)
HOLD_AFTER_REFUSAL = 50
#: the interpolation's stencil (degree + 1 points)
STENCIL = 6


def default_max_spacing(bending_modulus: float, viscosity: float, strain_rate: float) -> float:
    """The spacing limit of a thread with bending: its bending length
    ``(E / (mu gamma))^(1/4)``, the length over which bending balances the drag of a
    flow of strain rate ``gamma`` (the buckling and folding wavelengths are a few times
    it).  0 (no limit) without bending or without a strain rate: then nothing sets a
    length below the thread's own, and the turn limit alone follows its curvature."""
    if bending_modulus <= 0.0 or strain_rate <= 0.0 or not math.isfinite(strain_rate):
        return 0.0
    return (bending_modulus / (viscosity * strain_rate)) ** 0.25


def set_limits(par: np.ndarray, max_turn: float, max_spacing: float, nodes_min: int,
               refine: bool, nodes: int, max_nodes: int) -> None:
    """Write the monitor's thresholds into the parameter vector for a grid of ``nodes``:
    refinement and coarsening are asked for only where they can happen."""
    par[KL.P_MAX_TURN] = max_turn
    can_refine = refine and nodes < max_nodes
    can_coarsen = refine and nodes > nodes_min
    spacing = max_spacing if max_spacing > 0.0 else math.inf
    par[KL.P_REFINE_TURN] = REFINE_AT * max_turn if can_refine else math.inf
    par[KL.P_REFINE_SPACING] = spacing if can_refine else math.inf
    par[KL.P_COARSEN_TURN] = COARSEN_AT * max_turn if can_coarsen else -1.0
    par[KL.P_COARSEN_SPACING] = COARSEN_AT * spacing if can_coarsen else -1.0
    par[KL.P_NODES_MIN] = nodes_min


def new_node_count(nodes: int, turn: float, spacing: float, max_turn: float,
                   max_spacing: float, nodes_min: int, max_nodes: int,
                   rejected: bool = False) -> int:
    """The node count for a shape of ``nodes`` nodes whose largest turn is ``turn`` and
    spacing ``spacing``: both at TARGET of their limits, at least MIN_GROWTH more
    segments when refining (``rejected``: a step whose shape turned by ``turn`` was not
    accepted, so refine), within [nodes_min, max_nodes]; ``nodes`` when nothing is to
    change."""
    segs = nodes - 1
    ratio = turn / (TARGET * max_turn)
    if max_spacing > 0.0:
        ratio = max(ratio, spacing / (TARGET * max_spacing))
    refine = rejected or turn > REFINE_AT * max_turn or (max_spacing > 0.0 and spacing > max_spacing)
    if refine:
        want = math.ceil(segs * min(max(ratio, MIN_GROWTH), MAX_GROWTH))
    elif ratio < COARSEN_AT / TARGET:
        want = math.ceil(segs * ratio)
        if want > segs / MIN_SHRINK:
            return nodes
    else:
        return nodes
    return int(min(max(want + 1, nodes_min), max_nodes))


def local_nodes_needed(X: np.ndarray, max_turn: float, max_spacing: float = 0.0,
                       nodes_min: int = 2) -> int:
    """About the nodes a local refinement would need for this shape: segments placed
    where the thread turns, each turning by TARGET of the limit (the total turn over
    TARGET * max_turn), plus those the spacing limit asks for along its length, at least
    ``nodes_min``.  The uniform grid's count over this is the price of uniformity."""
    a = np.diff(X, axis=0)
    c = np.einsum("ij,ij->i", a[:-1], a[1:]) / (np.linalg.norm(a[:-1], axis=1) * np.linalg.norm(a[1:], axis=1))
    total_turn = float(np.arccos(np.clip(c, -1.0, 1.0)).sum())
    length = float(np.linalg.norm(a, axis=1).sum())
    need = total_turn / (TARGET * max_turn)
    if max_spacing > 0.0:
        need += length / (TARGET * max_spacing)
    return int(max(nodes_min, math.ceil(need) + 1))


def largest_turn(X: np.ndarray, with_node: bool = False):
    """The largest angle between neighbouring segments of ``X`` (rad); with
    ``with_node``, also the node where it turns by it."""
    turn, node = _largest_turn(np.ascontiguousarray(X, float))
    return (float(turn), int(node)) if with_node else float(turn)


# ----------------------------------------------------------------------------- interpolation
def _lagrange_matrix_rows(x: np.ndarray, n: int):
    """Stencil starts and weights of degree STENCIL-1 Lagrange interpolation at ``x``
    (in units of the source spacing, source points at 0..n-1), the stencil shifted
    inwards near the ends."""
    m = min(STENCIL, n)
    start = np.clip(np.floor(x).astype(np.int64) - (m // 2 - 1), 0, n - m)
    w = np.ones((x.size, m))
    for j in range(m):
        xj = start + j
        for k in range(m):
            if k != j:
                w[:, j] *= (x - (start + k)) / (j - k)
    return start, w


def interpolate_uniform(values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``values`` given at 0..n-1 (first axis), interpolated at ``x``."""
    v = np.asarray(values, float)
    n = v.shape[0]
    start, w = _lagrange_matrix_rows(np.asarray(x, float), n)
    out = np.zeros((x.size,) + v.shape[1:])
    for j in range(w.shape[1]):
        out += w[:, j].reshape((-1,) + (1,) * (v.ndim - 1)) * v[start + j]
    return out


def resample_nodes(values: np.ndarray, nodes: int) -> np.ndarray:
    """Node values (first axis, uniform in sigma, both ends included) on ``nodes`` nodes."""
    n = values.shape[0]
    x = np.linspace(0.0, n - 1.0, nodes)
    out = interpolate_uniform(values, x)
    out[0] = values[0]
    out[-1] = values[-1]
    return out


def resample_segments(values: np.ndarray, nodes: int) -> np.ndarray:
    """Segment values of a grid (``values[j]`` at the midpoint of segment j, first
    axis) at the midpoints of ``nodes - 1`` segments."""
    n = values.shape[0]
    sig = (np.arange(nodes - 1) + 0.5) / (nodes - 1)
    return interpolate_uniform(values, sig * n - 0.5)


def project_onto_lengths(X: np.ndarray, h: float, fixed=(False, False),
                         tol: float = 1e-15, max_iter: int = 20) -> np.ndarray:
    """The polyline nearest to ``X`` (least squares over the nodes) whose segments all
    have length ``h``: Gauss-Newton on ``|x_(j+1) - x_j|^2 = h^2`` with the
    minimum-norm correction, each iteration a tridiagonal solve.  ``fixed``: the tail or
    head node does not move (a pinned end)."""
    from scipy.linalg import solve_banded

    X = np.array(X, float, copy=True)
    for _ in range(max_iter):
        s = np.diff(X, axis=0)
        g = np.einsum("ij,ij->i", s, s) - h * h
        if np.abs(g).max() <= tol * h * h:
            break
        s2 = np.einsum("ij,ij->i", s, s)
        diag = 8.0 * s2
        if fixed[0]:
            diag[0] -= 4.0 * s2[0]
        if fixed[1]:
            diag[-1] -= 4.0 * s2[-1]
        off = -4.0 * np.einsum("ij,ij->i", s[:-1], s[1:])
        ab = np.zeros((3, s.shape[0]))
        ab[0, 1:] = off
        ab[1] = diag
        ab[2, :-1] = off
        lam = solve_banded((1, 1), ab, g)
        # dX = -J^T lam with dg_j/dx_(j+1) = 2 s_j, dg_j/dx_j = -2 s_j
        dX = np.zeros_like(X)
        dX[1:] -= 2.0 * lam[:, None] * s
        dX[:-1] += 2.0 * lam[:, None] * s
        if fixed[0]:
            dX[0] = 0.0
        if fixed[1]:
            dX[-1] = 0.0
        X += dX
    return X


# ----------------------------------------------------------------------------- a state
#: workspace arrays whose size does not depend on the node count
_FIXED_SIZE_WORK = {"ends", "end_out", "stencil", "nl_h", "ot_sph", "ot_probe", "ot_probe_u",
                    "ot_probe_prev"}


def redraw(state: KL.State, work: KL.Work, par: np.ndarray, nodes: int, *, nonlocal_sbt: bool,
           others: bool, contact: bool = False) -> tuple[KL.State, KL.Work]:
    """The state and workspace of a thread moved to ``nodes`` nodes (see the module)."""
    N, d = state.X.shape
    pinned = tuple(int(c) in (KL.END_PINNED, KL.END_SKEIN_PINNED) for c in state.code[:2])

    def length_of(lrem):
        return float(par[KL.P_L0] + (par[KL.P_STORED] - lrem[0]) + (par[KL.P_STORED + 1] - lrem[1]))

    h = {name: length_of(lr) / (nodes - 1) for name, lr in
         (("X", state.lrem), ("Xp", state.lremp), ("Xpp", state.lrempp))}
    new = {}
    for name in ("X", "Xp", "Xpp"):
        new[name] = np.ascontiguousarray(
            project_onto_lengths(resample_nodes(getattr(state, name), nodes), h[name], pinned))
    for name in ("tau", "taup"):
        t = np.zeros(nodes)
        t[:nodes - 1] = resample_segments(getattr(state, name)[:N - 1], nodes)
        new[name] = t
    for name in KL.STATE_FIELDS:
        if name not in new:
            new[name] = np.array(getattr(state, name), copy=True)
    new_state = KL.State(**new)

    fresh = KL.allocate_work(nodes, d, nonlocal_sbt=nonlocal_sbt, others=others, contact=contact)
    sigma = np.linspace(0.0, 1.0, nodes)
    fields = {}
    for name in KL.Work._fields:
        old = getattr(work, name)
        target = getattr(fresh, name)
        if name in _FIXED_SIZE_WORK:
            fields[name] = np.array(old, copy=True)
        elif name == "nl_off":
            fields[name] = target   # [0, nodes] (or empty) as allocated
        elif name == "wvel":
            v = work.end_out[2:4]
            fields[name] = -v[0] * (1.0 - sigma) + v[1] * sigma
        elif old.ndim >= 1 and old.shape[0] == N and target.shape[0] == nodes and N != nodes:
            fields[name] = np.ascontiguousarray(resample_nodes(old, nodes))
        elif old.shape == target.shape:
            fields[name] = np.array(old, copy=True)
        else:
            fields[name] = target
    return new_state, KL.Work(**fields)
