# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Load a run and plot it
#
# This example runs the paper's case A (a thread pinned at its tail, a free skein at
# its head, in a 1 m/s flow) with the full filament model, reads the run directory
# back with `filament.load_run`, and plots the length history and the thread at a
# few frames, coloured by tension.
#
# It is a [jupytext](https://jupytext.readthedocs.io) notebook: open it in Jupyter
# with jupytext installed, or run it as a script (`python docs/examples/load_and_plot.py`);
# the tests run it. It writes `out/examples/load_and_plot/` and `load_and_plot.png`
# in the current folder.

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed; remove this line in Jupyter
import matplotlib.pyplot as plt
import numpy as np

import filament
from filament.runner import run_scene

# %% [markdown]
# ## Run
# `scenarios/paper/...` is found in a checkout and, from an installed package, in the
# bundled scenes. `with_settings` is `--set` from Python: the full model and a frame
# every 20 ms.

# %%
out = Path("out/examples/load_and_plot")
scene = filament.with_settings(filament.load_scene("scenarios/paper/pinned_thread.toml"),
                               {"model": "filament", "output.every": 0.02})
summary = run_scene(scene, out, force=True)
print(f"t50 = {summary['t50']:.4g} s, t_dep = {summary['t_dep']:.4g} s")

# %% [markdown]
# ## Load
# `history` is a dict of numpy arrays (one per `history.csv` column), `summary` the
# `summary.json`, `scene` the scene the run recorded, and `frames` the VTK frames as
# pyvista meshes with named blocks.

# %%
run = filament.load_run(out)
print(sorted(run.history)[:6], "...")
print(len(run.frames), "frames at t =", np.round(run.times, 3))
last_with_skein = next(i for i in reversed(range(len(run.frames))) if run.frames[i]["spheres"].n_points)
print("blocks:", run.frames[last_with_skein].keys())

# %% [markdown]
# ## Plot
# Left: the thread length L(t) from the history, with the stored length Lmax and
# t50. Right: the thread at a few frames (x along the flow), coloured by tension.
# The thread is straight and aligned, so the frames differ in length only: they are
# drawn one above the other.

# %%
fig, (ax_l, ax_t) = plt.subplots(1, 2, figsize=(11, 4))
h = run.history
ax_l.plot(h["t"], 100 * h["L"], "k-", lw=2, label="L(t), full model")
ax_l.axhline(100 * run.summary["Lmax"], color="gray", ls="--", lw=1, label="$L_{max}$")
ax_l.axvline(run.summary["t50"], color="tab:blue", ls=":", lw=1, label=f"$t_{{50}}$ = {run.summary['t50']:.3g} s")
ax_l.set_xlabel("t (s)")
ax_l.set_ylabel("L (cm)")
ax_l.legend(loc="lower right", fontsize=9)

picks = np.unique(np.linspace(1, len(run.frames) - 1, 5).astype(int))
t_max = max(float(run.frames[i]["thread"]["tension"].max()) for i in picks)
for row, i in enumerate(picks):
    thread = run.frames[i]["thread"]
    x = thread.points[:, 0]
    sc = ax_t.scatter(100 * (x - x[0]), np.full(len(x), row), c=1e6 * thread["tension"], s=12,
                      cmap="viridis", vmin=0.0, vmax=1e6 * t_max)
    ax_t.plot(100 * (x - x[0]), np.full(len(x), row), "-", color="0.7", lw=0.8, zorder=0)
ax_t.set_yticks(range(len(picks)), [f"t = {run.times[i]:.2f} s" for i in picks])
ax_t.set_xlabel("distance from the pinned tail (cm)")
fig.colorbar(sc, ax=ax_t, label="tension (uN)")
fig.tight_layout()
fig.savefig("load_and_plot.png", dpi=110)
print("wrote load_and_plot.png")
