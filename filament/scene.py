"""Scenes: TOML -> a validated, typed :class:`Scene` (SPEC section 3).

Every check names the field it refuses, in the dotted form a user would write in
``--set`` (``head.peel.exponent must be in [0, 1], got 1.5``).  Nothing here does
numerical work; the scene only says *what* is simulated.  Which effects get built
follows from it (:meth:`Scene.effects`).

One source of truth: the field table
------------------------------------
Each scene key is one dataclass field below, declared with :func:`setting` (its type,
default, range, unit, meaning, and for a key of one variant the selector values that
use it, ``only=``).  That declaration drives

* the parser (:func:`parse_scene` reads every declared key of a table, with its range
  and default, and refuses undeclared ones as typos);
* the resolved scene written to each run folder (:func:`resolved_dict`,
  :func:`resolved_toml`), with every default and override applied;
* the reference page, docs/scene-reference.md (:func:`reference_markdown`;
  ``python tests/test_scene_reference.py > docs/scene-reference.md``; a test fails
  when the page is stale).

To add a key, add one field with ``setting(...)`` to its table's dataclass, e.g. in
:class:`Numerics`::

    rtol: float = setting(1e-6, "number", lo=0.0, lo_open=True, unit="1",
                          doc="relative error tolerance of the adaptive step")

and regenerate docs/scene-reference.md (``python tests/test_scene_reference.py >
docs/scene-reference.md``).  Nothing else changes: the key is parsed with its range,
written to the resolved scene and listed in the reference.  Further forms:

* a key of some variants only: ``only=("extension", "shear")`` (the table's selector is
  the field declared with ``selects=True``, e.g. ``flow.kind``); ``required_for=`` the
  variants that must give it; ``toml="x"`` when the TOML name differs from the field;
* a sub-table such as ``flow.time``: a dataclass of ``setting`` fields (it may have its
  own ``selects=True`` key and variants) and, in its parent,
  ``time: FlowTime | None = setting(None, "table", table_cls=FlowTime, doc=...)``;
* a new top-level table such as ``[hydrodynamics]``: a dataclass of ``setting`` fields
  and one field of :class:`Scene`,
  ``hydrodynamics: Hydrodynamics = table(required=False, doc=...)``.

Rules across keys (the profile's samples increasing, a sphere larger than the thread,
``dt <= t_end``) stay in code: in the table's ``_parse_*`` function, in
:data:`_TABLE_RULES` for a sub-table (``flow.time``'s pulse and table) or in
:func:`_check_consistency`, raising :class:`SceneError` with the field's dotted name.
``flow``, ``thread``, the ends and ``peel`` have such functions; they read their keys
through the same declarations (:func:`_read_field`, :func:`_read_fields`).

Angles (``type = "angle"``) are a number in radians or a string with a unit
(``"45 deg"``, ``"0.785 rad"``); a bare number beyond 2 pi is refused with a hint to
write ``"... deg"``.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
import re
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .errors import SceneError
from .laws import peel_coefficient_np, sphere_drag_np, stored_length_np, thread_drag_scale_np

__all__ = [
    "SceneError", "Scene", "Fluid", "Flow", "Thread", "End", "Peel", "Run", "Numerics",
    "Output", "FlowTime", "Hydrodynamics", "Contact", "load_scene", "parse_scene", "apply_overrides",
    "with_settings",
    "SUCTION_COEFFICIENTS", "parse_angle", "resolved_dict", "resolved_toml", "scene_hash",
    "reference_markdown", "Key", "setting", "table",
]

#: bluegill suction profile (SI eq:suctionprofile), speed / u0 as a polynomial in x*
SUCTION_COEFFICIENTS = (1.0, -2.19, 1.86, -0.70, 0.09)

TIME_KINDS = ("ramp", "pulse", "periodic", "table")
FLOW_KINDS = ("uniform", "extension", "shear", "linear", "profile", "suction", "cellular")
END_KINDS = ("free", "pinned", "skein", "bead")
SHAPES = ("straight", "arc", "points", "file")
INTEGRATORS = ("bdf2", "bdf1")


# --------------------------------------------------------------------------- the field table
REQUIRED = dataclasses.MISSING  # a key with no default


@dataclass(frozen=True)
class Key:
    """The declaration of one scene key (see the module docstring)."""
    type: str                      # number integer boolean string angle vector direction numbers matrix points table
    default: Any = REQUIRED        # the value when the key is absent (REQUIRED: must be given)
    unit: str = ""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    toml: str | None = None        # the key's TOML name when it differs from the field name
    only: tuple = ()               # the selector values (kind/shape) that use this key; () = all
    required_for: tuple = ()       # selector values for which the key has no default
    default_text: str | None = None  # how the reference shows a computed default
    note: str = ""                 # an extra rule, shown in the reference
    written: Callable[[Any], bool] | None = None  # resolved scene: write it for this object?
    min_len: int = 1               # numbers: shortest list
    selects: bool = False          # this key (kind, shape) selects the table's variant
    table_cls: type | None = None  # type = "table": the dataclass declaring the sub-table's keys

    def range_text(self) -> str:
        if self.choices is not None:
            return ", ".join(str(c) for c in self.choices)
        if self.lo is None and self.hi is None:
            return ""
        return _range_text(self.lo, self.hi, self.lo_open, self.hi_open).replace("must be ", "")


def setting(default: Any = REQUIRED, type: str = "number", **kw) -> Any:
    """A dataclass field that is also a scene key (``Key(type, default, **kw)``)."""
    key = Key(type=type, default=default, **kw)
    dc_default = default
    if default is REQUIRED and key.required_for:
        raise TypeError("required_for needs a default for the other variants")
    if isinstance(dc_default, (list, dict)):
        dc_default = tuple(dc_default)
    if dc_default is REQUIRED:
        return field(metadata={"key": key})
    return field(default=dc_default, metadata={"key": key})


def table(required: bool = True, doc: str = "") -> Any:
    """A :class:`Scene` field holding one TOML table (its dataclass declares the keys)."""
    return field(metadata={"table": True, "required": required, "doc": doc})


def _keys(cls) -> list[tuple[dataclasses.Field, Key]]:
    return [(f, f.metadata["key"]) for f in dataclasses.fields(cls) if "key" in f.metadata]


def _selector(cls) -> tuple[str, tuple] | None:
    """(name, choices) of the key that selects ``cls``'s variant (``selects=True``), if any."""
    for f, k in _keys(cls):
        if k.selects:
            return f.name, k.choices
    return None


@functools.cache
def _field_of(cls, name: str) -> dataclasses.Field:
    return {f.name: f for f in dataclasses.fields(cls)}[name]


def _toml_name(f: dataclasses.Field, key: Key) -> str:
    return key.toml or f.name


# --------------------------------------------------------------------------- angles
_ANGLE_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
                       r"(deg|degs|degree|degrees|°|rad|rads|radian|radians)\s*$")


def parse_angle(name: str, v) -> float:
    """An angle in radians from a number (radians, |v| <= 2 pi) or a string with a unit."""
    if isinstance(v, str):
        m = _ANGLE_RE.match(v)
        if not m:
            raise SceneError(name, f"must be a number in radians or a string with a unit "
                                   f"(\"45 deg\", \"0.785 rad\"), got {_describe(v)}")
        x = float(m.group(1))
        if not math.isfinite(x):
            raise SceneError(name, f"must be finite, got {v!r}")
        return math.radians(x) if m.group(2).startswith(("d", "°")) else x
    x = _finite(name, v)
    if abs(x) > 2.0 * math.pi:
        raise SceneError(name, f"is in radians, so it must be within [-2 pi, 2 pi] (for degrees "
                               f"write \"{v:g} deg\"), got {x:g}")
    return x


# --------------------------------------------------------------------------- typed parts
@dataclass(frozen=True)
class Fluid:
    viscosity: float = setting(type="number", lo=0.0, lo_open=True, unit="Pa s",
                               doc="dynamic viscosity mu of the fluid")


_SPEED_KINDS = ("uniform", "suction", "cellular")


@dataclass(frozen=True)
class FlowTime:
    """``flow.time``: the factor f(t) multiplying the steady field (formulas:
    :func:`filament.kernels.flow.time_factor`); only the parameters of ``kind`` matter."""
    kind: str = setting(type="string", choices=TIME_KINDS, selects=True,
                        doc="the time factor f(t) multiplying the steady flow")
    tau: float = setting(0.0, "number", unit="s", only=("ramp",), required_for=("ramp",),
                         lo=0.0, lo_open=True, doc="ramp: f = min(1, t / tau)")
    start: float = setting(0.0, "number", unit="s", only=("pulse",),
                           doc="pulse: start of the rise")
    duration: float = setting(0.0, "number", unit="s", only=("pulse",), required_for=("pulse",),
                              lo=0.0, doc="pulse: start of the rise to start of the fall (the width "
                                          "at half height)",
                              note="at least flow.time.rise")
    rise: float = setting(0.0, "number", unit="s", only=("pulse",), required_for=("pulse",), lo=0.0,
                          doc="pulse: width of each smooth (C^1) edge; 0: rectangular")
    period: float = setting(0.0, "number", unit="s", only=("periodic",), required_for=("periodic",),
                            lo=0.0, lo_open=True, doc="periodic: f = mean + amplitude sin(2 pi t / period)")
    amplitude: float = setting(1.0, "number", unit="1", only=("periodic",),
                               doc="periodic: amplitude of the sine")
    mean: float = setting(0.0, "number", unit="1", only=("periodic",), doc="periodic: the mean of f")
    t: tuple = setting((), "numbers", unit="s", only=("table",), required_for=("table",), min_len=2,
                       doc="table: times, strictly increasing (f is linear between them, constant "
                           "outside)")
    factor: tuple = setting((), "numbers", unit="1", only=("table",), required_for=("table",),
                            min_len=2, doc="table: f at those times", note="as long as flow.time.t")


@dataclass(frozen=True)
class Flow:
    """Background flow; only the parameters of ``kind`` are meaningful."""
    kind: str = setting(type="string", choices=FLOW_KINDS, selects=True, doc="the background flow u(x)")
    speed: float = setting(0.0, "number", unit="m/s", only=_SPEED_KINDS,
                           required_for=("suction", "cellular"),
                           doc="uniform: the speed; suction: u0 (> 0); cellular: U")
    direction: tuple = setting((1.0, 0.0, 0.0), "direction", unit="1", only=("uniform", "suction"),
                               doc="uniform: flow direction; suction: mouth -> water (normalised)")
    rate: float = setting(0.0, "number", unit="1/s", only=("extension", "shear"),
                          required_for=("extension", "shear"),
                          doc="extension: strain rate; shear: shear rate (u = rate * y e_x)")
    axis: float = setting(0.0, "angle", unit="rad", only=("extension",),
                          doc="extension: the stretching direction in the x-y plane")
    origin: tuple = setting((0.0, 0.0, 0.0), "vector", unit="m", only=("extension", "shear", "linear"),
                            doc="the point where the flow vanishes")
    gradient: tuple = setting(((0.0,) * 3,) * 3, "matrix", unit="1/s", only=("linear",),
                              required_for=("linear",),
                              doc="linear: velocity gradient G (u = G (x - origin)), traceless")
    gape: float = setting(0.0, "number", unit="m", only=("suction",), required_for=("suction",),
                          lo=0.0, lo_open=True, doc="suction: mouth gape (length scale of x*)")
    mouth: tuple = setting((0.0, 0.0, 0.0), "vector", unit="m", only=("suction",),
                           doc="suction: position of the mouth")
    coefficients: tuple = setting(SUCTION_COEFFICIENTS, "numbers", unit="1", only=("suction",),
                                  doc="suction: speed / u0 as a polynomial in x* (constant first)")
    x_max: float = setting(1.36, "number", unit="1", only=("suction",), lo=0.0, lo_open=True,
                           doc="suction: the profile fit is used for x* < x_max")
    samples_x: tuple = setting((), "numbers", unit="m", toml="x", only=("profile",),
                               required_for=("profile",), min_len=2,
                               doc="profile: sample positions along x, strictly increasing")
    samples_u: tuple = setting((), "numbers", unit="m/s", toml="speed", only=("profile",),
                               required_for=("profile",), min_len=2,
                               doc="profile: speed at those positions (natural cubic spline)")
    wavenumber: float = setting(0.0, "number", unit="1/m", only=("cellular",),
                                required_for=("cellular",), lo=0.0, lo_open=True,
                                doc="cellular: wavenumber k of U (sin kx cos ky, -cos kx sin ky)")
    amplitude: float = setting(0.0, "number", unit="m", only=("cellular",),
                               doc="cellular: oscillation b of the cell boundaries, x -> x - b sin(omega t)")
    frequency: float = setting(0.0, "number", unit="Hz", only=("cellular",),
                               doc="cellular: oscillation frequency (omega = 2 pi frequency); "
                                   "with amplitude != 0 the cells oscillate")
    time: FlowTime | None = setting(None, "table", table_cls=FlowTime,
                                    default_text="- (a steady flow)",
                                    doc="the factor f(t) multiplying the field (a table, keys below)")

    @property
    def time_dependent(self) -> bool:
        """True when u changes in time: a time factor or oscillating cellular cells."""
        oscillates = self.kind == "cellular" and self.amplitude != 0.0 and self.frequency != 0.0
        return self.time is not None or oscillates

    @property
    def planar(self) -> bool:
        """True when the flow never has a z component and does not depend on z."""
        if self.kind == "uniform":
            return self.direction[2] == 0.0 or self.speed == 0.0
        if self.kind == "suction":
            return self.direction[2] == 0.0 and self.mouth[2] == 0.0
        if self.kind == "linear":
            g = np.asarray(self.gradient)
            return bool(np.all(g[2, :] == 0.0) and np.all(g[:, 2] == 0.0))
        return True


@dataclass(frozen=True)
class Peel:
    """Peel law T = alpha V^m (eq:FpV); ``coefficient`` is alpha in N (m/s)^-m."""
    coefficient: float = setting(type="number", lo=0.0, lo_open=True, unit="N (m/s)^-m",
                                 written=lambda p: p.force_ratio is None,
                                 default_text="required, unless force_ratio is given",
                                 doc="alpha of the peel law T = alpha V^m",
                                 note="give either coefficient, or force_ratio + drag + velocity_scale")
    exponent: float = setting(type="number", lo=0.0, hi=1.0, unit="1", doc="m of the peel law")
    force_ratio: float | None = setting(None, "number", lo=0.0, lo_open=True, unit="1",
                                        default_text="-, or required with drag and velocity_scale",
                                        doc="P: the chosen drag scale over the peel force (sets alpha)")
    drag: str | None = setting(None, "string", choices=("skein", "thread"),
                               doc="drag scale of P: 6 pi mu R0 V (skein) or 4 pi mu L0 V (thread)")
    velocity_scale: float | None = setting(None, "number", lo=0.0, lo_open=True, unit="m/s",
                                           doc="the speed V at which P is evaluated")


_SPHERE_KINDS = ("skein", "bead")


@dataclass(frozen=True)
class End:
    kind: str = setting("free", "string", choices=END_KINDS, selects=True,
                        doc="free end, pinned point, skein (unravels) or bead (a sphere)")
    radius: float = setting(0.0, "number", unit="m", only=_SPHERE_KINDS, required_for=_SPHERE_KINDS,
                            lo=0.0, lo_open=True, doc="sphere radius R0, larger than thread.radius")
    pinned: bool = setting(False, "boolean", only=_SPHERE_KINDS, doc="the sphere is held still")
    packing: float = setting(1.0, "number", unit="1", only=("skein",), lo=0.0, hi=1.0, lo_open=True,
                             doc="packing fraction eta_p: stored length (4/3) eta_p R0^3 / r^2")
    peel: Peel | None = setting(None, "table", table_cls=Peel, only=("skein",), required_for=("skein",),
                                doc="the peel law of the skein (a table, keys below)")

    @property
    def has_sphere(self) -> bool:
        return self.kind in ("skein", "bead")


@dataclass(frozen=True)
class Thread:
    radius: float = setting(type="number", lo=0.0, lo_open=True, unit="m", doc="thread radius r")
    length: float = setting(type="number", lo=0.0, lo_open=True, unit="m",
                            written=lambda th: th.shape != "points",
                            doc="initial length L0 (shape = points or file: optional, must match the polyline)",
                            note="must exceed sqrt(e) * thread.radius (slender-body drag)")
    bending_modulus: float = setting(0.0, "number", lo=0.0, unit="N m^2", doc="bending modulus E (E I)")
    shape: str = setting("straight", "string", choices=SHAPES, selects=True, doc="initial centreline")
    angle: float = setting(0.0, "angle", unit="rad",
                           doc="direction tail -> head in the x-y plane (straight, arc)")
    head_at: tuple = setting((0.0, 0.0, 0.0), "vector", unit="m", doc="initial head position")
    arc_angle: float = setting(0.0, "angle", unit="rad", only=("arc",), required_for=("arc",),
                               lo=-2 * math.pi, hi=2 * math.pi,
                               doc="shape = arc: total turning angle (+ = counter-clockwise)")
    points: tuple = setting((), "points", unit="m", only=("points",), required_for=("points",),
                            doc="shape = points: centreline tail first, [[x, y(, z)], ...] or a file "
                                "of 2 or 3 columns (relative to the scene file)")
    # shape = "file" is read into points and becomes shape = "points" (the resolved scene
    # then holds the centreline itself)
    file: str = setting("", "string", only=("file",), required_for=("file",),
                        doc="shape = file: a mesh file whose polyline is the centreline, in m (any "
                            "format meshio reads: .vtu, .vtk, .xdmf, .obj, ...; .vtp through "
                            "pyvista; relative to the scene file); read as thread.points",
                        note="at least 2 distinct points, one unbranched polyline")
    perturbation_amplitude: float = setting(0.0, "number", unit="1", toml="perturbation.amplitude",
                                            lo=0.0, hi=1.0, written=lambda th: th.perturbation_amplitude > 0,
                                            default_text="0 (no [thread.perturbation])",
                                            doc="sine perturbation of the initial shape, relative to length "
                                                "(straight, arc; required in the table)")
    perturbation_mode: int = setting(1, "integer", unit="1", toml="perturbation.mode", lo=1, hi=10_000,
                                     written=lambda th: th.perturbation_amplitude > 0,
                                     doc="number of half waves of the perturbation")


@dataclass(frozen=True)
class Run:
    t_end: float = setting(type="number", lo=0.0, lo_open=True, unit="s", doc="simulated end time")
    stop: str = setting("depleted", "string", choices=("depleted", "t_end"),
                        doc="stop when every skein is depleted, or run to t_end",
                        note="depleted needs a skein")


#: the error tolerance of a scene that gives neither numerics.dt nor numerics.rtol
DEFAULT_RTOL = 1e-4
#: the first step of an error-controlled run without numerics.dt, as a fraction of t_end
AUTO_FIRST_STEP = 1e-6


@dataclass(frozen=True)
class Numerics:
    nodes: int = setting(64, "integer", lo=8, hi=1_000_000, unit="1", doc="grid nodes along the thread")
    dt: float | None = setting(None, "number", lo=0.0, lo_open=True, unit="s",
                               default_text="none (error-controlled steps)",
                               doc="time step; with numerics.rtol, only the first step",
                               note="must not exceed run.t_end")
    rtol: float | None = setting(None, "number", lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                                 unit="1", default_text=f"{DEFAULT_RTOL:g} when dt is not given",
                                 doc="relative local error per step: error-controlled steps "
                                     "(positions against the thread length, stored thread in "
                                     "its smooth variable)")
    atol: float = setting(0.0, "number", lo=0.0, unit="m",
                          doc="absolute local error of the positions per step (with rtol)")
    dt_min: float = setting(0.0, "number", lo=0.0, unit="s",
                            doc="smallest step the controller may take (a run that needs a "
                                "smaller one stops with status blowup); 0: 1e-14 of run.t_end")
    dt_max: float | None = setting(None, "number", lo=0.0, lo_open=True, unit="s",
                                   default_text="run.t_end", doc="largest step the controller may take")
    integrator: str = setting("bdf2", "string", choices=INTEGRATORS, doc="time integrator")
    dimensions: int | None = setting(None, "integer", choices=(2, 3), unit="1",
                                     default_text="2 for planar scenes, else 3",
                                     doc="solve in 2 or 3 dimensions")
    checkpoint_every: float = setting(0.0, "number", lo=0.0, unit="s",
                                      doc="simulated time between checkpoints (0: 10 frames, or t_end / 20)")
    max_turn: float = setting(0.1, "number", lo=0.0, hi=math.pi, lo_open=True, hi_open=True, unit="rad",
                              doc="largest angle between neighbouring segments a shape may turn by; "
                                  "more nodes where it would be exceeded (the full model)")
    max_spacing: float | None = setting(None, "number", lo=0.0, unit="m",
                                        default_text="the bending length (E / (mu gamma))^(1/4), "
                                                     "gamma the flow's largest strain rate; none "
                                                     "without bending or strain",
                                        doc="largest node spacing; 0: no limit")
    max_nodes: int | None = setting(None, "integer", lo=8, hi=10_000_000, unit="1",
                                    default_text="65536, or numerics.nodes if more",
                                    doc="most nodes a thread may have (at least numerics.nodes)")
    refine: bool = setting(True, "boolean",
                           doc="add and remove nodes as the thread grows and bends; without, a "
                               "shape the nodes do not resolve stops the run (status unresolved)")


@dataclass(frozen=True)
class Output:
    dir: str = setting("", "string", default_text="out/<name>", doc="run folder (--out overrides it)")
    every: float = setting(1.0e-3, "number", lo=0.0, unit="s",
                           doc="simulated time between VTK frames (0: no frames)",
                           note="0 or at least numerics.dt")
    history_every: float = setting(0.0, "number", lo=0.0, unit="s",
                                   doc="simulated time between history.csv rows (0: with each frame, "
                                       "or every step without frames)")
    frames: bool = setting(True, "boolean", doc="write VTK frames")
    flow: bool = setting(False, "boolean", doc="write the background flow on a grid too")
    format: str = setting("vtp", "string", choices=("vtp", "xdmf"),
                          doc="frames as frames.pvd + frames/*.vtp, or as one frames.xdmf series + "
                              "frames/frames-*.h5 (h5py; for 10^4+ frames)")


@dataclass(frozen=True)
class Hydrodynamics:
    """Effects beyond local drag; both off by default, and nothing is built for them then."""
    skein_flow: bool = setting(False, "boolean",
                               doc="every sphere's Stokes disturbance flow acts on the thread; the "
                                   "thread then leaves the sphere at its surface")
    nonlocal_sbt: bool = setting(False, "boolean", toml="nonlocal",
                                 doc="the Tornberg-Shelley nonlocal slender-body operator K[f] added "
                                     "to the local one (needs thread.radius / thread.length <= 0.1)")

    def effects(self) -> list[str]:
        return [name for name, on in (("skein_flow", self.skein_flow),
                                      ("nonlocal", self.nonlocal_sbt)) if on]


@dataclass(frozen=True)
class Contact:
    """Steric contact: threads touch and push each other apart instead of passing through
    (kernels/contact.py, docs/theory.md)."""
    enabled: bool | None = setting(None, "boolean", default_text="on with two threads or more",
                                   doc="threads touching each other or a sphere push apart: "
                                       "centrelines stay 2 thread.radius apart (R + r from a "
                                       "sphere's centre), and a thread does not cross itself",
                                   note="needs [[threads]] (a single thread that folds: one entry)")
    tolerance: float = setting(0.01, "number", lo=0.0, lo_open=True, hi=0.5, unit="1",
                               doc="the overlap a step may leave, as a fraction of the contact "
                                   "distance")

    def on(self, threads: int) -> bool:
        """Whether contact is built for a scene of ``threads`` threads."""
        return self.enabled if self.enabled is not None else threads > 1


#: slender-body theory's expansion parameter r/L0 above which ``nonlocal`` is refused
NONLOCAL_MAX_EPS = 0.1


#: a thread's name: its block in the frames and its rows in history.csv (also a folder name)
THREAD_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
#: the tables a [[threads]] entry may give (each merged over the top-level table of that name)
THREAD_TABLES = ("thread", "tail", "head")


@dataclass(frozen=True)
class ThreadEntry:
    """One thread of a multi-thread scene (an entry of ``[[threads]]``), its tables resolved."""
    name: str = setting(type="string", doc="the thread's name: its blocks in the frames and its "
                                           "rows in history.csv and summary.json",
                        note="unique; 1-64 letters, digits, '-', '_', '.'; starts with a letter "
                             "or digit")
    thread: Thread | None = setting(None, "table", table_cls=Thread,
                                    default_text="the top-level [thread]",
                                    doc="keys of [thread] this thread changes (an inline table, "
                                        "e.g. { head_at = [1e-4, 0], angle = \"30 deg\" })")
    tail: End | None = setting(None, "table", table_cls=End, default_text="the top-level [tail]",
                               doc="keys of [tail] this thread changes")
    head: End | None = setting(None, "table", table_cls=End, default_text="the top-level [head]",
                               doc="keys of [head] this thread changes")


@dataclass(frozen=True, kw_only=True)
class Scene:
    name: str = setting("scene", "string", doc="the scene's name (default folder out/<name>)")
    model: str = setting("filament", "string", choices=("filament", "reduced"),
                         doc="full filament model or the paper's 1-D reduced model")
    fluid: Fluid = table(doc="the fluid")
    flow: Flow = table(doc="the background flow; keys per flow.kind")
    thread: Thread = table(doc="the thread and its initial centreline")
    tail: End = table(required=False, doc="the tail end (first node)")
    head: End = table(required=False, doc="the head end (last node)")
    run: Run = table(doc="how long to run")
    numerics: Numerics = table(required=False, doc="discretisation and time stepping")
    output: Output = table(required=False, doc="what to write")
    hydrodynamics: Hydrodynamics = table(required=False, doc="effects beyond local drag")
    contact: Contact = table(required=False, doc="steric contact between threads and spheres")
    description: str = setting("", "string", doc="free text")
    #: the threads of a multi-thread scene ([[threads]]); () for a scene of one thread, which
    #: is then ``thread``, ``tail`` and ``head`` (with threads: those of the first entry)
    threads: tuple = ()
    source: str = ""                 # path of the TOML file, if any
    raw: dict = field(default_factory=dict, compare=False, repr=False)  # the parsed TOML

    # ---- derived, used by both models --------------------------------------------
    def ends(self) -> dict[str, End]:
        return {"tail": self.tail, "head": self.head}

    def skein_ends(self) -> list[str]:
        return [k for k, e in self.ends().items() if e.kind == "skein"]

    def stored_length(self, end: str) -> float:
        """l_stored = (4/3) eta_p R0^3 / r^2 (eq:Lmax): thread a skein can release, m."""
        e = self.ends()[end]
        if e.kind != "skein":
            return 0.0
        return stored_length_np(e.radius, self.thread.radius, e.packing)

    @property
    def max_length(self) -> float:
        """Lmax = L0 + sum of l_stored over the skeins, m."""
        return self.thread.length + sum(self.stored_length(k) for k in ("tail", "head"))

    @property
    def planar(self) -> bool:
        if self.numerics.dimensions is not None:
            return self.numerics.dimensions == 2
        if self.threads:
            pts = [z for e in self.threads for z in _points_z(e.thread)]
        else:
            pts = initial_points_z(self)
        return self.flow.planar and all(z == 0.0 for z in pts)

    @property
    def thread_names(self) -> list[str]:
        return [e.name for e in self.threads]

    def thread_scene(self, index: int) -> "Scene":
        """Thread ``index`` of a multi-thread scene as a scene of its own: the same fluid,
        flow, run and numerics (in this scene's dimensions), its own thread and ends."""
        e = self.threads[index]
        nm = replace(self.numerics, dimensions=self.dimensions)
        return replace(self, thread=e.thread, tail=e.tail, head=e.head, threads=(), numerics=nm,
                       raw={})

    @property
    def dimensions(self) -> int:
        return 2 if self.planar else 3

    def effects(self) -> list[str]:
        """The effects this scene asks for, in the order the engine builds them (several
        threads: those of any thread)."""
        if self.threads:
            fx = list(dict.fromkeys(f for i in range(len(self.threads))
                                    for f in self.thread_scene(i).effects()))
            if self.hydrodynamics.effects() and len(self.threads) > 1:
                fx.append("threads:interact")   # kernels/interactions.py
            if self.contact.on(len(self.threads)):
                fx.append("contact")            # kernels/contact.py
            return fx
        fx = ["drag", "tension", "flow:" + self.flow.kind]
        if self.flow.kind == "cellular" and self.flow.amplitude and self.flow.frequency:
            fx.append("flow:oscillating")
        if self.flow.time is not None:
            fx.append("flow:time:" + self.flow.time.kind)
        if self.thread.bending_modulus > 0.0:
            fx.append("bending")
        for name, e in self.ends().items():
            if e.has_sphere:
                fx.append(f"{name}:sphere" + (":pinned" if e.pinned else ""))
                if e.kind == "skein":
                    fx.append(f"{name}:peel")
                    fx.append(f"{name}:shrink")
            elif e.kind == "pinned":
                fx.append(f"{name}:pinned")
            else:
                fx.append(f"{name}:free")
        fx += self.hydrodynamics.effects()
        fx.append("planar" if self.planar else "3d")
        return fx


def initial_points_z(scene: Scene) -> list[float]:
    return _points_z(scene.thread)


def _points_z(th: Thread) -> list[float]:
    if th.shape == "points":
        return [p[2] for p in th.points]
    return [th.head_at[2]]


# --------------------------------------------------------------------------- readers
_MISSING = object()

def _variant_keys(cls) -> dict[str, tuple]:
    """selector value -> the (top-level TOML) keys only that variant uses; from the table.
    Used only to say *why* a key is refused ("head.peel is only for head.kind = skein")."""
    users: dict[str, list] = {}
    for f, k in _keys(cls):
        for v in k.only:
            users.setdefault(v, []).append(_toml_name(f, k).split(".")[0])
    return {v: tuple(users[v]) for v in _selector(cls)[1] if v in users}


_FLOW_KEYS = _variant_keys(Flow)
_END_KEYS = _variant_keys(End)
_SHAPE_KEYS = _variant_keys(Thread)


def _variants_using(table: dict[str, tuple], key: str) -> list[str]:
    return [k for k, keys in table.items() if key in keys]


class _Section:
    """Reads one TOML table, remembering which keys were used so typos are refused."""

    def __init__(self, data: Any, path: str):
        if not isinstance(data, dict):
            raise SceneError(path or "scene", f"must be a table, got {_describe(data)}")
        self.data = data
        self.path = path
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=_MISSING):
        self.used.add(key)
        if key not in self.data:
            if default is _MISSING:
                near = difflib.get_close_matches(key, [k for k in self.data if k not in self.used],
                                                 n=1, cutoff=0.85)
                hint = f" (is {self._name(near[0])} a misspelling?)" if near else ""
                raise SceneError(self._name(key), f"is required but missing{hint}")
            return default
        return self.data[key]

    def number(self, key: str, default=_MISSING, *, lo=None, hi=None, lo_open=False,
               hi_open=False) -> float:
        name = self._name(key)
        v = _finite(name, self.raw(key, default))
        _check_range(name, v, lo, hi, lo_open, hi_open)
        return v

    def integer(self, key: str, default=_MISSING, *, lo=None, hi=None) -> int:
        v = self.raw(key, default)
        name = self._name(key)
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            else:
                raise SceneError(name, f"must be an integer, got {_describe(v)}")
        if abs(v) > 2 ** 62:
            limit = _range_text(lo, hi, False, False) if lo is not None or hi is not None \
                else "must be an integer of at most 18 digits"
            raise SceneError(name, f"{limit}, got an integer of {len(str(abs(v)))} digits")
        _check_range(name, v, lo, hi, False, False)
        return int(v)

    def boolean(self, key: str, default=_MISSING) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise SceneError(self._name(key), f"must be true or false, got {_describe(v)}")
        return v

    def string(self, key: str, default=_MISSING, *, choices=None) -> str:
        v = self.raw(key, default)
        name = self._name(key)
        if not isinstance(v, str):
            raise SceneError(name, f"must be a string, got {_describe(v)}")
        if choices is not None and v not in choices:
            raise SceneError(name, f"must be one of {', '.join(choices)}, got {_quoted(v)}")
        return v

    def vector(self, key: str, default=_MISSING, *, size=3, unit=False) -> tuple:
        """A list of ``size`` numbers (a 2-vector [x, y] is accepted for size 3: z = 0)."""
        v = self.raw(key, default)
        name = self._name(key)
        if not isinstance(v, (list, tuple)) or len(v) not in ((2, 3) if size == 3 else (size,)):
            raise SceneError(name, f"must be a list of {size} numbers, got {_describe(v)}")
        out = [_finite(f"{name}[{i}]", c) for i, c in enumerate(v)]
        while len(out) < size:
            out.append(0.0)
        if unit:
            n = math.sqrt(sum(c * c for c in out))
            if not (n > 0.0 and math.isfinite(n)):
                raise SceneError(name, f"must be a non-zero direction, got {_fmt_list(out)}")
            out = [c / n for c in out]
        return tuple(out)

    def numbers(self, key: str, default=_MISSING, *, min_len=1) -> tuple:
        """A list of at least ``min_len`` finite numbers."""
        v = self.raw(key, default)
        name = self._name(key)
        if not isinstance(v, (list, tuple)) or len(v) < min_len:
            raise SceneError(name, f"must be a list of at least {min_len} numbers, got {_describe(v)}")
        return tuple(_finite(f"{name}[{i}]", c) for i, c in enumerate(v))

    def section(self, key: str, required=True) -> "_Section | None":
        v = self.raw(key, _MISSING if required else None)
        if v is None:
            return None
        return _Section(v, self._name(key))

    def finish(self, variants: dict[str, tuple] | None = None, selector: str = "kind",
               chosen: str | None = None, known=None) -> None:
        """Refuse keys nobody read: a key of another variant (``variants``: which keys
        each value of ``selector`` uses) is named as such, anything else as a typo."""
        unknown = sorted(set(self.data) - self.used)
        if not unknown:
            return
        k = unknown[0]
        name = self._name(k)
        users = _variants_using(variants or {}, k)
        if users:
            raise SceneError(name, f"is only for {self._name(selector)} = {' or '.join(users)}, "
                                   f"got {self._name(selector)} = {chosen!r}")
        near = difflib.get_close_matches(k, sorted(known or self.used), n=1, cutoff=0.7)
        hint = f" (did you mean {self._name(near[0])}?)" if near else " (misspelt?)"
        raise SceneError(name, f"is not a known setting{hint}")


def _finite(name: str, v) -> float:
    """``v`` as a finite float; booleans, strings and huge integers are refused."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(name, f"must be a number, got {_describe(v)}")
    try:
        f = float(v)
    except OverflowError:
        raise SceneError(name, f"must be a finite number, got an integer of {len(str(v))} digits") from None
    if not math.isfinite(f):
        raise SceneError(name, f"must be finite, got {f}")
    return f


def _check_range(name, v, lo, hi, lo_open, hi_open):
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise SceneError(name, _range_text(lo, hi, lo_open, hi_open) + f", got {v:g}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise SceneError(name, _range_text(lo, hi, lo_open, hi_open) + f", got {v:g}")


def _range_text(lo, hi, lo_open, hi_open):
    if lo is not None and hi is not None:
        return f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"must be {'>' if lo_open else '>='} {lo:g}"
    return f"must be {'<' if hi_open else '<='} {hi:g}"


def _fmt_list(v) -> str:
    return "[" + ", ".join(f"{c:g}" for c in v) + "]"


def _quoted(v: str) -> str:
    """``v`` quoted, its first 57 characters when longer than 60."""
    return f"{v!r}" if len(v) <= 60 else f"{v[:57]!r}..."


def _describe(v) -> str:
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"string {_quoted(v)}"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)}"
    if isinstance(v, int) and abs(v) > 10 ** 30:
        return f"an integer of {len(str(abs(v)))} digits"
    return f"{type(v).__name__} {v!r}"


# --------------------------------------------------------------------------- parsing
def load_scene(path: str | Path, overrides: list[str] | None = None) -> Scene:
    """Read a TOML scene file, apply ``--set`` overrides and validate it.

    A relative path such as ``scenarios/paper/pinned_skein.toml`` that is not in the
    current folder is read from the scenes bundled with the package (``filament scenes``).
    """
    path = Path(path)
    if not path.exists():
        from .bundled import resolve_scene_path

        path = resolve_scene_path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneError("scene", f"file does not exist, got {str(path)!r}") from None
    except IsADirectoryError:
        raise SceneError("scene", f"must be a file, got directory {str(path)!r}") from None
    except OSError as exc:
        raise SceneError("scene", f"file cannot be read ({exc.strerror}), got {str(path)!r}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError("scene", f"file must be UTF-8 text (TOML), got byte 0x{raw[exc.start]:02x} "
                                  f"at offset {exc.start} of {str(path)!r}") from None
    # a byte-order mark (some Windows editors write one) is not TOML, but harmless
    text = text.removeprefix("\ufeff")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError("scene", f"file is not valid TOML ({exc}), got {str(path)!r}") from None
    except RecursionError:
        raise SceneError("scene", f"file nests arrays or tables too deeply (at most {MAX_NESTING} "
                                  f"levels), got {str(path)!r}") from None
    _check_nesting(data, "")
    if overrides:
        data = apply_overrides(data, overrides)
    return parse_scene(data, source=str(path), base_dir=path.parent)


def _parse_value(text: str, key: str = "--set"):
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word such as extension or t_end
    except RecursionError:
        raise SceneError(key, f"nests arrays or tables too deeply (at most {MAX_NESTING} levels), "
                              f"got a value of {len(text)} characters") from None
    _check_nesting(value, key)
    return value


#: the deepest nesting of arrays and tables a scene may have (a scene's own values nest a
#: handful of levels: the points of a thread in a [[threads]] entry)
MAX_NESTING = 32


def _check_nesting(value, path: str) -> None:
    """Refuse values nested deeper than :data:`MAX_NESTING` (walked without recursion, so
    a deep value cannot exhaust the stack here or in the checks after)."""
    stack = [(value, path, 0)]
    while stack:
        v, where, depth = stack.pop()
        if depth > MAX_NESTING:
            raise SceneError(where or "scene", f"nests arrays or tables too deeply (at most "
                                               f"{MAX_NESTING} levels), got more")
        if isinstance(v, dict):
            stack.extend((x, f"{where}.{k}" if where else str(k), depth + 1) for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((x, where, depth + 1) for x in v)


def _set_path(data: dict, key: str, value, item: str) -> None:
    parts = [p.strip() for p in key.split(".")]
    if not key.strip() or any(not p for p in parts):
        raise SceneError("--set", f"needs a key section.key before '=', got {item!r}")
    node = data
    for i, p in enumerate(parts[:-1]):
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SceneError(".".join(parts[:i + 1]), f"is not a table, so {key} cannot be set, got {item!r}")
        node = nxt
    node[parts[-1]] = value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """``section.key=value`` settings (value in TOML syntax, bare words are strings).

    A key that the scene does not know is refused by :func:`parse_scene` like a typo
    in the file, naming the key.
    """
    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise SceneError("--set", f"expects section.key=value, got {item!r}")
        key, value = item.split("=", 1)
        _set_path(data, key, _parse_value(value.strip(), key.strip() or "--set"), item)
    return data



def _table_keys(cls) -> tuple:
    return tuple(dict.fromkeys(_toml_name(f, k).split(".")[0] for f, k in _keys(cls)))


def _read_field(s: "_Section", cls, name: str, variant: str | None = None, *,
                required: bool = False):
    """Read field ``name`` of dataclass ``cls`` from section ``s`` as its :class:`Key`
    declares it (type, default, range); ``variant``: the table's selector value."""
    f = _field_of(cls, name)
    k: Key = f.metadata["key"]
    key = _toml_name(f, k).split(".")[-1]
    default = _MISSING if (required or k.default is REQUIRED or variant in k.required_for) else k.default
    t = k.type
    rng = dict(lo=k.lo, hi=k.hi)
    if t == "number":
        if default is None and not s.has(key):
            return None      # an optional number (numerics.rtol): absent means "not given"
        return s.number(key, default, lo_open=k.lo_open, hi_open=k.hi_open, **rng)
    if t == "integer":
        v = s.raw(key, default)
        if v is None:
            return None
        v = s.integer(key, default, **rng)
        if k.choices is not None and v not in k.choices:
            raise SceneError(s._name(key), f"must be {' or '.join(str(c) for c in k.choices)}, got {v}")
        return v
    if t == "boolean":
        if default is None and not s.has(key):
            return None      # an optional switch (contact.enabled): absent means "the default rule"
        return s.boolean(key, default)
    if t == "string":
        return s.string(key, default, choices=k.choices)
    if t == "angle":
        v = s.raw(key, default)
        x = parse_angle(s._name(key), v)
        _check_range(s._name(key), x, k.lo, k.hi, k.lo_open, k.hi_open)
        return x
    if t in ("vector", "direction"):
        return s.vector(key, default, unit=t == "direction")
    if t == "numbers":
        return s.numbers(key, default, min_len=k.min_len)
    if t == "matrix":
        g = s.raw(key, default)
        name3 = s._name(key)
        if not isinstance(g, (list, tuple)) or len(g) != 3 or any(
                not isinstance(r, (list, tuple)) or len(r) != 3 for r in g):
            raise SceneError(name3, f"must be a 3x3 matrix (list of 3 rows of 3), got {_describe(g)}")
        return tuple(tuple(_finite(f"{name3}[{i}][{j}]", c) for j, c in enumerate(r))
                     for i, r in enumerate(g))
    if t == "table" and k.table_cls is not None:
        sub = s.section(key, required=default is _MISSING)
        return k.default if sub is None else _read_table(sub, k.table_cls)
    return s.raw(key, default)  # points: read by its table's parser


def _read_fields(s: "_Section", cls) -> dict[str, Any]:
    """Every declared key of ``cls`` that applies: the selector first (``selects=True``),
    then the keys of all variants and of the chosen one, each as declared."""
    sel = _selector(cls)
    kw: dict[str, Any] = {}
    variant = None
    if sel is not None:
        variant = kw[sel[0]] = _read_field(s, cls, sel[0])
    for f, k in _keys(cls):
        if f.name in kw or (k.only and variant not in k.only):
            continue
        kw[f.name] = _read_field(s, cls, f.name, variant)
    return kw


def _finish(s: "_Section", cls, kw: dict) -> None:
    """Refuse the keys nobody read, naming the variant a key belongs to."""
    sel = _selector(cls)
    if sel is None:
        s.finish()
    else:
        s.finish(_variant_keys(cls), sel[0], kw[sel[0]])


def _read_table(s: "_Section", cls):
    """A table read through its declaration: every declared key, the table's rules across
    keys (:data:`_TABLE_RULES`, if any), unknown keys refused."""
    kw = _read_fields(s, cls)
    rule = _TABLE_RULES.get(cls)
    if rule is not None:
        rule(kw, s.path)
    _finish(s, cls, kw)
    return cls(**kw)


def _check_flow_time(kw: dict, path: str) -> None:
    kind = kw["kind"]
    if kind == "pulse" and kw["duration"] < kw["rise"]:
        raise SceneError(f"{path}.duration", f"must be at least {path}.rise ({kw['rise']:g} s) so "
                                             f"that the pulse reaches 1, got {kw['duration']:g}")
    if kind == "table":
        ts, fs = kw["t"], kw["factor"]
        if len(fs) != len(ts):
            raise SceneError(f"{path}.factor", f"must be as long as {path}.t ({len(ts)}), "
                                               f"got a list of {len(fs)}")
        bad = [i for i, (a, b) in enumerate(zip(ts, ts[1:])) if b <= a]
        if bad:
            i = bad[0] + 1
            raise SceneError(f"{path}.t[{i}]", f"must be larger than {path}.t[{i - 1}] "
                                               f"({ts[i - 1]:g}) (strictly increasing), got {ts[i]:g}")


#: rules across the keys of a sub-table read by :func:`_read_table`: cls -> rule(kw, path)
_TABLE_RULES: dict[type, Callable[[dict, str], None]] = {FlowTime: _check_flow_time}

#: top-level tables that another command reads from ``Scene.raw`` (``filament ensemble``:
#: docs/ensemble.md); a single run accepts and ignores them, the resolved scene omits them
OTHER_COMMAND_TABLES = ("ensemble",)


def parse_scene(data: dict, source: str = "", base_dir: Path | None = None, *,
                _thread_entry: bool = False) -> Scene:
    """Validate a scene given as nested dictionaries (the parsed TOML).

    ``_thread_entry``: one ``[[threads]]`` entry's scene, whose checks that concern every
    thread together are made once for the scene (:func:`_parse_threads`)."""
    if not _thread_entry:
        _check_nesting(data, "")
    if isinstance(data, dict) and "threads" in data:
        return _parse_threads(data, source, base_dir)
    top = _Section(data, "")
    top_keys = _table_keys(Scene) + tuple(f.name for f in _TABLES) + OTHER_COMMAND_TABLES
    # a misspelt table ([fluidd]) is reported as such, not as "fluid is missing"
    if any(k not in top_keys for k in data):
        top.used.update(k for k in top_keys if k in data)
        top.finish(known=top_keys)
    parts: dict[str, Any] = {f.name: _read_field(top, Scene, f.name) for f, _ in _keys(Scene)}
    for f in _TABLES:
        s = top.section(f.name, required=f.metadata["required"]) or _Section({}, f.name)
        parser = _TABLE_PARSERS.get(f.name)
        parts[f.name] = parser(s, parts, base_dir) if parser else _read_table(s, globals()[f.type])
    if not parts["output"].dir and "dir" not in (data.get("output") or {}):
        check_folder_name("name", parts["name"])
        parts["output"] = replace(parts["output"], dir=f"out/{parts['name']}")
    else:
        check_folder_name("output.dir", parts["output"].dir)
    top.used.update(OTHER_COMMAND_TABLES)
    top.finish()
    parts["numerics"] = _resolve_steps(parts["numerics"], parts["run"])
    scene = Scene(**parts, source=source, raw=data)
    _check_consistency(scene, thread_entry=_thread_entry)
    return scene


# --------------------------------------------------------------------------- several threads
def _merge_table(base: dict, over: dict, cls) -> dict:
    """A thread's table: the top-level one with the entry's keys laid over it.

    Keys of the top-level table that the entry's variant does not use are dropped (an
    entry with ``kind = "free"`` does not inherit a skein's radius and peel law, one with
    ``shape = "points"`` no arc angle and no length); sub-tables (``peel``,
    ``perturbation``) merge key by key, and a peel law given one way (``coefficient``, or
    ``force_ratio`` with ``drag`` and ``velocity_scale``) replaces one given the other way.
    """
    out = copy.deepcopy(base)
    sel = _selector(cls)
    if sel is not None and sel[0] in over:
        variant = over[sel[0]]
        for f, k in _keys(cls):
            if k.only and variant not in k.only:
                out.pop(_toml_name(f, k).split(".")[0], None)
        if cls is Thread and variant in ("points", "file") and "length" not in over:
            out.pop("length", None)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            merged = dict(out[key])
            if key == "peel":
                by_ratio = ("force_ratio", "drag", "velocity_scale")
                if "coefficient" in value:
                    for k in by_ratio:
                        merged.pop(k, None)
                elif any(k in value for k in by_ratio):
                    merged.pop("coefficient", None)
            merged.update(copy.deepcopy(value))
            out[key] = merged
        else:
            out[key] = copy.deepcopy(value)
    return out


def _given(entry: dict, field_name: str) -> bool:
    """True when the dotted field (``thread.points[3]``, ``head.peel.exponent``) is in the entry."""
    node: Any = entry
    for part in re.sub(r"\[\d+\]", "", field_name).split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _parse_threads(data: dict, source: str, base_dir: Path | None) -> Scene:
    """A scene of several threads: each ``[[threads]]`` entry is the top-level [thread],
    [tail] and [head] with the entry's keys laid over them, and is validated as a scene of
    its own; a refusal names the field as ``threads[i].<field>``."""
    entries = data["threads"]
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        got = "an empty list" if isinstance(entries, list) and not entries else _describe(entries)
        raise SceneError("threads", f"must be a non-empty array of tables ([[threads]] entries "
                                    f"with a name each), got {got}")
    if data.get("model", "filament") == "reduced":
        raise SceneError("threads", "needs model = \"filament\" (the reduced model integrates one "
                                    "thread; run each thread as a scene of its own), got "
                                    "model = 'reduced'")
    for t in THREAD_TABLES:
        if t in data and not isinstance(data[t], dict):
            raise SceneError(t, f"must be a table, got {_describe(data[t])}")
    single = {k: v for k, v in data.items() if k not in ("threads",) + THREAD_TABLES}
    seen: dict[str, int] = {}
    parsed: list[tuple[ThreadEntry, Scene]] = []
    for i, entry in enumerate(entries):
        path = f"threads[{i}]"
        unknown = sorted(k for k in entry if k not in ("name",) + THREAD_TABLES)
        if unknown:
            near = difflib.get_close_matches(unknown[0], ("name",) + THREAD_TABLES, n=1, cutoff=0.6)
            hint = f" (did you mean {path}.{near[0]}?)" if near else \
                " (a thread entry gives name, thread, tail and head)"
            raise SceneError(f"{path}.{unknown[0]}", f"is not a known setting{hint}")
        if "name" not in entry:
            raise SceneError(f"{path}.name", "is required but missing (each thread is named)")
        name = entry["name"]
        if not isinstance(name, str) or not THREAD_NAME.match(name):
            raise SceneError(f"{path}.name", "must be 1-64 letters, digits, '-', '_' or '.', "
                                             f"starting with a letter or digit, got {_describe(name)}")
        if name in seen:
            raise SceneError(f"{path}.name", f"must be unique, got {name!r} (also threads[{seen[name]}]"
                                             ".name)")
        seen[name] = i
        one = dict(single)
        for t in THREAD_TABLES:
            over = entry.get(t, {})
            if not isinstance(over, dict):
                raise SceneError(f"{path}.{t}", f"must be a table, got {_describe(over)}")
            cls = Thread if t == "thread" else End
            one[t] = _merge_table(data.get(t, {}), over, cls)
        if not entry.get("thread") and "thread" not in data:
            raise SceneError(f"{path}.thread", "is required but missing (give [thread] for every "
                                               "thread, or a thread table in each entry)")
        try:
            scene = parse_scene(one, source=source, base_dir=base_dir, _thread_entry=True)
        except SceneError as exc:
            top = re.sub(r"\[\d+\]$", "", exc.field.split(".")[0])
            if top in THREAD_TABLES:
                if not _given(entry, exc.field) and _given(data, exc.field):
                    # the value is the top-level default's: name that one
                    raise SceneError(exc.field, f"{exc.problem} (for {path}, {name!r})") from None
                raise SceneError(f"{path}.{exc.field}", exc.problem) from None
            if i > 0:   # thread 0 passed this check: it depends on this thread
                raise SceneError(exc.field, f"{exc.problem} (for {path}, {name!r})") from None
            raise
        parsed.append((ThreadEntry(name=name, thread=scene.thread, tail=scene.tail,
                                   head=scene.head), scene))
    scene = replace(parsed[0][1], threads=tuple(e for e, _ in parsed), raw=data)
    if scene.output.format != "vtp" and scene.output.frames and scene.output.every > 0:
        raise SceneError("output.format", "must be \"vtp\" for a scene of several threads (its "
                                          "frames are one multiblock per time, frames.pvd + "
                                          f"frames/*.vtm), got {scene.output.format!r}")
    if scene.hydrodynamics.skein_flow and not any(e.tail.has_sphere or e.head.has_sphere
                                                  for e in scene.threads):
        raise SceneError("hydrodynamics.skein_flow", "needs a sphere on some thread (tail.kind or "
                         "head.kind = skein or bead), got none")
    return scene


def _resolve_steps(nm: "Numerics", run: "Run") -> "Numerics":
    """Fixed steps with dt alone; error control with rtol, or by default without dt."""
    if nm.rtol is None and nm.dt is None:
        nm = replace(nm, rtol=DEFAULT_RTOL)
    if nm.dt is None:
        first = AUTO_FIRST_STEP * run.t_end
        if nm.dt_max is not None:
            first = min(first, nm.dt_max)
        nm = replace(nm, dt=max(first, nm.dt_min))
    return nm


def _parse_flow(s: _Section) -> Flow:
    kw = _read_fields(s, Flow)
    kind = kw["kind"]
    if kind == "linear":
        rows = kw["gradient"]
        trace = rows[0][0] + rows[1][1] + rows[2][2]
        scale = max(1e-300, max(abs(c) for r in rows for c in r))
        if abs(trace) > 1e-12 * scale:
            raise SceneError("flow.gradient", f"must be traceless (incompressible flow), got trace {trace:g}")
    elif kind == "profile":
        xs, us = kw["samples_x"], kw["samples_u"]
        if len(us) != len(xs):
            raise SceneError("flow.speed", f"must be as long as flow.x ({len(xs)}), got a list of {len(us)}")
        bad = [i for i, (a, b) in enumerate(zip(xs, xs[1:])) if b <= a]
        if bad:
            i = bad[0] + 1
            raise SceneError(f"flow.x[{i}]", f"must be larger than flow.x[{i - 1}] ({xs[i - 1]:g}) "
                                             f"(strictly increasing), got {xs[i]:g}")
    elif kind == "suction":
        _check_range("flow.speed", kw["speed"], 0.0, None, True, False)
    _finish(s, Flow, kw)
    return Flow(**kw)


#: slender-body drag needs delta = -1/log(e (r/L)^2) > 0, i.e. L > sqrt(e) r (SPEC section 1)
_MIN_ASPECT = math.sqrt(math.e)


def _parse_thread(s: _Section, base_dir: Path | None) -> Thread:
    def read(name, variant=None, section=s, **kw):
        return _read_field(section, Thread, name, variant, **kw)

    radius = read("radius")
    shape = read("shape")
    kw: dict[str, Any] = dict(radius=radius, bending_modulus=read("bending_modulus"), shape=shape,
                              angle=read("angle"), head_at=read("head_at"))
    if shape in ("points", "file"):
        if shape == "file":
            pts = _read_centreline_file(read("file", "file"), base_dir)
            kw["shape"] = "points"
        else:
            pts = s.raw("points")
        if isinstance(pts, str):
            pts = _read_points_file(pts, base_dir)
        if not isinstance(pts, (list, tuple)) or len(pts) < 2:
            raise SceneError("thread.points", f"must be a list of at least 2 points (or a file name), got {_describe(pts)}")
        clean = []
        for i, p in enumerate(pts):
            if not isinstance(p, (list, tuple)) or len(p) not in (2, 3):
                raise SceneError(f"thread.points[{i}]", f"must be [x, y] or [x, y, z], got {_describe(p)}")
            q = [_finite(f"thread.points[{i}][{j}]", c) for j, c in enumerate(p)]
            clean.append(tuple(q + [0.0] * (3 - len(q))))
        arr = np.asarray(clean)
        with np.errstate(over="ignore", invalid="ignore"):   # an infinite length is refused below
            seg = np.linalg.norm(np.diff(arr, axis=0), axis=1)
        if np.any(seg == 0.0):
            i = int(np.argmax(seg == 0.0)) + 1
            raise SceneError(f"thread.points[{i}]", f"must differ from thread.points[{i - 1}], got "
                                                    f"{_fmt_list(clean[i])} twice")
        kw["points"] = tuple(clean)
        poly_length = float(seg.sum())
        if not math.isfinite(poly_length):
            raise SceneError("thread.points", f"must have a finite length, got {poly_length}")
        length = s.number("length", poly_length, lo=0.0, lo_open=True)
        if abs(length - poly_length) > 1e-9 * poly_length:
            raise SceneError("thread.length", f"must agree with the length of thread.points "
                                              f"({poly_length:g} m; omit one), got {length:g}")
        kw["length"] = poly_length
    else:
        kw["length"] = read("length")
    if shape == "arc":
        kw["arc_angle"] = read("arc_angle", "arc")
    pert = s.section("perturbation", required=False)
    if pert is not None:
        kw["perturbation_amplitude"] = read("perturbation_amplitude", section=pert, required=True)
        kw["perturbation_mode"] = read("perturbation_mode", section=pert)
        pert.finish()
    s.finish(_SHAPE_KEYS, "shape", shape)
    if not kw["length"] > _MIN_ASPECT * radius:
        what = "the length of thread.points" if shape == "points" else "thread.length"
        raise SceneError("thread.length", f"must exceed sqrt(e) * thread.radius = {_MIN_ASPECT * radius:g} m "
                                          f"for slender-body drag, got {kw['length']:g}"
                                          + ("" if what == "thread.length" else f" ({what})"))
    return Thread(**kw)


def _read_centreline_file(name: str, base_dir: Path | None) -> list:
    """thread.file: the polyline of a mesh file (relative to the scene's folder)."""
    from .centreline_file import CentrelineFileError, read_polyline

    p = Path(name)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    try:
        return read_polyline(p).tolist()
    except CentrelineFileError as exc:
        raise SceneError("thread.file", str(exc)) from None


def _read_points_file(name: str, base_dir: Path | None) -> list:
    p = Path(name)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.is_file():
        raise SceneError("thread.points", f"file does not exist, got {str(p)!r}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": handled below
            arr = np.loadtxt(p, delimiter="," if p.suffix == ".csv" else None, ndmin=2,
                             encoding="utf-8")
    except (OSError, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        raise SceneError("thread.points", f"file must hold rows of 2 or 3 numbers ({exc}), got {str(p)!r}") from None
    if arr.size == 0:
        raise SceneError("thread.points", f"file must hold at least 2 points, got an empty file {str(p)!r}")
    if arr.shape[1] not in (2, 3):
        raise SceneError("thread.points", f"file must have 2 or 3 columns, got {arr.shape[1]} in {str(p)!r}")
    return arr.tolist()



def _parse_end(s: _Section, which: str, fluid: Fluid, thread: Thread) -> End:
    kind = _read_field(s, End, "kind")
    kw: dict[str, Any] = {"kind": kind}
    if kind in _SPHERE_KINDS:
        R0 = _read_field(s, End, "radius", kind)
        if R0 <= thread.radius:
            raise SceneError(f"{which}.radius", f"must be larger than thread.radius ({thread.radius:g} m), got {R0:g}")
        kw["radius"] = R0
        kw["pinned"] = _read_field(s, End, "pinned", kind)
    if kind == "skein":
        kw["packing"] = _read_field(s, End, "packing", kind)
        try:
            stored = stored_length_np(kw["radius"], thread.radius, kw["packing"])
        except (OverflowError, ZeroDivisionError):
            stored = math.inf
        if not math.isfinite(stored + thread.length):
            raise SceneError(f"{which}.radius", "must store a finite thread length "
                                                f"(4/3) packing R0^3 / r^2, got {kw['radius']:g}")
        ps = s.section("peel")
        kw["peel"] = _parse_peel(ps, f"{which}.peel", fluid, thread, kw["radius"])
    s.finish(_END_KEYS, "kind", kind)
    return End(**kw)


def _parse_peel(s: _Section, path: str, fluid: Fluid, thread: Thread, R0: float) -> Peel:
    def read(name):
        return _read_field(s, Peel, name, required=True)

    m = read("exponent")
    if s.has("coefficient"):
        for k in ("force_ratio", "drag", "velocity_scale"):
            if s.has(k):
                raise SceneError(f"{path}.{k}", f"cannot be given together with {path}.coefficient, "
                                                f"got both")
        alpha = read("coefficient")
        s.finish()
        return Peel(coefficient=alpha, exponent=m)
    if not s.has("force_ratio"):
        s.used.update(("coefficient", "force_ratio", "drag", "velocity_scale"))
        s.finish()  # a misspelt coefficient is named first
        raise SceneError(f"{path}.coefficient", "is required (or give force_ratio, drag and "
                                                "velocity_scale), got neither")
    P = read("force_ratio")
    drag = read("drag")
    vs = read("velocity_scale")
    s.finish()
    mu = fluid.viscosity
    # SPEC section 2: P is the ratio of the chosen drag scale to the peel force
    scale = sphere_drag_np(mu, R0) if drag == "skein" else thread_drag_scale_np(mu, thread.length)
    alpha = peel_coefficient_np(P, m, scale, vs)
    if not (math.isfinite(scale) and scale > 0.0) or (
            not math.isfinite(alpha) and math.isfinite(peel_coefficient_np(P, m, scale / mu, vs))):
        # the drag scale mu x size overflows (or underflows): the viscosity is to blame
        raise SceneError("fluid.viscosity", f"must give a finite drag scale for {path} "
                                            f"(drag = {drag!r}: {scale:g}), got {mu:g}")
    if not (math.isfinite(alpha) and alpha > 0.0):
        raise SceneError(f"{path}.force_ratio", f"must give a positive finite peel coefficient, "
                                                f"got alpha = {alpha:g} from {P:g}")
    return Peel(coefficient=alpha, exponent=m, force_ratio=P, drag=drag, velocity_scale=vs)


_TABLES = [f for f in dataclasses.fields(Scene) if f.metadata.get("table")]
_TABLE_PARSERS = {
    "flow": lambda s, parts, base: _parse_flow(s),
    "thread": lambda s, parts, base: _parse_thread(s, base),
    "tail": lambda s, parts, base: _parse_end(s, "tail", parts["fluid"], parts["thread"]),
    "head": lambda s, parts, base: _parse_end(s, "head", parts["fluid"], parts["thread"]),
}


def _end_positions(th: Thread) -> tuple[np.ndarray, np.ndarray]:
    """Initial (tail, head) positions of the thread, m (straight, arc or points)."""
    head = np.asarray(th.head_at, float)
    if th.shape == "points":
        return np.asarray(th.points[0], float), np.asarray(th.points[-1], float)
    t = np.array([math.cos(th.angle), math.sin(th.angle), 0.0])
    if th.shape == "arc" and th.arc_angle != 0.0:
        chord = 2.0 * th.length / abs(th.arc_angle) * abs(math.sin(th.arc_angle / 2.0))
    else:
        chord = th.length
    # the chord of an arc is turned by half the arc angle from the end tangents; only its
    # length matters for the overlap checks below
    return head - chord * t, head


#: the longest name of one folder or file in a path, in bytes (NAME_MAX of Linux, macOS
#: and Windows file systems)
NAME_MAX = 255


def check_folder_name(field_name: str, path: str) -> None:
    """Refuse a folder path no file system accepts: empty, with a NUL character, or with
    a component longer than :data:`NAME_MAX` bytes (``name`` makes the folder out/<name>)."""
    if not isinstance(path, str):
        raise SceneError(field_name, f"must be a string, got {_describe(path)}")
    if not path.strip():
        hint = {"name": "a name for the run folder out/<name>",
                "output.dir": "a folder (leave output.dir out for out/<name>)"}.get(field_name, "a folder")
        raise SceneError(field_name, f"must name {hint}, got {path!r}")
    if "\0" in path:
        raise SceneError(field_name, f"must not contain a NUL character, got {_describe(path)}")
    if field_name == "name" and (path.strip() == "." or ".." in re.split(r"[/\\]", path)):
        raise SceneError(field_name, f"must name a folder inside out/ (the run folder is "
                                     f"out/<name>; give output.dir for another), got {_describe(path)}")
    for part in re.split(r"[/\\]", path):
        size = len(os.fsencode(part)) if part else 0
        if size > NAME_MAX:
            raise SceneError(field_name, f"has a folder name of {size} bytes; a file system takes "
                                         f"at most {NAME_MAX}, got {_describe(path)}")


#: the longest interval between outputs (frames, rows, checkpoints), in run.t_end: a longer
#: one writes what run.t_end would (the first and the last), and its count of steps must
#: stay an integer
MAX_INTERVAL = 1e6


#: how far from the origin, in thread.length, a thread or a flow's centre may be: float64
#: resolves a position there to 2e-8 thread lengths
MAX_DISTANCE = 1e8


def _check_distances(scene: Scene) -> None:
    th = scene.thread
    far = MAX_DISTANCE * th.length
    places = [("thread.head_at", th.head_at)]
    if th.shape == "points":
        places += [(f"thread.points[{i}]", p) for i, p in enumerate(th.points)]
    places += [("flow.origin", scene.flow.origin), ("flow.mouth", scene.flow.mouth)]
    for name, x in places:
        d = max(abs(float(c)) for c in x)
        if d > far:
            raise SceneError(name, f"must lie within {MAX_DISTANCE:g} x thread.length ({far:g} m) of "
                                   f"the origin (float64 resolves the thread there to 2e-8 of its "
                                   f"length), got a coordinate of {d:g} m")


def _check_consistency(scene: Scene, thread_entry: bool = False) -> None:
    _check_distances(scene)
    th = scene.thread
    tail, head = scene.tail, scene.head
    hd = scene.hydrodynamics
    if scene.contact.enabled and not thread_entry and not scene.threads:
        raise SceneError("contact.enabled", "needs a scene of [[threads]] (for one thread that "
                                            "folds on itself, write it as a single [[threads]] "
                                            "entry)")
    if hd.skein_flow and not (tail.has_sphere or head.has_sphere) and not thread_entry:
        raise SceneError("hydrodynamics.skein_flow", "needs a sphere on the thread (tail.kind or "
                         "head.kind = skein or bead), got none")
    eps = th.radius / th.length
    if hd.nonlocal_sbt and eps > NONLOCAL_MAX_EPS:
        raise SceneError("hydrodynamics.nonlocal", f"needs a slender thread, thread.radius / "
                         f"thread.length <= {NONLOCAL_MAX_EPS:g}, got {eps:.3g}")
    def fixed(e: End) -> bool:
        return e.kind == "pinned" or (e.has_sphere and e.pinned)

    def held(e: End) -> str:
        return f"{e.kind!r}" + (" with pinned = true" if e.has_sphere else "")

    if fixed(tail) and fixed(head) and not scene.skein_ends():
        raise SceneError("head.kind", "must not be held still when the tail is too (no skein: "
                                      f"nothing moves and nothing peels), got {held(head)} "
                                      f"and tail.kind {held(tail)}")
    if tail.kind == "skein" and head.kind == "skein" and tail.pinned and head.pinned:
        raise SceneError("head.pinned", "cannot be true when the tail skein is pinned too (the "
                                        "thread between two fixed skeins cannot peel), got true")
    # spheres (skein, bead) are centred at the thread ends; local slender-body theory has no
    # sphere-sphere or sphere-pin contact, so such starts are refused
    x_tail, x_head = _end_positions(th)
    gap = float(np.linalg.norm(x_head - x_tail))
    if tail.has_sphere and head.has_sphere and gap < tail.radius + head.radius:
        raise SceneError("head.radius", f"must leave the two spheres apart: tail.radius + head.radius "
                                        f"must not exceed the end-to-end distance ({gap:g} m), "
                                        f"got {tail.radius:g} + {head.radius:g}")
    for name, e, other in (("tail", tail, head), ("head", head, tail)):
        if e.has_sphere and other.kind == "pinned" and gap <= e.radius:
            raise SceneError(f"{name}.radius", f"must be smaller than the distance to the pinned "
                                               f"{'head' if name == 'tail' else 'tail'} ({gap:g} m), "
                                               f"got {e.radius:g}")
    nm = scene.numerics
    if nm.max_nodes is not None and nm.max_nodes < nm.nodes:
        raise SceneError("numerics.max_nodes", f"must be at least numerics.nodes ({nm.nodes}), "
                                               f"got {nm.max_nodes}")
    if nm.dt_max is not None and nm.dt_min > nm.dt_max:
        raise SceneError("numerics.dt_min", f"must not exceed numerics.dt_max ({nm.dt_max:g} s), "
                                            f"got {nm.dt_min:g}")
    if nm.rtol is not None and nm.dt_max is not None and nm.dt > nm.dt_max:
        raise SceneError("numerics.dt", f"(the first step) must not exceed numerics.dt_max "
                                        f"({nm.dt_max:g} s), got {nm.dt:g}")
    if scene.numerics.dt > scene.run.t_end:
        raise SceneError("numerics.dt", f"must not exceed run.t_end ({scene.run.t_end:g} s), "
                                        f"got {scene.numerics.dt:g}")
    for name, v in (("output.every", scene.output.every),
                    ("output.history_every", scene.output.history_every),
                    ("numerics.checkpoint_every", scene.numerics.checkpoint_every)):
        if v > MAX_INTERVAL * scene.run.t_end:
            raise SceneError(name, f"must be at most {MAX_INTERVAL:g} x run.t_end "
                                   f"({MAX_INTERVAL * scene.run.t_end:g} s; any interval beyond "
                                   f"run.t_end writes only the first and the last), got {v:g}")
    if scene.output.every > 0 and scene.output.every < scene.numerics.dt * (1 - 1e-12):
        raise SceneError("output.every", f"must be 0 or at least numerics.dt ({scene.numerics.dt:g} s), "
                                         f"got {scene.output.every:g}")
    if scene.run.stop == "depleted" and not scene.skein_ends():
        raise SceneError("run.stop", "must be 't_end' for a scene without a skein (nothing can "
                                     "be depleted), got 'depleted'")
    if th.shape == "points" and th.perturbation_amplitude > 0:
        raise SceneError("thread.perturbation", "applies to shape = straight or arc only, got "
                                                "shape = 'points'")
    if scene.numerics.dimensions == 2:
        z = initial_points_z(scene)
        if any(v != 0.0 for v in z):
            raise SceneError("numerics.dimensions", "must be 3 for a thread off the plane z = 0, got 2")
        if not scene.flow.planar:
            raise SceneError("numerics.dimensions", "must be 3 for a flow with a z component, got 2")


def one_thread(scene: Scene, command: str) -> Scene:
    """``scene`` if it has one thread; a scene of several threads is refused for
    ``command`` (a study of one thread), naming ``threads``."""
    if scene.threads:
        raise SceneError("threads", f"must be left out for {command}, which studies one thread "
                                    f"(run a scene of several threads with filament run), got "
                                    f"{len(scene.threads)} threads")
    return scene


def with_settings(scene: Scene, settings: list[str] | dict[str, Any]) -> Scene:
    """Programmatic ``--set``: a new, re-validated scene with some values changed.

    ``settings`` is a list of ``"section.key=value"`` strings or a mapping
    ``{"head.peel.force_ratio": 3.0}``.
    """
    data = copy.deepcopy(scene.raw)
    if isinstance(settings, dict):
        for key, value in settings.items():
            _set_path(data, key, value, f"{key}={value!r}")
    else:
        data = apply_overrides(data, list(settings))
    base = Path(scene.source).parent if scene.source else None
    return parse_scene(data, source=scene.source, base_dir=base)



# --------------------------------------------------------------------------- the resolved scene
def _plain(v):
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _table_dict(obj) -> dict:
    cls = type(obj)
    sel = getattr(obj, _selector(cls)[0]) if _selector(cls) else None
    out: dict[str, Any] = {}
    for f, k in _keys(cls):
        if k.only and sel not in k.only:
            continue
        if k.written is not None and not k.written(obj):
            continue
        v = getattr(obj, f.name)
        if v is None:
            continue
        v = _table_dict(v) if dataclasses.is_dataclass(v) else _plain(v)
        *parents, last = _toml_name(f, k).split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = v
    return out


def resolved_dict(scene: Scene) -> dict:
    """The scene with every default and override applied, as TOML-ready tables.

    ``parse_scene(resolved_dict(s))`` equals ``s`` (up to ``source``); a points file
    is inlined, a peel law given by force ratio keeps its force ratio.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(Scene):
        if "key" in f.metadata:
            out[f.name] = getattr(scene, f.name)
        elif f.metadata.get("table") and not (scene.threads and f.name in THREAD_TABLES):
            out[f.name] = _table_dict(getattr(scene, f.name))
    if scene.threads:
        # every thread written out in full (no top-level defaults to merge over)
        out["threads"] = [{"name": e.name, **{t: _table_dict(getattr(e, t)) for t in THREAD_TABLES}}
                          for e in scene.threads]
    return out


def resolved_toml(scene: Scene) -> str:
    """:func:`resolved_dict` as TOML text (``filament run`` can run it as it is)."""
    import tomli_w

    head = ("# The resolved scene of this run: every default and override applied.\n"
            "# filament run scene.toml --out NEW_FOLDER reproduces the run.\n")
    text = tomli_w.dumps(resolved_dict(scene))
    # tomli-w puts every array element on its own line; a short array of numbers reads
    # better on one (the innermost first, so a points list becomes one point a line)
    return head + _NUMBER_ARRAY.sub(_one_line, text)


_NUMBER_ARRAY = re.compile(r"\[\n((?:[ ]+[-+0-9.eEinfa]+,\n)+)[ ]*\]")


def _one_line(m: re.Match) -> str:
    items = [v.strip().rstrip(",") for v in m.group(1).splitlines()]
    line = "[" + ", ".join(items) + "]"
    return line if len(line) <= 100 else m.group(0)


def scene_hash(scene: Scene) -> str:
    """sha256 of the resolved scene (canonical JSON), the same for equal scenes."""
    text = json.dumps(resolved_dict(scene), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """Nested tables -> ``{"head.peel.exponent": 0.5, ...}`` in table order."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def first_difference(a: dict, b: dict) -> str | None:
    """The first dotted key whose value differs between two resolved scenes (or None)."""
    fa, fb = flatten(a), flatten(b)
    for k in list(fa) + [k for k in fb if k not in fa]:
        if fa.get(k, _MISSING) != fb.get(k, _MISSING):
            return k
    return None


# --------------------------------------------------------------------------- the reference page
_TYPE_TEXT = {
    "number": "number", "integer": "integer", "boolean": "boolean", "string": "string",
    "angle": "angle", "vector": "[x, y, z]", "direction": "[x, y, z]", "numbers": "list of numbers",
    "matrix": "3x3 matrix", "points": "list of points or file", "table": "table",
}


def _default_text(k: Key) -> str:
    if k.default_text is not None:
        return k.default_text
    if k.default is REQUIRED:
        return "required"
    d = k.default
    if d is None:
        return "-"
    if isinstance(d, bool):
        text = str(d).lower()
    elif isinstance(d, str):
        text = f'"{d}"'
    elif isinstance(d, tuple):
        text = json.dumps(_plain(d))
    else:
        text = f"{d:g}" if isinstance(d, float) else str(d)
    if k.required_for:
        return "required" if set(k.required_for) >= set(k.only or ()) and k.only else \
            f"{text}; required for {', '.join(k.required_for)}"
    return text


def _rows(cls, prefix: str) -> list[str]:
    rows = []
    sel = (_selector(cls) or (None,))[0]
    for f, k in _keys(cls):
        name = prefix + _toml_name(f, k)
        used = f"{prefix}{sel} = {' / '.join(k.only)}" if k.only else "always"
        doc = k.doc + (f"; {k.note}" if k.note else "")
        rng = k.range_text()
        if k.type == "angle":
            rng = (rng + "; " if rng else "") + 'radians (|x| <= 2 pi), or "45 deg", "0.785 rad"'
        cells = [f"`{name}`", _TYPE_TEXT[k.type], _default_text(k), rng or "-", k.unit or "-", used, doc]
        rows.append("| " + " | ".join(c.replace("|", "&#124;") for c in cells) + " |")
    return rows


_HEADER = "| key | type | default | allowed | unit | used when | meaning |\n|---|---|---|---|---|---|---|"


def reference_markdown() -> str:
    """docs/scene-reference.md, generated from the field table of this module."""
    lines = ["# Scene reference", "",
             "Every key a scene file (or `--set section.key=value`) can give, with its type, default,",
             "allowed values, unit and meaning. Generated from the field declarations in",
             "`filament/scene.py` (one source of truth); regenerate with", "",
             "    python tests/test_scene_reference.py > docs/scene-reference.md", "",
             "(`tests/test_scene_reference.py` fails when this page is stale). A key of one variant",
             "(\"used when\") is refused, naming the variant, when given for another.",
             "Angles are a number in radians or a string with a unit, `\"45 deg\"`, `\"0.785 rad\"`;",
             "a bare number beyond 2 pi is refused. Every run folder records the resolved scene,",
             "with every default applied, in this form (`scene.toml`, see docs/output.md).", "",
             "## Top level", "", _HEADER] + _rows(Scene, "")
    for f in _TABLES:
        cls = globals()[f.type]
        req = "required" if f.metadata["required"] else "optional"
        lines += ["", f"## [{f.name}]", "", f"{f.metadata['doc'][0].upper()}{f.metadata['doc'][1:]} "
                  f"({req} table).", "", _HEADER] + _rows(cls, f"{f.name}.")
        for g, k in _keys(cls):
            if k.type == "table":
                sub = k.table_cls
                lines += ["", f"### [{f.name}.{g.name}]", "", _HEADER] + _rows(sub, f"{f.name}.{g.name}.")
    lines += ["", "## [[threads]]", "",
              "Several threads in one scene (optional; the full model only). Each `[[threads]]`",
              "entry is one thread: a `name` and the keys of `[thread]`, `[tail]` and `[head]`",
              "that this thread changes. The top-level `[thread]`, `[tail]` and `[head]` tables are",
              "then the defaults every thread starts from (`[thread]` may be left out when every",
              "entry gives a whole thread table), so that 50 skeins are 50 short entries:", "",
              "    [[threads]]",
              "    name = \"s01\"",
              "    thread = { head_at = [2e-4, 1e-4], angle = \"30 deg\" }",
              "    head = { radius = 40e-6 }", "",
              "An entry's keys are laid over the defaults key by key, sub-tables too",
              "(`head = { peel = { exponent = 0.3 } }` keeps the default's other peel keys). A key",
              "of the defaults that the entry's variant does not use is dropped: an entry with",
              "`head = { kind = \"free\" }` does not inherit a skein's radius and peel law, one with",
              "`shape = \"points\"` no arc angle or length, and a peel law given by `coefficient`",
              "replaces one given by `force_ratio` (and the other way round). Every thread is",
              "then validated as a scene of its own; a refusal names the field as",
              "`threads[i].<field>` (`threads[3].thread.angle`), or as the top-level field with",
              "`(for threads[i], 'name')` when the value is the default's.", "",
              "The threads share the fluid, the flow, `[run]`, `[numerics]` (one time step for",
              "all; error control takes the largest error of the threads), `[output]` and",
              "`[hydrodynamics]`. With two threads or more they touch: contact keeps them apart",
              "(`[contact]`, docs/theory.md; `contact.enabled = false` lets them pass through",
              "each other). Without effects in `[hydrodynamics]` their flows do not interact; with",
              "`nonlocal` every thread also feels the others' force density (their Stokeslets), with",
              "`skein_flow` every sphere's flow, and every thread takes the same steps",
              "(docs/hydrodynamics.md). The run stops at `run.t_end`, or with",
              "`run.stop = \"depleted\"` when every thread's skeins are depleted (each thread then",
              "needs a skein); a thread whose skeins are all depleted keeps its last state while",
              "the others go on. The frames are `frames.pvd` + one multiblock `frames/*.vtm` per",
              "frame, a block per thread named after it (`output.format = \"xdmf\"` is refused),",
              "`history.csv` has a `thread` column and `summary.json` a `threads` table",
              "(docs/output.md). The reduced model refuses a scene with `[[threads]]`: it",
              "integrates one thread (run each as a scene of its own).", "",
              _HEADER] + _rows(ThreadEntry, "threads[i].")
    lines += ["", "## [ensemble]", "",
              "Read by `filament ensemble` (members, seed, times, main and the `[ensemble.draw]`",
              "distributions; see docs/ensemble.md). A single run accepts and ignores it, and the",
              "resolved scene of a run does not record it.", ""]
    return "\n".join(lines)

