"""``filament bench accuracy``: what accuracy costs in time (work-precision).

Two studies, each over nodes N and time step dt, for both integrators (bdf1:
backward Euler, first order; bdf2: SBDF2, second order):

(a) an aligned peeling case against the reduced model: the pinned skein in the
    suction flow (case S, x* = 0.3), error of t50 and t_dep against the reduced
    model's quadrature (1e-10);
(b) a curved scene with bending and a skein against a fine reference: the held
    skein of scenarios/curved/pinned_skein_angle.toml with its thread starting at 45
    degrees to a 1 m/s flow, which swings into the flow in ~0.1 ms bending into a hook
    (E = 5e-18 N m^2); error of the thread's orientation and maximum curvature at
    t = 0.1 ms against N = 256, dt = dt_min / 10 with bdf2.

Writes ``docs/accuracy.md`` (tables, observed orders, the settings to pick for 1 %,
0.1 % and 0.01 %) and ``docs/figures/accuracy_work_precision.png``.  Times are
process CPU time of the stepping alone (numba compiled beforehand).
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from ..engine import Filament
from ..scene import load_scene, with_settings
from ..kernels.layout import D_LENERR
from .speed import machine

ROOT = Path(__file__).resolve().parents[2]


def run_aligned(nodes, dt, integrator):
    scene = load_scene(ROOT / "scenarios" / "paper" / "suction_x0.3.toml")
    s = with_settings(scene, {"model": "filament", "numerics.nodes": nodes, "numerics.dt": dt,
                              "numerics.integrator": integrator, "output.every": 0.0})
    f = Filament(s)
    f.advance(1)
    c0 = time.process_time()
    while not f.all_depleted:
        st = f.advance(1_000_000)
        if st not in ("running", "depleted"):
            raise RuntimeError(f.message)
    return {"t50": f.t50, "t_dep": f.t_dep, "cpu_s": time.process_time() - c0, "steps": f.steps,
            "length_error": f.max_length_error}


T_SWING = 1e-4


ADAPTIVE_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6)


def run_adaptive_aligned(rtol, nodes=32):
    """Case S with error-controlled steps (numerics.rtol), as :func:`run_aligned`."""
    scene = load_scene(ROOT / "scenarios" / "paper" / "suction_x0.3.toml")
    s = with_settings(scene, {"model": "filament", "numerics.nodes": nodes, "numerics.rtol": rtol,
                              "output.every": 0.0})
    f = Filament(s)
    c0 = time.process_time()
    while not f.all_depleted:
        st = f.advance(1_000_000)
        if st not in ("running", "depleted"):
            raise RuntimeError(f.message)
    return {"t50": f.t50, "t_dep": f.t_dep, "cpu_s": time.process_time() - c0, "steps": f.steps,
            "rtol": rtol, "nodes": nodes}


def run_adaptive_curved(rtol, nodes=32):
    """The swing with error-controlled steps; the orientation at 0.1 ms by dense output."""
    scene = load_scene(ROOT / "scenarios" / "curved" / "pinned_skein_angle.toml")
    s = with_settings(scene, {"numerics.nodes": nodes, "numerics.rtol": rtol,
                              "output.every": 0.0, "thread.angle": math.pi / 4})
    f = Filament(s)
    c0 = time.process_time()
    if f.advance_to(T_SWING) != "running":
        raise RuntimeError(f.message)
    d = f.at(T_SWING).diagnostics()
    return {"orientation": d["orientation"], "cpu_s": time.process_time() - c0, "steps": f.steps,
            "rtol": rtol, "nodes": nodes}


def run_curved(nodes, dt, integrator):
    """Held skein in a uniform flow, thread starting at 45 degrees: it swings into the
    flow in ~L0/U = 0.1 ms and bends into a hook on the way (scenarios/curved/
    pinned_skein_angle.toml).  Shape observables at t = 0.1 ms."""
    scene = load_scene(ROOT / "scenarios" / "curved" / "pinned_skein_angle.toml")
    s = with_settings(scene, {"numerics.nodes": nodes, "numerics.dt": dt,
                              "numerics.integrator": integrator, "output.every": 0.0,
                              "thread.angle": math.pi / 4})
    f = Filament(s)
    f.advance(1)
    c0 = time.process_time()
    if f.advance(int(round(T_SWING / dt)) - f.steps) != "running":
        raise RuntimeError(f.message)
    d = f.diagnostics()
    return {"orientation": d["orientation"], "curvature": d["max_curvature"],
            "cpu_s": time.process_time() - c0, "steps": f.steps,
            "length_error": f.max_length_error, "final_length_error": float(f.diag[D_LENERR])}


def _orders(errs):
    e = np.abs(np.asarray(errs, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log2(e[:-1] / e[1:])


def study(kind, nodes_list, dts, integrators, progress=True):
    runner = run_aligned if kind == "aligned" else run_curved
    rows = []
    for integ in integrators:
        for n in nodes_list:
            for dt in dts:
                r = runner(n, dt, integ)
                r.update(nodes=n, dt=dt, integrator=integ)
                rows.append(r)
                if progress:
                    print(f"  {kind}: {integ} N={n} dt={dt:.3g} cpu={r['cpu_s']:.3f}s", flush=True)
    return rows


def _fmt(v):
    return "-" if v is None or not np.isfinite(v) else f"{v:.2e}"


def _cheapest(rows, key, target):
    ok = [r for r in rows if r[key] is not None and abs(r[key]) <= target]
    return min(ok, key=lambda r: r["cpu_s"]) if ok else None


def write_report(aligned, ref_aligned, curved, ref_curved, out_md: Path, out_png: Path,
                 command: str, adaptive=None):
    for r in (adaptive[0] if adaptive else []):
        r["err_t50"] = r["t50"] / ref_aligned["t50"] - 1.0
    for r in (adaptive[1] if adaptive else []):
        r["err_orient"] = (r["orientation"] - ref_curved["orientation"]) / abs(ref_curved["orientation"])
    for r in aligned:
        r["err_t50"] = r["t50"] / ref_aligned["t50"] - 1.0
        r["err_tdep"] = r["t_dep"] / ref_aligned["t_dep"] - 1.0
    for r in curved:
        r["err_orient"] = (r["orientation"] - ref_curved["orientation"]) / abs(ref_curved["orientation"])
        r["err_curv"] = r["curvature"] / ref_curved["curvature"] - 1.0
    _plot(aligned, curved, out_png, adaptive)
    L = []
    L.append("# What accuracy costs in time (work-precision)")
    L.append("")
    L.append(f"Regenerate this page and its figure with `{command}`")
    L.append(f"(machine: {machine()}; CPU time of the stepping alone, numba compiled beforehand).")
    L.append("")
    L.append("Integrators: `bdf2` (default) is the linearly implicit SBDF2 scheme of docs/theory.md "
             "(positions and segment tensions in one solve per step), second order in time; `bdf1` is "
             "the same coupled step with backward Euler, first order. Space: second-order finite "
             "differences on N nodes. The last column is the run's largest relative segment-length "
             "error (`max_length_error`).")
    L.append("")
    L.append("![work-precision](figures/accuracy_work_precision.png)")
    L.append("")
    for title, rows, keys, ref in (
            ("(a) Aligned peeling against the reduced model: case S (suction, x* = 0.3)", aligned,
             [("err_t50", "t50"), ("err_tdep", "t_dep")],
             f"reduced model (quadrature): t50 = {ref_aligned['t50']:.9g} s, t_dep = {ref_aligned['t_dep']:.9g} s"),
            ("(b) Curved with bending and a held skein: the 45-degree swing, against N = 256 bdf2", curved,
             [("err_orient", "orientation at 0.1 ms"), ("err_curv", "max curvature at 0.1 ms")],
             f"reference: orientation(0.1 ms) = {ref_curved['orientation']:.9g} rad, max curvature(0.1 ms) = "
             f"{ref_curved['curvature']:.9g} 1/m")):
        L.append(f"## {title}")
        L.append("")
        L.append(ref + ".")
        L.append("")
        lkeys = [("length_error", "max length error")]
        if "final_length_error" in rows[0]:
            lkeys.append(("final_length_error", "length error at 0.1 ms"))
        L.append("| integrator | N | dt (s) | steps | CPU (s) | " + " | ".join(f"rel. error {lab}" for _, lab in keys)
                 + "".join(f" | {lab}" for _, lab in lkeys) + " |")
        L.append("|---|---:|---:|---:|---:|" + "---:|" * (len(keys) + len(lkeys)))
        for r in rows:
            L.append(f"| {r['integrator']} | {r['nodes']} | {r['dt']:.3g} | {r['steps']} | {r['cpu_s']:.3f} | "
                     + " | ".join(_fmt(r[k]) for k, _ in keys) + "".join(f" | {_fmt(r[k])}" for k, _ in lkeys)
                     + " |")
        L.append("")
        # observed orders: in dt at the largest N, in N at the smallest dt
        nmax = max(r["nodes"] for r in rows)
        dmin = min(r["dt"] for r in rows)
        L.append("Observed orders (log2 of successive error ratios):")
        L.append("")
        for k, lab in keys:
            for integ in sorted({r["integrator"] for r in rows}):
                by_dt = sorted([r for r in rows if r["integrator"] == integ and r["nodes"] == nmax],
                               key=lambda r: -r["dt"])
                by_n = sorted([r for r in rows if r["integrator"] == integ and r["dt"] == dmin],
                              key=lambda r: r["nodes"])
                odt = ", ".join(f"{o:.2f}" for o in _orders([r[k] for r in by_dt]))
                # self-convergence at fixed N: differences of successive dt, free of the
                # spatial error that floors the comparison with the reference
                vals = [r[k] for r in by_dt]
                sdt = ", ".join(f"{o:.2f}" for o in _orders(np.diff(vals)))
                on = ", ".join(f"{o:.2f}" for o in _orders([r[k] for r in by_n]))
                L.append(f"- {lab}, {integ}: in dt against the reference (N = {nmax}) {odt}; "
                         f"in dt by self-convergence at N = {nmax} {sdt}; "
                         f"in N (dt = {dmin:.3g}, N doubling) {on}")
        L.append("")
        L.append("Cheapest settings that reach a target (CPU time of the stepping):")
        L.append("")
        L.append("| target | quantity | integrator | N | dt (s) | CPU (s) |")
        L.append("|---|---|---|---:|---:|---:|")
        for target in (1e-2, 1e-3, 1e-4):
            for k, lab in keys:
                c = _cheapest(rows, k, target)
                if c is None:
                    L.append(f"| {100 * target:g} % | {lab} | not reached in this grid | | | |")
                else:
                    L.append(f"| {100 * target:g} % | {lab} | {c['integrator']} | {c['nodes']} | "
                             f"{c['dt']:.3g} | {c['cpu_s']:.3f} |")
        L.append("")
    L.extend(_reading(aligned, curved))
    if adaptive:
        L.append("")
        L.append("## (c) Error-controlled steps beside the fixed steps")
        L.append("")
        L.append("The red curves of the figure: the same two studies with `numerics.rtol` = "
                 "1e-3 .. 1e-6 at N = 32 and nothing else set (no dt). The errors are against "
                 "the same references as (a) and (b), so (b) includes N = 32's own spatial "
                 "error. All paper cases, tolerance against delivered error: "
                 "[accuracy-adaptive.md](accuracy-adaptive.md) (`filament bench adaptive`).")
        L.append("")
        L.append("| study | rtol | relative error | steps | CPU s |")
        L.append("|---|---:|---:|---:|---:|")
        for name, rows, key in (("case S, t50", adaptive[0], "err_t50"),
                                ("swing, orientation", adaptive[1], "err_orient")):
            for r in rows:
                L.append(f"| {name} | {r['rtol']:.0e} | {r[key]:+.2e} | {r['steps']} | {r['cpu_s']:.4f} |")
    out_md.write_text("\n".join(L) + "\n")


def _self_orders(rows, integ, nodes, key):
    """Self-convergence orders in dt of ``key`` at ``nodes`` (differences of successive dt)."""
    vals = [r[key] for r in sorted(rows, key=lambda r: -r["dt"])
            if r["integrator"] == integ and r["nodes"] == nodes]
    return _orders(np.diff(vals))


def _reading(aligned, curved):
    """The "Reading it" section, every number taken from the rows of the tables above."""
    L = ["## Reading it", ""]
    na, nc = max(r["nodes"] for r in aligned), max(r["nodes"] for r in curved)
    sa = _self_orders(aligned, "bdf2", na, "err_t50")
    sc = _self_orders(curved, "bdf2", nc, "err_orient")
    s1 = _self_orders(curved, "bdf1", nc, "err_orient")
    def fmt(o):
        return f"{np.nanmin(o):.2f}-{np.nanmax(o):.2f}" if np.size(o) else "(too few dt for an order)"

    def beaten(rows, key):
        """(bdf1 runs, how many of them a bdf2 run matches in error at no more CPU time)."""
        one = [r for r in rows if r["integrator"] == "bdf1"]
        two = [r for r in rows if r["integrator"] == "bdf2"]
        return len(one), sum(any(q["cpu_s"] <= r["cpu_s"] and abs(q[key]) <= abs(r[key]) for q in two)
                             for r in one)
    ba, bc = beaten(aligned, "err_t50"), beaten(curved, "err_orient")
    L.append(f"- **Pick bdf2**: by self-convergence its t50 error falls at order {fmt(sa)} (N = {na}) "
             f"and the swing's orientation at order {fmt(sc)} (N = {nc}), bdf1's orientation at "
             f"{fmt(s1)}. A bdf2 run at no more CPU time is at least as accurate as {ba[1]} of the "
             f"{ba[0]} bdf1 runs of (a) (t50) and {bc[1]} of the {bc[0]} of (b) (orientation).")
    dmax = max(r["dt"] for r in aligned)
    at = [r["err_t50"] for r in aligned if r["integrator"] == "bdf2" and r["dt"] == dmax]
    L.append(f"- **Aligned cases are limited by dt**, and few nodes suffice: at dt = {dmax:.3g} s the "
             f"bdf2 t50 error is {min(at):.2e} ... {max(at):.2e} over N = "
             f"{min(r['nodes'] for r in aligned)}-{na}. The largest length error of all these runs is "
             f"{max(r['length_error'] for r in aligned):.1e}.")
    sel = sorted([r for r in curved if r["integrator"] == "bdf2" and r["nodes"] == nc], key=lambda r: -r["dt"])
    fin = _orders([r["final_length_error"] for r in sel])
    L.append(f"- **Bent threads need nodes as well as a small dt**: during the swing the shape "
             f"observables converge at second order in N (the orders above); in dt, the comparison "
             f"with the reference soon meets the spatial error of the run's N, so read the "
             f"self-convergence orders. The length constraint is imposed at the new time level: at "
             f"N = {nc} the bdf2 length error at 0.1 ms is {sel[0]['final_length_error']:.1e} at "
             f"dt = {sel[0]['dt']:.3g} s and {sel[-1]['final_length_error']:.1e} at dt = "
             f"{sel[-1]['dt']:.3g} s (orders {', '.join(f'{o:.2f}' for o in fin)} per halving). "
             f"The largest length error of a run is {sel[0]['length_error']:.1e} at dt = "
             f"{sel[0]['dt']:.3g} s and {sel[-1]['length_error']:.1e} at dt = {sel[-1]['dt']:.3g} s"
             + (f": only {sel[0]['length_error'] / sel[-1]['length_error']:.1f}-fold less over a "
                f"{sel[0]['dt'] / sel[-1]['dt']:.0f}-fold smaller dt. It is a transient of the first few "
                "steps, as the thread starts to swing and the skein to peel, below the 1e-4 at which "
                "a step is relinearised."
                if sel[-1]["length_error"] > 0.25 * sel[0]["length_error"] else "."))
    L.append("")
    return L


def _plot(aligned, curved, path, adaptive=None):
    import matplotlib.pyplot as plt

    fig = work_precision_figure(aligned, curved, adaptive)
    fig.savefig(path)
    plt.close(fig)


def work_precision_figure(aligned, curved, adaptive=None):
    """The two work-precision panels of docs/figures/accuracy_work_precision.png (rows as
    in :func:`write_report`, with their ``err_t50`` / ``err_orient`` filled in)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6), dpi=120, constrained_layout=True)
    # titles in two lines: one line of the swing's title is wider than its panel;
    # each legend below its panel, where it covers no curve
    for ax, rows, key, title in (
            (axes[0], aligned, "err_t50", "(a) case S against the reduced model: t50"),
            (axes[1], curved, "err_orient", "(b) 45° swing of a held skein's thread:\n"
                                            "orientation at 0.1 ms")):
        nodes = sorted({r["nodes"] for r in rows})
        colors = {n: plt.cm.viridis(i / max(1, len(nodes) - 1)) for i, n in enumerate(nodes)}
        for integ, marker, ls in (("bdf2", "o", "-"), ("bdf1", "s", "--")):
            for n in nodes:
                rr = sorted([r for r in rows if r["integrator"] == integ and r["nodes"] == n],
                            key=lambda r: r["cpu_s"])
                if not rr:
                    continue
                x = [r["cpu_s"] for r in rr]
                y = [max(abs(r[key]), 1e-16) for r in rr]
                ax.loglog(x, y, ls, marker=marker, color=colors[n], ms=4,
                          label=f"{integ} N={n}")
        if adaptive:
            ar = sorted(adaptive[0 if key == "err_t50" else 1], key=lambda r: r["cpu_s"])
            ax.loglog([r["cpu_s"] for r in ar], [max(abs(r[key]), 1e-16) for r in ar], "-",
                      marker="D", color="crimson", ms=5, lw=1.6,
                      label=f"rtol 1e-3..1e-6, N={ar[0]['nodes']}")
        for target in (1e-2, 1e-3, 1e-4):
            ax.axhline(target, color="0.7", lw=0.7, ls=":")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.14),
                  frameon=False)
        ax.set_xlabel("CPU time of the stepping (s)")
        ax.set_ylabel("relative error")
        ax.set_title(title, fontsize=11)
        ax.grid(alpha=0.3, which="both")
    return fig


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench accuracy", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a small grid (for a check, not the docs)")
    p.add_argument("--out", default=str(ROOT / "docs"), help="where accuracy.md and figures/ go")
    args = p.parse_args(argv)
    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    if args.quick:
        nodes_a, dts_a = [16, 32], [4e-4, 2e-4]
        nodes_c, dts_c = [16, 32], [4e-6, 2e-6]
    else:
        nodes_a, dts_a = [16, 32, 64, 128, 256], [8e-4, 4e-4, 2e-4, 1e-4, 5e-5]
        nodes_c, dts_c = [16, 32, 64, 128], [4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7]
    from ..runner import run_scene
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        ref_a = run_scene(load_scene(ROOT / "scenarios" / "paper" / "suction_x0.3.toml"),
                          Path(tmp) / "ref", force=True, quiet=True)
    print("reference (a): reduced model", ref_a["t50"], ref_a["t_dep"], flush=True)
    ref_c = run_curved(256, min(dts_c) / 10, "bdf2")
    print("reference (b): N=256", ref_c, flush=True)
    aligned = study("aligned", nodes_a, dts_a, ("bdf2", "bdf1"))
    curved = study("curved", nodes_c, dts_c, ("bdf2", "bdf1"))
    run_adaptive_aligned(1e-2)   # compile outside the timings
    run_adaptive_curved(1e-2)
    adaptive = ([run_adaptive_aligned(r) for r in ADAPTIVE_RTOLS],
                [run_adaptive_curved(r) for r in ADAPTIVE_RTOLS])
    command = "filament bench accuracy" + (" --quick" if args.quick else "")
    write_report(aligned, ref_a, curved, ref_c, out / "accuracy.md",
                 out / "figures" / "accuracy_work_precision.png", command, adaptive)
    print(f"wrote {out / 'accuracy.md'} and {out / 'figures' / 'accuracy_work_precision.png'}")
    return 0
