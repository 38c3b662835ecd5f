"""`optimize` storage that survives kills, torn files and silent servers (issue 18, item 3).

Studies are tiny (1 s walks, a few trials). The process tests (kill and resume, workers dying with
their run) run `zmc-gait optimize` as a real child process, since that is what gets killed.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import optuna
import pytest

from codegen.analysis import optimize as opt
from codegen.analysis import study_store as ss
from codegen.errors import ParameterError
from codegen.model.robot import default_robot

from cli_entry import run_entry

ROBOT = default_robot()
WALK_S = 1.0
REPO = Path(__file__).resolve().parents[1]


def _config(**kw) -> opt.StudyConfig:
    return opt.StudyConfig(seconds=WALK_S, sampler="random", **kw)


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_bytes().split(b"\n") if line]


def _start_trials(study) -> int:
    return sum(1 for t in study.trials if t.user_attrs.get("start"))


# ----------------------------------------------------------------------------- journal lock
def test_a_stale_symlink_lock_in_a_subfolder_is_removed_not_spun_on(tmp_path):
    journal = tmp_path / "sub" / "s.log"
    journal.parent.mkdir()
    os.symlink("sub/s.log", f"{journal}.lock")  # what Optuna's lock leaves when a run is killed mid-append
    notes: list[str] = []
    t0 = time.process_time()
    study = opt.run_study(ROBOT, _config(), trials=2, storage=f"journal:{journal}", notes=notes.append)
    assert opt.finished(study) == 2
    assert any("removed the stale lock" in n for n in notes)
    assert time.process_time() - t0 < 30  # no spinning: the whole run is a few seconds of CPU


def test_the_journal_lock_wait_is_bounded(tmp_path):
    journal = tmp_path / "s.log"
    journal.touch()
    holder = os.open(f"{journal}.flock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(holder, fcntl.LOCK_EX)  # another process in the middle of an append
    try:
        lock = ss.FlockLock(journal, timeout=0.3)
        t0 = time.monotonic()
        with pytest.raises(ParameterError, match="held by another process for more than 0.3 s"):
            lock.acquire()
        assert time.monotonic() - t0 < 2.0
    finally:
        os.close(holder)
    assert ss.FlockLock(journal, timeout=0.3).acquire()  # released: free at once


# ----------------------------------------------------------------------------- torn and foreign journals
def test_a_torn_last_record_is_dropped_and_the_study_resumes(tmp_path):
    journal = tmp_path / "s.log"
    storage = f"journal:{journal}"
    opt.run_study(ROBOT, _config(), trials=2, storage=storage)
    whole = journal.read_bytes()
    journal.write_bytes(whole + b'{"op_code":5,"worker_id":"x","trial_id":1,"par')  # a kill during an append
    notes: list[str] = []
    study = opt.run_study(ROBOT, _config(), trials=4, storage=storage, notes=notes.append)
    assert opt.finished(study) == 4 and _start_trials(study) == 1
    assert len(notes) == 1 and "dropped a torn last record (46 bytes" in notes[0]
    assert journal.read_bytes().startswith(whole) and journal.read_bytes().endswith(b"\n")


@pytest.mark.parametrize("content, words", [
    (bytes(range(256)) * 8, "record 1"),
    (b'{"op_code":0,"worker_id":"a","study_name":"s","directions":[1]}\n\x00\x17garbage\n{"op_code":4}\n', "record 2"),
    (b'{"table":"users"}\n', "has no op_code"),
])
def test_a_journal_that_is_not_whole_is_refused_exit_2_and_left_unchanged(tmp_path, content, words):
    journal = tmp_path / "s.log"
    journal.write_bytes(content)
    r = run_entry("optimize", "--trials", "1", "--seconds", str(WALK_S), "--storage", f"journal:{journal}")
    assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert journal.read_bytes() == content


def test_check_journal_counts_whole_records_and_the_torn_tail(tmp_path):
    rec = b'{"op_code":0,"worker_id":"a","study_name":"s","directions":[1]}\n'
    found = ss.check_journal(tmp_path / "j", rec + rec.replace(b":0", b":4") + b'{"op_co')
    assert (found.records, found.whole_bytes, found.torn_bytes) == (2, 2 * len(rec), 7)


# ----------------------------------------------------------------------------- one run per journal
def test_a_second_run_on_a_journal_in_use_is_refused_at_once(tmp_path):
    storage = f"journal:{tmp_path / 's.log'}"
    store = ss.open_store(storage)
    with ss.run_lock(store):
        with pytest.raises(ParameterError, match="in use by another zmc-gait optimize run"):
            opt.run_study(ROBOT, _config(), trials=1, storage=storage)
    assert opt.finished(opt.run_study(ROBOT, _config(), trials=1, storage=storage)) == 1


def test_two_concurrent_runs_leave_no_duplicated_trials_and_one_start_trial(tmp_path):
    storage = f"journal:{tmp_path / 's.log'}"
    errors: list[BaseException] = []

    def run() -> None:
        try:
            opt.run_study(ROBOT, _config(), trials=3, storage=storage)
        except ParameterError as exc:
            errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    study = opt.run_study(ROBOT, _config(), trials=3, storage=storage)
    params = [tuple(sorted(t.params.items())) for t in study.trials]
    assert len(params) == len(set(params)) == 3 and _start_trials(study) == 1
    assert len(errors) <= 1 and all("in use" in str(e) for e in errors)


# ----------------------------------------------------------------------------- stores we did not make
def test_an_sqlite_file_of_another_application_is_refused_untouched(tmp_path):
    db = tmp_path / "app.db"
    with sqlite3.connect(db) as con:
        con.execute("CREATE TABLE users (id INTEGER PRIMARY KEY, name TEXT)")
    with pytest.raises(ParameterError, match=r"holds tables zmc-gait did not make \(users\)"):
        ss.open_store(f"sqlite:///{db}")
    with sqlite3.connect(db) as con:
        assert [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")] == ["users"]


def test_a_file_that_is_not_sqlite_is_refused(tmp_path):
    f = tmp_path / "notes.db"
    f.write_text("hello")
    with pytest.raises(ParameterError, match="is not an SQLite database"):
        ss.open_store(f"sqlite:///{f}")


def test_an_sqlite_study_of_our_own_resumes(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    opt.run_study(ROBOT, _config(), trials=1, storage=url)
    assert opt.finished(opt.run_study(ROBOT, _config(), trials=2, storage=url)) == 2


def test_a_same_name_study_made_by_another_tool_is_refused(tmp_path):
    journal = tmp_path / "s.log"
    other = optuna.create_study(storage=ss.open_store(f"journal:{journal}").storage, study_name="mine")
    other.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)
    with pytest.raises(ParameterError, match="was not made by zmc-gait"):
        opt.run_study(ROBOT, _config(), trials=1, storage=f"journal:{journal}", study_name="mine")
    two = optuna.create_study(storage=ss.open_store(f"journal:{journal}").storage, study_name="two",
                              directions=["minimize", "minimize"])
    assert two
    r = run_entry("optimize", "--trials", "1", "--seconds", str(WALK_S), "--storage", f"journal:{journal}",
                  "--study", "two")
    assert r.returncode == 2 and "two" in r.stderr and "Traceback" not in r.stderr


# ----------------------------------------------------------------------------- servers
def test_postgresql_url_without_a_driver_gets_psycopg2_explicitly():
    import psycopg2  # noqa: F401 - a test dependency (pyproject [test]): never skipped
    assert ss._pick_driver("postgresql://user@host/db") == "postgresql+psycopg2://user@host/db"
    assert ss._pick_driver("postgresql+psycopg://u@h/d") == "postgresql+psycopg://u@h/d"


def test_a_postgresql_server_that_accepts_but_never_answers_is_an_error_in_bounded_time(monkeypatch):
    import psycopg2  # noqa: F401 - a test dependency (pyproject [test]): never skipped
    listener = socket.create_server(("127.0.0.1", 0))
    accepted: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        listener.settimeout(0.1)
        while not stop.is_set():
            try:
                accepted.append(listener.accept()[0])  # and never a byte back
            except OSError:
                pass

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    monkeypatch.setattr(ss, "CONNECT_TIMEOUT_S", 2)
    try:
        t0 = time.monotonic()
        with pytest.raises(ParameterError, match="storage postgresql://"):
            ss.open_store(f"postgresql://zmc@127.0.0.1:{listener.getsockname()[1]}/db")
        assert time.monotonic() - t0 < 15
        assert accepted  # it did connect: the wait was for an answer
    finally:
        stop.set()
        t.join()
        listener.close()
        for s in accepted:
            s.close()


# ----------------------------------------------------------------------------- command-line refusals
@pytest.mark.parametrize("args, words", [
    (["--sampler", "cmaes", "--objective", "slip,energy"], "cmaes optimises one objective"),
    (["--bound", "period=1e300"], "bound period must be a number in [0.001, 1000] s"),
    (["--bound", "a1=-1e300:1e300"], "bound a1 must be a number in [-1e+09, 1e+09]"),
])
def test_impossible_study_settings_are_one_line_exit_2(tmp_path, args, words):
    with _no_warnings():
        r = run_entry("optimize", "--trials", "1", "--seconds", str(WALK_S),
                      "--storage", f"journal:{tmp_path / 's.log'}", *args)
    assert r.returncode == 2 and words in r.stderr and r.stderr.count("\n") == 1, r.stderr


class _no_warnings:
    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings(record=True)
        self.seen = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._cm.__exit__(*exc)
        assert not self.seen, [str(w.message) for w in self.seen]


# ----------------------------------------------------------------------------- kills
def _optimize_process(journal: Path, trials: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import cli; cli.entry()", "optimize", "--trials", str(trials),
                             "--seconds", str(WALK_S), "--sampler", "random", "--storage", f"journal:{journal}",
                             *extra], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for_trials(journal: Path, n: int, proc: subprocess.Popen, seconds: float = 120.0) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if journal.exists():
            done = [r for r in _records(_whole(journal)) if r.get("op_code") in (4, 6) and r.get("state") in (1, 2, 3)]
            if len(done) >= n:
                return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    raise AssertionError(f"{n} finished trials never appeared in {journal}")


def _whole(journal: Path) -> Path:
    """A copy of the journal's whole records (the live file may end in a record being written)."""
    data = journal.read_bytes()
    copy = journal.with_suffix(".copy")
    copy.write_bytes(data[:data.rfind(b"\n") + 1])
    return copy


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def test_a_killed_run_resumes_to_its_target_with_one_start_trial(tmp_path):
    journal = tmp_path / "s.log"
    p = _optimize_process(journal, 40)
    try:
        _wait_for_trials(journal, 2, p)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    with open(journal, "ab") as f:
        f.write(b'{"op_code":6,"worker_id":"killed-mid-wri')  # as if the kill had landed in an append
    r = run_entry("optimize", "--trials", "4", "--seconds", str(WALK_S), "--sampler", "random",
                  "--storage", f"journal:{journal}")
    assert r.returncode == 0, r.stderr
    assert "dropped a torn last record" in r.stderr
    name = opt.default_study_name(opt.StudyConfig(seconds=WALK_S, sampler="random"))
    study = optuna.load_study(study_name=name, storage=ss.open_store(f"journal:{journal}").storage)
    assert opt.finished(study) >= 4 and _start_trials(study) == 1
    params = [tuple(sorted(t.params.items())) for t in study.trials if t.state.is_finished()]
    assert len(params) == len(set(params))


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_stop_writing_when_their_run_is_killed(tmp_path, sig):
    journal = tmp_path / "s.log"
    p = _optimize_process(journal, 200, "--workers", "2")
    try:
        _wait_for_trials(journal, 2, p)
        workers = _children(p.pid)
        assert len(workers) >= 2, workers
    finally:
        p.send_signal(sig)
        p.wait(timeout=30)
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers), "a worker outlived its run"
    size = journal.stat().st_size
    time.sleep(2.0)
    assert journal.stat().st_size == size  # nobody writes any more


def test_a_megabyte_driver_error_line_is_cut_in_the_message():
    text = ss._one_line(RuntimeError("y" * (1 << 20)))
    assert len(text) < 200 and text.startswith("RuntimeError: 'yyy")


def test_a_second_run_on_an_sqlite_file_in_use_is_refused_at_once(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    store = ss.open_store(url)
    with ss.run_lock(store):
        with pytest.raises(ParameterError, match="sqlite .* is in use by another zmc-gait optimize run"):
            opt.run_study(ROBOT, _config(), trials=1, storage=url)


def test_a_whole_last_record_without_its_newline_is_kept(tmp_path):
    journal = tmp_path / "s.log"
    storage = f"journal:{journal}"
    opt.run_study(ROBOT, _config(), trials=2, storage=storage)
    whole = journal.read_bytes()
    journal.write_bytes(whole[:-1])  # the newline of the last record lost
    notes: list[str] = []
    study = opt.run_study(ROBOT, _config(), trials=2, storage=storage, notes=notes.append)
    assert opt.finished(study) == 2 and journal.read_bytes().startswith(whole)  # nothing dropped or redone
    assert len(notes) == 1 and "newline" in notes[0]


def test_a_fresh_symlink_lock_of_a_live_optuna_process_is_left_alone(tmp_path):
    journal = tmp_path / "s.log"
    journal.touch()
    os.symlink(journal, f"{journal}.lock")  # absolute, resolves, just made: someone is appending
    assert ss.open_store(f"journal:{journal}").notes == ()
    assert os.path.islink(f"{journal}.lock")
