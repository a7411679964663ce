"""``filament bench hydrodynamics``: the cost per step of each ``[hydrodynamics]`` effect.

For each scene, node count and variant (local drag, skein_flow, nonlocal, both; a variant
the full model refuses is reported as such) a stepper is built, warmed up, and timed over
``--steps`` steps of :meth:`filament.engine.Filament.advance`, best of ``--repeats``, the
variants in turn within each repeat (the machine is shared: the best run is the least
disturbed, and alternating lets the variants share the same load).  Prints ms per step and the ratio
to local drag.
"""
from __future__ import annotations

import argparse
import time

DEFAULT_SCENES = ("scenarios/paper/pinned_skein.toml", "scenarios/paper/free_skein_thread.toml")


def _stepper(scene, nodes: int, variant: str):
    """A warmed-up stepper of the variant, or the refusal's text."""
    from ..engine import Filament
    from ..simulation import check_scene
    from ..studies.hydro_study import variant_scene
    from ..scene import SceneError, with_settings

    sc = with_settings(variant_scene(scene, variant), {"numerics.nodes": nodes,
                                                      "run.stop": "t_end"})
    try:
        check_scene(sc)
    except SceneError:
        return "refused"
    fil = Filament(sc)
    fil.advance(20)
    return fil


def costs_per_step(scene, nodes: int, variants, steps: int, repeats: int) -> dict:
    """Best wall time per step (ms) of ``steps`` steps for each variant, the variants timed
    in turn within each repeat (so that they share the machine's load); or why not."""
    fils = {v: _stepper(scene, nodes, v) for v in variants}
    best = {v: float("inf") for v in variants}
    for _ in range(repeats):
        for v, fil in fils.items():
            if isinstance(fil, str):
                continue
            start = time.perf_counter()
            status = fil.advance(steps)
            best[v] = min(best[v], (time.perf_counter() - start) / steps)
            if status != "running":
                fils[v] = f"stopped: {status}"
    return {v: (1e3 * best[v] if not isinstance(fils[v], str) else fils[v]) for v in variants}


def main(argv=None) -> int:
    from ..studies.hydro_study import VARIANTS
    from ..scene import load_scene

    p = argparse.ArgumentParser(prog="filament bench hydrodynamics", description=__doc__)
    p.add_argument("scenes", nargs="*", default=list(DEFAULT_SCENES))
    p.add_argument("--nodes", default="64,256")
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args(argv)
    nodes = [int(n) for n in a.nodes.split(",")]
    variants = [v for v in a.variants.split(",") if v]
    print("| scene | N | " + " | ".join(f"{v} (ms/step)" for v in variants) + " | "
          + " | ".join(f"{v} / local" for v in variants if v != "local") + " |")
    print("|---|---|" + "---|" * (2 * len(variants) - 1))
    for path in a.scenes:
        scene = load_scene(path)
        for n in nodes:
            cost = costs_per_step(scene, n, variants, a.steps, a.repeats)
            cells = [f"{c:.4f}" if isinstance(c, float) else c for c in cost.values()]
            ratios = []
            for v in variants:
                if v == "local":
                    continue
                ok = isinstance(cost.get(v), float) and isinstance(cost.get("local"), float)
                ratios.append(f"{cost[v] / cost['local']:.2f}" if ok else "-")
            print(f"| {scene.name} | {n} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
    return 0
