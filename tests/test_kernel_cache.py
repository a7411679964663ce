"""The kernels' numba cache is dropped when any kernel source changes.

numba itself only notices a change in the file that defines a function, so a step
kernel that inlines a solver from another file would keep running a stale copy.
"""
import importlib.util

from filament.kernels.cache import STAMP, drop_stale_caches

SOURCE = '''
from numba import njit


@njit(cache=True)
def twice(x):
    return 2.0 * x
'''


def load(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def cached_files(folder):
    return sorted(f.name for f in folder.glob("*.nb[ic]"))


def test_cache_survives_unchanged_sources_and_is_dropped_after_an_edit(tmp_path):
    src = tmp_path / "kern.py"
    src.write_text(SOURCE)
    mod = load(src)
    assert mod.twice(2.0) == 4.0
    folder = tmp_path / "__pycache__"
    assert cached_files(folder)          # numba wrote its cache next to the source
    drop_stale_caches([mod])             # no stamp yet: treated as stale
    assert not cached_files(folder)
    assert (folder / STAMP).exists()
    mod = load(src)
    mod.twice(1.0)
    kept = cached_files(folder)
    assert kept
    drop_stale_caches([mod])             # same sources: the cache stays
    assert cached_files(folder) == kept
    src.write_text(SOURCE + "\n# an edit\n")
    drop_stale_caches([load(src)])       # changed source: dropped
    assert not cached_files(folder)
