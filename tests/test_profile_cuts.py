"""``filament bench profile`` cuts the step kernel at marked lines; each must exist once.

The benchmark edits a copy of filament/kernels/step.py; if the kernel is edited so
that a marker disappears or repeats, the profile would silently time the wrong
section.  (Only the source is checked here: compiling the cuts is the benchmark.)
"""
import ast

import pytest

from filament.benchmarks.profile import CUTS, cut_source


@pytest.mark.parametrize("k", range(len(CUTS)))
def test_every_cut_is_placed_once_and_compiles_as_python(k):
    src = cut_source(k)
    ast.parse(src)
    expected = 0 if CUTS[k][1] is None else 1
    assert src.count("if par[0] > -1.0:") == expected
