"""The distribution: its name, its package list, its metadata (Python version, Project-URLs,
classifiers, CITATION.cff), and a wheel that works outside the checkout.

The wheel test builds the wheel (``pip wheel``), installs it without dependencies into
a fresh venv that borrows the test environment's third-party packages (a ``.pth``
line: their own ``.pth`` files, among them the editable install of this checkout,
are not processed), and runs the commands from an empty temporary folder.
"""
from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import sysconfig
import tomllib
import venv
from pathlib import Path

import pytest
from setuptools import find_packages

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def test_distribution_name_differs_from_the_import_name_and_is_used_in_hints():
    """'filament' on PyPI is another project: every install hint names the distribution."""
    name = PYPROJECT["project"]["name"]
    assert name == "hagfish-filament"
    assert PYPROJECT["project"]["scripts"] == {"filament": "filament.cli:main"}
    hints = []
    for p in [*REPO.glob("filament/**/*.py"), *REPO.glob("docs/*.md"), REPO / "README.md"]:
        text = p.read_text(encoding="utf-8")
        hints += [(p.name, line) for line in text.splitlines() if "pip install 'filament" in line
                  or 'pip install "filament' in line or "pip install filament" in line]
    assert hints == []


def test_every_subpackage_is_in_the_wheel_list():
    """pyproject.toml lists packages explicitly (the bundled data needs package-dir):
    a new subpackage of filament/ must be added there."""
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = set(find_packages(str(REPO), include=["filament", "filament.*"]))
    assert found - listed == set()
    assert {"filament.scenarios", "filament.viz"} <= listed
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    assert (REPO / "CHANGELOG.md").is_file()


# ----------------------------------------------------------------------------- Python version
#: standard-library modules and names younger than the oldest Python anyone would declare
STDLIB_SINCE = {"tomllib": (3, 11), "zoneinfo": (3, 9), "graphlib": (3, 9)}
NAMES_SINCE = {("typing", "Self"): (3, 11), ("typing", "LiteralString"): (3, 11),
               ("typing", "Never"): (3, 11), ("typing", "assert_never"): (3, 11),
               ("typing", "override"): (3, 12), ("datetime", "UTC"): (3, 11)}


def _declared_python() -> tuple[int, int]:
    m = re.fullmatch(r">=\s*(\d+)\.(\d+)", PYPROJECT["project"]["requires-python"].strip())
    assert m, PYPROJECT["project"]["requires-python"]
    return int(m.group(1)), int(m.group(2))


def _guarded(parents: list[ast.AST]) -> bool:
    """Inside ``try: ... except ImportError`` (or ModuleNotFoundError), or under an
    ``if sys.version_info ...`` test: the import has a fallback."""
    for node in parents:
        if isinstance(node, ast.Try):
            for h in node.handlers:
                names = [h.type] if not isinstance(h.type, ast.Tuple) else list(h.type.elts)
                if any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError")
                       for n in names):
                    return True
        if isinstance(node, ast.If) and "version_info" in ast.unparse(node.test):
            return True
    return False


def needed_python(source: str) -> dict[str, tuple[int, int]]:
    """What one module's unguarded imports need: {what: (major, minor)}."""
    need: dict[str, tuple[int, int]] = {}

    def visit(node, parents):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and not _guarded(parents):
            if isinstance(node, ast.Import):
                mods = [(a.name.split(".")[0], None) for a in node.names]
            elif node.level == 0 and node.module:
                mods = [(node.module.split(".")[0], a.name) for a in node.names]
            else:
                mods = []
            for mod, name in mods:
                if mod in STDLIB_SINCE:
                    need[mod] = STDLIB_SINCE[mod]
                if (mod, name) in NAMES_SINCE:
                    need[f"{mod}.{name}"] = NAMES_SINCE[(mod, name)]
        for child in ast.iter_child_nodes(node):
            visit(child, parents + [node])

    visit(ast.parse(source), [])
    return need


def test_the_version_check_sees_unguarded_imports_only():
    assert needed_python("import tomllib\n") == {"tomllib": (3, 11)}
    assert needed_python("from typing import Self\n") == {"typing.Self": (3, 11)}
    assert needed_python("try:\n    import tomllib\nexcept ImportError:\n    import tomli as tomllib\n") == {}
    assert needed_python("import sys\nif sys.version_info >= (3, 11):\n    import tomllib\n") == {}
    assert needed_python("def f():\n    import tomllib\n") == {"tomllib": (3, 11)}


def test_requires_python_is_what_the_code_imports():
    """requires-python is the oldest Python on which every module imports and parses: the
    newest standard-library module imported without a fallback sets it, the grammar of
    every file must be that version's, and the classifiers and the README say the same."""
    declared = _declared_python()
    need = {}
    for path in sorted([*REPO.glob("filament/**/*.py"), *REPO.glob("viz/*.py")]):
        source = path.read_text(encoding="utf-8")
        ast.parse(source, feature_version=declared)   # no syntax newer than declared
        for what, version in needed_python(source).items():
            need.setdefault(version, []).append(f"{path.relative_to(REPO)}: {what}")
    newest = max(need, default=(3, 0))
    assert newest <= declared, f"requires-python >={declared[0]}.{declared[1]}, but {need[newest]}"
    assert newest == declared, f"requires-python could be >={newest[0]}.{newest[1]}"
    classifiers = PYPROJECT["project"]["classifiers"]
    minors = sorted(int(c.rsplit(".", 1)[1]) for c in classifiers
                    if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c))
    assert minors and minors[0] == declared[1], classifiers
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert f"Python >= {declared[0]}.{declared[1]}" in readme
    assert not re.search(r"Python >= 3\.(?!%d\b)\d+" % declared[1], readme)


# ----------------------------------------------------------------------------- metadata
PROJECT_ADDRESS = "https://github.com/hagfish-filament/filament"


def test_project_urls_and_classifiers():
    urls = {k.lower(): v for k, v in PYPROJECT["project"]["urls"].items()}
    assert {"source", "documentation", "issues"} <= set(urls)
    assert urls["source"] == PROJECT_ADDRESS
    assert urls["issues"] == PROJECT_ADDRESS + "/issues"
    assert all(v.startswith(PROJECT_ADDRESS + "/") for k, v in urls.items() if k != "source")
    trove = pytest.importorskip("trove_classifiers")
    classifiers = PYPROJECT["project"]["classifiers"]
    assert [c for c in classifiers if c not in trove.classifiers] == []
    assert "License :: OSI Approved :: MIT License" in classifiers
    assert any(c.startswith("Topic :: Scientific/Engineering") for c in classifiers)


def test_citation_file_cites_the_paper():
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((REPO / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["message"]
    assert cff["version"] == PYPROJECT["project"]["version"]
    assert cff["repository-code"] == PROJECT_ADDRESS
    paper = cff["preferred-citation"]
    assert paper["title"] == "Unraveling hagfish slime"
    assert [a["family-names"] for a in paper["authors"]] == ["Chaudhary", "Ewoldt", "Thiffeault"]
    assert {"type": "other", "value": "arXiv:1809.05914", "description": "arXiv preprint"} \
        in paper["identifiers"]
    assert paper["url"] == "https://arxiv.org/abs/1809.05914"


def test_scenes_command_lists_locates_and_copies(tmp_path, capsys):
    from filament.cli import main

    assert main(["scenes"]) == 0
    listing = capsys.readouterr().out
    assert "scenarios/paper/pinned_skein.toml" in listing and "scenarios/curved/shear_skein.toml" in listing
    assert main(["scenes", "path", "viz/paraview_render.py"]) == 0
    assert Path(capsys.readouterr().out.strip()) == REPO / "viz" / "paraview_render.py"
    assert main(["scenes", "copy", str(tmp_path / "mine")]) == 0
    assert (tmp_path / "mine" / "scenarios" / "paper" / "pinned_skein.toml").read_bytes() == \
        (REPO / "scenarios" / "paper" / "pinned_skein.toml").read_bytes()
    assert (tmp_path / "mine" / "viz" / "paraview_render.py").is_file()
    capsys.readouterr()
    assert main(["scenes", "copy", str(tmp_path / "mine")]) == 2  # refuses to overwrite
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert main(["scenes", "path", "scenarios/paper/nothing.toml"]) == 2


def test_a_bundled_scene_is_found_from_another_folder(tmp_path, monkeypatch, capsys):
    from filament.scene import load_scene

    monkeypatch.chdir(tmp_path)
    scene = load_scene("scenarios/paper/pinned_thread.toml")
    assert Path(scene.source) == REPO / "scenarios" / "paper" / "pinned_thread.toml"
    assert "bundled" in capsys.readouterr().err


def _fresh_venv_with_wheel(tmp_path: Path) -> Path:
    wheels = tmp_path / "wheels"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels),
                        str(REPO)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    (wheel,) = wheels.glob("hagfish_filament-*.whl")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                        text=True).strip())
    # third-party packages of this environment (numpy, numba, pyvista, ...); a path line in
    # a .pth is appended to sys.path without running that folder's own .pth files
    (site / "borrowed_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                        str(wheel)], capture_output=True, text=True, timeout=300)
    if r.returncode != 0 and "no such option: --python" in r.stderr:  # pip < 22.3
        pytest.skip("pip too old for --python")
    assert r.returncode == 0, r.stderr[-3000:]
    return env_dir


@pytest.mark.wheel
def test_installed_wheel_works_outside_the_checkout(tmp_path):
    env_dir = _fresh_venv_with_wheel(tmp_path)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"

    def run(*cmd, timeout=240):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=work, env=env)
        assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-2000:])
        return r

    py, filament = str(env_dir / "bin" / "python"), str(env_dir / "bin" / "filament")
    where = run(py, "-c", "import filament, filament.bundled as b; print(filament.__file__); print(b.bundled_root())")
    module_file, root = where.stdout.split()
    assert Path(module_file).is_relative_to(env_dir) and Path(root).is_relative_to(env_dir)
    # the metadata pip shows: Project-URLs, classifiers, the Python it needs
    meta = run(py, "-c", "import importlib.metadata as m; d = m.metadata('hagfish-filament'); "
               "print('\\n'.join(f'{k}: {v}' for k, v in d.items()))").stdout
    for label in ("Source", "Documentation", "Issues"):
        assert f"Project-URL: {label}, {PYPROJECT['project']['urls'][label]}" in meta, meta
    assert f"Requires-Python: {PYPROJECT['project']['requires-python']}" in meta
    assert all(f"Classifier: {c}" in meta for c in PYPROJECT["project"]["classifiers"])
    # the tutorial's first command, as written, from a folder without scenarios/
    r = run(filament, "run", "scenarios/paper/pinned_thread.toml", "--out", "A", "--quiet")
    assert "bundled" in r.stderr and (work / "A" / "summary.json").is_file()
    run(filament, "figures", "paper", "--no-grid", "--quiet")
    assert sorted(p.name for p in (work / "figures").glob("*.png")) == [
        "paper_free_skein_thread.png", "paper_pinned_skein.png", "paper_pinned_thread.png",
        "paper_suction.png", "paper_two_skeins.png"]
    script = Path(run(filament, "scenes", "path", "viz/paraview_render.py").stdout.strip())
    assert script.is_relative_to(env_dir) and "PVDReader" in script.read_text()
    run(filament, "scenes", "copy", "mine")
    assert len(list((work / "mine" / "scenarios").glob("*/*.toml"))) == len(list((REPO / "scenarios").glob("*/*.toml")))
