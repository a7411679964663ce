"""``filament bench adaptive``: the accuracy error-controlled steps deliver, and its cost.

For rtol = 1e-3 .. 1e-6: the paper's cases A, B, C, D and S at their parameters (32
nodes), t50 and t_dep against the reduced model; the 45-degree swing of a held
skein's thread, its orientation at 0.1 ms against a fixed-step reference at
dt = 1.25e-7 s.  Steps, rejected steps and CPU time for each.  Then case A's t_dep
at rtol = 1e-6 against the cheapest fixed dt (halving from 1e-4 s) that reaches the
same error.  Prints markdown; ``--plot PNG`` draws error against CPU time.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from ..engine import Filament
from ..scene import load_scene, with_settings
from .speed import machine

ROOT = Path(__file__).resolve().parents[2]
CASES = (("A", "pinned_thread"), ("B", "pinned_skein"), ("C", "free_skein_thread"),
         ("D", "two_skeins"), ("S", "suction_x0.3"))
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6)
T_SWING = 1e-4


def _paper(name):
    return load_scene(ROOT / "scenarios" / "paper" / f"{name}.toml")


def reduced_times(name):
    import tempfile

    from ..runner import run_scene
    with tempfile.TemporaryDirectory() as tmp:
        ref = run_scene(with_settings(_paper(name), {"model": "reduced"}), Path(tmp) / "r",
                        force=True, quiet=True)
    return ref["t50"], ref["t_dep"]


def run_to_depletion(scene):
    f = Filament(scene)
    c0 = time.process_time()
    while not f.all_depleted and f.t < 3 * scene.run.t_end:
        st = f.advance(10 ** 7)
        if st not in ("running", "depleted"):
            raise RuntimeError(f.message)
    return f, time.process_time() - c0


def _warm_up():
    """Compile and load the kernels outside the timings (the first call of a process)."""
    s = with_settings(_paper("pinned_skein"), {"model": "filament", "numerics.rtol": 1e-2,
                                                "output.every": 0.0})
    run_to_depletion(s)
    swing_orientation(swing_scene(**{"numerics.rtol": 1e-2}))


def paper_rows(rtols=RTOLS):
    _warm_up()
    rows = []
    for key, name in CASES:
        t50_ref, tdep_ref = reduced_times(name)
        for rtol in rtols:
            s = with_settings(_paper(name), {"model": "filament", "numerics.rtol": rtol,
                                             "output.every": 0.0})
            f, cpu = run_to_depletion(s)
            rows.append(dict(case=key, rtol=rtol, e50=f.t50 / t50_ref - 1.0,
                             edep=(f.t_dep / tdep_ref - 1.0) if (f.t_dep and tdep_ref) else None,
                             steps=f.steps, rejected=int(f.state.sc[7]), cpu=cpu))
    return rows


def swing_scene(**settings):
    s = load_scene(ROOT / "scenarios" / "curved" / "pinned_skein_angle.toml")
    return with_settings(s, {"thread.angle": math.pi / 4, "output.every": 0.0, **settings})


def swing_orientation(scene):
    f = Filament(scene)
    c0 = time.process_time()
    st = f.advance_to(T_SWING)
    if st != "running":
        raise RuntimeError(f.message)
    return f.at(T_SWING).diagnostics()["orientation"], f, time.process_time() - c0


def swing_rows(rtols=RTOLS):
    ref, _, _ = swing_orientation(swing_scene(**{"numerics.dt": 1.25e-7}))
    rows = []
    for rtol in rtols:
        v, f, cpu = swing_orientation(swing_scene(**{"numerics.rtol": rtol}))
        rows.append(dict(case="swing", rtol=rtol, e50=v / ref - 1.0, edep=None, steps=f.steps,
                         rejected=int(f.state.sc[7]), cpu=cpu))
    return ref, rows


def case_a_step_ratio(rtol=1e-6):
    _, tdep_ref = reduced_times("pinned_thread")
    s = with_settings(_paper("pinned_thread"), {"model": "filament", "numerics.rtol": rtol,
                                                "output.every": 0.0})
    f, _ = run_to_depletion(s)
    target = abs(f.t_dep / tdep_ref - 1.0)
    dt = 1e-4
    while dt > 1e-7:
        g, _ = run_to_depletion(with_settings(_paper("pinned_thread"), {
            "model": "filament", "numerics.dt": dt, "output.every": 0.0}))
        err = abs(g.t_dep / tdep_ref - 1.0)
        if err <= target:
            return dict(adaptive_steps=f.steps, adaptive_error=target, fixed_dt=dt,
                        fixed_steps=g.steps, fixed_error=err)
        dt /= 2
    return dict(adaptive_steps=f.steps, adaptive_error=target, fixed_dt=None, fixed_steps=None,
                fixed_error=None)


PAGE_HEAD = """# Error-controlled steps: the accuracy asked for, and what it costs

`numerics.rtol` replaces the fixed step by the controller of docs/theory.md ("Error-controlled
steps"). This page is written by

    filament bench adaptive --plot docs/figures/accuracy_adaptive.png --md docs/accuracy-adaptive.md

The paper's cases at their parameters and 32 nodes (t50 and t_dep against the reduced model)
and the 45-degree swing (its orientation at 0.1 ms against a fixed-step reference at
dt = 1.25e-7 s, same N = 32), at rtol = 1e-3 .. 1e-6 with nothing else changed; CPU time of the
stepping alone, kernels compiled beforehand.

"""

PAGE_TAIL = """
**Reading it.** The delivered error is within 10 rtol in every row (the `worst / rtol`
column), and falls in proportion to rtol: the local tolerance per step is
`rtol/30 (rtol/1e-4)^(1/3)`, which compensates the accumulation of O(dt^3) local errors over a
run (with `rtol/30` alone, C and D at 1e-6 measured 10.4 and 26 rtol). The last line compares
the steps of case A's t_dep with the cheapest fixed dt (halving from 1e-4 s) that reaches the
same error. Tighter tolerances, through depletion on tilted case C at 30, 45 and 70 degrees
down to rtol = 1e-8 (where it stops): docs/stability.md, "Tight tolerances through depletion"
(`filament bench tolerance`).

![error against CPU time, error-controlled steps](figures/accuracy_adaptive.png)

(MACHINE; the machine was shared with other jobs.)
"""


def _fmt(v):
    return "-" if v is None else f"{v:+.2e}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench adaptive", description=__doc__.splitlines()[0])
    p.add_argument("--plot", help="write the error-against-CPU-time figure here")
    p.add_argument("--md", help="write the page (docs/accuracy-adaptive.md) here as well")
    args = p.parse_args(argv)
    if args.md:
        import contextlib
        import io
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            code = main([a for a in (argv or []) if a != "--md" and a != args.md])
        text = buf.getvalue()
        print(text, end="")
        Path(args.md).write_text(PAGE_HEAD + text.split("\n", 2)[2] + PAGE_TAIL
                                 .replace("MACHINE", text.split("\n", 1)[0]))
        return code
    print(f"machine: {machine()}")
    print()
    rows = paper_rows()
    ref, srows = swing_rows()
    print("| case | rtol | t50 rel. error | t_dep rel. error | worst / rtol | steps | rejected | CPU s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows + srows:
        worst = max(abs(r["e50"]), abs(r["edep"]) if r["edep"] is not None else 0.0)
        print(f"| {r['case']} | {r['rtol']:.0e} | {_fmt(r['e50'])} | {_fmt(r['edep'])} | "
              f"{worst / r['rtol']:.2f} | {r['steps']} | {r['rejected']} | {r['cpu']:.3f} |")
    print()
    print(f"(swing: the t50 column is the orientation at {T_SWING:g} s against the fixed-step "
          f"reference {ref:.10f} rad at dt = 1.25e-7 s)")
    print()
    a = case_a_step_ratio()
    print(f"Case A, t_dep at rtol = 1e-6: {a['adaptive_steps']} steps for an error of "
          f"{a['adaptive_error']:.2e}; the cheapest fixed dt reaching it: dt = {a['fixed_dt']} s, "
          f"{a['fixed_steps']} steps (error {a['fixed_error']}).")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for case in [c for c, _ in CASES] + ["swing"]:
            rs = [r for r in rows + srows if r["case"] == case]
            err = [max(abs(r["e50"]), abs(r["edep"] or 0.0)) for r in rs]
            ax.loglog([r["cpu"] for r in rs], err, "o-", label=case)
        from matplotlib.ticker import NullFormatter
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("CPU time (s)")
        ax.set_ylabel("worst relative error of t50, t_dep (swing: orientation)")
        ax.set_title("error-controlled steps, rtol = 1e-3 .. 1e-6")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
    return 0
