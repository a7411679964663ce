"""Threads acting on each other ([[threads]] with [hydrodynamics], kernels/interactions.py).

* The line of Stokeslets a thread's force density makes, against its closed form on a
  straight segment (the Stokeslet's line integrals, elementary): exact where every segment
  is near the point, second order in the node spacing otherwise.
* Two mirror-image threads stay mirror images (the exchange pairs every target with its
  sources in the right order and with the right sign).
* A neighbour far away changes a thread by a Stokeslet's 1/D: the change halves when
  the distance doubles (within 15 %: the next term is O(L/D)).
* With an effect the pair's step converges at second order in dt (the coupling is
  iterated to convergence within the step, so it is implicit).
* Without an effect the threads do not interact, and a thread without a sphere may feel
  another thread's (a scene where no thread has one is refused:
  tests/bad_scenes/threads_skein_flow_no_sphere.toml).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from filament.cli import main
from filament.kernels import interactions as KI
from filament.multi import ThreadSet
from filament.scene import SceneError, parse_scene

import tomllib

PAIR = """\
name = "pair"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "uniform"
speed = {speed}
direction = [-1.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 1.0e-4
angle = "{angle}"
[head]
kind = "skein"
radius = 50e-6
pinned = true
peel = {{ force_ratio = 0.5, exponent = 0.5, drag = "thread", velocity_scale = 1.0 }}
[run]
t_end = {t_end}
[numerics]
nodes = 16
dt = {dt}
[output]
frames = false
[hydrodynamics]
skein_flow = {skein_flow}
nonlocal = {nonlocal_}
[[threads]]
name = "a"
[[threads]]
name = "b"
thread = {{ head_at = [0.0, {gap}], angle = "{angle_b}" }}
"""


def pair(gap=3e-4, angle="0 deg", angle_b=None, t_end=0.01, dt=1e-4, skein_flow=True,
         nonlocal_=True, single=False, speed=1.0):
    text = PAIR.format(speed=speed, gap=gap, angle=angle, angle_b=angle_b or angle, t_end=t_end, dt=dt,
                       skein_flow=str(skein_flow).lower(), nonlocal_=str(nonlocal_).lower())
    if single:
        text = text[:text.index("[[threads]]")]
    return parse_scene(tomllib.loads(text))


def advance(scene):
    ts = ThreadSet(scene)
    assert ts.advance_to(scene.run.t_end) == "running"
    return ts


# ---------------------------------------------------------------------- the kernel
def _line_closed_form(a, d):
    """int_{-a}^{a} (I + Rh Rh)/|R| ds at distance d on the bisector of a straight segment:
    (tangential, normal) factors of a uniform force density."""
    rho = math.hypot(a, d)
    return 4.0 * math.asinh(a / d) - 2.0 * a / rho, 2.0 * math.asinh(a / d) + 2.0 * a / rho


def _line(N, a, tangential=True):
    pts = np.zeros((N, 3))
    pts[:, 0] = np.linspace(-a, a, N)
    f = np.zeros((N, 3))
    f[:, 0 if tangential else 1] = 1.0
    return pts, f


def _stokeslets(target, pts, f, reg=0.0):
    out = np.zeros((len(target), 3))
    KI.add_line_stokeslets(target, pts, f, reg, 1.0, np.zeros(len(pts)), out)
    return out


@pytest.mark.parametrize("N", [3, 5])
def test_line_of_stokeslets_is_exact_where_every_segment_is_near(N):
    """A uniform force on a straight segment is linear on every segment, and segments within
    NEAR_SEGMENTS lengths of the point are integrated exactly: the closed form to round-off
    at any distance, even 1/1000 of a segment."""
    a = 0.5
    h = 2 * a / (N - 1)
    for d in (1e-3 * h, 0.3 * h, 2.0 * h):
        tang, norm = _line_closed_form(a, d)
        target = np.array([[0.0, d, 0.0]])
        for tangential, expect, comp in ((True, tang, 0), (False, norm, 1)):
            pts, f = _line(N, a, tangential)
            out = _stokeslets(target, pts, f)
            assert out[0, comp] == pytest.approx(expect, rel=1e-11)
            assert abs(out[0, 1 - comp]) <= 1e-11 * expect     # odd in s: no other component


@pytest.mark.parametrize("d", [1e-3, 1e-2])
def test_line_of_stokeslets_close_to_the_line_is_within_its_rules_error(d):
    """A point 1e-3 or 1e-2 of the line's length off it, closer than the node spacing of
    most grids here: the near segments exact, the far ones by Simpson's rule, whose error
    on the ~1/|s| integrand does not fall with the spacing but is set by the exact zone's
    size (measured 1.1-1.8e-6; bound 3e-6)."""
    a = 0.5
    tang, norm = _line_closed_form(a, d)
    target = np.array([[0.0, d, 0.0]])
    for N in (17, 33, 65, 129, 257, 513):
        for tangential, expect, comp in ((True, tang, 0), (False, norm, 1)):
            pts, f = _line(N, a, tangential)
            assert _stokeslets(target, pts, f)[0, comp] == pytest.approx(expect, rel=3e-6)


def test_line_of_stokeslets_converges_at_second_order_far_from_the_line():
    """A point 1.5 line lengths off the segment's end, a force varying as cos: every
    segment is summed by the trapezoidal rule there; second order in the spacing."""
    a = 0.5
    target = np.array([[1.2, 1.5, 0.3]])
    vals = []
    for N in (9, 17, 33, 65, 129, 257):
        pts, _ = _line(N, a)
        f = np.stack([np.cos(3 * pts[:, 0]), np.sin(2 * pts[:, 0]), 0.5 + pts[:, 0] ** 2], axis=1)
        vals.append(_stokeslets(target, pts, f)[0])
    diffs = [float(np.abs(v1 - v0).max()) for v0, v1 in zip(vals[:-1], vals[1:])]
    orders = [math.log2(e0 / e1) for e0, e1 in zip(diffs[:-1], diffs[1:])]
    assert min(orders) > 1.9, orders


# ---------------------------------------------------------------------- the coupling
def test_mirror_image_threads_stay_mirror_images():
    gap = 2.5e-4
    ts = advance(pair(gap=gap, angle="10 deg", angle_b="-10 deg", t_end=0.02))
    a, b = (fil.positions for fil in ts.threads)
    assert not np.allclose(a[:, 1], 0.0)                       # they did move sideways
    scale = np.abs(a).max()
    assert np.abs(a[:, 0] - b[:, 0]).max() <= 1e-10 * scale
    assert np.abs(a[:, 1] - (gap - b[:, 1])).max() <= 1e-10 * scale


def test_the_neighbours_effect_falls_like_one_over_the_distance():
    """Thread a's head tension at t = 10 ms with b at D and 2D (D >> L, R0): b acts through
    its net force (the sphere's Stokeslet and the thread's), whose flow falls as 1/D."""
    from filament.engine import Filament

    alone = Filament(pair(single=True))
    assert alone.advance_to(0.01) == "running"
    T0 = float(alone.end_tensions[1])
    changes = []
    for D in (4e-3, 8e-3, 16e-3):
        ts = advance(pair(gap=D))
        changes.append(float(ts.threads[0].end_tensions[1]) - T0)
    assert all(c < 0.0 for c in changes)           # a neighbour upstream-beside slows the flow
    ratios = [c0 / c1 for c0, c1 in zip(changes[:-1], changes[1:])]
    assert ratios == pytest.approx([2.0, 2.0], rel=0.15), ratios


def test_the_pair_converges_at_second_order_in_dt():
    """Both effects, the skeins 4 R0 apart, in a slow flow (1 cm/s: the threads turn
    towards it over ~10 ms): thread a's tail position at t = 20 ms for dt = 4e-4 ..
    5e-5 s against dt = 2.5e-5 s."""
    tails = []
    for dt in (4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5):
        ts = advance(pair(gap=2e-4, angle="30 deg", angle_b="-30 deg", t_end=0.02, dt=dt,
                          speed=0.01))
        tails.append(ts.threads[0].positions[0].copy())
    errors = [float(np.linalg.norm(x - tails[-1])) for x in tails[:-1]]
    orders = [math.log2(e0 / e1) for e0, e1 in zip(errors[:-2], errors[1:-1])]
    assert min(orders) >= 1.8, (errors, orders)


def test_error_controlled_pair_delivers_its_tolerance():
    """The slow-flow pair of the order test with error control, rtol = 1e-3 .. 1e-5:
    thread a at t = 20 ms (dense output) within 10 rtol of the thread's length of the
    fixed-step run at dt = 2.5e-5 s (docs/accuracy-adaptive.md's bound for one thread;
    measured 0.095, 0.16, 0.23 rtol)."""
    from dataclasses import replace

    def scene(dt):
        return pair(gap=2e-4, angle="30 deg", angle_b="-30 deg", t_end=0.02, dt=dt, speed=0.01)

    ref = advance(scene(2.5e-5)).threads[0].positions
    for rtol in (1e-3, 1e-4, 1e-5):
        sc = scene(1e-5)
        ts = ThreadSet(replace(sc, numerics=replace(sc.numerics, rtol=rtol)))
        assert ts.advance_to(0.02) == "running"
        err = np.abs(ts.threads[0].at(0.02).positions - ref).max() / 1e-4
        assert err <= 10 * rtol, (rtol, err)


# ---------------------------------------------------------------------- the scene
def test_without_effects_the_threads_do_not_interact():
    from filament.engine import Filament

    ts = advance(pair(gap=2e-4, skein_flow=False, nonlocal_=False))
    assert not ts.interacting
    alone = Filament(pair(single=True, skein_flow=False, nonlocal_=False))
    alone.advance_to(0.01)
    assert np.array_equal(ts.threads[0].positions, alone.positions)


def test_a_thread_without_a_sphere_feels_the_others():
    text = PAIR.format(speed=1.0, gap=2e-4, angle="0 deg", angle_b="0 deg", t_end=0.005, dt=1e-4,
                       skein_flow="true", nonlocal_="false")
    text = text.replace('thread = { head_at = [0.0, 0.0002], angle = "0 deg" }',
                        'thread = { head_at = [0.0, 0.0002], angle = "0 deg" }\nhead = { kind = "pinned" }')
    text = text.replace("[run]\n", "[run]\nstop = \"t_end\"\n")
    scene = parse_scene(tomllib.loads(text))
    assert not scene.threads[1].head.has_sphere
    ts = advance(scene)
    alone = advance(parse_scene(tomllib.loads(text.replace("skein_flow = true", "skein_flow = false"))))
    # thread b (held at its head, no sphere) is turned by a's sphere flow, not by its own
    assert np.abs(ts.threads[1].positions - alone.threads[1].positions).max() > 1e-7


def test_neighbour_study_writes_its_table_and_refuses_an_existing_folder(tmp_path, capsys):
    import csv

    bundled = Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "pinned_skein.toml"
    out = tmp_path / "pair"
    argv = ["research", "neighbours", str(bundled), "--out", str(out), "--separations", "6,20",
            "--variants", "local,skein_flow", "--set", "run.t_end=0.004", "--t-end-factor", "1",
            "--quiet"]
    assert main(argv) == 0
    rows = list(csv.DictReader(open(out / "neighbours.csv")))
    assert [(r["variant"], r["d_over_R0"]) for r in rows] == [
        ("local", "6.0"), ("local", "20.0"), ("skein_flow", "6.0"), ("skein_flow", "20.0")]
    assert all(r["status"] == "reached run.t_end" for r in rows)
    assert rows[0]["solves_per_step"] == "" and float(rows[2]["solves_per_step"]) >= 1.0
    assert (out / "neighbours.png").stat().st_size > 0 and (out / "skein_flow" / "d6").is_dir()
    capsys.readouterr()
    assert main(argv) == 2
    assert "already holds results" in capsys.readouterr().err
    assert main(argv + ["--force"]) == 0
    capsys.readouterr()
    assert main(["research", "neighbours", str(bundled), "--out", str(out), "--separations", "2",
                 "--force", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --separations ")


def test_resume_of_interacting_threads_continues_as_the_run_went_on(tmp_path):
    """Checkpoints carry each thread's sphere records (the other threads' next step
    extrapolates them): a run cut after its checkpoint at 5 ms continues with --resume to
    the same history and results."""
    import json
    import shutil

    text = PAIR.format(speed=1.0, gap=3e-4, angle="10 deg", angle_b="-10 deg", t_end=0.01,
                       dt=1e-4, skein_flow="true", nonlocal_="true")
    scene = tmp_path / "pair.toml"
    scene.write_text(text)
    full = tmp_path / "full"
    sets = ["--set", "numerics.checkpoint_every=0.005", "--set", "output.history_every=0.001"]
    assert main(["run", str(scene), "--out", str(full), "--quiet", *sets]) == 0
    cut = tmp_path / "cut"
    shutil.copytree(full, cut)
    (cut / "summary.json").unlink()
    checkpoints = sorted((cut / "checkpoints").glob("*.npz"))
    assert len(checkpoints) == 2
    checkpoints[-1].unlink()
    assert main(["run", str(scene), "--out", str(cut), "--quiet", "--resume", *sets]) == 0
    assert (cut / "history.csv").read_text() == (full / "history.csv").read_text()
    a, b = (json.loads((d / "summary.json").read_text())["threads"] for d in (full, cut))
    assert a == b
