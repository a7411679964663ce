"""``filament research hydrodynamics``: each scene with local drag, with the skein's flow,
with the nonlocal operator, and with both.

For every scene and variant the scene runs through the public run API
(:func:`filament.runner.run_scene`, full model, frames off) into ``OUT/<scene>/<variant>/``.
The study writes ``OUT/hydrodynamics.csv`` and ``OUT/hydrodynamics.md`` (t50, t_dep, their
change relative to local drag, wall time and time per step) and ``OUT/hydrodynamics.png``
(L(t) of the variants, one panel per scene, the grey dotted line at t = 0.4 s).  Every variant runs to ``--t-end-factor``
(default 3) times the scene's ``run.t_end``, so that a slower variant still depletes.

A variant the full model does not build yet, or one a scene cannot have (``skein_flow``
without a sphere), is a row with the reason in ``status``; asking *only* for such variants
(``--variants``) is bad input (exit 2).
"""
from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

from ..scene import Scene, SceneError, load_scene, one_thread, with_settings

__all__ = ["VARIANTS", "variant_scene", "hydrodynamics_study"]

#: variant -> (skein_flow, nonlocal)
VARIANTS = {"local": (False, False), "skein_flow": (True, False), "nonlocal": (False, True),
            "both": (True, True)}


#: every variant runs to at most this many times the scene's ``run.t_end`` (an effect
#: that slows the unraveling would otherwise end before its depletion)
T_END_FACTOR = 3.0


def variant_scene(scene: Scene, variant: str, t_end_factor: float = 1.0) -> Scene:
    """``scene`` with the variant's ``[hydrodynamics]`` switches, full model, no frames,
    ``run.t_end`` times ``t_end_factor``."""
    skein_flow, nonlocal_ = VARIANTS[variant]
    return with_settings(scene, {"model": "filament", "output.frames": False,
                                 "hydrodynamics.skein_flow": skein_flow,
                                 "hydrodynamics.nonlocal": nonlocal_,
                                 "run.t_end": scene.run.t_end * t_end_factor})


def _run_one(scene: Scene, variant: str, out: Path, quiet: bool, t_end_factor: float) -> dict:
    from ..simulation import check_scene
    from ..runner import run_scene

    row = dict(scene=scene.name, variant=variant, t50=None, t_dep=None, rel_t50=None,
               rel_t_dep=None, steps=None, wall_s=None, ms_per_step=None, status="")
    try:
        sc = variant_scene(scene, variant, t_end_factor)
        check_scene(sc)
    except SceneError as exc:
        row["status"] = f"refused: {exc}"
        return row
    start = time.perf_counter()
    s = run_scene(sc, out, force=True, quiet=quiet)
    wall = time.perf_counter() - start
    row.update(t50=s["t50"], t_dep=s["t_dep"], steps=s["steps"], wall_s=wall,
               ms_per_step=1e3 * s["wall_time_s"] / max(1, s["steps"]),
               status="depleted" if s["depleted"] else s.get("stop_reason", "t_end"))
    return row


def _relative(v, ref):
    if v is None or ref is None or ref == 0.0:
        return None
    return (v - ref) / ref


def hydrodynamics_study(scenes: list[Scene], out: str | Path, variants=tuple(VARIANTS),
                        quiet: bool = True, t_end_factor: float = T_END_FACTOR,
                        force: bool = False) -> list[dict]:
    """Run every scene in every variant; write the table and the figure; return the rows.
    An existing, non-empty ``out`` is refused unless ``force`` (which clears it first)."""
    from ..output.records import prepare_result_folder

    names = _unique_names(scenes)
    out = prepare_result_folder(out, force=force, command="research hydrodynamics",
                                known=("hydrodynamics.csv", "hydrodynamics.md", "hydrodynamics.png",
                                       "pmin.md") + tuple(names))
    rows = []
    for scene, name in zip(scenes, names):
        local = None
        for variant in variants:
            row = _run_one(scene, variant, out / name / variant, quiet, t_end_factor)
            row["scene"] = name
            if variant == "local":
                local = row
            if local is not None and row["status"] and not row["status"].startswith("refused"):
                row["rel_t50"] = _relative(row["t50"], local["t50"])
                row["rel_t_dep"] = _relative(row["t_dep"], local["t_dep"])
            rows.append(row)
    _write_csv(out / "hydrodynamics.csv", rows)
    _write_markdown(out / "hydrodynamics.md", rows)
    _plot(out / "hydrodynamics.png", out, rows)
    return rows


def _unique_names(scenes):
    seen: dict[str, int] = {}
    names = []
    for sc in scenes:
        n = seen.get(sc.name, 0)
        seen[sc.name] = n + 1
        names.append(sc.name if n == 0 else f"{sc.name}_{n + 1}")
    return names


_COLS = ("scene", "variant", "t50", "t_dep", "rel_t50", "rel_t_dep", "steps", "wall_s",
         "ms_per_step", "status")


def _write_csv(path: Path, rows: list[dict], cols=_COLS) -> None:
    """The rows' ``cols`` as CSV (None: an empty cell)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow(["" if r[c] is None else r[c] for c in cols])


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def _percent(v):
    """A relative change in percent to three digits (small changes keep theirs)."""
    return "-" if v is None else f"{100.0 * v:+.3g}%"


def _write_markdown(path: Path, rows: list[dict]) -> None:
    lines = ["| scene | variant | t50 (s) | t_dep (s) | t50 vs local | t_dep vs local | ms/step | status |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['variant']} | {_fmt(r['t50'], '.6g')} | "
                     f"{_fmt(r['t_dep'], '.6g')} | {_percent(r['rel_t50'])} | "
                     f"{_percent(r['rel_t_dep'])} | {_fmt(r['ms_per_step'], '.3g')} | "
                     f"{r['status'].replace('|', '/')} |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _plot(path: Path, out: Path, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    n = len(scenes)
    cols = min(3, n)
    fig, axes = plt.subplots(math.ceil(n / cols), cols, figsize=(4.2 * cols, 3.2 * math.ceil(n / cols)),
                             squeeze=False)
    styles = {"local": "-", "skein_flow": "--", "nonlocal": ":", "both": "-."}
    for ax, name in zip(axes.flat, scenes):
        drawn = False
        for r in rows:
            if r["scene"] != name or r["status"].startswith("refused"):
                continue
            hist = out / name / r["variant"] / "history.csv"
            if not hist.exists():
                continue
            h = np.genfromtxt(hist, delimiter=",", names=True)
            ax.plot(h["t"], h["L"], styles[r["variant"]], label=r["variant"])
            drawn = True
        ax.axvline(T_TARGET, color="0.6", lw=0.8, ls=":")   # the paper's t50 threshold
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("L (m)")
        if drawn:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- P_min
#: the paper's physiological unraveling time: P_min is the smallest P with t50 <= this
T_TARGET = 0.4


def full_model_t50(scene: Scene, variant: str, force_ratio: float, t_target: float = T_TARGET):
    """t50 (s) of the full model at ``force_ratio`` (``head``/``tail`` skein's
    ``peel.force_ratio``), or None if it is not reached by ``t_target`` (the run stops
    there: only the side of ``t_target`` matters to the bisection)."""
    from ..engine import Filament

    end = scene.skein_ends()[0]
    sc = with_settings(variant_scene(scene, variant),
                       {f"{end}.peel.force_ratio": force_ratio, "run.t_end": t_target * 1.001})
    fil = Filament(sc)
    chunk = max(1, int(round(0.005 / sc.numerics.dt)))
    while fil.t < t_target and fil.t50 is None:
        if fil.advance(chunk) != "running":
            break
    return fil.t50


def p_min_full(scene: Scene, variant: str, t_target: float = T_TARGET, lo: float = 0.01,
               hi: float = 100.0, rtol: float = 1e-4) -> float | None:
    """The smallest force ratio P with t50 <= t_target in the full model, by bisection in
    log P (t50 falls as P grows: a smaller peel coefficient peels faster everywhere);
    None if even ``hi`` is too slow.  ``rtol``: the bracket's relative width at the end."""
    def fast(P):
        t50 = full_model_t50(scene, variant, P, t_target)
        return t50 is not None and t50 <= t_target
    if not fast(hi):
        return None
    if fast(lo):
        return lo
    a, b = math.log(lo), math.log(hi)
    while b - a > rtol:
        mid = 0.5 * (a + b)
        if fast(math.exp(mid)):
            b = mid
        else:
            a = mid
    return math.exp(b)


def p_min_table(scenes: list[Scene], variants, out: Path) -> str:
    """Markdown table of the full model's P_min per scene and variant (written to out/pmin.md)."""
    lines = [f"| scene | m | " + " | ".join(f"P_min {v}" for v in variants) + " |",
             "|---|---|" + "---|" * len(variants)]
    for sc in scenes:
        end = sc.ends()[sc.skein_ends()[0]]
        cells = []
        for v in variants:
            P = p_min_full(sc, v)
            cells.append("never (P <= 100)" if P is None else f"{P:.4g}")
        lines.append(f"| {sc.name} | {end.peel.exponent:g} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "pmin.md").write_text(text, encoding="utf-8")
    return text


# --------------------------------------------------------------------------- CLI
def add_arguments(q) -> None:
    q.add_argument("scenes", nargs="+", metavar="SCENE")
    q.add_argument("--out", required=True)
    q.add_argument("--variants", default=",".join(VARIANTS),
                   help="comma-separated subset of " + ", ".join(VARIANTS))
    q.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    q.add_argument("--t-end-factor", type=float, default=T_END_FACTOR,
                   help=f"run each variant to this many times run.t_end (default {T_END_FACTOR:g})")
    q.add_argument("--pmin", action="store_true",
                   help=f"instead: the full model's P_min (smallest P with t50 <= {T_TARGET:g} s, "
                        "bisection in log P to 1e-4) per scene and variant, into DIR/pmin.md")
    q.add_argument("--force", action="store_true", help="clear an existing result folder --out first")
    q.add_argument("--quiet", action="store_true")


def main(args) -> int:
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if v not in VARIANTS:
            raise SceneError("--variants", f"must be among {', '.join(VARIANTS)}, got {v!r}")
    if not variants:
        raise SceneError("--variants", "must name at least one variant")
    scenes = [one_thread(load_scene(p, args.set), "filament research hydrodynamics")
              for p in args.scenes]
    if args.pmin:
        from ..simulation import check_scene
        for sc in scenes:
            if not sc.skein_ends():
                raise SceneError("head.kind", f"{sc.name}: P_min needs a skein end")
            for v in variants:
                check_scene(variant_scene(sc, v))
        print(p_min_table(scenes, variants, Path(args.out)), end="")
        print(f"-> {Path(args.out) / 'pmin.md'}")
        return 0
    if "local" not in variants:
        # only effects were asked for: if the full model can build none of them, say so
        # now (exit 2, one line) instead of writing a table of refusals
        from ..simulation import check_scene
        errors = []
        for sc in scenes:
            for v in variants:
                try:
                    check_scene(variant_scene(sc, v))
                except SceneError as exc:
                    errors.append(exc)
        if len(errors) == len(scenes) * len(variants):
            raise errors[0]
    if not args.t_end_factor > 0.0:
        raise SceneError("--t-end-factor", f"must be positive, got {args.t_end_factor:g}")
    rows = hydrodynamics_study(scenes, args.out, variants, quiet=args.quiet,
                               t_end_factor=args.t_end_factor, force=args.force)
    refused = sorted({r["status"][len("refused: "):] for r in rows if r["status"].startswith("refused")})
    for reason in refused:
        print(f"note: {reason}; those rows are marked refused", file=sys.stderr)
    print(Path(args.out, "hydrodynamics.md").read_text(encoding="utf-8"), end="")
    print(f"-> {Path(args.out) / 'hydrodynamics.csv'}, {Path(args.out) / 'hydrodynamics.png'}")
    return 0
