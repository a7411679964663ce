"""The README's set-up command, its short tour and docs/tutorial.md run as written, in
that order, in one folder, and the tutorial says what its commands print.

The commands are the lines of the ``sh`` code blocks: the README's "A short tour" block
and every ``sh`` block of the tutorial.  A comment on a command's own line ending in
``# exit status N: ...`` (the tour), or a line ``# exit status N: ...`` under it (the
tutorial), says the command exits with N; otherwise it must exit 0.  In the tutorial a
line starting with ``#`` under a command is what the command printed: ``...`` stands for
what changes from machine to machine (wall times), every other piece must appear in the
command's output.  They run in one shell, in order, in a fresh folder that looks like a
clone (the repository's ``scenarios/`` and ``viz/``, a ``.venv`` that is the running
interpreter's), after the ``filament`` command of the README's first set-up line, so a
folder written twice (the second time refused, exit 2) is caught.  The ParaView
commands run only where pvbatch and xvfb-run are installed (CI installs them).  The
wall time of every command is printed (``pytest -s``): docs/tutorial.md's table of times
comes from it.
"""
from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MARK = "@@tutorial-status@@"


def sh_blocks(text: str) -> list[list[str]]:
    """The lines of every ```sh block of a markdown text."""
    return [b.strip("\n").splitlines() for b in re.findall(r"^```sh\n(.*?)^```", text, re.S | re.M)]


#: a command's own comment saying it is meant to fail: ``cmd   # exit status 2: why``
_TRAILING_STATUS = re.compile(r"\s#\s*exit status (\d+)\b")


def _command(line: str) -> dict:
    m = _TRAILING_STATUS.search(line)
    return {"command": line.strip(), "status": int(m.group(1)) if m else 0, "pieces": []}


def tutorial_commands(text: str) -> list[dict]:
    """Commands of the ```sh blocks, each with the status and output pieces shown under it."""
    cmds = []
    for block in sh_blocks(text):
        for line in block:
            if not line.strip():
                continue
            if line.startswith("#"):
                assert cmds, f"output line before any command: {line!r}"
                shown = line[1:].strip()
                m = re.match(r"exit status (\d+):\s*(.*)", shown)
                if m:
                    cmds[-1]["status"] = int(m.group(1))
                    shown = m.group(2)
                cmds[-1]["pieces"] += [p.strip() for p in shown.split("...") if p.strip()]
            else:
                cmds.append(_command(line))
    return cmds


def section(text: str, heading: str) -> str:
    """The text of the markdown section ``## heading`` (up to the next ``## ``)."""
    m = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert m, f"no section '## {heading}'"
    return m.group(1)


def tour_commands(readme: str) -> list[dict]:
    """The commands of the README's "A short tour" (its one ```sh block)."""
    (block,) = sh_blocks(section(readme, "A short tour"))
    return [_command(line) for line in block if line.strip() and not line.startswith("#")]


def readme_run_commands(text: str) -> list[str]:
    """The ``filament`` commands of the README's first set-up line (after venv and pip)."""
    first = sh_or_plain_blocks(text)[0]
    parts = [p.strip() for p in " ".join(first).split("&&")]
    assert parts[0].startswith("python3 -m venv .venv"), parts
    return [p for p in parts if p.startswith(".venv/bin/filament ")]


def sh_or_plain_blocks(text: str) -> list[list[str]]:
    return [b.strip("\n").splitlines() for b in re.findall(r"^```[a-z]*\n(.*?)^```", text, re.S | re.M)]


def _fresh_clone_like(root: Path) -> None:
    """Scenes and viz/ of the repository, and a .venv whose filament is the one under test."""
    for name in ("scenarios", "viz"):
        (root / name).symlink_to(REPO / name)
    venv = Path(sys.prefix)
    if sys.prefix != sys.base_prefix and (venv / "bin" / "activate").is_file() \
            and (venv / "bin" / "filament").is_file():
        (root / ".venv").symlink_to(venv)
        return
    # not running in a venv: a stand-in with the same two entry points
    bin_ = root / ".venv" / "bin"
    bin_.mkdir(parents=True)
    (bin_ / "activate").write_text(f'export PATH="{bin_}:$PATH"\n')
    (bin_ / "filament").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m filament.cli "$@"\n')
    (bin_ / "filament").chmod(0o755)


def _run_in_one_shell(commands: list[str], cwd: Path, timeout: float) -> list[tuple[int, str, float]]:
    """Each command's exit status, output and wall time (s), the commands run in order in one
    bash (so ``. .venv/bin/activate`` holds for the ones after it)."""
    script = ["exec 2>&1"]
    for c in commands:
        if c.startswith("xvfb-run"):
            # pvbatch aborting (SIGABRT, 134) in its OpenGL start-up while other X servers
            # start on the machine: one retry for that crash only (as in test_paraview)
            c = f"{c}; s=$?; if [ $s -eq 134 ]; then {c}; else (exit $s); fi"
        script += ["t0=$(date +%s.%N)", c, f's=$?; echo "{MARK} $s $t0 $(date +%s.%N)"']
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHONPATH"))}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"   # `filament` only through the venv, as for a reader
    env["MPLBACKEND"] = "Agg"
    r = subprocess.run(["bash", "-c", "\n".join(script)], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    results, out = [], r.stdout
    for _ in commands:
        before, sep, rest = out.partition(MARK)
        assert sep, f"the shell stopped early; output so far:\n{r.stdout[-3000:]}"
        marks, _, out = rest.partition("\n")
        status, t0, t1 = marks.split()
        results.append((int(status), before, float(t1) - float(t0)))
    return results


def test_the_parser_reads_commands_status_and_output():
    text = "```sh\na --x\n# t50 1.5 s, ... steps in ... -> out/a\nb\n# exit status 2: error: b\n```\n"
    assert tutorial_commands(text) == [
        {"command": "a --x", "status": 0, "pieces": ["t50 1.5 s,", "steps in", "-> out/a"]},
        {"command": "b", "status": 2, "pieces": ["error: b"]}]


def test_the_tour_parser_reads_its_block_and_the_marked_failures():
    readme = ("# x\n\n## Set-up\n\n```\nnot this\n```\n\n## A short tour\n\nText.\n\n```sh\n"
              "a --out out/a      # what it does\n"
              "a --out out/a      # exit status 2: out/a holds a run\n"
              "b | c              # a pipe, run as written\n"
              "```\n\n## Next\n\n```sh\nnot this either\n```\n")
    assert tour_commands(readme) == [
        {"command": "a --out out/a      # what it does", "status": 0, "pieces": []},
        {"command": "a --out out/a      # exit status 2: out/a holds a run", "status": 2, "pieces": []},
        {"command": "b | c              # a pipe, run as written", "status": 0, "pieces": []}]


def test_a_folder_written_twice_and_a_pasted_pipe_are_caught(tmp_path):
    """What the run catches: the second command into one folder exits 2, and a line of
    alternatives written with '|' is a pipe into commands that do not exist (127)."""
    _fresh_clone_like(tmp_path)
    cmds = [". .venv/bin/activate",
            "filament run scenarios/paper/pinned_thread.toml --out out/A --quiet",
            "filament run scenarios/paper/pinned_thread.toml --out out/A --quiet",
            "filament scenes | profile | accuracy"]
    (s0, _, _), (s1, _, _), (s2, out, _), (s3, _, _) = _run_in_one_shell(cmds, tmp_path, timeout=300)
    assert (s0, s1, s2) == (0, 0, 2) and "already holds a run" in out
    assert s3 == 127


@pytest.mark.slow
def test_the_readme_tour_and_the_tutorial_run_as_written_in_one_folder(tmp_path):
    readme_text = (REPO / "README.md").read_text()
    setup = [_command(c) for c in readme_run_commands(readme_text)]
    tour = tour_commands(readme_text)
    tutorial = tutorial_commands((REPO / "docs" / "tutorial.md").read_text())
    assert setup and len(tour) >= 15 and len(tutorial) >= 10
    assert tour[0]["command"] == ". .venv/bin/activate" == tutorial[0]["command"]
    assert any(c["status"] == 2 for c in tour) and any(c["status"] == 2 for c in tutorial)
    have_paraview = shutil.which("pvbatch") and shutil.which("xvfb-run")
    todo = [(where, c) for where, cmds in (("README set-up", setup), ("README tour", tour),
                                           ("docs/tutorial.md", tutorial))
            for c in cmds if have_paraview or not c["command"].startswith("xvfb-run")]
    _fresh_clone_like(tmp_path)
    # kernels not yet in numba's cache compile in here; after them the commands take ~3 min
    results = _run_in_one_shell([c["command"] for _, c in todo], tmp_path, timeout=3600)
    print("\n| where | command | wall (s) |\n|---|---|---|")
    for (where, c), (status, out, wall) in zip(todo, results):
        shown = re.split(r"\s+#\s", c["command"])[0]
        print(f"| {where} | `{shown}` | {wall:.1f} |")
    print(f"| | total | {sum(r[2] for r in results):.0f} |")
    for (where, c), (status, out, wall) in zip(todo, results):
        assert status == c["status"], f"{where}: {c['command']}\nexit {status}:\n{out[-3000:]}"
        for piece in c["pieces"]:
            assert piece in out, f"{where}: {c['command']}\nprinted:\n{out[-3000:]}\nnot: {piece!r}"
    # what the tour and the tutorial say the commands leave
    for made in ("out/A/render/frames.gif", "out/free_skein_thread-compare/compare.png",
                 "out/multi/skein_comb/frames.pvd", "out/multi/skein_pair/summary.json",
                 "out/neighbours/neighbours.csv", "figures/paper_pinned_skein.png",
                 "out/B-full/render/frames.gif", "out/B-compare/compare.png", "out/B-sweep/sweep.png",
                 "out/comb/frames.pvd", "out/pair/summary.json"):
        assert (tmp_path / made).is_file(), made


# ----------------------------------------------------------------------------- progress
class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_closes_a_depleted_run_full_with_the_reason(monkeypatch):
    """tqdm on a terminal: a run that stops at t = 0.2258 s of t_end = 0.3 s ends its bar at
    100 % with the reason, not at 75 %."""
    from filament.progress import Progress

    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    p = Progress(0.3)
    for t in (0.1, 0.2, 0.2258):
        p.update(t)
    p.close("all skeins depleted")
    p.close()                      # a second close (the runner's finally) prints nothing more
    last = term.getvalue().replace("\r", "\n").strip().splitlines()[-1]
    assert "100%" in last and "0.2258/0.2258 s" in last and "all skeins depleted" in last


def test_progress_without_terminal_ends_with_one_line_of_reason(monkeypatch):
    from filament.progress import Progress

    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    p = Progress(0.3)
    for t in (0.1, 0.2258):
        p.update(t)
    p.close("all skeins depleted")
    assert log.getvalue().strip().splitlines()[-1].startswith("t = 0.2258 s: all skeins depleted (")


def test_a_run_reports_its_compile_apart_from_its_wall_time(tmp_path):
    """A full-model run warms its kernels up before its first step (compile, or load from
    numba's cache) and reports that as compile_time_s; wall_time_s is the simulation's."""
    import json

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "filament.cli", "run",
                        str(REPO / "scenarios" / "paper" / "pinned_skein.toml"), "--model", "filament",
                        "--set", "run.t_end=0.01", "--out", str(out)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["compile_time_s"] > 0.0 and summary["wall_time_s"] > 0.0
    if "compiling kernels" in r.stderr:      # a cold cache: announced, with its duration
        took = float(re.search(r"done in (\d+) s", r.stderr).group(1))
        assert abs(took - summary["compile_time_s"]) <= 1.0


def test_the_compile_notice_says_how_long_it_took(monkeypatch):
    """A warm-up longer than ANNOUNCE_AFTER_S is announced, with its duration; a short one
    (numba's cache loaded) and a quiet run say nothing."""
    import time

    from filament import progress as P

    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    monkeypatch.setattr(P, "ANNOUNCE_AFTER_S", 0.05)
    p = P.Progress(0.3)
    took = p.warm_up(lambda: time.sleep(0.3))
    assert took >= 0.3
    assert re.fullmatch(r"compiling kernels for this run \(numba, cached for the next\)\.\.\. "
                        r"done in \d+ s\n", log.getvalue()), log.getvalue()
    p.update(0.1)
    p.close()
    before = log.getvalue()
    assert P.Progress(0.3).warm_up(lambda: None) < 0.05
    assert log.getvalue() == before
    quiet = P.Progress(0.3, quiet=True)
    quiet.warm_up(lambda: time.sleep(0.2))
    quiet.close("all skeins depleted")
    assert log.getvalue() == before
