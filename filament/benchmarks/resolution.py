"""Resolution that follows the thread, measured: the tables of docs/resolution.md.

``filament bench resolution [--members N] [--seed S] [--scene PATH] [--t-end T] [--paper]``

* members of a mixing ensemble (default the time-periodic cellular flow, seed 1), each
  run as the ensemble runs it with refinement on and off: status, final length, nodes
  at the end and at most, largest turn, length error, regrids, wall time, and the nodes
  a local refinement would have needed at the end (:func:`filament.regrid.local_nodes_needed`);
* ``--paper``: the paper's straight, aligned cases with refinement on: t50, t_dep and the
  node counts (no regrid expected).
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MIXING = ROOT / "scenarios" / "mixing" / "cellular_periodic.toml"
PAPER = ("pinned_skein", "pinned_thread", "free_skein_thread", "two_skeins", "suction_x0.6")


def _run_through_depletions(fil, t_end: float, stop_when_all_depleted: bool) -> None:
    """Step ``fil`` to ``t_end``, on through each depletion, or until every skein is
    empty when ``stop_when_all_depleted``."""
    while fil.status == "running" and fil.t < t_end - 1e-12:
        if fil.advance_to(t_end) == "depleted":
            fil.status = "running"
            if fil.all_depleted and stop_when_all_depleted:
                break


def _member(scene, t_end: float) -> dict:
    from ..engine import Filament
    from ..regrid import local_nodes_needed

    fil = Filament(scene)
    fil.warm_up()
    start = time.perf_counter()
    _run_through_depletions(fil, t_end, scene.run.stop == "depleted")
    wall = time.perf_counter() - start
    problem = fil.resolution_problem()
    status = fil.status if fil.status != "running" else ("unresolved" if problem else "done")
    r = fil.resolution_summary
    return {"status": status, "t": fil.t, "L": fil.length, "nodes": fil.nodes,
            "nodes_max": r["nodes_max"], "turn": r["max_turn_angle"],
            "length_error": fil.max_length_error, "regrids": r["regrids"], "wall": wall,
            "local": local_nodes_needed(fil.X, fil.max_turn, fil.max_spacing, fil.nodes_min)}


def mixing_table(path: Path, members: int, seed: int, t_end: float, refine_off: bool,
                 settings: dict | None = None) -> list[dict]:
    from ..scene import load_scene, with_settings
    from ..studies.ensemble import draw_members, parse_ensemble

    scene = load_scene(path)
    spec = parse_ensemble(scene, members=members, seed=seed)
    rows = []
    for k, drawn in enumerate(draw_members(spec)):
        for refine in ((True, False) if refine_off else (True,)):
            sc = with_settings(scene, dict(drawn, model="filament", **(settings or {}),
                                           **{"numerics.refine": refine}))
            row = _member(sc, min(t_end, scene.run.t_end))
            row.update(member=k, refine=refine)
            rows.append(row)
            print(f"{k:6d} {'on' if refine else 'off':>6} {row['status']:>10} {row['t']:7.3f} "
                  f"{row['L'] * 1e3:8.3f} {row['nodes']:6d} {row['nodes_max']:6d} {row['local']:7d} "
                  f"{row['turn']:6.3f} {row['length_error']:9.2e} {row['regrids']:7d} "
                  f"{row['wall']:7.1f}", flush=True)
    return rows


def paper_table() -> None:
    from ..engine import Filament
    from ..scene import load_scene

    print("| case | t50 (s) | t_dep (s) | nodes | nodes_max | regrids |")
    print("|---|---|---|---|---|---|")
    for name in PAPER:
        sc = replace(load_scene(ROOT / "scenarios" / "paper" / f"{name}.toml"), model="filament")
        fil = Filament(sc)
        _run_through_depletions(fil, sc.run.t_end, True)
        r = fil.resolution_summary
        t50 = f"{fil.t50:.6g}" if fil.t50 is not None else "-"
        tdep = f"{fil.t_dep:.6g}" if fil.t_dep is not None else "-"
        print(f"| {name} | {t50} | {tdep} | {sc.numerics.nodes} | {r['nodes_max']} | {r['regrids']} |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench resolution", description=__doc__.split("\n")[0])
    p.add_argument("--scene", default=str(MIXING))
    p.add_argument("--members", type=int, default=8)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--refine-off", action="store_true", help="each member also with numerics.refine = false")
    p.add_argument("--paper", action="store_true", help="the paper's cases instead")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="a scene value for every member (e.g. numerics.rtol=1e-4)")
    a = p.parse_args(argv)
    if a.paper:
        paper_table()
        return 0
    print(f"{'member':>6} {'refine':>6} {'status':>10} {'t (s)':>7} {'L (mm)':>8} {'nodes':>6} "
          f"{'max':>6} {'local':>7} {'turn':>6} {'len err':>9} {'regrids':>7} {'wall s':>7}")
    from ..scene import _parse_value

    settings = {}
    for item in a.set:
        key, _, value = item.partition("=")
        settings[key.strip()] = _parse_value(value.strip(), key.strip())
    mixing_table(Path(a.scene), a.members, a.seed, a.t_end, a.refine_off, settings)
    return 0
