"""``filament bench startup``: what the first run costs, from an empty numba cache.

Runs ``filament run scenarios/paper/pinned_skein.toml --model filament`` (the README's
first command: 2,258 steps at N = 32, frames every 5 ms) as a fresh process, first
with an empty numba cache (cold: every kernel it calls compiles), then again with that
cache (warm).  For each: wall time, the child's CPU time (user + system: what the
compile costs on a machine whose other core is busy), its peak memory, and the
``compile_time_s`` its summary reports.  ``--scenes`` adds the first compile of other
bundled scenes, each from an empty cache and cut short with ``run.t_end`` (the
compile does not depend on it); ``--cache-dir`` uses a given cache folder instead of
a temporary one (empty it first for a cold start).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..bundled import bundled_root
from .speed import machine

ROOT = bundled_root()  # the repository in a checkout; the package with the bundled scenes when installed
FIRST = "scenarios/paper/pinned_skein.toml"
#: scenes whose first compile is measured by --scenes, with what cuts their run short
OTHER_SCENES = {
    "scenarios/paper/pinned_skein.toml --set numerics.rtol=1e-5": "run.t_end=0.01",
    "scenarios/curved/free_skein_extension_angle.toml": "run.t_end=0.005",
    "scenarios/curved/cellular.toml": "run.t_end=0.01",
    "scenarios/multi/skein_comb.toml": "run.t_end=0.002",
    "scenarios/multi/skein_pair.toml": "run.t_end=0.0005",
    "scenarios/hard/stiff_wave.toml": "run.t_end=0.01",
}


def _folder_bytes(folder: Path) -> int:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())


def _run(cache: str, out: Path, scene: str, extra: list[str]) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    words = scene.split()
    cmd = [sys.executable, "-m", "filament.cli", "run", str(ROOT / words[0]), *words[1:],
           "--model", "filament", "--out", str(out), "--force", "--quiet", *extra]
    t0 = time.perf_counter()
    child = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)   # this child's own CPU time and peak memory
    wall = time.perf_counter() - t0
    child.returncode = os.waitstatus_to_exitcode(status)
    if child.returncode != 0:
        raise subprocess.CalledProcessError(child.returncode, cmd)
    summary = json.loads((out / "summary.json").read_text())
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024.0, "compile": summary.get("compile_time_s", float("nan")),
            "cache_mb": _folder_bytes(Path(cache)) / 1e6 if Path(cache).is_dir() else 0.0}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="filament bench startup", description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3, help="warm runs (the best is reported)")
    p.add_argument("--scenes", action="store_true",
                   help="also the first compile of other bundled scenes, each from an empty cache")
    p.add_argument("--cache-dir", help="numba cache folder to use (default: a new temporary one)")
    args = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cache = args.cache_dir or os.path.join(tmp, "numba-cache")
        out = Path(tmp) / "run"
        cold = _run(cache, out, FIRST, [])
        rows.append(("README's first command, cold (empty numba cache)", cold))
        warm = min((_run(cache, out, FIRST, []) for _ in range(args.repeat)), key=lambda r: r["wall"])
        rows.append((f"the same, warm (cached kernels), best of {args.repeat}", warm))
        if args.scenes:
            for k, (scene, cut) in enumerate(OTHER_SCENES.items()):
                own = os.path.join(tmp, f"cache-{k}")
                rows.append((f"`{scene}`, cold", _run(own, out, scene, ["--set", cut])))
    print(f"machine: {machine()}")
    print()
    print("| start | wall (s) | CPU (s) | compile_time_s | peak memory (MB) | numba cache (MB) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in rows:
        print(f"| {name} | {r['wall']:.1f} | {r['cpu']:.1f} | {r['compile']:.1f} | {r['rss_mb']:.0f} "
              f"| {r['cache_mb']:.1f} |")
    return 0
