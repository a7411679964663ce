"""``filament figures paper``: regenerate the paper's reduced-model figures and tables.

Writes into ``--out`` (default ``figures`` under the current folder, like every other
command's output; the repository's own figures are made with ``--out docs/figures``):

* ``paper_<case>.png`` for the four cases of the paper's section "Thread cell in
  one-dimensional flow": the case variable ``L(t)`` (``L1`` for two_skeins), its kinematic
  bound and the ``Lmax`` line, from the scenes in ``scenarios/paper``;
* ``paper_suction.png``: SI Fig. suction_unraveling (x* = 0.3, 0.6, 0.9 and the uniform
  flow of case B, with the bound ``L0 + U t``);
* ``paper_depletiontime_all.png``: Fig. depletiontime_all, t50 versus P for
  m in {0, 1/4, 1/3, 1/2, 3/4, 1}, cases A-D, with the 0.4 s line; the grid is computed
  by adaptive quadrature in ``--jobs`` processes with a progress bar;
* the P_min table (smallest P with t50 <= 0.4 s), printed and, only with ``--doc FILE``,
  written between the ``<!-- pmin:begin -->`` / ``<!-- pmin:end -->`` markers of FILE
  (``--doc docs/reduced.md`` for the repository's page).  A FILE without both markers is
  refused before any work (exit 2).
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from ..bundled import bundled_root
from ..errors import SceneError

SCENES = bundled_root() / "scenarios" / "paper"
#: the markers of the P_min table in the file given to ``--doc``
PMIN_BEGIN, PMIN_END = "<!-- pmin:begin -->", "<!-- pmin:end -->"
LETTERS = "ABCD"
CASE_FILES = {"A": "pinned_thread", "B": "pinned_skein", "C": "free_skein_thread", "D": "two_skeins"}


def add_arguments(p) -> None:
    p.add_argument("what", choices=("paper",), help="which set of figures")
    p.add_argument("--out", default="figures",
                   help="folder for the PNGs, under the current folder (default: %(default)s)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes for the t50 grid")
    p.add_argument("--doc", metavar="FILE", default=None,
                   help=f"also write the P_min table into this markdown file, between its "
                        f"{PMIN_BEGIN} and {PMIN_END} lines (default: no file is edited)")
    p.add_argument("--no-grid", action="store_true",
                   help="only the case and suction figures (seconds): no t50 grid, no P_min table")
    p.add_argument("--quiet", action="store_true")


# --------------------------------------------------------------------------- the grid
def _row(key: str, m: float) -> tuple:
    from ..reduced.grid import t50_quad_row

    return key, m, t50_quad_row(key, m)


def quad_grid(jobs: int = 1, quiet: bool = False) -> np.ndarray:
    """t50 (s, inf = never) by quadrature, shape (4 cases, 6 m, 40 P)."""
    from ..progress import Progress
    from ..reduced.grid import PAPER_EXPONENTS, PAPER_FORCE_RATIOS

    tasks = [(k, m) for k in LETTERS for m in PAPER_EXPONENTS]
    out = np.full((len(LETTERS), len(PAPER_EXPONENTS), len(PAPER_FORCE_RATIOS)), np.inf)
    bar = Progress(len(tasks), quiet=quiet, label="t50 grid rows", unit="rows")

    def store(key, m, row):
        i, j = LETTERS.index(key), PAPER_EXPONENTS.index(m)
        out[i, j] = [np.inf if v is None else v for v in row]

    done = 0
    if jobs <= 1:
        for k, m in tasks:
            store(*_row(k, m))
            done += 1
            bar.update(done)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = [pool.submit(_row, k, m) for k, m in tasks]
            for f in as_completed(futs):
                store(*f.result())
                done += 1
                bar.update(done)
    bar.close()
    return out


def pmin_table(grid: np.ndarray | None = None) -> tuple[str, dict]:
    """Markdown table of P_min per case and m: bisection value and first grid point."""
    from ..reduced.grid import (PAPER_EXPONENTS, PAPER_FORCE_RATIOS, T_PHYSIOLOGICAL, p_min,
                               paper_cases)
    from ..reduced.times import unravel_times

    names = {0.0: "0", 0.25: "1/4", 1.0 / 3.0: "1/3", 0.5: "1/2", 0.75: "3/4", 1.0: "1"}
    P = np.asarray(PAPER_FORCE_RATIOS)
    values = {}
    lines = ["| case | " + " | ".join(f"m = {names[m]}" for m in PAPER_EXPONENTS) + " |",
             "|---|" + "---|" * len(PAPER_EXPONENTS)]
    for i, case in enumerate(paper_cases()):
        exact = p_min(case, PAPER_EXPONENTS)
        cells = []
        for j, m in enumerate(PAPER_EXPONENTS):
            pm = float(exact[j])
            if math.isnan(pm):
                cells.append("never")
                values[(case.key, m)] = None
                continue
            # the quadrature confirms the bisection's bracket
            t_hi = unravel_times(case.with_force_ratio(pm * (1 + 1e-6), m)).t50
            assert t_hi is not None and t_hi <= T_PHYSIOLOGICAL * (1 + 1e-9), (case.key, m)
            cell = f"{pm:.3g}"
            if grid is not None:
                ok = np.flatnonzero(grid[i, j] <= T_PHYSIOLOGICAL)
                cell += f" ({P[ok[0]]:.3g})" if ok.size else " (-)"
            cells.append(cell)
            values[(case.key, m)] = pm
        lines.append(f"| {case.key} {case.name} | " + " | ".join(cells) + " |")
    return "\n".join(lines), values


# --------------------------------------------------------------------------- plots
def _scene_case(name: str):
    from ..reduced.model import reduced_case
    from ..scene import load_scene

    scene = load_scene(SCENES / f"{name}.toml")
    return scene, reduced_case(scene).case


def _curve(case, t_end):
    from ..reduced.model import trajectory

    rows = trajectory(case, t_end, t_end / 400.0)
    t = np.array([r[0] for r in rows])
    L = np.array([r[1] for r in rows])
    return t, L


def plot_case(key: str, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = case_figure(key)
    path = out / f"paper_{_scene_case(CASE_FILES[key])[1].name}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def case_figure(key: str):
    """The figure of :func:`plot_case`: L(t) of case ``key`` with its bound and Lmax."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..reduced.times import unravel_times

    scene, case = _scene_case(CASE_FILES[key])
    times = unravel_times(case)
    t_end = times.t_dep * 1.1 if times.t_dep else scene.run.t_end
    t, L = _curve(case, t_end)
    if times.t_dep:  # depleted: the length stays at Lmax
        t, L = np.append(t, t_end), np.append(L, case.max_length)
    var = "L_1" if key == "D" else "L"
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, 100 * L, "k-", lw=2, label=f"${var}(t)$, eq. {case.name}")
    tb = np.linspace(0, t_end, 400)
    ax.plot(tb, 100 * case.bound(tb), "k--", lw=1, dashes=(8, 3, 2, 3), label="kinematic bound")
    ax.axhline(100 * case.max_length, color="gray", ls="--", lw=1,
               label="$L_{1,max}$" if key == "D" else "$L_{max}$")
    if times.t_dep:
        ax.axvline(times.t_dep, color="tab:red", lw=0.8, ls=":")
        # left of the line: the line is near the right edge, and text past it would leave the axes
        ax.text(times.t_dep, 0.05 * 100 * case.max_length, f"$t_{{dep}}$ = {times.t_dep:.4g} s ",
                color="tab:red", fontsize=9, ha="right")
    ax.set_ylim(0, 1.45 * 100 * case.max_length)    # room above the Lmax line for the legend
    ax.set_xlim(0, t_end)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"${var}$ (cm)")
    ax.set_title(f"Case {key}: {case.title}, P = {case.force_ratio:.3g}, m = {case.m:g}")
    ax.legend(loc="upper left", fontsize=9)   # the curves all start low on the left
    fig.tight_layout()
    return fig


def plot_suction(out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = suction_figure()
    path = out / "paper_suction.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def suction_figure():
    """The figure of :func:`plot_suction`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..reduced.times import unravel_times

    fig, ax = plt.subplots(figsize=(6.5, 5))
    colours = {"0.3": "gold", "0.6": "darkorange", "0.9": "green"}
    t_max = 0.0
    for x, col in colours.items():
        _, case = _scene_case(f"suction_x{x}")
        td = unravel_times(case).t_dep
        t, L = _curve(case, td)
        t_max = max(t_max, td)
        ax.plot(t, 100 * L, "--", color=col, lw=2, label=f"suction, $x^*$ = {x}: $t_{{dep}}$ = {td:.3g} s")
    _, caseB = _scene_case("pinned_skein")
    td = unravel_times(caseB).t_dep
    t, L = _curve(caseB, td)
    ax.plot(t, 100 * L, "k-", lw=1.5, label=f"uniform 1 m/s (case B): $t_{{dep}}$ = {td:.3g} s")
    tb = np.geomspace(1e-3, t_max, 400)
    ax.plot(tb, 100 * caseB.bound(tb), "k:", lw=1, label="$L_0 + U t$")
    ax.axhline(100 * caseB.max_length, color="gray", ls="--", lw=1, label="$L_{max}$")
    ax.set_xscale("log")
    ax.set_xlim(1e-2, 1.1 * t_max)
    ax.set_ylim(0, 1.15 * 100 * caseB.max_length)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("L (cm)")
    ax.set_title("Pinned skein in suction flow (gape 10 cm), P = 1/2, m = 1/2")
    # below the axes: inside, it would cover the curves (every corner holds one)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    return fig


def plot_depletiontime_all(grid: np.ndarray, out: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = depletiontime_figure(grid)
    path = out / "paper_depletiontime_all.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def depletiontime_figure(grid: np.ndarray):
    """The figure of :func:`plot_depletiontime_all` (grid: t50, shape (4, 6, 40))."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..reduced.grid import PAPER_EXPONENTS, PAPER_FORCE_RATIOS, T_PHYSIOLOGICAL, paper_cases

    P = np.asarray(PAPER_FORCE_RATIOS)
    names = ["0", "1/4", "1/3", "1/2", "3/4", "1"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True)
    for ax, case, G in zip(axes.ravel(), paper_cases(), grid):
        for j, m in enumerate(PAPER_EXPONENTS):
            t50 = np.where(np.isfinite(G[j]), G[j], np.nan)
            if m == 0:
                # drawn last, in black, with open squares: where it exists (large P) it lies on
                # the other exponents' lines, which would hide it
                ax.loglog(P, t50, "s-", ms=5, lw=1.6, color="k", mfc="none", zorder=5,
                          label="m = 0 (no $t_{50}$ at small P)")
            else:
                ax.loglog(P, t50, "o-", ms=3, lw=1.2, color=f"C{j}", label=f"m = {names[j]}")
        ax.axhline(T_PHYSIOLOGICAL, color="0.35", ls=":", lw=1.2,
                   label=f"$t_{{50}}$ = {T_PHYSIOLOGICAL:g} s")
        ax.set_title(f"({case.key}) {case.title}")
        ax.set_ylabel("$t_{50}$ (s)")
        ax.grid(True, which="both", alpha=0.2)
    for ax in axes[1]:
        ax.set_xlabel("force ratio P")
    # one legend for the four panels, in one row under them: inside, it covers the curves of case A
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False,
               handlelength=2.5, columnspacing=1.2)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def check_doc(doc: Path) -> str:
    """The text of the ``--doc`` file, refused (SceneError) unless it holds both markers."""
    try:
        text = doc.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("--doc", f"must be a readable markdown file, got {str(doc)!r} "
                                  f"({getattr(exc, 'strerror', None) or exc})") from None
    if PMIN_BEGIN not in text or PMIN_END not in text.split(PMIN_BEGIN, 1)[1]:
        raise SceneError("--doc", f"must hold a {PMIN_BEGIN} line and a {PMIN_END} line after it, "
                                  f"between which the table goes; {str(doc)!r} does not")
    return text


def _replace_block(doc: Path, table: str) -> None:
    head, rest = check_doc(doc).split(PMIN_BEGIN, 1)
    _, tail = rest.split(PMIN_END, 1)
    doc.write_text(head + PMIN_BEGIN + "\n" + table + "\n" + PMIN_END + tail, encoding="utf-8")


def main(args) -> int:
    if args.jobs < 1:
        raise SceneError("--jobs", f"must be at least 1, got {args.jobs}")
    if args.doc is not None:
        if args.no_grid:
            raise SceneError("--doc", "needs the t50 grid, which --no-grid leaves out")
        check_doc(Path(args.doc))   # refused before any work
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_case(k, out) for k in LETTERS]
    paths.append(plot_suction(out))
    if args.no_grid:
        for p in paths:
            print(f"wrote {p}")
        return 0
    grid = quad_grid(jobs=args.jobs, quiet=args.quiet)
    paths.append(plot_depletiontime_all(grid, out))
    table, _ = pmin_table(grid)
    print("P_min (smallest P with t50 <= 0.4 s; bisection, first grid point in brackets):")
    print(table)
    if args.doc is not None:
        _replace_block(Path(args.doc), table)
        print(f"table written to {args.doc}")
    for p in paths:
        print(f"wrote {p}")
    return 0
