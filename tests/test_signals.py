"""SIGINT and SIGTERM stop a run with a checkpoint where it stopped, one line saying how
to continue, and exit status 128 + the signal (130, 143); the resumed run ends as an
uninterrupted one would."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"
SMALL = ["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.dt=5e-4",
         "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.1", "--quiet"]


def _signal_at_update(monkeypatch, signum: int, at: int) -> None:
    """Deliver ``signum`` to this process during the run's ``at``-th progress report."""
    from filament.progress import Progress

    real = Progress.update
    calls = []

    def update(self, value, extra=""):
        calls.append(value)
        if len(calls) == at:
            os.kill(os.getpid(), signum)
        return real(self, value, extra)

    monkeypatch.setattr(Progress, "update", update)


def _checkpoints(d: Path) -> list[str]:
    return sorted(p.name for p in (d / "checkpoints").glob("checkpoint_*.npz"))


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_checkpoints_where_the_run_stops_and_resume_finishes_it(
        tmp_path, capsys, monkeypatch, signum, status):
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["run", str(PINNED), *SMALL, "--out", str(ref)]) == 0
    capsys.readouterr()
    with monkeypatch.context() as m:
        _signal_at_update(m, signum, 3)
        code = main(["run", str(PINNED), *SMALL, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == status, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"stopped by {signal.Signals(signum).name} at simulated time")
    assert "--resume" in err and str(out) in err
    assert not (out / "summary.json").exists()      # an unfinished run has no summary
    # the checkpoint is at the stop (step 3 of 10-step stretches), not at the last periodic one
    names = _checkpoints(out)
    assert names and names[-1] not in _checkpoints(ref)
    assert main(["run", str(PINNED), *SMALL, "--out", str(out), "--resume"]) == 0
    got, want = (json.loads((d / "summary.json").read_text()) for d in (out, ref))
    for k in ("t_dep", "t50", "L_final", "steps", "events", "stop_reason", "status"):
        assert got[k] == want[k], k
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()


COMB = REPO / "scenarios" / "multi" / "skein_comb.toml"


@pytest.mark.parametrize("scene, argv", [
    (COMB, ["--set", "numerics.nodes=16", "--set", "output.every=0.02", "--quiet"]),
    (PINNED, ["--model", "filament", "--set", "numerics.nodes=16", "--set", "numerics.rtol=1e-4",
              "--set", "output.every=5e-3", "--set", "numerics.checkpoint_every=0.1", "--quiet"]),
], ids=["several-threads", "error-controlled"])
def test_the_other_run_loops_stop_at_a_checkpoint_too(tmp_path, capsys, monkeypatch, scene, argv):
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["run", str(scene), *argv, "--out", str(ref)]) == 0
    capsys.readouterr()
    with monkeypatch.context() as m:
        _signal_at_update(m, signal.SIGTERM, 3)
        code = main(["run", str(scene), *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 143 and err.count("\n") == 1 and "--resume" in err, err
    assert _checkpoints(out) and _checkpoints(out)[-1] not in _checkpoints(ref)
    assert main(["run", str(scene), *argv, "--out", str(out), "--resume"]) == 0
    got, want = (json.loads((d / "summary.json").read_text()) for d in (out, ref))
    for k in ("t_dep", "t50", "L_final", "steps", "events", "stop_reason"):
        assert got[k] == want[k], k


def test_handlers_are_restored_after_a_run(tmp_path, capsys):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    assert main(["run", str(PINNED), *SMALL, "--out", str(tmp_path / "o")]) == 0
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_sigterm_to_a_real_process(tmp_path):
    """The signal from outside: a run long enough to be caught mid-way."""
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "filament.cli", "run", str(PINNED), "--model", "filament",
            "--set", "numerics.nodes=16", "--set", "numerics.dt=2e-6", "--set", "run.t_end=0.2",
            "--set", "output.every=1e-3", "--set", "numerics.checkpoint_every=0.1",
            "--out", str(out), "--quiet"]
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    hist = out / "history.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if hist.is_file() and hist.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the run ended before it could be signalled")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.count("\n") == 1 and "--resume" in err, err
    assert _checkpoints(out)
