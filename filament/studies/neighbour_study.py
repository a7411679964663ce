"""``filament research neighbours``: how much a second skein beside it changes a thread's t50.

The scene's thread (``a``) gets a copy of itself (``b``) beside it: the same thread, skeins
and peel laws, moved by ``d`` along the in-plane normal of a's initial chord.  ``d`` is
the distance between the two skeins' centres, given in units of the skein's initial
radius R0 (``d / R0 = 2``: touching).  The pair runs as one ``[[threads]]`` scene with
local drag and with each ``[hydrodynamics]`` variant (:data:`filament.hydro_study.VARIANTS`);
with an effect the threads act on each other (kernels/interactions.py), without they do
not, so the local rows are the single thread's and the reference.  Each variant is also
run as the single thread alone (the column ``alone``), and the table gives thread a's t50
against it: the neighbour's share of the change, separately from the thread's own.

Writes ``OUT/neighbours.csv``, ``OUT/neighbours.md`` and ``OUT/neighbours.png`` (t50 of a
against d / R0, one line per variant, the single thread's as dotted levels).
"""
from __future__ import annotations

import copy
import math
import sys
import time
from pathlib import Path

import numpy as np

from .hydro_study import T_END_FACTOR, T_TARGET, VARIANTS, _fmt, _write_csv, variant_scene
from ..scene import Scene, SceneError, load_scene, one_thread, parse_scene

__all__ = ["pair_scene", "neighbour_study"]

#: skein centre distances, in initial skein radii
DEFAULT_SEPARATIONS = (3.0, 4.0, 6.0, 10.0, 20.0)


def _skein_radius(scene: Scene) -> float:
    end = scene.ends()[scene.skein_ends()[0]]
    return end.radius


def _normal(scene: Scene) -> np.ndarray:
    """The in-plane unit normal of the thread's initial chord (tail to head)."""
    from ..engine import initial_centreline

    X = initial_centreline(scene, 8, 3)
    chord = X[-1] - X[0]
    n = np.array([-chord[1], chord[0], 0.0])
    return n / np.linalg.norm(n)


def pair_scene(scene: Scene, separation: float, variant: str,
               t_end_factor: float = T_END_FACTOR) -> Scene:
    """``scene``'s thread and a copy of it whose skein centre is ``separation`` (m) away
    along the chord's normal, as one [[threads]] scene in ``variant``."""
    single = variant_scene(scene, variant, t_end_factor)
    data = copy.deepcopy(single.raw)
    head = np.asarray(single.thread.head_at, float)
    shifted = head + separation * _normal(single)
    given = data.get("thread", {}).get("head_at")
    dims = len(given) if isinstance(given, list) and len(given) in (2, 3) else 3
    data["threads"] = [{"name": "a"},
                       {"name": "b", "thread": {"head_at": [float(v) for v in shifted[:dims]]}}]
    data["name"] = f"{single.name}_pair"
    base = Path(scene.source).parent if scene.source else None
    return parse_scene(data, source=scene.source, base_dir=base)


def _run(sc: Scene, out: Path, quiet: bool) -> dict:
    from ..runner import run_scene

    start = time.perf_counter()
    s = run_scene(sc, out, force=True, quiet=quiet)
    s["wall_s"] = time.perf_counter() - start
    return s


def neighbour_study(scene: Scene, separations, out: str | Path, variants=tuple(VARIANTS),
                    quiet: bool = True, t_end_factor: float = T_END_FACTOR,
                    force: bool = False) -> list[dict]:
    """Run the pair at every separation (in skein radii) in every variant, and the single
    thread in every variant; write the table and the figure; return the rows.  An existing,
    non-empty ``out`` is refused unless ``force`` (which clears it first)."""
    from ..simulation import check_scene
    from ..output.records import prepare_result_folder

    for variant in variants:    # refuse what cannot be built before any folder is touched
        check_scene(variant_scene(scene, variant, t_end_factor))
    out = prepare_result_folder(out, force=force, command="research neighbours",
                                known=("neighbours.csv", "neighbours.md", "neighbours.png")
                                + tuple(VARIANTS))
    R0 = _skein_radius(scene)
    rows = []
    for variant in variants:
        alone_sc = variant_scene(scene, variant, t_end_factor)
        check_scene(alone_sc)
        alone = _run(alone_sc, out / variant / "alone", quiet)
        for sep in separations:
            sc = pair_scene(scene, sep * R0, variant, t_end_factor)
            check_scene(sc)
            s = _run(sc, out / variant / f"d{sep:g}", quiet)
            a = s["threads"]["a"]
            rel = None
            if a["t50"] is not None and alone["t50"]:
                rel = (a["t50"] - alone["t50"]) / alone["t50"]
            rows.append(dict(variant=variant, d_over_R0=sep, d=sep * R0, t50=a["t50"],
                             t50_b=s["threads"]["b"]["t50"], t_dep=a["t_dep"], alone_t50=alone["t50"],
                             rel_t50=rel, steps=s["steps"], t_final=s["t_final"],
                             solves_per_step=s.get("coupling_solves_per_step"),
                             ms_per_step=1e3 * s["wall_time_s"] / max(1, s["steps"]),
                             alone_ms_per_step=1e3 * alone["wall_time_s"] / max(1, alone["steps"]),
                             status=s["status"] if s["exit_status"] else
                             ("depleted" if s["depleted"] else s.get("stop_reason", ""))))
    _write_csv(out / "neighbours.csv", rows, _COLS)
    _write_markdown(out / "neighbours.md", rows, scene, R0)
    _plot(out / "neighbours.png", rows, scene.name)
    return rows


_COLS = ("variant", "d_over_R0", "d", "t50", "t50_b", "t_dep", "alone_t50", "rel_t50", "steps",
         "t_final", "solves_per_step", "ms_per_step", "alone_ms_per_step", "status")


def _write_markdown(path: Path, rows: list[dict], scene: Scene, R0: float) -> None:
    lines = [f"{scene.name}, a second thread beside it (R0 = {R0 * 1e6:g} um):", "",
             "| variant | d / R0 | t50 of a (s) | t50 alone (s) | change by the neighbour | "
             "solves/step | ms/step (pair) | ms/step (alone) | status |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rel = "-" if r["rel_t50"] is None else f"{100.0 * r['rel_t50']:+.3g}%"
        lines.append(f"| {r['variant']} | {r['d_over_R0']:g} | {_fmt(r['t50'], '.5g')} | "
                     f"{_fmt(r['alone_t50'], '.5g')} | {rel} | {_fmt(r['solves_per_step'], '.3g')} | "
                     f"{_fmt(r['ms_per_step'], '.3g')} | "
                     f"{_fmt(r['alone_ms_per_step'], '.3g')} | {str(r['status']).replace('|', '/')} |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _plot(path: Path, rows: list[dict], name: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    styles = {"local": "o-", "skein_flow": "s--", "nonlocal": "^:", "both": "d-."}
    for i, variant in enumerate(dict.fromkeys(r["variant"] for r in rows)):
        rs = [r for r in rows if r["variant"] == variant and r["t50"] is not None]
        if not rs:
            continue
        line, = ax.plot([r["d_over_R0"] for r in rs], [r["t50"] for r in rs], styles.get(variant, "o-"),
                        label=variant)
        if rs[0]["alone_t50"] is not None:
            ax.axhline(rs[0]["alone_t50"], color=line.get_color(), lw=0.8, ls=":")
        # a pair that ran to its end without reaching t50: an open triangle at that time
        slow = [r for r in rows if r["variant"] == variant and r["t50"] is None
                and r["status"] not in ("blowup", "ill-posed", "singular")]
        if slow:
            ax.plot([r["d_over_R0"] for r in slow], [r["t_final"] for r in slow], "^",
                    mfc="none", ms=6 + 3 * i, color=line.get_color())
    ax.set_xscale("log")
    seps = sorted({r["d_over_R0"] for r in rows})
    ax.set_xticks(seps)
    ax.set_xticklabels([f"{v:g}" for v in seps])
    ax.minorticks_off()
    ax.set_xlabel("distance between the skeins' centres, d / R0")
    ax.set_ylabel("t50 of thread a (s)")
    ax.axhline(T_TARGET, color="0.6", lw=0.8, ls="--")    # the paper's t50 threshold
    ax.set_title(f"{name}: a neighbour at distance d\n(dotted: alone; open triangle: t50 not "
                 "reached by the run's end; grey dashed: 0.4 s)", fontsize=8)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- CLI
def add_arguments(q) -> None:
    q.add_argument("scene", metavar="SCENE")
    q.add_argument("--out", required=True)
    q.add_argument("--separations", default=",".join(f"{s:g}" for s in DEFAULT_SEPARATIONS),
                   help="distances between the skeins' centres in initial skein radii, "
                        "comma-separated, each > 2 (default %(default)s)")
    q.add_argument("--variants", default=",".join(VARIANTS),
                   help="comma-separated subset of " + ", ".join(VARIANTS))
    q.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    q.add_argument("--t-end-factor", type=float, default=T_END_FACTOR,
                   help=f"run each variant to this many times run.t_end (default {T_END_FACTOR:g})")
    q.add_argument("--force", action="store_true", help="clear an existing result folder --out first")
    q.add_argument("--quiet", action="store_true")


def main(args) -> int:
    scene = one_thread(load_scene(args.scene, args.set), "filament research neighbours")
    if not scene.skein_ends():
        raise SceneError("head.kind", f"{scene.name}: the study needs a skein end (its radius sets "
                                      "the separations)")
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    if not variants or any(v not in VARIANTS for v in variants):
        bad = next((v for v in variants if v not in VARIANTS), "")
        raise SceneError("--variants", f"must name variants among {', '.join(VARIANTS)}, got {bad!r}")
    try:
        seps = [float(v) for v in args.separations.split(",") if v.strip()]
    except ValueError:
        raise SceneError("--separations", f"must be comma-separated numbers, got {args.separations!r}") from None
    if not seps or any(not (math.isfinite(s) and s > 2.0) for s in seps):
        raise SceneError("--separations", "must be distances > 2 skein radii (2: the skeins touch), "
                                          f"got {args.separations!r}")
    if not args.t_end_factor > 0.0:
        raise SceneError("--t-end-factor", f"must be positive, got {args.t_end_factor:g}")
    rows = neighbour_study(scene, seps, args.out, variants, quiet=args.quiet,
                           t_end_factor=args.t_end_factor, force=args.force)
    print(Path(args.out, "neighbours.md").read_text(encoding="utf-8"), end="")
    print(f"-> {Path(args.out) / 'neighbours.csv'}, {Path(args.out) / 'neighbours.png'}")
    failed = [r for r in rows if r["status"] in ("blowup", "ill-posed", "singular")]
    for r in failed:
        print(f"note: {r['variant']} at d/R0 = {r['d_over_R0']:g} stopped ({r['status']})", file=sys.stderr)
    return 1 if failed else 0
