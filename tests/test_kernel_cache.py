"""The kernels' numba cache is dropped when any kernel source changes.

numba itself only notices a change in the file that defines a function, so a step
kernel that inlines a solver from another file would keep running a stale copy.  The
guard finds numba's cache folders as numba does, so it also holds with
``NUMBA_CACHE_DIR`` set (a shared or read-only install).
"""
import os
import subprocess
import sys
import textwrap

from filament.kernels.cache import STAMP, cache_folder, drop_stale_caches, kernel_sources

SOURCE = '''
from numba import njit


@njit(cache=True)
def twice(x):
    return 2.0 * x
'''

# compiles kern.py's function (caching it), then runs the guard with kern.py and
# helper.py as sources (kern.py inlining helper.py, say) and prints what is cached
SCRIPT = textwrap.dedent('''
    import importlib.util, sys
    from pathlib import Path
    from filament.kernels.cache import cache_folder, drop_stale_caches
    src, helper, action = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    if action == "compile":
        spec = importlib.util.spec_from_file_location(src.stem, src)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        assert mod.twice(2.0) == 4.0
    else:
        drop_stale_caches([src, helper], owners=[src])
    folder = cache_folder(src)
    print(folder)
    print(" ".join(sorted(f.name for f in folder.glob("*.nb[ic]"))))
''')


def run(tmp_path, action, env):
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "src" / "kern.py"),
                          str(tmp_path / "src" / "helper.py"), action],
                         env=env, capture_output=True, text=True, check=True).stdout.split("\n")
    return out[0], out[1].split()


def check_guard(tmp_path, env):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "kern.py").write_text(SOURCE)
    (tmp_path / "src" / "helper.py").write_text("X = 1\n")
    folder, cached = run(tmp_path, "compile", env)
    assert cached, "numba wrote no cache"
    folder, cached = run(tmp_path, "guard", env)      # no stamp yet: treated as stale
    assert not cached
    assert os.path.exists(os.path.join(folder, STAMP))
    _, kept = run(tmp_path, "compile", env)
    _, cached = run(tmp_path, "guard", env)           # same sources: the cache stays
    assert cached == kept and kept
    (tmp_path / "src" / "helper.py").write_text("X = 2\n")   # an edit of the inlined file
    _, cached = run(tmp_path, "guard", env)
    assert not cached
    return folder


def test_cache_beside_the_sources_is_dropped_after_an_edit(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    folder = check_guard(tmp_path, env)
    assert folder == str(tmp_path / "src" / "__pycache__")


def test_cache_in_numba_cache_dir_is_dropped_after_an_edit(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    folder = check_guard(tmp_path, env)
    assert folder.startswith(str(tmp_path / "cache"))


def test_every_kernel_source_and_the_laws_are_guarded():
    names = {p.name for p in kernel_sources()}
    assert {"step.py", "native.py", "control.py", "threads.py", "cache.py"} <= names
    assert "laws.py" in names
    assert all(cache_folder(p) is not None for p in kernel_sources())
