"""The numbers in README.md that come from a run are what the code gives now.

Each such number sits next to the command that makes it; here the command runs again
(into a temporary folder) and the number it gives must round to the one written, to the
digits written: a caption that says 1.19e-5 holds while a fresh run gives 1.185e-5 to
1.195e-5.  The compile notice and wall times in the README are measurements of a
machine, not results, and are not checked.
"""
from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def caption() -> str:
    """The italic caption under the README's two figures."""
    m = re.search(r"^\*Above: (.*?)\*$", README, re.S | re.M)
    assert m, "no caption starting '*Above:' in README.md"
    return " ".join(m.group(1).split())


def half_unit(text: str) -> float:
    """Half a unit in the last digit written: '1.19e-5' -> 5e-8, '112' -> 0.5."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def test_half_unit_reads_the_digits_written():
    assert math.isclose(half_unit("1.19e-5"), 5e-8)
    assert half_unit("112") == 0.5 and math.isclose(half_unit("2.5e-05"), 5e-7)


def test_the_compare_caption_is_what_compare_gives_now(tmp_path, capsys):
    text = caption()
    assert "`filament compare scenarios/paper/pinned_skein.toml`" in text
    m = re.search(r"agree to within ([0-9.]+e-?[0-9]+) of Lmax", text)
    assert m, text
    written = float(m.group(1))
    out = tmp_path / "compare"
    assert main(["compare", str(REPO / "scenarios" / "paper" / "pinned_skein.toml"), "--out", str(out),
                 "--quiet"]) == 0
    printed = re.search(r"max \|L_full - L_reduced\| / Lmax = (\S+);", capsys.readouterr().out)
    now = json.loads((out / "compare.json").read_text())["max_abs_L_difference_over_Lmax"]
    assert printed and float(printed.group(1)) == float(f"{now:.2e}")
    assert abs(now - written) <= half_unit(m.group(1)), \
        f"README says {m.group(1)}, filament compare gives {now:.4g}: regenerate the figure and caption"


def test_the_render_caption_length_is_what_the_run_gives_now(tmp_path):
    text = caption()
    scene = "scenarios/curved/free_skein_extension_angle.toml"
    assert f"`filament run {scene} --out out/ext45 && filament render out/ext45`" in text
    m = re.search(r"at t = ([0-9.]+) s .*? the ([0-9.]+) um thread", text)
    assert m, text
    t_shown, L_shown = float(m.group(1)), m.group(2)
    out = tmp_path / "ext45"
    assert main(["run", str(REPO / scene), "--out", str(out), "--quiet", "--set", f"run.t_end={t_shown}",
                 "--set", "run.stop=t_end"]) == 0
    with open(out / "history.csv") as fh:
        rows = [r for r in csv.DictReader(fh)]
    t = np.array([float(r["t"]) for r in rows])
    L = np.array([float(r["L"]) for r in rows])
    assert abs(t[-1] - t_shown) < 1e-9
    assert abs(1e6 * L[-1] - float(L_shown)) <= half_unit(L_shown), \
        f"README says {L_shown} um at t = {t_shown} s, the run gives {1e6 * L[-1]:.2f} um"
