"""Steric contact (kernels/contact.py): threads touch and push apart, never through.

The distances here are measured independently of the kernel: each segment sampled at
points at most r/20 apart and the smallest distance between samples taken (the sampling
overestimates the true distance by less than (r/40)^2 / r, far below the tolerance).
The tolerance asserted is the scene's ``contact.tolerance`` (1 % of the contact
distance, its default); without contact the same scenes overlap, so each test can fail.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from filament.cli import main
from filament.multi import ThreadSet
from filament.scene import load_scene

R_THREAD = 1.0e-6
TOL = 0.01

#: two free 100 um threads, parallel, centrelines 3 r apart, squeezed together by a
#: planar extension of 10 1/s for 0.3 s (alone, local drag brings them to 0.15 r)
SQUEEZE = """\
name = "squeezed_pair"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "extension"
rate = 10.0
[thread]
radius = 1.0e-6
length = 1.0e-4
bending_modulus = 0.0
shape = "straight"
angle = 0.0
[tail]
kind = "free"
[head]
kind = "free"
[run]
t_end = 0.3
stop = "t_end"
[numerics]
nodes = 32
dt = 1.0e-3
[output]
every = 0.1
[[threads]]
name = "a"
thread = { head_at = [5.0e-5, 1.5e-6, 0.0] }
[[threads]]
name = "b"
thread = { head_at = [5.0e-5, -1.5e-6, 0.0] }
"""


def samples(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points along each segment of polyline X (3-D) and their arclength."""
    X3 = np.zeros((len(X), 3))
    X3[:, :X.shape[1]] = X
    seg = np.diff(X3, axis=0)
    per = max(2, math.ceil(float(np.linalg.norm(seg, axis=1).max()) / (R_THREAD / 20.0)))
    w = np.linspace(0.0, 1.0, per, endpoint=False)
    pts = (X3[:-1, None, :] + w[None, :, None] * seg[:, None, :]).reshape(-1, 3)
    pts = np.vstack([pts, X3[-1]])
    s0 = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    arc = (s0[:-1, None] + w[None, :] * np.diff(s0)[:, None]).ravel()
    return pts, np.append(arc, s0[-1])


def gap_between(Xa: np.ndarray, Xb: np.ndarray) -> float:
    pa, _ = samples(Xa)
    pb, _ = samples(Xb)
    d, _ = cKDTree(pb).query(pa)
    return float(d.min())


def self_gap(X: np.ndarray, r: float) -> float:
    """The smallest distance between points of one centreline further than 1.1 pi r apart
    along it (nearer points are the same stretch of thread)."""
    p, s = samples(X)
    pairs = cKDTree(p).query_pairs(2.5 * r, output_type="ndarray")
    apart = pairs[np.abs(s[pairs[:, 0]] - s[pairs[:, 1]]) > 1.1 * math.pi * r]
    if len(apart) == 0:
        return math.inf
    return float(np.linalg.norm(p[apart[:, 0]] - p[apart[:, 1]], axis=1).min())


def step_through(path, sets, measure):
    """Run a scene step by step through the Python API; ``measure(ts)`` after every step.
    Returns the ThreadSet and the measurements."""
    scene = load_scene(path, sets)
    ts = ThreadSet(scene)
    out = [measure(ts)]
    while ts.t < scene.run.t_end * (1.0 - 1e-12):
        status = ts.advance(1)
        assert status == "running", ts.message
        out.append(measure(ts))
    return ts, out


@pytest.fixture(scope="module")
def squeeze(tmp_path_factory):
    path = tmp_path_factory.mktemp("contact") / "squeeze.toml"
    path.write_text(SQUEEZE)
    return path


def pair_gap(ts):
    return gap_between(ts.threads[0].X, ts.threads[1].X)


@pytest.mark.parametrize("sets", [[], ["numerics.dt=2.5e-4"], ["hydrodynamics.nonlocal=true"]],
                         ids=["local-dt1e-3", "local-dt2.5e-4", "nonlocal-dt1e-3"])
def test_squeezed_pair_keeps_its_centrelines_two_radii_apart(squeeze, sets):
    ts, gaps = step_through(squeeze, sets, pair_gap)
    assert min(gaps) >= 2.0 * R_THREAD * (1.0 - TOL)
    # they are pressed together, not kept apart by something else: touching at the end
    assert gaps[-1] <= 2.0 * R_THREAD * (1.0 + TOL)
    assert ts.clock[ts_clock("C_CONTACTS")] > 0


def ts_clock(name):
    from filament.kernels import threads as KT
    return getattr(KT, name)


def test_without_contact_the_squeezed_pair_overlaps(squeeze):
    _, gaps = step_through(squeeze, ["contact.enabled=false"], pair_gap)
    assert min(gaps) < R_THREAD


def test_the_final_gap_converges_in_nodes_and_dt(squeeze):
    finals = {}
    for nodes, dt in ((16, 1e-3), (32, 1e-3), (32, 5e-4), (64, 5e-4)):
        ts, gaps = step_through(squeeze, [f"numerics.nodes={nodes}", f"numerics.dt={dt}"], pair_gap)
        finals[nodes, dt] = gaps[-1]
    # every grid leaves the surfaces touching within the tolerance
    for g in finals.values():
        assert 2.0 * R_THREAD * (1.0 - TOL) <= g <= 2.0 * R_THREAD * (1.0 + TOL)


#: one thread crossing over itself: a lemniscate of Gerono (half-width 30 um) in the x-y
#: plane, its two crossings 2.67 r apart in z (z rises along the thread from 0 to 4 r),
#: in the axisymmetric extension G = diag(5, 5, -10) 1/s, which stretches the loop and
#: presses the crossings together (alone they come to 0.36 r by t = 0.2 s)
def crossing_points(r=R_THREAD, a=3.0e-5, n=120):
    theta = np.linspace(0.25 * math.pi, 1.75 * math.pi, n)
    z = 4.0 * r * (theta - theta[0]) / (theta[-1] - theta[0])
    return np.column_stack([a * np.cos(theta), a * np.sin(theta) * np.cos(theta), z])


def crossing_scene(tmp_path, contact: bool):
    pts = ", ".join(f"[{x!r}, {y!r}, {z!r}]" for x, y, z in crossing_points().tolist())
    text = SQUEEZE.split("[[threads]]")[0].replace(
        'shape = "straight"\nangle = 0.0', f'shape = "points"\npoints = [{pts}]').replace(
        'kind = "extension"\nrate = 10.0',
        'kind = "linear"\ngradient = [[5.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, -10.0]]').replace(
        "nodes = 32", "nodes = 96").replace("length = 1.0e-4\n", "").replace(
        "t_end = 0.3", "t_end = 0.2")
    text += f'[contact]\nenabled = {"true" if contact else "false"}\n[[threads]]\nname = "loop"\n'
    path = tmp_path / f"crossing_{contact}.toml"
    path.write_text(text)
    return path


def test_a_thread_does_not_cross_itself(tmp_path):
    _, gaps = step_through(crossing_scene(tmp_path, True), [],
                           lambda ts: self_gap(ts.threads[0].X, R_THREAD))
    assert min(gaps) >= 2.0 * R_THREAD * (1.0 - TOL)
    assert gaps[-1] <= 2.0 * R_THREAD * (1.0 + TOL)   # pressed together at the end
    _, loose = step_through(crossing_scene(tmp_path, False), [],
                            lambda ts: self_gap(ts.threads[0].X, R_THREAD))
    assert min(loose) < R_THREAD   # without contact it passes through itself


#: a free 60 um thread across a slow stream, upstream of a held skein (R0 = 20 um) whose
#: thread trails downstream: the stream presses the free thread against the sphere
PRESSED = """\
name = "pressed"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "uniform"
speed = 1.0e-3
direction = [-1.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 2.0e-5
bending_modulus = 1.0e-18
[tail]
kind = "free"
[head]
kind = "skein"
radius = 20e-6
pinned = true
peel = { force_ratio = 0.5, exponent = 0.5, drag = "thread", velocity_scale = 1.0e-3 }
[run]
t_end = 0.15
stop = "t_end"
[numerics]
nodes = 32
dt = 1.0e-3
[output]
every = 0.05
[[threads]]
name = "held"
thread = { head_at = [0.0, 0.0, 0.0] }
[[threads]]
name = "pressed"
thread = { length = 6.0e-5, angle = "90 deg", head_at = [8.0e-5, 3.0e-5, 0.0] }
head = { kind = "free" }
"""


def sphere_gap(ts):
    held, free = ts.threads
    c = held.sphere_centre(1)
    R = held.skein_radius(1)
    p, _ = samples(free.X)
    return float(np.linalg.norm(p - c[:p.shape[1]], axis=1).min()) - R


def test_a_thread_pressed_against_a_held_skein_stays_outside_it(tmp_path):
    path = tmp_path / "pressed.toml"
    path.write_text(PRESSED)
    ts, gaps = step_through(path, [], sphere_gap)
    assert min(gaps) >= R_THREAD * (1.0 - TOL) - TOL * 20e-6
    assert gaps[-1] <= R_THREAD + TOL * 21e-6   # pressed on it at the end
    _, loose = step_through(path, ["contact.enabled=false"], sphere_gap)
    assert min(loose) < 0.0   # without contact it passes into the sphere


FAR = SQUEEZE.replace("5.0e-5, 1.5e-6", "5.0e-5, 4.0e-4").replace("5.0e-5, -1.5e-6", "5.0e-5, -4.0e-4") \
    .replace('kind = "extension"\nrate = 10.0', 'kind = "shear"\nrate = 20.0')


def test_threads_that_never_meet_are_bit_identical_with_contact_on_and_off(tmp_path):
    path = tmp_path / "far.toml"
    path.write_text(FAR)
    on, _ = step_through(path, [], lambda ts: None)
    off, _ = step_through(path, ["contact.enabled=false"], lambda ts: None)
    assert on.contact and not off.contact
    for a, b in zip(on.threads, off.threads):
        assert np.array_equal(a.X, b.X)
        assert np.array_equal(a.tension, b.tension)


def test_records_carry_the_contacts(squeeze, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(squeeze), "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "contact" in summary["effects"]
    assert summary["contacts_max"] > 0
    assert -TOL * 2 * R_THREAD <= summary["min_gap"] <= TOL * 2 * R_THREAD
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert "contacts" in header and "min_gap" in header
    import pyvista as pv

    frame = pv.read(sorted((out / "frames").glob("*.vtm"))[-1])
    block = frame["a"]["thread"]
    force = np.asarray(block.point_data["contact_force"])
    assert force.shape[1] == 3 and np.abs(force).max() > 0.0


@pytest.mark.parametrize("setting, field", [
    ("contact.tolerance=0", "contact.tolerance"),
    ("contact.tolerance=-0.1", "contact.tolerance"),
    ("contact.tolerance=0.9", "contact.tolerance"),
    ("contact.enabled=1", "contact.enabled"),
])
def test_bad_contact_settings_are_refused_in_one_line(squeeze, tmp_path, capsys, setting, field):
    out = tmp_path / "bad"
    assert main(["run", str(squeeze), "--out", str(out), "--set", setting]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]
    assert not out.exists()


def test_contact_on_a_single_thread_scene_asks_for_threads(tmp_path, capsys):
    text = SQUEEZE.split("[[threads]]")[0] + "[contact]\nenabled = true\n"
    path = tmp_path / "one.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact.enabled" in err[0] and "[[threads]]" in err[0]


def test_threads_that_start_inside_each_other_are_refused(tmp_path, capsys):
    path = tmp_path / "inside.toml"
    path.write_text(SQUEEZE.replace("5.0e-5, -1.5e-6", "5.0e-5, 0.5e-6"))
    out = tmp_path / "inside"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "threads[1]" in err[0]


def test_the_bundled_network_runs_with_its_contacts_and_renders(tmp_path):
    """scenarios/network/stagnation_100.toml (100 skeins at a corner of the cellular
    flow), its first 20 ms: the compressing axis brings skeins and threads into contact
    from t ~ 8 ms; no pair overlaps beyond the tolerance of its contact distance (the
    skeins' 60 um); the render draws it."""
    from pathlib import Path

    scene = Path(__file__).resolve().parents[1] / "scenarios" / "network" / "stagnation_100.toml"
    out = tmp_path / "net"
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--set", "run.t_end=0.02",
                 "--set", "output.every=0.01"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["thread_count"] == 100 and summary["status"] == "completed"
    assert summary["contacts_max"] >= 10
    assert summary["min_gap"] >= -TOL * 60e-6
    assert main(["render", str(out), "--times", "0.02", "--out", str(tmp_path / "png"),
                 "--quiet"]) == 0
    assert len(list((tmp_path / "png").glob("*.png"))) == 1
