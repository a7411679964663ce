"""Mutated scenes: never a traceback.

Every bundled scene (``scenarios/**/*.toml``) is mutated, by a fixed seed, into
:data:`PER_SCENE` variants: one value made huge, tiny, negative, zero, NaN, infinite or
of the wrong type; a string emptied, lengthened or given a NUL; a list emptied or nested
deep; a table removed, replaced by a number, or given an unknown key; a setting the
scene lacks added with an odd value (error-controlled steps, a tiny output interval).  Each variant is
loaded (``parse_scene``) and checked by its model (``check_scene``): the outcome must be
a :class:`SceneError` of one line, or acceptance.  A sample of the accepted variants is
run for a few steps (``run_scene`` on a coarse grid, a short ``run.t_end``): it must end
completed with a finite, sane summary (L_final within Lmax, the length constraint kept),
or with a one-line refusal.  Anything else (another exception, a
message of several lines, a non-finite result) fails the test, naming the mutation.
A sample of the refused variants is also written as TOML and given to ``filament run``:
exit status 2, one line, no output folder.
"""
from __future__ import annotations

import copy
import math
import random
import tomllib
from pathlib import Path

import pytest

from filament.scene import SceneError, parse_scene, with_settings

REPO = Path(__file__).resolve().parents[1]
SCENES = sorted((REPO / "scenarios").rglob("*.toml"))
#: variants per bundled scene, and variants actually run (a few steps each)
PER_SCENE = 14
#: of which settings added to the scene (:data:`ADDED`)
PER_SCENE_ADDED = 2
RUNS = 30
SEED = 20261224
#: how the variants split (docs/output.md quotes these): a change to the checks, to the
#: bundled scenes or to the generator moves them, and the doc with them
REFUSED, ACCEPTED = 220, 116


def _leaves(node, path=()):
    """(path, value) of every value in the parsed TOML, tables and lists included."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):
            yield from _leaves(v, path + (i,))


def _replacements(value) -> list:
    if isinstance(value, bool):
        return ["yes", 1, None]
    if isinstance(value, (int, float)):
        v = float(value)
        return [1e308, -1e308, 1e-300, -1e-300, -v if v else -1.0, 0, 0.0, math.nan, math.inf,
                -math.inf, 10 ** 400, "abc", True, [v], {"x": v}, v * 1e12, v * 1e-12]
    if isinstance(value, str):
        return ["", "x" * 5000, "a\0b", 3, "no-such-choice", value * 200, " "]
    if isinstance(value, list):
        deep = 1.0
        for _ in range(40):
            deep = [deep]
        return [[], [math.nan] + value[1:], deep, "abc", value * 50, [value]]
    if isinstance(value, dict):
        return [None, 3, {}, dict(value, zzz_extra=1), "abc"]
    return []


#: settings a scene may lack, added with odd values: error-controlled steps, their limits,
#: and output intervals far below the step
ADDED = [(("numerics", "rtol"), v) for v in (1e-4, 1e-12, 0.5)] + [
    (("numerics", "dt_min"), 1e-300), (("numerics", "dt_max"), 1e-300),
    (("output", "history_every"), 1e-300), (("run", "stop"), "t_end"),
    (("numerics", "checkpoint_every"), 1e-300)]


def _mutate(data: dict, path: tuple, new):
    """``data`` with the value at ``path`` replaced (None: removed)."""
    out = copy.deepcopy(data)
    if not path:
        return out
    node = out
    for p in path[:-1]:
        node = node.setdefault(p, {}) if isinstance(node, dict) else node[p]
    if new is None:
        del node[path[-1]]
    else:
        node[path[-1]] = new
    return out


def _label(path, new) -> str:
    what = "removed" if new is None else repr(new)
    return f"{'.'.join(map(str, path)) or '(scene)'} = {what[:40]}"


def variants():
    """(scene file, mutation label, mutated data): deterministic, PER_SCENE per scene."""
    rng = random.Random(SEED)
    out = []
    for path in SCENES:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        options = [(p, new) for p, v in _leaves(data) if p for new in _replacements(v)]
        added = rng.sample(ADDED, PER_SCENE_ADDED)
        for p, new in rng.sample(options, PER_SCENE - PER_SCENE_ADDED) + added:
            out.append((path, _label(p, new), _mutate(data, p, new)))
    return out


VARIANTS = variants()


def _check(scene) -> None:
    if scene.model == "reduced":
        from filament.reduced import check_scene
    else:
        from filament.simulation import check_scene
    check_scene(scene)


def _outcome(path: Path, data: dict):
    """The accepted scene, or None after a one-line refusal (anything else raises)."""
    try:
        scene = parse_scene(data, source=str(path), base_dir=path.parent)
        _check(scene)
    except SceneError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.strip() and len(msg) < 1000, msg
        return None
    return scene


def test_the_generator_covers_every_scene_and_is_deterministic():
    assert len(SCENES) >= 20
    assert len(VARIANTS) == PER_SCENE * len(SCENES) >= 250
    assert {p for p, _, _ in VARIANTS} == set(SCENES)
    assert [label for _, label, _ in variants()] == [label for _, label, _ in VARIANTS]


@pytest.mark.filterwarnings("error::RuntimeWarning")   # a warning would be a second line
def test_every_variant_is_refused_in_one_line_or_accepted():
    failures = []
    refused = 0
    for path, label, data in VARIANTS:
        try:
            refused += _outcome(path, data) is None
        except Exception as exc:  # noqa: BLE001 - the point: nothing else may escape
            failures.append(f"{path.relative_to(REPO)}: {label}: {type(exc).__name__}: {exc}"[:300])
    assert failures == []
    assert (refused, len(VARIANTS) - refused) == (REFUSED, ACCEPTED)


def _short(scene):
    """The scene on a coarse grid for a few steps (a refusal of that is an outcome too)."""
    nm = scene.numerics
    sets = {"run.t_end": min(scene.run.t_end, 20 * nm.dt if nm.rtol is None else scene.run.t_end),
            "output.every": 0.0}
    if scene.model == "filament" and not scene.threads:
        sets["numerics.nodes"] = min(nm.nodes, 24)
    if nm.rtol is not None:
        sets["run.t_end"] = min(scene.run.t_end, 1e3 * nm.dt)
    return with_settings(scene, sets)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_sample_of_accepted_variants_runs_to_a_finite_summary(tmp_path):
    from filament.runner import run_scene

    rng = random.Random(SEED + 1)
    accepted = [(p, label, s) for p, label, d in VARIANTS if (s := _outcome(p, d)) is not None]
    sample = rng.sample(accepted, min(RUNS, len(accepted)))
    failures, ran = [], 0
    for i, (path, label, scene) in enumerate(sample):
        where = f"{path.relative_to(REPO)}: {label}"
        try:
            short = _short(scene)
            _check(short)
            summary = run_scene(short, tmp_path / f"run{i}", quiet=True)
        except SceneError as exc:
            if "\n" in str(exc):
                failures.append(f"{where}: a refusal of several lines: {exc}")
            continue
        except Exception as exc:  # noqa: BLE001
            failures.append(f"{where}: {type(exc).__name__}: {exc}"[:300])
            continue
        ran += 1
        for k in ("L_final", "Lmax", "wall_time_s", "max_length_error"):
            if not (isinstance(summary.get(k), (int, float)) and math.isfinite(summary[k])):
                failures.append(f"{where}: summary {k} = {summary.get(k)!r}")
        if summary.get("exit_status") != 0 or summary.get("status") != "completed":
            failures.append(f"{where}: status {summary.get('status')!r}, "
                            f"exit {summary.get('exit_status')!r}")
        # sane: the thread neither shrank below its start nor outgrew its stores, and kept
        # its length constraint
        elif not (0.0 < summary["L_final"] <= summary["Lmax"] * (1 + 1e-9)
                  and summary["max_length_error"] < 1e-3):
            failures.append(f"{where}: L_final {summary['L_final']!r} of Lmax {summary['Lmax']!r}, "
                            f"length error {summary['max_length_error']!r}")
    assert failures == []
    assert ran >= RUNS // 2


def _toml(value) -> str:
    """``value`` as TOML (tables inline, every key quoted): enough for the variants."""
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"


#: refused variants also put through the command line, as TOML files
CLI_CASES = 60


def test_refused_variants_are_one_line_and_exit_2_on_the_command_line(tmp_path, capsys):
    from filament.cli import main

    rng = random.Random(SEED + 2)
    refused = [(p, label, d) for p, label, d in VARIANTS if _outcome(p, d) is None]

    def refusal(path, data) -> str:
        try:
            _check(parse_scene(data, source=str(path), base_dir=path.parent))
        except SceneError as exc:
            return f"error: {exc}\n"
        return "(accepted)"

    failures = []
    for i, (path, label, data) in enumerate(rng.sample(refused, min(CLI_CASES, len(refused)))):
        scene = tmp_path / f"{path.stem}-{i}.toml"   # (no bundled scene reads another file)
        scene.write_text("".join(f"{_toml(str(k))} = {_toml(v)}\n" for k, v in data.items()))
        out = tmp_path / f"out{i}"
        code = main(["run", str(scene), "--out", str(out), "--quiet"])
        cap = capsys.readouterr()
        # the same refusal as through the API: the TOML text says what the data said
        if code != 2 or cap.err != refusal(path, data) or out.exists():
            failures.append(f"{path.relative_to(REPO)}: {label}: exit {code}, {cap.err[:200]!r}")
    assert failures == []
