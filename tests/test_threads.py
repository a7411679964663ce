"""Several threads in one scene ([[threads]]): one compiled step for all.

A two-thread run equals the two single-thread runs bit for bit with fixed steps
(each thread takes the same grid steps as alone); with error control the step is
shared, so the runs agree within the tolerance: docs/accuracy-adaptive.md measures the
delivered error of t50 and t_dep within 10 rtol of the converged values, so two such
runs differ by at most 20 rtol.  The frames hold one named block per thread, the
history a thread column, the summary each thread's results.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from filament.cli import main
from filament.scene import SceneError, load_scene

BASE = """\
name = "{name}"
model = "filament"
[fluid]
viscosity = 1.0e-3
[flow]
kind = "uniform"
speed = 1.0
direction = [-1.0, 0.0, 0.0]
[thread]
radius = 1.0e-6
length = 1.0e-4
[head]
kind = "skein"
radius = 50e-6
pinned = true
peel = {{ force_ratio = 0.5, exponent = 0.5, drag = "thread", velocity_scale = 1.0 }}
[run]
t_end = 0.3
[numerics]
nodes = 16
dt = 5.0e-4
[output]
every = 0.01
[contact]
enabled = false
"""
#: (without contact: thread b's released thread runs into a's skein at t ~ 0.03 s, which
#: the single runs cannot show)
#: thread b: its skein smaller (it depletes first, at about 0.14 s against 0.23 s) and
#: 0.5 mm downstream of a
THREADS = """
[[threads]]
name = "a"
[[threads]]
name = "b"
thread = { head_at = [5e-4, 0.0] }
head = { radius = 40e-6 }
"""
SINGLE_B = ["head.radius=40e-6", "thread.head_at=[5e-4, 0.0]"]


def run(tmp_path: Path, label: str, text: str, *sets: str, code: int = 0) -> Path:
    scene = tmp_path / f"{label}.toml"
    scene.write_text(text)
    out = tmp_path / label
    argv = ["run", str(scene), "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == code
    return out


def history(out: Path) -> tuple[list[str], list[list[str]]]:
    with open(out / "history.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def thread_rows(out: Path, name: str) -> list[list[str]]:
    header, rows = history(out)
    assert header[0] == "thread"
    return [r[1:] for r in rows if r[0] == name]


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def fixed_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fixed")
    multi = run(tmp, "multi", BASE.format(name="two") + THREADS)
    a = run(tmp, "a", BASE.format(name="a"))
    b = run(tmp, "b", BASE.format(name="b"), *SINGLE_B)
    return multi, a, b


def test_fixed_steps_equal_the_single_runs_bit_for_bit(fixed_runs):
    multi, a, b = fixed_runs
    header_m, _ = history(multi)
    header_a, rows_a = history(a)
    assert header_m[1:] == header_a
    assert thread_rows(multi, "a") == rows_a
    assert thread_rows(multi, "b") == history(b)[1]
    per = summary(multi)["threads"]
    for name, single in (("a", a), ("b", b)):
        s = summary(single)
        for key in ("t50", "t_dep", "L_final", "max_length_error", "steps", "t_final"):
            assert per[name][key] == s[key], (name, key)
        assert per[name]["depleted"] and per[name]["status"] == "completed"


def test_summary_reports_every_thread_and_the_run(fixed_runs):
    multi, a, b = fixed_runs
    s = summary(multi)
    per = s["threads"]
    assert list(per) == ["a", "b"] and s["thread_count"] == 2
    assert per["b"]["t_dep"] < per["a"]["t_dep"]
    # the run's t_dep and t50: when the last thread got there; lengths summed
    assert s["t_dep"] == per["a"]["t_dep"] and s["t50"] == max(p["t50"] for p in per.values())
    assert s["L_final"] == pytest.approx(per["a"]["L_final"] + per["b"]["L_final"], rel=1e-15)
    assert s["max_length_error"] == max(p["max_length_error"] for p in per.values())
    assert [(e["thread"], e["end"]) for e in s["events"]] == [("b", "head"), ("a", "head")]
    # one clock: the run's steps are those of the thread that went on longest
    assert s["steps"] == max(p["steps"] for p in per.values()) == summary(a)["steps"]
    assert s["stop_reason"] == "all skeins depleted"


def test_a_depleted_thread_stays_finished_while_the_other_goes_on(fixed_runs):
    multi, a, b = fixed_runs
    import pyvista as pv

    t_b = summary(multi)["threads"]["b"]["t_final"]
    rows_b = thread_rows(multi, "b")
    assert float(rows_b[-1][0]) == t_b            # no row of b after it finished
    assert float(thread_rows(multi, "a")[-1][0]) > t_b + 0.05
    reader = pv.get_reader(str(multi / "frames.pvd"))
    times = np.asarray(reader.time_values)
    after = [i for i, t in enumerate(times) if t > t_b]
    assert len(after) >= 5
    last_single_b = pv.read(sorted((b / "frames").glob("thread_*.vtp"))[-1]).points
    a_points = []
    for i in after:
        frame = pv.read(multi / "frames" / f"frame_{i:06d}.vtm")
        # b frozen in its last state (bit for bit its single run's last frame); a moves on
        assert np.array_equal(frame["b"]["thread"].points, last_single_b)
        assert frame["b"]["thread"].field_data["thread_t"][0] == t_b
        a_points.append(np.asarray(frame["a"]["thread"].points))
    assert not np.array_equal(a_points[0], a_points[-1])


def test_frames_hold_one_named_block_per_thread(fixed_runs):
    multi, _, _ = fixed_runs
    import pyvista as pv

    from filament.output.vtk import read_pvd

    entries = read_pvd(multi / "frames.pvd")
    assert len(entries) == len(list((multi / "frames").glob("frame_*.vtm")))
    mesh = pv.read(multi / entries[3]["file"])
    assert mesh.keys() == ["a", "b"]
    for name in ("a", "b"):
        assert mesh[name].keys() == ["thread", "skeins", "spheres"]
        assert mesh[name]["thread"].n_points == 16
        assert "tension" in mesh[name]["thread"].point_data
    # the two heads are 0.5 mm apart, as the scene puts them
    heads = [np.asarray(mesh[n]["skeins"].points[0]) for n in ("a", "b")]
    assert heads[1][0] - heads[0][0] == pytest.approx(5e-4, rel=1e-12)
    # the time series of pyvista's own reader: the blocks by name at every time
    series = pv.read(multi / "frames.pvd")
    assert series[0].keys() == ["a", "b"]


def test_one_thread_of_threads_is_the_plain_scene_with_error_control(tmp_path):
    """The shared controller on one thread is the single thread's controller, bit for bit."""
    sets = ("numerics.rtol=1e-4", "numerics.dt=1e-6")
    one = run(tmp_path, "one", BASE.format(name="one") + '\n[[threads]]\nname = "a"\n', *sets)
    plain = run(tmp_path, "plain", BASE.format(name="plain"), *sets)
    assert thread_rows(one, "a") == history(plain)[1]
    s_one, s_plain = summary(one), summary(plain)
    for key in ("rejected_steps", "dt_min", "dt_max", "steps", "t_dep", "t50"):
        assert s_one[key] == s_plain[key], key


def test_error_control_shares_the_step_within_the_tolerance(tmp_path):
    rtol = 1e-4
    sets = (f"numerics.rtol={rtol}", "numerics.dt=1e-6")
    multi = run(tmp_path, "multi", BASE.format(name="two") + THREADS, *sets)
    a = run(tmp_path, "a", BASE.format(name="a"), *sets)
    b = run(tmp_path, "b", BASE.format(name="b"), *SINGLE_B, *sets)
    per = summary(multi)["threads"]
    for name, single in (("a", a), ("b", b)):
        s = summary(single)
        for key in ("t50", "t_dep"):
            assert abs(per[name][key] - s[key]) <= 20 * rtol * s[key], (name, key)
    # one clock: every row of a running thread at the same times
    ta = [r[0] for r in thread_rows(multi, "a")]
    tb = [r[0] for r in thread_rows(multi, "b")]
    assert tb[:-1] == ta[:len(tb) - 1]


def test_a_failing_thread_stops_the_run_naming_it(tmp_path, capsys):
    # thread b across the flow: with dt = 0.5 ms (five times L/U) its free tail swings
    # further than a segment in the first step, which the step refuses (its segments would
    # be off their length by more than 1e-3: status unresolved, exit 1)
    text = BASE.format(name="fail") + THREADS.replace("head_at = [5e-4, 0.0]",
                                                      'head_at = [5e-4, 0.0], angle = "90 deg"')
    out = run(tmp_path, "fail", text, code=1)
    err = capsys.readouterr().err
    assert "thread 'b' (threads[1])" in err and "numerics.dt <=" in err
    s = summary(out)
    assert s["status"] == "unresolved" and s["threads"]["b"]["status"] == "unresolved"
    assert s["threads"]["a"]["status"] == "completed"


def test_the_thread_count_does_not_compile_again(tmp_path):
    from filament.kernels import threads as KT

    run(tmp_path, "two", BASE.format(name="two") + THREADS, "run.t_end=0.01")
    before = len(KT.advance_threads.signatures)
    three = THREADS + '[[threads]]\nname = "c"\nthread = { head_at = [1e-3, 0.0] }\n'
    run(tmp_path, "three", BASE.format(name="three") + three, "run.t_end=0.01")
    assert len(KT.advance_threads.signatures) == before == 1


def test_entries_lay_their_keys_over_the_top_level_tables(tmp_path):
    text = BASE.format(name="merge") + THREADS + """
[[threads]]
name = "c"
head = { kind = "free" }
tail = { kind = "bead", radius = 20e-6 }
[[threads]]
name = "d"
head = { peel = { coefficient = 1e-6 } }
"""
    p = tmp_path / "merge.toml"
    p.write_text(text.replace("t_end = 0.3", 't_end = 0.3\nstop = "t_end"'))
    scene = load_scene(p)
    a, b, c, d = scene.threads
    assert (a.head.radius, b.head.radius) == (50e-6, 40e-6) and b.thread.head_at[0] == 5e-4
    assert b.thread.radius == a.thread.radius == 1e-6
    # a free head inherits no radius or peel law; a bead tail its own radius
    assert c.head.kind == "free" and c.head.peel is None and c.tail.radius == 20e-6
    # a peel law given by coefficient replaces the one given by force ratio
    assert d.head.peel.coefficient == 1e-6 and d.head.peel.force_ratio is None
    assert d.head.peel.exponent == 0.5
    assert scene.thread_scene(1).head == b.head and scene.thread_scene(1).threads == ()


def test_refusals_name_the_thread(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(BASE.format(name="bad") + THREADS)
    with pytest.raises(SceneError) as info:
        load_scene(p, ["numerics.nodes=7"])
    assert info.value.field == "numerics.nodes"
    p.write_text(BASE.format(name="bad") + THREADS.replace("radius = 40e-6", "radius = -1"))
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert info.value.field == "threads[1].head.radius"
    assert math.isfinite(load_scene(ok_scene(tmp_path)).threads[0].head.radius)


def ok_scene(tmp_path):
    p = tmp_path / "ok.toml"
    p.write_text(BASE.format(name="ok") + THREADS)
    return p


def test_load_run_reads_the_threads(fixed_runs):
    import filament

    multi, _, b = fixed_runs
    run = filament.load_run(multi)
    assert run.threads == ["a", "b"]
    assert set(run.history["thread"]) == {"a", "b"}
    hb = run.thread_history("b")
    single = filament.load_run(b)
    for column in ("t", "L", "head_R"):
        np.testing.assert_array_equal(hb[column], single.history[column])
    frame = run.frames[-1]
    assert frame.keys() == ["a", "b"]
    # b's skein is gone (an empty spheres block), a's last frame is its depletion
    assert frame["b"].keys() == ["thread", "skeins", "spheres"] and frame["b"]["spheres"].n_points == 0
    np.testing.assert_array_equal(frame["b"]["thread"].points, single.frames[-1]["thread"].points)
    with pytest.raises(KeyError, match="no thread 'c'"):
        run.thread_history("c")


def test_bundled_example_runs_and_renders_every_thread(tmp_path):
    """scenarios/multi/skein_comb.toml: five held skeins 1 cm apart; the render of an
    early frame shows five separate threads (bands of coloured pixels)."""
    from PIL import Image

    repo = Path(__file__).resolve().parents[1]
    out = tmp_path / "comb"
    assert main(["run", str(repo / "scenarios" / "multi" / "skein_comb.toml"), "--out", str(out),
                 "--quiet", "--set", "run.t_end=0.05"]) == 0
    per = summary(out)["threads"]
    assert list(per) == ["R50", "R45", "R40", "R35", "R30"]
    # the peel law of case B (drag = "thread") does not depend on R0: every skein releases
    # at the same rate until it runs out; a smaller one stores less, (4/3) R0^3 / r^2
    lengths = [per[n]["L_final"] for n in per]
    assert max(lengths) - min(lengths) <= 1e-9 * max(lengths)
    stored = [per[n]["Lmax"] - 1e-4 for n in per]
    assert stored == pytest.approx([4 / 3 * (r * 1e-6) ** 3 / 1e-12 for r in (50, 45, 40, 35, 30)],
                                   rel=1e-12)
    assert main(["render", str(out), "--every", "10", "--quiet", "--no-zoom"]) == 0
    img = np.asarray(Image.open(out / "render" / "frame_0001.png").convert("RGB"), float)
    coloured = (img.max(axis=2) - img.min(axis=2)) > 60      # the tubes, not grey text
    # above the scale bar, left of the legend of the names
    rows = coloured[:int(0.9 * img.shape[0]), :int(0.85 * img.shape[1])].any(axis=1)
    bands = int(np.count_nonzero(rows[1:] & ~rows[:-1]) + rows[0])
    assert bands == 5


@pytest.mark.parametrize("sets", [(), ("numerics.rtol=1e-4", "numerics.dt=1e-6")],
                         ids=["fixed", "adaptive"])
def test_resume_continues_as_the_run_went_on(tmp_path, sets):
    """A run stopped after its checkpoint at t = 0.12 s (both threads running; b depletes at
    0.14 s) continues with --resume to the same history, frames and results."""
    import shutil

    sets = ("numerics.checkpoint_every=0.12", *sets)
    full = run(tmp_path, "full", BASE.format(name="two") + THREADS, *sets)
    cut = tmp_path / "cut"
    shutil.copytree(full, cut)
    (cut / "summary.json").unlink()
    checkpoints = sorted((cut / "checkpoints").glob("*.npz"))
    assert len(checkpoints) == 2
    checkpoints[-1].unlink()      # the run "stopped" after its checkpoint at t = 0.12 s
    argv = ["run", str(tmp_path / "full.toml"), "--out", str(cut), "--quiet", "--resume"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 0
    assert history(cut) == history(full)
    assert (cut / "frames.pvd").read_text() == (full / "frames.pvd").read_text()
    last = sorted((full / "frames").glob("frame_*.vtm"))[-1].name
    assert (cut / "frames" / last).read_bytes() == (full / "frames" / last).read_bytes()
    for name in ("a", "b"):
        files = sorted(p.name for p in (full / "frames" / name).iterdir())
        assert sorted(p.name for p in (cut / "frames" / name).iterdir()) == files
        assert (cut / "frames" / name / files[-1]).read_bytes() == \
            (full / "frames" / name / files[-1]).read_bytes()
    per_cut, per_full = summary(cut)["threads"], summary(full)["threads"]
    for name in ("a", "b"):
        for key in ("t50", "t_dep", "L_final", "steps", "t_final", "max_length_error"):
            assert per_cut[name][key] == per_full[name][key], (name, key)
    assert summary(cut)["resumed"]
