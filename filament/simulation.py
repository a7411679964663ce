"""A run of the full filament model, for a scene of one thread or of several.

The one-thread stepper (:mod:`filament.engine`) and the stepper of several threads
together (:mod:`filament.multi`) share these two entry points; callers need not ask
which a scene needs.
"""
from __future__ import annotations

from .scene import Scene, SceneError

__all__ = ["check_scene", "simulate", "stepper"]


#: the most fixed steps a run may take (run.t_end / numerics.dt): beyond it a run would
#: take days, or its count of steps would not fit the stepper's integers
MAX_STEPS = 1e9


def check_scene(scene: Scene) -> None:
    """Refusals specific to the full model, before any file is written."""
    nm, t_end = scene.numerics, scene.run.t_end
    if nm.rtol is None and t_end / nm.dt > MAX_STEPS:
        raise SceneError("numerics.dt", f"must give at most {MAX_STEPS:.0e} steps to run.t_end "
                                        f"({t_end:g} s), got {nm.dt:g} s: {t_end / nm.dt:.3g} steps; "
                                        "raise numerics.dt or lower run.t_end")
    if scene.threads:
        from .multi import check_scene as check_threads

        check_threads(scene)
    else:
        from .engine import check_scene as check_thread

        check_thread(scene)


def simulate(scene: Scene, run_dir, progress) -> dict:
    """Run the full model to the scene's stop condition; write history, frames,
    checkpoints (see :func:`filament.engine.simulate`)."""
    if scene.threads:
        from .multi import simulate as simulate_threads

        return simulate_threads(scene, run_dir, progress)
    from .engine import simulate as simulate_thread

    return simulate_thread(scene, run_dir, progress)


def stepper(scene: Scene):
    """The full model's stepper for ``scene``: :class:`filament.engine.Filament` for one
    thread, :class:`filament.multi.ThreadSet` for several."""
    if scene.threads:
        from .multi import ThreadSet

        return ThreadSet(scene)
    from .engine import Filament

    return Filament(scene)
