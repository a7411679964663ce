"""The threads' flows on each other solved within the step (kernels/coupling.py).

Millimetre threads a few radii apart couple as strongly as the fluid's drag on each
(the fixed-point passes contract by m ~ 0.9, kernels/interactions.py): the coupling is
then found by Newton-GMRES.  The check is the coupling's own equation: after a step the
flow each thread was solved with (``ot_prev``) is, within COUPLING_TOL of its size, the
flow the solutions' sources give (``ot_u``).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from filament.cli import main
from filament.kernels import interactions as KI
from filament.kernels import threads as KT
from filament.multi import ThreadSet
from filament.scene import load_scene

#: two free 1 mm threads, parallel, centrelines 3 r apart, in a planar extension, with
#: the nonlocal operator (E = 5e-18, the hagfish thread's)
PAIR = """\
name = "close_pair"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "extension"
rate = 10.0
[thread]
radius = 1.0e-6
length = 1.0e-3
bending_modulus = 5.0e-18
shape = "straight"
angle = 0.0
[tail]
kind = "free"
[head]
kind = "free"
[hydrodynamics]
nonlocal = true
[run]
t_end = 0.02
stop = "t_end"
[numerics]
nodes = 64
dt = 1.0e-3
[output]
every = 0.01
[[threads]]
name = "a"
thread = { head_at = [5.0e-4, 1.5e-6, 0.0] }
[[threads]]
name = "b"
thread = { head_at = [5.0e-4, -1.5e-6, 0.0] }
"""


def eight_threads() -> str:
    """Eight 1 mm threads 0.3 mm apart, at 30 degrees in a shear of 10 1/s."""
    text = PAIR.split("[[threads]]")[0].replace('kind = "extension"', 'kind = "shear"').replace(
        "angle = 0.0", 'angle = "30 deg"')
    for i in range(8):
        text += f'[[threads]]\nname = "t{i}"\nthread = {{ head_at = [5.0e-4, {i * 3e-4!r}, 0.0] }}\n'
    return text


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    path = tmp_path_factory.mktemp("coupling") / "pair.toml"
    path.write_text(PAIR)
    return path


def test_close_pair_solves_its_coupling_at_every_step(pair):
    scene = load_scene(pair, ["contact.enabled=false"])
    ts = ThreadSet(scene)
    krylov = []
    while ts.t < scene.run.t_end * (1 - 1e-12):
        before = ts.clock[KT.C_KRYLOV]
        assert ts.advance(1) == "running", ts.message
        krylov.append(ts.clock[KT.C_KRYLOV] - before)
        for f in ts.threads:
            used, given = f._work.ot_prev, f._work.ot_u
            size = max(float(np.abs(given).max()), 1e-300)
            assert float(np.abs(given - used).max()) <= KI.COUPLING_TOL * size
    # the fixed-point passes alone do not settle it: GMRES does, in a few iterations
    assert max(krylov) > 0 and max(krylov) <= 24


def test_close_pair_and_eight_threads_run_and_report_the_iterations(pair, tmp_path):
    eight = tmp_path / "eight.toml"
    eight.write_text(eight_threads())
    for path in (pair, eight):
        out = tmp_path / path.stem
        assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "completed"
        assert isinstance(summary["gmres_iterations_max"], int)
        assert summary["coupling_solves_per_step"] >= 1.0
    assert json.loads((tmp_path / "pair" / "summary.json").read_text())["gmres_iterations_max"] > 0
