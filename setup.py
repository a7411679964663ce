"""The compiled core of the step kernel (filament/kernels/core/*.c), built as the
extension module filament.kernels._core; everything else is in pyproject.toml."""
import sys

from setuptools import Extension, setup

# -O3 unrolls the block loops of the fixed block sizes; contraction into fused
# multiply-adds where the machine has them (as the numba kernels do)
flags = [] if sys.platform == "win32" else ["-O3", "-ffp-contract=fast", "-std=c99"]

setup(ext_modules=[Extension(
    "filament.kernels._core",
    sources=["filament/kernels/core/block_solve.c", "filament/kernels/core/module.c"],
    depends=["filament/kernels/core/rows.h"],
    extra_compile_args=flags,
)])
