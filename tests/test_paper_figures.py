"""``filament figures paper`` writes where it is run (``./figures`` or ``--out``), like every
other command, and edits a document only when given one (``--doc FILE``).

The t50 grid (960 quadratures, ~20 s) is replaced by a made-up one where the document is
tested; what is checked there is where the table goes, not its numbers (tests/test_reduced.py
checks those).
"""
from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import numpy as np
import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
CASE_PNGS = ["paper_free_skein_thread.png", "paper_pinned_skein.png", "paper_pinned_thread.png",
             "paper_suction.png", "paper_two_skeins.png"]


def _docs_fingerprint() -> dict[str, str]:
    files = [*sorted((REPO / "docs" / "figures").glob("paper_*.png")), REPO / "docs" / "reduced.md"]
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def test_defaults_write_under_the_current_folder_and_edit_no_document():
    from filament.studies.figures import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["paper"])
    assert args.out == "figures" and args.doc is None


def test_figures_land_in_the_current_folder_not_in_the_checkout(tmp_path, monkeypatch, capsys):
    before = _docs_fingerprint()
    monkeypatch.chdir(tmp_path)
    assert main(["figures", "paper", "--no-grid", "--quiet"]) == 0
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == CASE_PNGS
    assert _docs_fingerprint() == before
    assert "wrote figures/paper_pinned_skein.png" in capsys.readouterr().out
    assert main(["figures", "paper", "--no-grid", "--quiet", "--out", "elsewhere/figs"]) == 0
    assert sorted(p.name for p in (tmp_path / "elsewhere" / "figs").iterdir()) == CASE_PNGS


PAGE = "# notes\n\nbefore\n\n<!-- pmin:begin -->\nold table\n<!-- pmin:end -->\n\nafter\n"


def test_the_table_goes_into_the_document_given_with_doc(tmp_path, monkeypatch, capsys):
    import filament.studies.figures as figures
    from filament.reduced.grid import PAPER_EXPONENTS, PAPER_FORCE_RATIOS

    grid = np.full((4, len(PAPER_EXPONENTS), len(PAPER_FORCE_RATIOS)), np.inf)
    grid[:2, :, -5:] = 0.1            # a made-up grid: only the largest P make it in A and B
    monkeypatch.setattr(figures, "quad_grid", lambda jobs=1, quiet=False: grid)
    monkeypatch.chdir(tmp_path)
    page = tmp_path / "page.md"
    page.write_text(PAGE)
    assert main(["figures", "paper", "--quiet", "--jobs", "1", "--doc", "page.md"]) == 0
    text = page.read_text()
    assert text.startswith("# notes\n\nbefore\n\n<!-- pmin:begin -->\n| case | m = 0 |")
    assert text.endswith("<!-- pmin:end -->\n\nafter\n") and "old table" not in text
    assert "| A pinned_thread | 1.43 (" in text and "| C free_skein_thread | never |" in text
    assert (tmp_path / "figures" / "paper_depletiontime_all.png").is_file()
    assert "table written to page.md" in capsys.readouterr().out


@pytest.mark.parametrize("argv, field", [
    (["--doc", "page.md"], "--doc must hold a <!-- pmin:begin --> line"),
    (["--doc", "missing.md"], "--doc must be a readable markdown file, got 'missing.md'"),
    (["--doc", "page.md", "--no-grid"], None),
    (["--jobs", "0"], "--jobs must be at least 1, got 0"),
])
def test_bad_doc_or_jobs_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv, field):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "page.md").write_text("# no markers here\n" if field and "hold" in field else PAGE)
    assert main(["figures", "paper", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert (field or "--doc needs the t50 grid, which --no-grid leaves out") in err
    assert not (tmp_path / "figures").exists()
