"""Optuna's distributed mode on a real PostgreSQL server: two workers, one study (issue 12).

Starts a throw-away server (initdb + pg_ctl in a temporary directory, loopback only,
trust authentication) when the PostgreSQL server binaries are installed; skips, saying
why, when they or the psycopg2 driver are absent -- except in CI (``CI=true``), where
``.ci/run`` installs them and their absence fails.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest

from codegen.analysis import optimize as opt
from codegen.model.robot import default_robot


def _pg_bin(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    hits = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return hits[-1] if hits else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _absent(reason: str) -> None:
    """Skip on a developer's machine; in CI (``CI=true``), where ``.ci/run`` installs the server,
    a missing piece is a failure, never a silent skip."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def postgres_url():
    try:
        import psycopg2  # noqa: F401
    except ImportError:
        _absent("psycopg2 (the PostgreSQL driver) is not installed")
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if not (initdb and pg_ctl):
        _absent("PostgreSQL server binaries (initdb, pg_ctl) not found on PATH or in /usr/lib/postgresql/*/bin")
    prefix: list[str] = []
    # not under pytest's tmp dir: that is private to the test user, and the server may run as postgres
    root = Path(tempfile.mkdtemp(prefix="zmc-gait-pg-"))
    if os.geteuid() == 0:  # the server refuses to run as root: run it as the postgres user
        runuser = shutil.which("runuser")
        try:
            import pwd

            pw = pwd.getpwnam("postgres")
        except KeyError:
            pw = None
        if not (runuser and pw):
            _absent("running as root without a postgres user and runuser to start the server as")
        os.chown(root, pw.pw_uid, pw.pw_gid)
        prefix = [runuser, "-u", "postgres", "--"]
    data, log = root / "data", root / "server.log"
    port = _free_port()
    run = lambda *cmd: subprocess.run(prefix + [*map(str, cmd)], check=True, capture_output=True, text=True,  # noqa: E731
                                      timeout=120)
    try:
        run(initdb, "-D", data, "-A", "trust", "-U", "zmc", "--no-sync", "-E", "UTF8")
    except subprocess.CalledProcessError as exc:
        shutil.rmtree(root, ignore_errors=True)
        raise RuntimeError(f"initdb failed: {exc.stderr.strip()}") from None
    run(pg_ctl, "-D", data, "-l", log, "-w", "-t", "60", "-o",
        f"-c listen_addresses=127.0.0.1 -p {port} -k {root} -c fsync=off", "start")
    try:
        yield f"postgresql+psycopg2://zmc@127.0.0.1:{port}/postgres"
    finally:
        run(pg_ctl, "-D", data, "-m", "immediate", "-w", "stop")
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_trials_land_in_one_postgresql_study(postgres_url):
    robot = default_robot()
    cfg = opt.StudyConfig(seconds=0.5, seed=5)
    study = opt.run_study(robot, cfg, trials=4, storage=postgres_url, study_name="pg-two-workers", workers=2)
    workers = {opt.trial_info(t).get("worker") for t in study.trials} - {None}
    assert opt.finished(study) == 4
    assert len(workers) == 2  # both processes wrote trials ...
    again = opt.open_study(cfg, postgres_url, "pg-two-workers")
    assert [t.number for t in again.trials] == list(range(4))  # ... into the one study, numbered in one sequence


def test_the_documented_postgresql_url_without_a_driver_works(postgres_url):
    """Issue 18: ``postgresql://user@host/db`` (no ``+driver``) with psycopg2 installed."""
    bare = postgres_url.replace("postgresql+psycopg2://", "postgresql://")
    cfg = opt.StudyConfig(seconds=1.0, sampler="random")
    study = opt.run_study(default_robot(), cfg, trials=1, storage=bare, study_name="pg-bare-url")
    assert opt.finished(study) == 1


def test_a_postgresql_database_with_another_applications_tables_is_refused(postgres_url):
    import sqlalchemy

    from codegen.errors import ParameterError
    from codegen.analysis.study_store import open_store

    admin = sqlalchemy.create_engine(postgres_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as con:
        con.execute(sqlalchemy.text("CREATE DATABASE shop"))
    admin.dispose()
    shop_url = postgres_url.rsplit("/", 1)[0] + "/shop"
    shop = sqlalchemy.create_engine(shop_url)
    with shop.begin() as con:
        con.execute(sqlalchemy.text("CREATE TABLE orders (id integer primary key)"))
    with pytest.raises(ParameterError, match=r"holds tables zmc-gait did not make \(orders\)"):
        open_store(shop_url)
    assert sqlalchemy.inspect(shop).get_table_names() == ["orders"]  # nothing added
    shop.dispose()


def test_two_runs_starting_together_on_one_server_add_one_start_trial(postgres_url, monkeypatch):
    """Both runs see an empty study; the window between that check and the enqueue is widened to
    0.3 s, so without the start lock both would add the start trial."""
    import threading
    import time

    import optuna

    slow = optuna.study.Study.enqueue_trial

    def enqueue_slowly(self, *a, **kw):
        time.sleep(0.3)
        return slow(self, *a, **kw)

    monkeypatch.setattr(optuna.study.Study, "enqueue_trial", enqueue_slowly)
    cfg = opt.StudyConfig(seconds=0.5, sampler="random")
    errors: list[BaseException] = []

    def run() -> None:
        try:
            opt.run_study(default_robot(), cfg, trials=2, storage=postgres_url, study_name="pg-race")
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert not errors, errors
    study = opt.open_study(cfg, postgres_url, "pg-race")
    assert sum(1 for t in study.trials if t.user_attrs.get("start")) == 1
