"""Progress for long commands: simulated time, rate and ETA on stderr.

Uses tqdm when stderr is a terminal; otherwise a plain line every few seconds
(so logs of batch jobs stay readable).  ``quiet`` turns all of it off.

A run whose numba kernels are not in the on-disk cache yet first says so
(``compiling kernels (first run, ~300 s)... done in 348 s``), because the first
report only comes once they are compiled.  :meth:`Progress.close` with a reason
completes the bar at the time the run stopped, so a run that ends early by design
(all skeins depleted) does not look like one that died at 75 %.
"""
from __future__ import annotations

import sys
import time

# wall time of compiling the full model's kernels for the README's first command: 348 s
# on the project's 2-core machine with the other core busy (`filament bench startup` for
# a cold start)
COMPILE_ESTIMATE_S = 300


def kernels_need_compiling(model: str) -> bool:
    """Whether a run of ``model`` will compile its numba kernels (no valid cache entry).

    Reads the cache index of the full model's main kernel, the one a run calls first
    and the largest to compile; numba drops an index whose source changed, and
    :mod:`filament.kernels.cache` drops those whose inlined helpers changed, so a
    present index means the run loads compiled code.  The reduced model compiles
    in well under a second and is never announced.
    """
    if model != "filament":
        return False
    try:
        from .kernels import step

        return not step.advance._cache._cache_file._load_index()
    except Exception:  # numba internals moved: say nothing rather than guess
        return False


class Progress:
    def __init__(self, total: float, *, quiet: bool = False, label: str = "t", unit: str = "s",
                 min_interval: float = 0.5, compiling: bool = False):
        self.total = float(total)
        self.quiet = quiet
        self.label = label
        self.unit = unit
        self._bar = None
        self._last_print = 0.0
        self._start = time.perf_counter()
        self._value = 0.0
        self._min_interval = min_interval
        self._first = None
        self._compiling = compiling and not quiet
        self._tty = sys.stderr.isatty()
        self._closed = False
        if quiet:
            return
        if self._compiling:
            print(f"compiling kernels (first run, ~{COMPILE_ESTIMATE_S} s)...", end="",
                  file=sys.stderr, flush=True)
        elif self._tty:
            self._open_bar()

    def _open_bar(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=self.total, unit=f"sim-{self.unit}", file=sys.stderr,
                         bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} " + self.unit +
                         " [{elapsed}<{remaining}]{postfix}")

    def _compiled(self) -> None:
        if self._compiling:
            self._compiling = False
            print(f" done in {time.perf_counter() - self._start:.0f} s", file=sys.stderr, flush=True)
            if self._tty:
                self._open_bar()

    def update(self, value: float, extra: str = "") -> None:
        if self.quiet:
            return
        self._compiled()
        value = min(float(value), self.total)
        if self._bar is not None:
            self._bar.update(value - self._value)
            if extra:
                self._bar.set_postfix_str(extra, refresh=False)
            self._value = value
            return
        now = time.perf_counter()
        if self._first is None:
            # rate and ETA from the first report on: start-up (numba compiling or
            # loading its cache) is not simulation speed
            self._first = (now, value)
            self._last_print = now
            self._value = value
            return
        self._value = value
        if now - self._last_print >= max(self._min_interval, 5.0) or value >= self.total:
            self._last_print = now
            self._print_line(extra)

    def _print_line(self, extra: str) -> None:
        t0, v0 = self._first if self._first is not None else (self._start, 0.0)
        elapsed = time.perf_counter() - t0
        done = self._value - v0
        frac = self._value / self.total if self.total > 0 else 1.0
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self._value) / rate if rate > 0 else float("inf")
        print(f"{self.label} = {self._value:.4g}/{self.total:.4g} {self.unit} ({100 * frac:.0f}%), "
              f"{rate:.3g} {self.unit}/s wall, ETA {eta:.0f} s {extra}".rstrip(), file=sys.stderr,
              flush=True)

    def close(self, reason: str = "") -> None:
        """End the progress output; ``reason`` (why the run stopped) ends it as complete.

        Safe to call more than once; only the first call prints.
        """
        if self._closed:
            return
        self._closed = True
        if self.quiet:
            return
        self._compiled()
        if self._bar is not None:
            if reason:
                # stopped where the run was meant to stop: a full bar, then why
                self._bar.total = self._value
                self._bar.set_postfix_str(reason, refresh=False)
                self._bar.refresh()
            self._bar.close()
            self._bar = None
        elif reason:
            wall = time.perf_counter() - self._start
            print(f"{self.label} = {self._value:.4g} {self.unit}: {reason} ({wall:.2f} s wall)",
                  file=sys.stderr, flush=True)
