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


#: the fewest fixed steps before the scene's first depletion: fewer leave the event, and
#: t50 with it, unresolved in time
MIN_STEPS_TO_EVENT = 10
#: the largest stiffness contrast E dt / (mu h^4) of a step's linear system (bending over
#: drag, h the grid spacing): beyond it float64 round-off, not bending, moves the thread
#: (a straight pinned-skein thread, where bending does nothing: t50 exact to 6 digits at
#: 9e12, off by 1e-4 at 9e13 and by 3 % at 9e15; the bundled scenes reach 4e9)
MAX_STIFFNESS = 1e13
#: the most thread a skein may store, in thread.length: beyond it the peeled length is
#: lost in the round-off of the stored one
MAX_STORED = 1e10


def first_depletion_estimate(scene: Scene) -> tuple[float, str] | None:
    """When the scene's first skein empties, and how that was estimated: the reduced
    model's t_dep when the scene is one of its steady cases, else the time to peel the
    smallest store at the flow's speed, or at its rate times Lmax (a lower bound: a
    skein never peels faster than the flow moves the thread past it); None without a
    skein or a speed to go by."""
    skeins = scene.skein_ends()
    if not skeins:
        return None
    if scene.flow.time is None:
        try:
            from .reduced.model import reduced_case
            from .reduced.times import unravel_times

            rs = reduced_case(scene)
            if not getattr(rs.case, "time_dependent", False):
                t_dep = unravel_times(rs.case).t_dep
                return (t_dep, "reduced-model t_dep") if t_dep is not None else None
        except (SceneError, ValueError, ArithmeticError):
            pass   # not one of the reduced cases
    flow = scene.flow
    stored = min(scene.stored_length(e) for e in skeins)
    if flow.kind in ("uniform", "suction", "cellular") and flow.speed > 0.0:
        return stored / flow.speed, "stored length / flow.speed"
    if flow.kind in ("extension", "shear") and flow.rate > 0.0:
        # no point of the thread moves faster than rate x Lmax relative to a skein on it
        return stored / (flow.rate * scene.max_length), "stored length / (flow.rate x Lmax)"
    return None


def _check_resolvable(scene: Scene) -> None:
    """Refuse a scene of one thread that float64 or the fixed step cannot resolve."""
    th, nm = scene.thread, scene.numerics
    for e in scene.skein_ends():
        stored = scene.stored_length(e)
        if stored > MAX_STORED * th.length:
            raise SceneError(f"{e}.radius", f"must store at most {MAX_STORED:g} x thread.length "
                                            f"(the peeled length is lost in the round-off of the "
                                            f"stored one), got {scene.ends()[e].radius:g} m storing "
                                            f"{stored:.3g} m")
    step = nm.dt if nm.rtol is None else (nm.dt_max or scene.run.t_end)
    h = th.length / (nm.nodes - 1)
    stiffness = th.bending_modulus * step / (scene.fluid.viscosity * h ** 4)
    if stiffness > MAX_STIFFNESS:
        raise SceneError("thread.bending_modulus", f"must keep the step's stiffness E dt / (mu h^4) "
                                                   f"at most {MAX_STIFFNESS:g} (beyond it round-off, "
                                                   f"not bending, moves the thread), got "
                                                   f"{th.bending_modulus:g}: {stiffness:.3g}")
    if nm.rtol is None:
        first = first_depletion_estimate(scene)
        if first is not None and first[0] < MIN_STEPS_TO_EVENT * nm.dt:
            raise SceneError("numerics.dt", f"must resolve the first depletion, at about "
                                            f"{first[0]:.3g} s ({first[1]}), in at least "
                                            f"{MIN_STEPS_TO_EVENT} steps, got {nm.dt:g} s; lower "
                                            "numerics.dt or use numerics.rtol")


def check_scene(scene: Scene) -> None:
    """Refusals specific to the full model, before any file is written."""
    nm, t_end = scene.numerics, scene.run.t_end
    if nm.rtol is None and t_end / nm.dt > MAX_STEPS:
        raise SceneError("numerics.dt", f"must give at most {MAX_STEPS:.0e} steps to run.t_end "
                                        f"({t_end:g} s), got {nm.dt:g} s: {t_end / nm.dt:.3g} steps; "
                                        "raise numerics.dt or lower run.t_end")
    for one in ([scene.thread_scene(i) for i in range(len(scene.threads))] if scene.threads
                else [scene]):
        _check_resolvable(one)
    # error-controlled steps write each row at its time: a row interval far below the step
    # would write rows without end
    if nm.rtol is not None and scene.output.history_every > 0 and \
            t_end / scene.output.history_every > MAX_STEPS:
        raise SceneError("output.history_every", f"must give at most {MAX_STEPS:.0e} rows to "
                                                 f"run.t_end ({t_end:g} s), got "
                                                 f"{scene.output.history_every:g} s: "
                                                 f"{t_end / scene.output.history_every:.3g} rows")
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
