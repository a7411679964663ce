"""``filament compare SCENE``: the reduced and the full model on one aligned scene.

Runs both into ``OUT/reduced`` and ``OUT/filament``, prints t50, t_dep and the
largest difference in L(t), and plots both L(t) with their difference
(``OUT/compare.png``; the numbers in ``OUT/compare.json``).  The scene must be one the
reduced model accepts.  An existing, non-empty ``OUT`` is refused unless ``--force``,
which clears it first.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..output.plots import read_history
from ..output.records import write_json_atomic
from ..runner import run_scene
from ..scene import load_scene, one_thread, with_settings


def add_arguments(p) -> None:
    p.add_argument("scene", help="scene file (TOML) of an aligned case")
    p.add_argument("--out", help="output directory (default: the scene's output.dir + '-compare')")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene value (repeatable)")
    p.add_argument("--force", action="store_true", help="clear an existing result folder --out first")
    p.add_argument("--quiet", action="store_true", help="no progress output")


#: what compare writes into its folder (``--force`` clears a folder of only these)
COMPARE_FILES = ("reduced", "filament", "compare.json", "compare.png")


def compare(scene, out: Path, *, force: bool = False, quiet: bool = True) -> dict:
    """Run both models; return a dictionary of the comparison (also written as JSON)."""
    from ..simulation import check_scene as check_full
    from ..output.records import prepare_result_folder
    from ..reduced import check_scene

    reduced_scene = with_settings(scene, {"model": "reduced"})
    check_scene(reduced_scene)  # refuse a non-aligned scene before any work
    full_scene = with_settings(scene, {"model": "filament"})
    check_full(full_scene)
    out = prepare_result_folder(out, force=force, command="compare", known=COMPARE_FILES)
    rs = run_scene(reduced_scene, out / "reduced", quiet=quiet)
    fs = run_scene(full_scene, out / "filament", quiet=quiet)
    hr = read_history(out / "reduced")
    hf = read_history(out / "filament")
    t = hf["t"]
    Lr = np.interp(t, hr["t"], hr["L"])
    diff = hf["L"] - Lr
    Lmax = fs["Lmax"]

    def rel(a, b):
        return None if a is None or b is None else a / b - 1.0

    result = {
        "scene": scene.name,
        "reduced": {"t50": rs["t50"], "t_dep": rs["t_dep"], "wall_time_s": rs["wall_time_s"]},
        "filament": {"t50": fs["t50"], "t_dep": fs["t_dep"], "wall_time_s": fs["wall_time_s"],
                     "nodes": fs["nodes"], "dt": fs["dt"], "max_length_error": fs["max_length_error"]},
        "t50_relative_difference": rel(fs["t50"], rs["t50"]),
        "t_dep_relative_difference": rel(fs["t_dep"], rs["t_dep"]),
        "max_abs_L_difference_over_Lmax": float(np.abs(diff).max() / Lmax),
    }
    write_json_atomic(out / "compare.json", result)
    _plot(out / "compare.png", scene.name, hr, hf, t, diff, Lmax)
    return result


def _plot(path, name, hr, hf, t, diff, Lmax):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 5.6), dpi=120, sharex=True,
                                 gridspec_kw={"height_ratios": [3, 1.4]}, constrained_layout=True)
    ax.plot(hr["t"], 1e3 * hr["L"], lw=2.5, color="C3", alpha=0.6, label="reduced (1-D) model")
    ax.plot(hf["t"], 1e3 * hf["L"], "--", color="C0", label="full filament")
    if "L_bound" in hr:
        ax.plot(hr["t"], 1e3 * hr["L_bound"], ":", color="0.4", label="kinematic bound")
    ax.axhline(1e3 * Lmax, color="0.6", lw=0.8, ls="-.", label="$L_{max}$")
    ax.set_ylim(0, 1.08e3 * Lmax)
    ax.set_ylabel("thread length L (mm)")
    ax.set_title(f"{name}: reduced vs full model")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    bx.plot(t, diff / Lmax, color="C0")
    bx.set_ylabel(r"$(L_{full}-L_{red})/L_{max}$")
    bx.set_xlabel("t (s)")
    bx.grid(alpha=0.3)
    bx.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    fig.savefig(path)
    plt.close(fig)


def main(args) -> int:
    scene = one_thread(load_scene(args.scene, args.set), "filament compare")
    out = Path(args.out or (scene.output.dir.rstrip("/") + "-compare"))
    r = compare(scene, out, force=args.force, quiet=args.quiet)

    def f(v, unit=" s"):
        return "not reached" if v is None else f"{v:.6g}{unit}"

    def d(v):
        return "-" if v is None else f"{v:+.2e}"

    print(f"{'':10}{'t50':>14}{'t_dep':>14}{'wall':>9}")
    for k in ("reduced", "filament"):
        print(f"{k:10}{f(r[k]['t50']):>14}{f(r[k]['t_dep']):>14}{r[k]['wall_time_s']:>8.2f}s")
    print(f"{'rel diff':10}{d(r['t50_relative_difference']):>14}{d(r['t_dep_relative_difference']):>14}")
    print(f"max |L_full - L_reduced| / Lmax = {r['max_abs_L_difference_over_Lmax']:.2e}; "
          f"plot: {out / 'compare.png'}")
    return 0
