"""Studies built on runs: the reduced/full comparison, sweeps and ensembles of scenes,
the curved-thread research studies, the hydrodynamics and neighbour studies, and the
regeneration of the figures and tables in ``docs/``.

Each module is a ``filament`` subcommand (``add_arguments(parser)``, ``main(args)``) or
a part of one; nothing below this package imports from it.
"""
