"""The ``filament`` command (SPEC section 4).

Each subcommand lives in its own module with ``add_arguments(parser)`` and
``main(args) -> int``; modules are imported only when their command runs, so a
small scene starts quickly.

Exit status: 0 done, 1 a run stopped early for a reason it reports, 2 bad input
(including a refused output folder or resume, and a scene too large for the memory), 3 numerical blow-up (non-finite value;
last good state kept), 4 an ill-posed scene detected while running (compression
without bending), 5 an output file could not be written (disk full, permissions; the
message names the file, the simulated time and the last checkpoint), 130 or 143 a run
stopped by SIGINT (Ctrl-C) or SIGTERM (128 + the signal's number; a full-model run first
writes a checkpoint where it stopped, and the message gives the ``--resume`` command).
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "run": ("filament.runner", "run a scene (reduced or full filament model)"),
    "compare": ("filament.studies.compare", "run the reduced and the full model on an aligned scene"),
    "sweep": ("filament.studies.sweep", "sweep scene parameters, in processes or on Dask"),
    "ensemble": ("filament.studies.ensemble", "many members with drawn inputs: t50 distributions, in "
                 "processes or on Dask"),
    "bench": ("filament.bench", "benchmarks: speed, profile, accuracy, convergence, reduced, frames, startup, stability"),
    "render": ("filament.output.render", "render a run directory to PNG/GIF/MP4 (pyvista)"),
    "figures": ("filament.studies.figures", "the paper's figures and P_min table (into ./figures, or --out)"),
    "warmup": ("filament.warmup", "compile the full model's kernels for scenes ahead of their runs"),
    "convert": ("filament.convert", "convert the frames of a finished run to XDMF + HDF5 or to .vtu"),
    "scenes": ("filament.bundled", "list, locate or copy the bundled scenes and the ParaView script"),
    "research": ("filament.studies.research", "curved threads: t50 versus initial angle or force ratio, "
                 "full model against the aligned reduced model"),
}

EXIT_OK, EXIT_STOPPED, EXIT_BAD_INPUT, EXIT_BLOWUP, EXIT_ILL_POSED, EXIT_IO_ERROR = 0, 1, 2, 3, 4, 5


def _usage() -> str:
    lines = ["usage: filament COMMAND [options]   (filament COMMAND --help for details)", "",
             "commands:"]
    for name, (_, text) in COMMANDS.items():
        lines.append(f"  {name:<9} {text}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return EXIT_OK if argv else EXIT_BAD_INPUT
    if argv[0] == "--version":
        from .version import __version__
        print(__version__)
        return EXIT_OK
    name = argv[0]
    if name not in COMMANDS:
        print(f"error: unknown command {name!r}\n{_usage()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"filament {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    try:
        args = parser.parse_args(argv[1:])
    except SystemExit as exc:  # argparse already printed one line of usage error
        return EXIT_OK if exc.code == 0 else EXIT_BAD_INPUT
    args.command_line = ["filament", *argv]
    from .output.records import RunIOError
    from .progress import RunInterrupted
    from .scene import SceneError
    from .studies.pool import WorkersDied

    try:
        return int(module.main(args) or 0)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunIOError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_IO_ERROR
    except WorkersDied as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_STOPPED
    except RunInterrupted as exc:
        print(exc, file=sys.stderr)
        return 128 + exc.signum
    except OSError as exc:
        # a study's result file (a run reports its own, with the simulated time): one line
        # naming the file, exit 5 as for a run
        import errno

        where = exc.filename if exc.filename is not None else "a file"
        advice = "; free space or choose a writable --out" if exc.errno in (
            errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM) else ""
        print(f"error: {where}: {exc.strerror or type(exc).__name__}{advice}", file=sys.stderr)
        return EXIT_IO_ERROR
    except MemoryError as exc:
        # numpy says how much it asked for ("Unable to allocate 7.28 TiB for an array ...")
        asked = str(exc) or "an allocation failed"
        print(f"error: out of memory: {asked}; make the scene smaller (numerics.nodes, the "
              f"threads, the output) or run it on a machine with more memory", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
