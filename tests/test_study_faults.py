"""Studies under faults: a full or read-only disk is one line and exit status 5, as for a
run; a worker process that dies does not end an ``--jobs`` ensemble or sweep (its tasks
run again in a new pool); SIGTERM or SIGINT (Ctrl-C, to the process group) to the driver
keeps the finished members, stops the workers at once and says how to resume in one line;
workers whose driver was killed exit; a Dask worker killed mid-ensemble loses nothing."""
from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from filament.cli import main

REPO = Path(__file__).resolve().parents[1]
PINNED = REPO / "scenarios" / "paper" / "pinned_skein.toml"
ENSEMBLE = REPO / "scenarios" / "ensemble" / "free_skein_force_ratio.toml"
STUDIES = {
    "sweep": ["sweep", str(PINNED), "--param", "head.peel.exponent=0.5,1", "--quiet"],
    "ensemble": ["ensemble", str(ENSEMBLE), "--members", "4", "--quiet"],
}


def run(capsys, argv):
    code = main([*map(str, argv)])
    cap = capsys.readouterr()
    return code, cap.err


# ---- full and read-only disks -----------------------------------------------------------
#: the fsyncs a study makes (its marker, its result table; an ensemble's record of
#: members): the disk fills before the n-th
@pytest.mark.parametrize("study, after", [("sweep", 0), ("sweep", 1), ("ensemble", 0),
                                          ("ensemble", 1), ("ensemble", 2)])
def test_a_full_disk_is_one_line_and_exit_5(tmp_path, capsys, monkeypatch, study, after):
    real = os.fsync
    calls = []

    def fsync(fd):
        calls.append(fd)
        if len(calls) > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    code, err = run(capsys, STUDIES[study] + ["--out", tmp_path / "out"])
    assert code == 5, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    # names the file: the marker, the spec, the record of members or the result table
    assert re.match(rf"error: {re.escape(str(tmp_path / 'out'))}/[^/ ]+: No space left on device;", err), err


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_a_read_only_folder_is_one_line_and_exit_5(tmp_path, capsys, monkeypatch, study):
    real = Path.mkdir

    def mkdir(self, *a, **kw):
        if self.name == "out":
            raise PermissionError(errno.EROFS, "Read-only file system", str(self))
        return real(self, *a, **kw)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    code, err = run(capsys, STUDIES[study] + ["--out", tmp_path / "out"])
    assert code == 5 and err.count("\n") == 1 and "Read-only file system" in err, err


# ---- a worker that dies -----------------------------------------------------------------
_MARK = "FILAMENT_TEST_KILL_ONCE"


def _dies_once(*args, **kwargs):
    """run_batch / run_point, except that the first call anywhere kills its process."""
    mark = Path(os.environ[_MARK])
    try:
        fd = os.open(mark, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return _real(*args, **kwargs)
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)


_real = None


@pytest.mark.parametrize("study", ["ensemble", "sweep"])
def test_a_killed_worker_is_replaced_and_its_tasks_run_again(tmp_path, capsys, monkeypatch, study):
    global _real
    import filament.studies.ensemble as ens
    import filament.studies.sweep as sw

    module, name = (ens, "run_batch") if study == "ensemble" else (sw, "run_point")
    ref = tmp_path / "ref"
    assert run(capsys, STUDIES[study] + ["--out", ref])[0] == 0
    _real = getattr(module, name)
    monkeypatch.setattr(module, name, _dies_once)
    monkeypatch.setenv(_MARK, str(tmp_path / "killed-once"))
    out = tmp_path / "out"
    extra = ["--batch", "1"] if study == "ensemble" else []
    code, err = run(capsys, STUDIES[study] + ["--out", out, "--jobs", "2", *extra])
    assert (tmp_path / "killed-once").exists()       # a worker did die
    assert code == 0, err
    table = "ensemble.csv" if study == "ensemble" else "sweep.csv"

    def rows(d):
        with open(d / table, newline="") as fh:
            return [{k: v for k, v in r.items() if k not in ("wall_time_s", "run_dir")}
                    for r in csv.DictReader(fh)]

    assert rows(out) == rows(ref)
    if study == "ensemble":
        members = [json.loads(x)["member"] for x in (out / "members.jsonl").read_text().splitlines()]
        assert sorted(members) == [0, 1, 2, 3]       # nobody recorded twice


def _always_dies(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGKILL)


def test_workers_that_keep_dying_stop_the_ensemble_in_one_line(tmp_path, capsys, monkeypatch):
    import filament.studies.ensemble as ens
    from filament.studies.pool import POOL_RESTARTS

    monkeypatch.setattr(ens, "run_batch", _always_dies)
    out = tmp_path / "out"
    code, err = run(capsys, STUDIES["ensemble"] + ["--out", out, "--jobs", "2", "--batch", "1"])
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"died {POOL_RESTARTS + 1} times" in err and "--resume" in err, err
    assert not (out / "ensemble.csv").exists()


# ---- signals to the driver ---------------------------------------------------------------
def _children(pid: int) -> list[int]:
    try:
        return [int(x) for x in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _start_ensemble(tmp_path: Path, out: Path, members: int = 40):
    """An ``--jobs 2`` ensemble in a session of its own (a signal to its process group
    reaches the driver and its workers, as Ctrl-C in a terminal does), once it has
    recorded 3 members."""
    cmd = [sys.executable, "-m", "filament.cli", "ensemble", str(ENSEMBLE), "--members", str(members),
           "--seed", "4", "--out", str(out), "--batch", "1", "--model", "filament", "--jobs", "2",
           "--quiet"]
    # SIGINT as a terminal leaves it: a shell's background job (a CI runner's, say) starts
    # its children with SIGINT ignored, and Python then never raises KeyboardInterrupt
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    log = out / "members.jsonl"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if log.is_file() and len(log.read_text().splitlines()) >= 3 and len(_children(proc.pid)) >= 2:
            return cmd, proc
        time.sleep(0.05)
    proc.kill()
    pytest.skip("the ensemble ended (or never started its workers) before it could be signalled")


def _gone_within(pids, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def _clean_up(proc, pids) -> None:
    """A failed case leaves no process of its own behind."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    for p in pids:
        if _alive(p):
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
def test_sigterm_to_an_ensemble_driver_keeps_members_and_stops_workers(tmp_path):
    out = tmp_path / "e"
    cmd, proc = _start_ensemble(tmp_path, out)
    workers = _children(proc.pid)
    try:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 143, err
        assert err.count("\n") == 1 and "--resume" in err and "members.jsonl" in err, err
        assert _gone_within(workers, 10)
    finally:
        _clean_up(proc, workers)
    before = len((out / "members.jsonl").read_text().splitlines())
    assert main(cmd[3:] + ["--resume"]) == 0
    members = [json.loads(x)["member"] for x in (out / "members.jsonl").read_text().splitlines()]
    assert sorted(members) == list(range(40)) and before >= 3


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("to", ["group", "driver"])
def test_sigint_to_an_ensemble_keeps_members_and_resume_finishes_it(tmp_path, to):
    """SIGINT to the process group (Ctrl-C in a terminal) or to the driver alone, once 3
    of 12 members are recorded: exit 130 with one line (no worker prints a traceback)
    naming the kept record and --resume; the workers are gone; the members recorded are
    the uninterrupted run's, and --resume runs only the others, to the uninterrupted
    table."""
    ref = tmp_path / "ref"
    out = tmp_path / "e"
    cmd, proc = _start_ensemble(tmp_path, out, members=12)
    workers = _children(proc.pid)
    try:
        if to == "group":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith("stopped by SIGINT: ") and "--resume" in err and "members.jsonl" in err, err
        assert _gone_within(workers, 10), [p for p in workers if _alive(p)]
    finally:
        _clean_up(proc, workers)
    kept = _members(out)
    assert 3 <= len(kept) < 12, len(kept)
    assert not (out / "ensemble.csv").exists()
    assert main([str(ref) if a == str(out) else a for a in cmd[3:]]) == 0
    whole = _members(ref)
    assert all(kept[m] == whole[m] for m in kept)
    assert main(cmd[3:] + ["--resume"]) == 0
    lines = (out / "members.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["member"] for x in lines) == list(range(12))   # nobody twice
    assert _members(out) == whole and _table(out) == _table(ref)
    assert json.loads((out / "ensemble.json").read_text())["run"]["members_run"] == 12 - len(kept)


def test_ctrl_c_in_a_serial_ensemble_says_what_was_kept(tmp_path, capsys, monkeypatch):
    """Ctrl-C while members run in the driver itself: exit 130, the same one line as for
    ``--jobs`` (members kept, --resume), and --resume runs the rest."""
    import filament.studies.ensemble as ens

    real, calls = ens.run_batch, []

    def interrupted_at_the_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(ens, "run_batch", interrupted_at_the_third)
    argv = STUDIES["ensemble"] + ["--out", tmp_path / "e", "--batch", "1", "--jobs", "1"]
    code, err = run(capsys, argv)
    assert code == 130 and err.count("\n") == 1, err
    assert err.startswith("stopped by SIGINT: 2 of 4 members finished") and "--resume" in err, err
    monkeypatch.setattr(ens, "run_batch", real)
    assert run(capsys, argv + ["--resume"])[0] == 0
    members = [json.loads(x)["member"] for x in (tmp_path / "e" / "members.jsonl").read_text().splitlines()]
    assert members == [0, 1, 2, 3]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
def test_workers_of_a_killed_driver_exit(tmp_path):
    out = tmp_path / "e"
    _, proc = _start_ensemble(tmp_path, out)
    workers = _children(proc.pid)
    try:
        proc.kill()
        proc.wait()
        assert _gone_within(workers, 15), [p for p in workers if _alive(p)]
    finally:
        _clean_up(proc, workers)


def _members(out: Path) -> dict[int, dict]:
    """Each member's record in ``members.jsonl``, without its wall time."""
    got = {}
    for line in (out / "members.jsonl").read_text().splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue   # a line the kill cut short: that member runs again
        got[rec["member"]] = {k: v for k, v in rec.items() if "wall" not in k}
    return got


def _table(out: Path) -> list[dict]:
    with open(out / "ensemble.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
def test_an_ensemble_driver_killed_at_three_moments_resumes_to_the_uninterrupted_members(tmp_path):
    """SIGKILL of an ``--jobs 2`` driver once 1, 4 and 8 of 12 members are recorded: the
    members recorded before the kill are kept as they were, ``--resume`` runs only the
    others, and the table is the uninterrupted run's."""
    argv = ["ensemble", str(ENSEMBLE), "--members", "12", "--seed", "4", "--batch", "1",
            "--model", "filament", "--jobs", "2", "--quiet"]
    ref = tmp_path / "ref"
    assert main([*argv, "--out", str(ref)]) == 0
    whole, table = _members(ref), _table(ref)
    assert sorted(whole) == list(range(12))
    for after in (1, 4, 8):
        out = tmp_path / f"killed{after}"
        proc = subprocess.Popen([sys.executable, "-m", "filament.cli", *argv, "--out", str(out)],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        log = out / "members.jsonl"
        workers: list[int] = []
        try:
            deadline = time.monotonic() + 180
            while proc.poll() is None and time.monotonic() < deadline:
                workers = sorted(set(workers) | set(_children(proc.pid)))
                if log.is_file() and len(log.read_text().splitlines()) >= after:
                    break
                time.sleep(0.02)
            if proc.poll() is not None:
                pytest.skip(f"the ensemble ended before {after} members were recorded")
            proc.kill()
            proc.wait()
            assert _gone_within(workers, 15), [p for p in workers if _alive(p)]
        finally:
            _clean_up(proc, workers)
            proc.communicate()
        kept = _members(out)
        assert after <= len(kept) < 12, len(kept)
        assert all(kept[m] == whole[m] for m in kept), after
        assert not (out / "ensemble.csv").exists() or _table(out) != table
        assert main([*argv, "--out", str(out), "--resume"]) == 0
        assert _members(out) == whole, after
        assert _table(out) == table, after
        assert json.loads((out / "ensemble.json").read_text())["run"]["members_run"] == 12 - len(kept)


def _spawned_by(pid: int) -> list[int]:
    """The processes ``pid`` started with multiprocessing's spawn (a Dask nanny's workers;
    not its resource tracker), found by their parent in /proc (a nanny starts them from
    a thread of its own, so they are not in the main thread's list of children)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"spawn_main" in (d / "cmdline").read_bytes():
                found.append(int(d.name))
        except (OSError, IndexError, ValueError):
            continue
    return found


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("retries", ["allowed", "none"])
def test_a_dask_worker_killed_mid_ensemble_loses_no_member(tmp_path, retries):
    """SIGKILL of one of the two worker processes of ``--scheduler local`` once 2 of 40
    members are recorded.  With the scheduler's retries (its default): the ensemble
    finishes (exit 0), each member recorded once, every member's record and the table
    those of a serial run.  With none (``allowed-failures = 0``, so the scheduler gives
    up the batches the worker held): the other batches still finish and are kept, the
    last line says so and how to resume (exit 1, no traceback of the driver), and
    --resume gives the serial run's table."""
    pytest.importorskip("dask.distributed")
    argv = ["ensemble", str(ENSEMBLE), "--members", "40", "--seed", "4", "--batch", "1",
            "--model", "filament", "--quiet"]
    out = tmp_path / "dask"
    env = dict(os.environ)
    if retries == "none":
        env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "0"
    proc = subprocess.Popen([sys.executable, "-m", "filament.cli", *argv, "--scheduler", "local",
                             "--jobs", "2", "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=env)
    log = out / "members.jsonl"
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 180
        while proc.poll() is None and time.monotonic() < deadline:
            workers = _spawned_by(proc.pid)
            if len(workers) == 2 and log.is_file() and len(log.read_text().splitlines()) >= 2:
                break
            time.sleep(0.02)
        if proc.poll() is not None or len(workers) != 2:
            pytest.skip("the ensemble ended (or never started two workers) before a worker could be killed")
        os.kill(workers[0], signal.SIGKILL)
        recorded_at_kill = len(log.read_text().splitlines())
        _, err = proc.communicate(timeout=180)
    finally:
        _clean_up(proc, workers)
    print(f"members recorded when the worker was killed: {recorded_at_kill} of 40")
    assert recorded_at_kill < 40
    assert not _alive(workers[0])
    ref = tmp_path / "serial"
    assert main([*argv, "--out", str(ref)]) == 0
    whole = _members(ref)
    if retries == "none":
        last = err.splitlines()[-1]
        assert proc.returncode == 1, err
        assert last.startswith("error: Dask workers died each time they ran ") and "--resume" in last, err
        assert "KilledWorker" not in err, err
        kept = _members(out)
        assert recorded_at_kill <= len(kept) < 40 and all(kept[m] == whole[m] for m in kept)
        assert main([*argv, "--out", str(out), "--resume"]) == 0
    else:
        assert proc.returncode == 0, err
    members = [json.loads(x)["member"] for x in log.read_text().splitlines()]
    assert sorted(members) == list(range(40))       # nobody lost, nobody recorded twice
    assert _members(out) == whole
    assert _table(out) == _table(ref)


def test_a_full_disk_under_ensemble_frames_is_not_a_member_result(tmp_path, capsys, monkeypatch):
    """The disk fills while a member writes its frames: the ensemble stops (exit 5), no
    member records the disk error as its result, and --resume runs that member again."""
    import filament.output.records as records

    argv = ["ensemble", str(ENSEMBLE), "--members", "3", "--out", str(tmp_path / "e"), "--frames",
            "--batch", "1", "--model", "filament", "--quiet"]
    real = records.write_text_atomic
    calls = []

    def fills_up(path, text):
        calls.append(path)
        if Path(path).name == "summary.json" and len(calls) > 8:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, text)

    monkeypatch.setattr(records, "write_text_atomic", fills_up)
    code, err = run(capsys, argv)
    assert code == 5 and err.count("\n") == 1 and "summary.json" in err, err
    lines = [json.loads(x) for x in (tmp_path / "e" / "members.jsonl").read_text().splitlines()]
    assert all(not r["status"].startswith("error") for r in lines) and len(lines) < 3
    monkeypatch.setattr(records, "write_text_atomic", real)
    code, err = run(capsys, argv + ["--resume"])
    assert code == 0, err
    lines = [json.loads(x) for x in (tmp_path / "e" / "members.jsonl").read_text().splitlines()]
    assert sorted(r["member"] for r in lines) == [0, 1, 2]
