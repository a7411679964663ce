"""The documentation figures' drawing code, fed small made-up tables: nothing drawn outside
the figure (a clipped title), no two labels on top of each other, one quantity per axis.

The studies behind the real figures take minutes; the drawing is what is tested here.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _inside(fig, artist) -> bool:
    fig.canvas.draw()
    box, page = artist.get_window_extent(), fig.bbox
    return box.x0 >= page.x0 - 0.5 and box.x1 <= page.x1 + 0.5 and box.y0 >= page.y0 - 0.5 and box.y1 <= page.y1 + 0.5


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_accuracy_figure_titles_are_not_clipped():
    from filament.benchmarks.accuracy import work_precision_figure

    def rows(key, cpu0):
        return [{"nodes": n, "dt": dt, "integrator": integ, "cpu_s": cpu0 * n / 16 / dt * 1e-4,
                 key: (1e-2 if integ == "bdf1" else 1e-4) * dt / 1e-4 * (1 + 16 / n)}
                for integ in ("bdf2", "bdf1") for n in (16, 32, 64) for dt in (4e-4, 2e-4, 1e-4)]

    fig = work_precision_figure(rows("err_t50", 5e-3), rows("err_orient", 3e-4))
    titles = [ax.title for ax in fig.axes]
    assert len(titles) == 2 and all(t.get_text() for t in titles)
    assert all(_inside(fig, t) for t in titles)
    # a title wider than its panel runs into the neighbour or off the page, depending on data
    for ax in fig.axes:
        assert ax.title.get_window_extent().width <= 0.95 * ax.get_window_extent().width
    plt.close(fig)


def test_accuracy_figure_legends_cover_no_curve():
    """Each panel's legend lies outside its plotting area (where the curves are), inside
    the page."""
    from filament.benchmarks.accuracy import work_precision_figure

    def rows(key, cpu0):
        return [{"nodes": n, "dt": dt, "integrator": integ, "cpu_s": cpu0 * n / 16 / dt * 1e-4,
                 key: (1e-2 if integ == "bdf1" else 1e-4) * dt / 1e-4 * (1 + 16 / n)}
                for integ in ("bdf2", "bdf1") for n in (16, 32, 64, 128, 256)
                for dt in (4e-4, 2e-4, 1e-4)]

    adaptive = ([{"nodes": 32, "cpu_s": c, "err_t50": e, "err_orient": e}
                 for c, e in ((3e-3, 1e-4), (1e-2, 1e-5))],) * 2
    fig = work_precision_figure(rows("err_t50", 5e-3), rows("err_orient", 3e-4), adaptive)
    fig.canvas.draw()
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None and _inside(fig, legend)
        assert not _overlap(legend.get_window_extent(), ax.get_window_extent())
    plt.close(fig)


def test_research_shape_figure_has_one_quantity_per_axis(tmp_path):
    from filament.studies.research import draw_shape_figure
    from filament.scene import load_scene

    scene = load_scene(REPO / "scenarios" / "curved" / "pinned_skein_angle.toml")
    t = np.linspace(0.0, 1e-3, 50)
    X = np.column_stack([np.linspace(-1e-4, 0.0, 8), np.zeros(8)])
    hist = {"t": t, "L": 1e-4 + 3.6e-3 * t, "orientation": 1.5 * np.exp(-t / 1e-4),
            "max_curvature": 1e4 * np.exp(-t / 1e-4) + 1e-3, "min_tension": 0 * t}
    path = tmp_path / "shape.png"
    captured = {}
    real_savefig = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        captured["fig"] = fig
        return real_savefig(fig, *a, **k)

    matplotlib.figure.Figure.savefig = keep
    try:
        draw_shape_figure(path, scene, [(0.0, X, 1e-4), (1e-3, X, 1.04e-4)], hist)
    finally:
        matplotlib.figure.Figure.savefig = real_savefig
    assert path.stat().st_size > 1000
    fig = captured["fig"]
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["y (mm)", "L (mm)", "end-to-end\nangle (rad)", "max curvature\n(1/m)"]
    # no twin axes: every axis has a panel of its own
    boxes = [ax.get_position() for ax in fig.axes]
    assert not any(_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def _peer_module():
    spec = importlib.util.spec_from_file_location("pyelastica_relaxation", REPO / "peer" / "pyelastica_relaxation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# the PyElastica half of docs/peer.md's table (n_el, rho, tag, wall s, err)
PEER_PE = [(8, 1.0, "max stable dt", 0.065, -1.49e-1), (16, 1.0, "max stable dt", 0.071, -3.80e-2),
           (16, 1.0, "dt/2", 0.142, -3.80e-2), (24, 1.0, "max stable dt", 0.084, -1.66e-2),
           (28, 1.0, "max stable dt", 0.087, -1.20e-2), (32, 1.0, "max stable dt", 0.090, -8.97e-3),
           (32, 1.0, "dt/2", 0.179, -8.97e-3), (36, 1.0, "max stable dt", 0.093, -6.88e-3),
           (40, 1.0, "max stable dt", 0.111, -5.39e-3), (48, 1.0, "max stable dt", 0.117, -3.42e-3),
           (48, 1.0, "dt/2", 0.234, -3.41e-3), (64, 1.0, "max stable dt", 0.180, -1.44e-3),
           (32, 0.1, "density check", 0.286, -9.05e-3), (32, 0.3, "density check", 0.164, -9.06e-3),
           (32, 3.0, "density check", 0.052, -6.75e-3), (32, 10.0, "density check", 0.030, 6.03e-2)]


def test_peer_figure_labels_do_not_collide(tmp_path):
    peer = _peer_module()
    fil = [{"N": N, "steps": k, "wall": 7e-5 + 6e-9 * k * N, "err": 8.0 / N ** 2 + 2.0 / k ** 2}
           for N in range(9, 66, 8) for k in (8, 12, 16, 24, 32, 48, 64)]
    pe = [{"N": n, "rho": rho, "tag": tag, "wall": w, "err": e} for n, rho, tag, w, e in PEER_PE]
    path = tmp_path / "peer.png"
    fig = peer.figure(fil, pe, path)
    assert path.stat().st_size > 1000
    ax = fig.axes[0]
    fig.canvas.draw()
    texts = [t for t in ax.texts if t.get_text() != "1 %"]
    assert len(texts) == 13     # 9 n_el labels and 4 densities
    boxes = [t.get_window_extent() for t in texts] + [ax.get_legend().get_window_extent()]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not _overlap(a, b), (a, b)
    frame = ax.get_window_extent()
    assert all(frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1
               for b in boxes)
    # the legend covers no data point
    legend = ax.get_legend().get_window_extent()
    for line in ax.get_lines():
        for px, py in ax.transData.transform(line.get_xydata()):
            assert not (legend.x0 < px < legend.x1 and legend.y0 < py < legend.y1)
    plt.close(fig)


def _legend_boxes(fig):
    fig.canvas.draw()
    legends = [lg for lg in fig.legends] + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [lg.get_window_extent() for lg in legends]


def test_depletiontime_figure_shows_m0_on_top_and_labels_the_0p4_s_line():
    """m = 0 has a t50 only at large P, where it lies on the other exponents' curves: it is
    drawn last and above them; the 0.4 s line has a legend entry; the one legend covers no
    panel."""
    from filament.reduced.grid import PAPER_FORCE_RATIOS
    from filament.studies.figures import depletiontime_figure

    P = np.asarray(PAPER_FORCE_RATIOS)
    rows = [0.1 + 1.0 / P ** (1 - m) for m in (0.0, 0.25, 1 / 3, 0.5, 0.75, 1.0)]
    rows[0] = np.where(P > 1.0, rows[1], np.inf)      # m = 0: none below P = 1, then the same
    fig = depletiontime_figure(np.array([rows] * 4))
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("m = ")]
        top = max(lines, key=lambda ln: ln.get_zorder())
        assert top.get_label().startswith("m = 0") and top.get_zorder() > lines[1].get_zorder()
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any("0.4 s" in x for x in labels) and any(x.startswith("m = 0") for x in labels)
    legend, = _legend_boxes(fig)
    assert not any(_overlap(legend, ax.get_window_extent()) for ax in fig.axes)
    assert _inside(fig, fig.legends[0])
    plt.close(fig)


@pytest.mark.parametrize("key", list("ABCD"))
def test_case_figure_legend_covers_no_curve_and_its_t_dep_label_stays_inside(key):
    from filament.studies.figures import case_figure

    fig = case_figure(key)
    ax = fig.axes[0]
    legend, = _legend_boxes(fig)
    for line in ax.get_lines():
        xy = line.get_transform().transform(np.column_stack(line.get_data()))
        # the points along each segment too (a horizontal line has only its two ends)
        f = np.linspace(0.0, 1.0, 50)[:, None, None]
        xy = (xy[:-1] + f * (xy[1:] - xy[:-1])).reshape(-1, 2)
        inside = ((xy[:, 0] > legend.x0) & (xy[:, 0] < legend.x1) & (xy[:, 1] > legend.y0) & (xy[:, 1] < legend.y1))
        assert not inside.any(), line.get_label()
    for text in ax.texts:
        box = text.get_window_extent()
        axes = ax.get_window_extent()
        assert axes.x0 <= box.x0 and box.x1 <= axes.x1, text.get_text()
    plt.close(fig)


def test_suction_figure_legend_is_outside_the_axes_and_names_every_line():
    from filament.studies.figures import suction_figure

    fig = suction_figure()
    ax = fig.axes[0]
    legend, = _legend_boxes(fig)
    assert not _overlap(legend, ax.get_window_extent()) and _inside(fig, ax.get_legend())
    assert all(not ln.get_label().startswith("_") for ln in ax.get_lines())
    plt.close(fig)


def test_run_plots_write_micrometres(synthetic_run, tmp_path, monkeypatch):
    from filament.output import plots

    seen = []
    real = plots._figure

    def spy():
        plt_, fig, ax = real()
        seen.append(ax)
        return plt_, fig, ax

    monkeypatch.setattr(plots, "_figure", spy)
    plots.plot_radii(synthetic_run, tmp_path / "r.png")
    assert seen[0].get_ylabel() == "skein radius R (\u00b5m)"
