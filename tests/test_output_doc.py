"""docs/output.md names every history.csv column and summary.json key a run writes
(full model in 2-D and 3-D, reduced model), with a unit column."""
from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "docs" / "output.md").read_text(encoding="utf-8")
SCENE = REPO / "scenarios" / "paper" / "pinned_skein.toml"
SMALL = ["--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4", "--quiet"]


def documented() -> set[str]:
    names = set()
    for line in DOC.splitlines():
        if line.startswith("| `"):
            first = line.split("|")[1]
            names.update(re.findall(r"`([^`]+)`", first))
    return names


@pytest.mark.parametrize("extra", [["--model", "reduced"], ["--model", "filament"],
                                   ["--model", "filament", "--set", "numerics.dimensions=3"]],
                         ids=["reduced", "filament-2d", "filament-3d"])
def test_every_column_and_key_is_documented(tmp_path, extra):
    out = tmp_path / "run"
    assert main(["run", str(SCENE), "--out", str(out), *SMALL, *extra]) == 0
    with open(out / "history.csv", newline="") as fh:
        columns = next(csv.reader(fh))
    names = documented()
    for c in columns:
        generic = re.sub(r"^(tail|head)_", "<end>_", c)
        assert c in names or generic in names, f"history.csv column {c!r} is not in docs/output.md"
    for key in json.loads((out / "summary.json").read_text()):
        assert key in names, f"summary.json key {key!r} is not in docs/output.md"


def test_every_column_and_key_of_several_threads_is_documented(tmp_path):
    text = SCENE.read_text().replace('model = "reduced"', 'model = "filament"')
    text += ('\n[[threads]]\nname = "a"\n[[threads]]\nname = "b"\nhead = { radius = 40e-6 }\n'
             'thread = { head_at = [0.0, 5.0e-4] }\n')
    scene = tmp_path / "threads.toml"
    scene.write_text(text)
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), *SMALL]) == 0
    with open(out / "history.csv", newline="") as fh:
        columns = next(csv.reader(fh))
    names = documented()
    assert columns[0] == "thread" and "thread" in names
    for c in columns:
        generic = re.sub(r"^(tail|head)_", "<end>_", c)
        assert c in names or generic in names, f"history.csv column {c!r} is not in docs/output.md"
    summary = json.loads((out / "summary.json").read_text())
    for key in summary:
        assert key in names, f"summary.json key {key!r} is not in docs/output.md"
    for key in summary["threads"]["b"]:
        assert key in names, f"summary.json threads key {key!r} is not in docs/output.md"


def test_every_run_file_is_documented():
    from filament.output.records import _RUN_FILES, RunLock
    for name in [*_RUN_FILES, RunLock.NAME]:
        if name in ("run.log", "scene.json"):
            continue  # names refused/cleared for older runs, not written today
        assert f"RUN/{name}" in DOC, name
