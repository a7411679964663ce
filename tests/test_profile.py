"""``filament bench profile`` times the step's phases; each must be a phase the step calls.

If the step is rearranged so that a profiled phase is no longer called (or renamed),
the profile would time code the engine does not run.  A small profile also runs
(no timing is asserted: benchmarks measure, tests do not).
"""
import ast
import math
import inspect

from filament.benchmarks.profile import PHASES, profile
from filament.kernels import step as S


def _called_names(fn) -> set[str]:
    tree = ast.parse(inspect.getsource(fn.py_func))
    return {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}


def test_every_profiled_phase_is_called_by_the_step():
    called = _called_names(S.solve_step) | _called_names(S.commit_step)
    for name in PHASES:
        assert name in called, name


def test_a_small_profile_runs():
    out = profile(64, bending=True, dims=2)
    assert set(PHASES) <= set(out) and out["whole step"] > 0.0
    assert all(math.isfinite(v) for v in out.values())
    # every timed phase takes time; only the remainder (the step less its timed phases) may
    # come out negative
    assert all(v > 0.0 for k, v in out.items() if k != "remainder"), out


def test_the_workspace_holds_every_end_slot_of_the_step():
    from filament.kernels import layout as KL
    assert KL.ENDS_SLOTS >= KL.N_ENDS
    assert max(KL.E_KFREE + 1, KL.E_SEGMIN, KL.E_SEGMAX) < KL.ENDS_SLOTS
