"""The compiled kernels of the full filament model (numba).

Importing any of them first drops cached compiled code that an edit of another kernel
source made stale (:mod:`filament.kernels.cache`).
"""
from .cache import drop_stale_caches as _drop_stale_caches

_drop_stale_caches()
