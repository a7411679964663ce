"""Progress for long commands: simulated time, rate and ETA on stderr.

Uses tqdm when stderr is a terminal; otherwise a plain line every few seconds
(so logs of batch jobs stay readable).  ``quiet`` turns all of it off.

Before its first step a full-model run compiles its numba kernels, or loads them from
numba's cache (:meth:`Progress.warm_up`).  A warm-up that takes longer than
:data:`ANNOUNCE_AFTER_S` is announced while it runs
(``compiling kernels for this run (numba, cached for the next)... done in 41 s``);
its duration is the run's ``compile_time_s``, kept out of ``wall_time_s``.
:meth:`Progress.close` with a reason completes the bar at the time the run stopped,
so a run that ends early by design (all skeins depleted) does not look like one that
died at 75 %.
"""
from __future__ import annotations

import sys
import threading
import time

#: a warm-up still running after this many seconds is compiling, not loading a cache
ANNOUNCE_AFTER_S = 1.0


class RunInterrupted(Exception):
    """A run stopped by a signal (SIGINT, SIGTERM) after the checkpoint at its stop;
    ``signum`` is the signal, ``t`` the simulated time of the stop (s)."""

    def __init__(self, signum: int, t: float | None):
        self.signum = signum
        self.t = t
        self.message = ""  # the one line the CLI prints; set by the runner
        super().__init__(f"stopped by signal {signum}")

    def __str__(self) -> str:
        return self.message or super().__str__()


class Progress:
    def __init__(self, total: float, *, quiet: bool = False, label: str = "t", unit: str = "s",
                 min_interval: float = 0.5):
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
        self._tty = sys.stderr.isatty()
        self._closed = False
        #: a signal asked the run to stop: its loop writes a checkpoint, then the next
        #: :meth:`update` raises :class:`RunInterrupted`
        self.stop_signal: int | None = None
        self._stop_seen = False
        self.t = 0.0
        if quiet:
            return
        if self._tty:
            self._open_bar()

    def _open_bar(self) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=self.total, unit=f"sim-{self.unit}", file=sys.stderr,
                         bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} " + self.unit +
                         " [{elapsed}<{remaining}]{postfix}")

    def warm_up(self, compile_kernels) -> float:
        """Call ``compile_kernels`` (which compiles the run's kernels or loads them from
        numba's cache) and return the seconds it took.  One that is still running after
        :data:`ANNOUNCE_AFTER_S` is announced on stderr, and its duration when done (the
        bar, if any, waits below the notice)."""
        start = time.perf_counter()
        announced = threading.Event()
        lock = threading.Lock()

        def announce():
            with lock:
                if not done.is_set():
                    if self._bar is not None:
                        self._bar.clear()
                    print("compiling kernels for this run (numba, cached for the next)...", end="",
                          file=sys.stderr, flush=True)
                    announced.set()

        done = threading.Event()
        timer = None
        if not self.quiet:
            timer = threading.Timer(ANNOUNCE_AFTER_S, announce)
            timer.daemon = True
            timer.start()
        try:
            compile_kernels()
        finally:
            with lock:
                done.set()
            if timer is not None:
                timer.cancel()
        took = time.perf_counter() - start
        if announced.is_set():
            print(f" done in {took:.0f} s", file=sys.stderr, flush=True)
            if self._bar is not None:
                self._bar.refresh()
        # the rate and ETA are of the simulation, not of the compiler
        self._start += took
        return took

    @property
    def stopping(self) -> bool:
        """Whether a signal asked the run to stop.  The run loop asks before its report
        and writes a checkpoint when told so; only then does :meth:`update` raise."""
        if self.stop_signal is not None:
            self._stop_seen = True
        return self.stop_signal is not None

    def update(self, value: float, extra: str = "") -> None:
        self.t = float(value)
        if self._stop_seen:
            raise RunInterrupted(self.stop_signal, self.t)
        if self.quiet:
            return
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
