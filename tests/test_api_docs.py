"""The API reference builds from the docstrings with pdoc, without a warning (docs/api/build.py)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("api_build", REPO / "docs" / "api" / "build.py")
api_build = importlib.util.module_from_spec(spec)
spec.loader.exec_module(api_build)


def test_api_reference_builds_without_warnings(tmp_path):
    problems = api_build.build(tmp_path)
    assert problems == []
    pages = {p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.html")}
    assert {"filament.html", "filament/runs.html", "filament/scene.html", "filament/output/xdmf.html",
            "filament/engine.html"} <= pages
    top = (tmp_path / "filament.html").read_text(encoding="utf-8")
    assert "load_run" in top and "history.csv" in top  # load_run's docstring is on the front page
    runs = (tmp_path / "filament" / "runs.html").read_text(encoding="utf-8")
    assert 'href="#read_frame_arrays"' in runs  # a :func: role became a link


def test_a_docstring_problem_fails_the_build(tmp_path, monkeypatch):
    """The check can fail: an annotation pdoc cannot evaluate is a warning."""
    (tmp_path / "broken_api_example.py").write_text(
        '"""A module."""\n\ndef f(x: "NoSuchType") -> int:\n    """Uses an unknown type."""\n    return 1\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    problems = api_build.build(tmp_path / "html", ["broken_api_example"])
    sys.modules.pop("broken_api_example", None)
    assert problems and "NoSuchType" in " ".join(problems)


def test_without_pdoc_the_build_says_which_extra_in_one_line(tmp_path):
    """pdoc missing (hidden from the import system): one line naming the extra, exit 2."""
    script = REPO / "docs" / "api" / "build.py"
    hide_pdoc = ("import runpy, sys; sys.modules['pdoc'] = None; "
                 f"sys.argv = [{str(script)!r}, {str(tmp_path / 'html')!r}]; "
                 f"runpy.run_path({str(script)!r}, run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", hide_pdoc], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and ".[docs]" in lines[0] and "pdoc" in lines[0], r.stderr
    assert not (tmp_path / "html").exists()
