"""Where an ``optimize`` study lives, and how it survives kills, torn files and silent servers.

A store URL is one of (dispatch table :data:`_OPENERS`):

- ``journal:PATH`` (or a path ending ``.log``/``.journal``): an Optuna journal file. Appends are
  serialised by :class:`FlockLock`, an ``flock`` on ``PATH.flock`` that the kernel drops when its
  holder dies, so a kill never leaves a stale lock (Optuna's default symlink lock ``PATH.lock``
  does, and with a journal in a subfolder its relative symlink dangles and every later run spun
  at 100 % CPU). The wait for the lock is bounded (:data:`LOCK_TIMEOUT_S`). A stale symlink lock
  (dangling, or older than Optuna's own 30 s grace period) left by an older run is removed; our
  lock file is another name, so plain Optuna tools never take it for theirs. Before use the journal is checked record by record (:func:`check_journal`): a torn
  last record (a kill or a full disk during an append) is cut off and reported; a file that is
  not an Optuna journal (random bytes, a damaged record before the end) is refused (exit 2),
  nothing changed.
- ``sqlite:///PATH``: an SQLite file; refused when it holds tables that are not Optuna's
  (another application's database).
- an RDB URL (``postgresql://user@host/db``, ...): ``postgresql://`` without a driver gets one
  explicitly (psycopg2 when installed, else psycopg 3); PostgreSQL connections have bounded
  connect, statement and TCP times (:data:`CONNECT_TIMEOUT_S`, :data:`STATEMENT_TIMEOUT_S`), so a
  server that accepts but never answers is an error, not a hang. A database with tables that
  are not Optuna's is refused.

A study in a store is zmc-gait's when it carries the ``config`` user attribute zmc-gait writes
(:func:`claim_study`); a same-name study made by another tool is refused.

One run at a time per journal (:func:`run_lock`): a second ``optimize`` on a journal in use is
refused at once, so two runs never duplicate trials or both enqueue the start trial. Parallel
work on one journal is ``--workers N`` (the workers are the run's children).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from codegen.checks import show_value
from codegen.errors import ParameterError
from codegen.fileio import output_target

#: Longest wait for a journal's append lock, s (an append holds it for a few ms).
LOCK_TIMEOUT_S = 30.0
#: Longest wait for a connection to an RDB server, s.
CONNECT_TIMEOUT_S = 10
#: Longest statement on an RDB server, s (also the TCP user timeout: a server that goes silent).
STATEMENT_TIMEOUT_S = 60
#: The tables Optuna's RDB storage makes (and nothing else may be in a store we open).
OPTUNA_TABLES = frozenset({
    "studies", "study_directions", "study_user_attributes", "study_system_attributes", "trials",
    "trial_user_attributes", "trial_system_attributes", "trial_params", "trial_values",
    "trial_intermediate_values", "trial_heartbeats", "version_info", "alembic_version",
})
#: How every whole journal record starts (Optuna writes ``json.dumps(..., separators=(",", ":"))``).
_RECORD_START = b'{"op_code":'
#: Longest quoted driver error line, characters.
MAX_QUOTED_CHARS = 160
_USAGE = "use journal:PATH, sqlite:///PATH or an RDB URL (postgresql://user@host/db)"


@dataclass(frozen=True)
class Store:
    """An opened store: the Optuna storage, what kind it is and what opening it repaired."""

    url: str
    kind: str                      #: "journal", "sqlite" or "rdb"
    storage: Any                   #: the Optuna storage
    path: Path | None = None       #: the file, for journal and sqlite
    notes: tuple[str, ...] = ()    #: what was recovered or dropped, one line each


# ----------------------------------------------------------------------------- journal lock
class FlockLock:
    """Optuna journal lock (``BaseJournalFileLock`` interface): ``flock`` on ``PATH.flock``.

    The kernel releases an ``flock`` when its holder exits or is killed, so there is no stale
    lock to detect. ``acquire`` polls every 10 ms and gives up after ``timeout`` seconds with a
    one-line :class:`ParameterError`.
    """

    def __init__(self, journal: Path, timeout: float = LOCK_TIMEOUT_S) -> None:
        self.path = Path(f"{journal}.flock")
        self.timeout = timeout
        self._fd: int | None = None

    def acquire(self) -> bool:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                self._fd = fd
                return True
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    raise ParameterError(f"journal lock {self.path} held by another process for more than "
                                         f"{self.timeout:g} s; is another run stuck? nothing was written") from None
                time.sleep(0.01)

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


#: Age after which Optuna itself takes its symlink lock for stale, s (its ``grace_period``).
SYMLINK_GRACE_S = 30.0


def _remove_symlink_lock(journal: Path) -> list[str]:
    """Optuna's symlink lock ``PATH.lock`` left by a killed run: remove it when it is stale
    (dangling, as a relative link from a subfolder is, or older than :data:`SYMLINK_GRACE_S`)."""
    lock = Path(f"{journal}.lock")
    if not lock.is_symlink():
        return []
    if lock.exists() and time.time() - lock.lstat().st_mtime < SYMLINK_GRACE_S:
        return []  # a live Optuna process may be appending: leave its lock alone
    lock.unlink()
    return [f"removed the stale lock {lock} a killed run had left"]


# ----------------------------------------------------------------------------- journal check
@dataclass(frozen=True)
class JournalCheck:
    """What :func:`check_journal` found: whole records, and the torn tail (bytes) if any."""

    records: int
    whole_bytes: int
    torn_bytes: int = 0
    unterminated: bool = False  #: the last record is whole but its newline is missing


def _bad_journal(path: Path, line_no: int, offset: int, why: str) -> ParameterError:
    return ParameterError(f"journal {path}: record {line_no} (byte {offset}) {why}: this is not an Optuna journal "
                          f"zmc-gait can resume, or it is damaged before its end; nothing was changed (move it "
                          f"away or give another journal:PATH)")


def check_journal(path: Path, data: bytes) -> JournalCheck:
    """Check ``data`` (the journal's bytes) record by record.

    Every line ending in a newline must be a JSON object with an integer ``op_code``; the first
    must create a study (op code 0). Bytes after the last newline that start like a record are a
    torn last record (:attr:`JournalCheck.torn_bytes`); anything else is a :class:`ParameterError`.
    """
    lines = data.split(b"\n")
    tail = lines.pop()  # after the last newline: b"" for a whole file
    offset = 0
    for i, line in enumerate(lines, start=1):
        try:
            rec = json.loads(line)
        except ValueError:
            raise _bad_journal(path, i, offset, f"is not JSON ({show_value(line[:24])})") from None
        if not isinstance(rec, dict) or not isinstance(rec.get("op_code"), int):
            raise _bad_journal(path, i, offset, "has no op_code")
        if i == 1 and rec["op_code"] != 0:
            raise _bad_journal(path, i, offset, "does not create a study")
        offset += len(line) + 1
    if tail and not (lines and (tail.startswith(_RECORD_START) or _RECORD_START.startswith(tail))):
        raise _bad_journal(path, len(lines) + 1, offset, f"is not JSON ({show_value(tail[:24])})")
    if tail and _is_record(tail):  # a JSON object is valid only once complete: just its newline is missing
        return JournalCheck(records=len(lines) + 1, whole_bytes=offset + len(tail), unterminated=True)
    return JournalCheck(records=len(lines), whole_bytes=offset, torn_bytes=len(tail))


def _is_record(data: bytes) -> bool:
    try:
        rec = json.loads(data)
    except ValueError:
        return False
    return isinstance(rec, dict) and isinstance(rec.get("op_code"), int)


def _repair_journal(path: Path, lock: FlockLock) -> list[str]:
    """Check the journal under its lock; cut a torn last record off. Returns what was done."""
    if not path.exists() or path.stat().st_size == 0:
        return []
    lock.acquire()
    try:
        data = path.read_bytes()
        found = check_journal(path, data)
        if found.unterminated:
            with open(path, "ab") as f:
                f.write(b"\n")
                f.flush()
                os.fsync(f.fileno())
            return [f"journal {path}: ended its whole last record with the newline a kill had cut off"]
        if not found.torn_bytes:
            return []
        with open(path, "r+b") as f:
            f.truncate(found.whole_bytes)
            f.flush()
            os.fsync(f.fileno())
        return [f"journal {path}: dropped a torn last record ({found.torn_bytes} bytes: a run was killed or the disk "
                f"filled during a write); {found.records} whole records kept"]
    finally:
        lock.release()


def _open_journal(url: str) -> Store:
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    path = url[len("journal:"):] if url.startswith("journal:") else url
    if not path:
        raise ParameterError("journal storage needs a path: journal:PATH")
    target = output_target(path)  # a regular file or none yet: never a FIFO, device or directory
    target.parent.mkdir(parents=True, exist_ok=True)
    notes = _remove_symlink_lock(target)
    lock = FlockLock(target)
    notes += _repair_journal(target, lock)
    storage = JournalStorage(JournalFileBackend(str(target), lock_obj=lock))
    return Store(url, "journal", storage, target, tuple(notes))


# ----------------------------------------------------------------------------- RDB
def _pick_driver(url: str) -> str:
    """``postgresql://`` names no driver and SQLAlchemy's default may not be the one installed:
    name psycopg2 when it is installed, else psycopg (3). Other URLs are returned unchanged."""
    import importlib.util

    for bare in ("postgresql://", "postgres://"):
        if url.startswith(bare):
            for module, dialect in (("psycopg2", "postgresql+psycopg2://"), ("psycopg", "postgresql+psycopg://")):
                if importlib.util.find_spec(module) is not None:
                    return dialect + url[len(bare):]
            raise ParameterError(f"storage {url}: no PostgreSQL driver installed (pip install psycopg2-binary)")
    return url


def _engine_kwargs(url: str) -> dict[str, Any]:
    """Bounded connect and statement times for PostgreSQL (libpq options, psycopg2 and psycopg)."""
    if not url.startswith("postgresql+"):
        return {}
    ms = STATEMENT_TIMEOUT_S * 1000
    return {"pool_timeout": CONNECT_TIMEOUT_S,
            "connect_args": {"connect_timeout": CONNECT_TIMEOUT_S, "tcp_user_timeout": ms,
                             "keepalives": 1, "keepalives_idle": 10, "keepalives_interval": 5,
                             "keepalives_count": 3,
                             "options": f"-c statement_timeout={ms} -c lock_timeout={ms}"}}


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {show_value(text[0], MAX_QUOTED_CHARS) if text else '(no message)'}"


def _foreign_tables(engine: Any) -> list[str]:
    import sqlalchemy

    return sorted(set(sqlalchemy.inspect(engine).get_table_names()) - OPTUNA_TABLES)


def _open_rdb(url: str, kind: str = "rdb", path: Path | None = None) -> Store:
    import optuna
    import sqlalchemy

    real = _pick_driver(url)
    kwargs = _engine_kwargs(real)
    try:
        engine = sqlalchemy.create_engine(real, **kwargs)
        try:
            foreign = _foreign_tables(engine)
        finally:
            engine.dispose()
    except ParameterError:
        raise
    except Exception as exc:  # noqa: BLE001 - driver missing, server down or silent, bad URL: one line
        raise ParameterError(f"storage {url}: {_one_line(exc)}") from None
    if foreign:
        raise ParameterError(f"storage {url} holds tables zmc-gait did not make ({', '.join(foreign[:5])}"
                             f"{', ...' if len(foreign) > 5 else ''}): it belongs to something else; give a new "
                             "database or file")
    for attempt in range(3):
        try:
            storage = optuna.storages.RDBStorage(real, engine_kwargs=kwargs)
            break
        except sqlalchemy.exc.IntegrityError:  # another run created the tables at the same moment: use them
            if attempt == 2:
                raise ParameterError(f"storage {url}: could not create Optuna's tables (another process kept "
                                     "creating them); run again") from None
            time.sleep(0.2)
        except Exception as exc:  # noqa: BLE001
            raise ParameterError(f"storage {url}: {_one_line(exc)}") from None
    return Store(url, kind, storage, path)


def _open_sqlite(url: str) -> Store:
    path = url[len("sqlite:///"):]
    if path in ("", ":memory:"):
        raise ParameterError(f"storage {url!r}: an SQLite study needs a file: sqlite:///PATH")
    target = output_target(path)
    if target.exists() and target.stat().st_size:
        with open(target, "rb") as f:
            if f.read(16) != b"SQLite format 3\x00":
                raise ParameterError(f"storage {url}: {target} is not an SQLite database; give a new file")
    return _open_rdb(url, "sqlite", target)


def _kind(url: str) -> str:
    if url.startswith("journal:") or url.endswith((".log", ".journal")):
        return "journal"
    if url.startswith("sqlite:"):
        return "sqlite"
    if "://" in url:
        return "rdb"
    raise ParameterError(f"storage {show_value(url)}: {_USAGE}")


_OPENERS: dict[str, Callable[[str], Store]] = {"journal": _open_journal, "sqlite": _open_sqlite, "rdb": _open_rdb}


def open_store(url: str) -> Store:
    """Open (creating if new) the store ``url``; see the module doc. One-line errors (exit 2)."""
    if not isinstance(url, str) or not url:
        raise ParameterError(f"storage must be given: {_USAGE}")
    return _OPENERS[_kind(url)](url)


def is_shared_server(url: str) -> bool:
    """True for an RDB server URL (workers on other machines may share the study)."""
    return _kind(url) == "rdb"


# ----------------------------------------------------------------------------- ownership
#: The study user attribute zmc-gait writes (the study's settings as JSON).
CONFIG_ATTR = "config"


def claim_study(study: Any, config_json: str) -> None:
    """Mark a new study as zmc-gait's (its settings) or check that a loaded one is, with the same
    settings. A study with trials but no settings was made by another tool: refused."""
    have = study.user_attrs.get(CONFIG_ATTR)
    if have is None:
        if study.get_trials(deepcopy=False):
            raise ParameterError(f"study {study.study_name!r} was not made by zmc-gait (it has trials but no "
                                 "zmc-gait settings); use another --study name or another store")
        study.set_user_attr(CONFIG_ATTR, config_json)
        return
    try:
        old = json.loads(have) if isinstance(have, str) else None
    except ValueError:
        old = None
    if not isinstance(old, dict):
        raise ParameterError(f"study {study.study_name!r} was not made by zmc-gait (its 'config' attribute is "
                             "not zmc-gait's); use another --study name or another store")
    if have != config_json:
        new = json.loads(config_json)
        diff = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
        raise ParameterError(f"study {study.study_name!r} exists with other settings ({', '.join(diff)}); "
                             f"use another --study name or the same settings to resume it")


# ----------------------------------------------------------------------------- one run per journal
@contextmanager
def run_lock(store: Store) -> Iterator[None]:
    """Hold the file's run lock (an ``flock`` on the journal or SQLite file itself) for one run; a
    second run on the same file is refused at once. A database server: no run lock (it is the
    place for several independent runs; their trial counts are capped by Optuna, their start
    trial by :func:`start_lock`)."""
    if store.kind not in ("journal", "sqlite") or store.path is None or not store.path.exists():
        yield
        return
    fd = os.open(store.path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            raise ParameterError(f"{store.kind} {store.path} is in use by another zmc-gait optimize run; wait for it "
                                 "to end, or run one study with --workers N for parallel trials") from None
        yield
    finally:
        os.close(fd)


@contextmanager
def start_lock(store: Store, study_name: str) -> Iterator[None]:
    """Serialise "add the start trial if the study has none" between runs on one PostgreSQL server:
    a session advisory lock keyed by the study name, on a connection of its own (its wait bounded
    by the statement timeout). Files need none: one run per file (:func:`run_lock`)."""
    url = str(getattr(store.storage, "url", ""))
    if store.kind != "rdb" or not url.startswith("postgresql"):
        yield
        return
    import hashlib

    import sqlalchemy

    key = int.from_bytes(hashlib.sha256(f"zmc-gait start {study_name}".encode()).digest()[:8], "big", signed=True)
    with store.storage.engine.connect() as con:
        con.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": key})
        try:
            yield
        finally:
            con.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": key})
            con.commit()


# ----------------------------------------------------------------------------- workers die with the run
def die_with_parent(parent_pid: int) -> None:
    """In a worker process: be killed (SIGKILL) when the run that started it dies, however it dies
    (Linux ``PR_SET_PDEATHSIG``); if the parent is already gone, exit now."""
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the per-trial check in parent_alive still stops it
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


@dataclass
class ParentWatch:
    """Optuna callback for a worker: stops the study once the parent run is gone."""

    parent_pid: int
    stopped: list[int] = field(default_factory=list)

    def __call__(self, study: Any, trial: Any) -> None:
        if os.getppid() != self.parent_pid:
            self.stopped.append(trial.number)
            study.stop()
