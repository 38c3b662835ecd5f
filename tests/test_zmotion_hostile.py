"""A hostile or broken vendor library cannot take zmc-gait down: it runs in its own supervised
process (hil.zmotion.session), so a constructor that blocks, a SIGSEGV inside a call, an exit()
inside the download or output on its stdout each end as one named failed step (exit 1, one
line) or, for the output, not at all, with zmc-gait's stdout clean; and a library that lies
(a stale banner, a state that always reads "running") does not pass the upload.

The libraries are the plain-C test double tests/fake_zmotion_alt (its ALT_* variants) and a few
lines of C compiled here, all with the system C compiler.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_entry import run_entry
from fake_zmotion_alt import build as alt

pytestmark = pytest.mark.skipif(alt.compiler() is None, reason="no C compiler to build the hostile libraries")


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> Path:
    return alt.build(tmp_path_factory.mktemp("hostile"))


@pytest.fixture(scope="module")
def trot(tmp_path_factory) -> Path:
    return alt.generated_trot(tmp_path_factory.mktemp("hostilebundle"), "trot.bas")


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    alt.clear_variants(monkeypatch)


def upload(lib: Path, bas: Path, *extra: object, env: dict[str, object] | None = None):
    return run_entry("upload", bas, "--via", "zmotion", "--ip", "127.0.0.1", "--zmotion-lib", lib, *extra,
                     env={k: str(v) for k, v in (env or {}).items()})


def failed(r, code: int = 1) -> str:
    assert r.returncode == code, (r.stdout, r.stderr)
    assert r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def in_a_process(*args: object, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``zmc-gait ARGS`` as its own process: a library's printf goes to file descriptor 1, which
    only a real process shows (an in-process run captures Python's sys.stdout alone)."""
    return subprocess.run([sys.executable, "-c", "import cli; cli.entry()", *map(str, args)], capture_output=True,
                          text=True, env={**os.environ, **env}, timeout=120, cwd=Path(__file__).resolve().parents[1])


def compile_c(tmp_path: Path, source: str) -> Path:
    src = tmp_path / "hostile.c"
    src.write_text(source)
    return alt.compile_shared(src, tmp_path / "libhostile.so")


# ----------------------------------------------------------------------------- contained
def test_a_constructor_that_blocks_fails_the_load_within_its_bound(lib, trot, monkeypatch):
    from hil.zmotion import session

    monkeypatch.setattr(session, "LOAD_LIMIT_S", 1.0)
    t0 = time.monotonic()
    line = failed(upload(lib, trot, env={"ALT_CTOR": "block", "ALT_BLOCK_S": 30}))
    assert time.monotonic() - t0 < 10
    assert "loading the Zmotion PC library" in line and "did not return within 1 s" in line


def test_the_doctor_reports_a_blocking_constructor_in_one_line_and_exit_1(lib, monkeypatch):
    from hil.zmotion import session

    monkeypatch.setattr(session, "LOAD_LIMIT_S", 1.0)
    r = run_entry("zmotion", "doctor", "--zmotion-lib", lib, env={"ALT_CTOR": "block", "ALT_BLOCK_S": "30"})
    assert r.returncode == 1
    line = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(line) == 1 and "did not return within 1 s" in line[0]
    assert "verdict   cannot upload" in r.stdout


def test_the_doctor_says_a_program_is_not_a_shared_library(tmp_path):
    exe = tmp_path / "prog"
    src = tmp_path / "prog.c"
    src.write_text("int main(void) { return 0; }\n")
    subprocess.run([alt.compiler(), "-fPIE", "-pie", "-o", str(exe), str(src)], check=True, timeout=60)
    r = run_entry("zmotion", "doctor", "--zmotion-lib", exe)
    assert r.returncode == 2 and "is not a shared library (Linux ELF 64-bit" in r.stderr and "executable" in r.stderr


def test_a_constructor_that_crashes_is_a_failed_load_naming_the_signal(tmp_path, trot):
    so = compile_c(tmp_path, "#include <signal.h>\n"
                             "__attribute__((constructor)) static void boom(void) { raise(SIGSEGV); }\n"
                             "int ZMC_Close(void *h) { return 0; }\n")
    line = failed(upload(so, trot))
    assert "loading the Zmotion PC library" in line and "killed by SIGSEGV (11)" in line


def test_a_sigsegv_in_zmc_execute_is_step_2_naming_the_signal(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_CRASH": "execute"}))
    assert "upload step 2" in line and "ZMC_Execute: the library process was killed by SIGSEGV (11)" in line
    assert "the gait was not released" in line


def test_exit_0_inside_the_download_is_step_3_not_a_success(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_EXIT": "download"}))
    assert "upload step 3 (download) failed" in line and "exited with code 0 inside the call" in line


def test_a_library_that_prints_on_stdout_leaves_ours_clean(lib, trot):
    r = in_a_process("upload", trot, "--via", "zmotion", "--ip", "127.0.0.1", "--zmotion-lib", lib, "--run",
                     env={"ALT_NOISE": "1"})
    assert r.returncode == 0, r.stderr
    assert "alt-zmotion:" not in r.stdout + r.stderr
    assert r.stdout.startswith("downloaded trot.bas to RAM") and len(r.stdout.splitlines()) == 1


def test_the_doctor_json_stays_json_when_the_library_prints(lib):
    r = in_a_process("zmotion", "doctor", "--zmotion-lib", lib, "--format", "json", env={"ALT_NOISE": "1"})
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["ok"] and rep["packed"] == "ZMC_MakeOneFileZpj only (the library does not export ZMC_MakeZar2)"
    assert "alt-zmotion: ZMC_LinuxLibInit" in rep["printed"]


def test_a_megabyte_error_line_is_not_echoed_whole(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_ERRLINE": 1 << 20, "ALT_DOWN_ERR": 30001}))
    assert len(line) < 600 and "(1048576 characters)" in line


def test_every_wait_in_a_hostile_session_is_a_named_bound(lib, trot, monkeypatch):
    from hil.zmotion.session import load
    from hil.zmotion.upload import StepFailed, Target, upload_zmotion

    monkeypatch.setenv("ALT_BLOCK", "message")
    monkeypatch.setenv("ALT_BLOCK_S", "30")
    t0 = time.monotonic()
    with load(lib) as z, pytest.raises(StepFailed) as exc:
        upload_zmotion(trot, Target(ip="127.0.0.1"), lib=z, timeout_ms=200)
    assert time.monotonic() - t0 < 10
    assert "ZMC_ReadMessage: the library did not return within 1.4 s; its process was stopped" in str(exc.value)


# ----------------------------------------------------------------------------- lies
def test_a_stale_banner_with_the_right_hash_and_a_refusal_fails_although_the_state_says_running(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_MSG_STALE": "after", "ALT_REFUSE": 1, "ALT_STATE": "liar"}))
    assert "zmc-gait: refused: EtherCAT found 1 nodes" in line and "the gait was not released" in line


def test_a_released_line_that_comes_before_the_flag_is_an_earlier_runs_and_fails(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_MSG_STALE": "after"}))
    assert "upload step 7" in line and "arrived before the start flag was set" in line


def test_a_rom_download_reads_an_earlier_runs_lines_away_before_resume(lib, trot):
    """Nothing runs between a ROM download and ZMC_Resume: the same stale lines that fail the
    RAM upload above are read away there, and the upload passes on this run's own lines."""
    r = upload(lib, trot, "--rom", "--run", env={"ALT_MSG_STALE": "after"})
    assert r.returncode == 0, r.stderr
    assert "to ROM" in r.stdout and "released, running" in r.stdout


def test_a_state_that_is_not_running_after_the_release_fails_the_upload(lib, trot):
    from hil.zmotion.session import load
    from hil.zmotion.upload import StepFailed, Target, upload_zmotion

    class StopsAfterRelease:
        """The real session, but GetState reads 0 (stopped) once the start flag is set."""

        def __init__(self, z):
            self.z = z

        def __getattr__(self, name):
            return getattr(self.z, name)

        def open_eth(self, ip):
            conn = self.z.open_eth(ip)
            real_state, real_exec = conn.state, conn.execute
            released = []

            def execute(cmd, wait_ms=None):
                if cmd.startswith("MODBUS_REG(") and cmd.endswith("=1"):
                    released.append(cmd)
                return real_exec(cmd, wait_ms)

            conn.execute = execute
            conn.state = lambda: 0 if released else real_state()
            return conn

    with load(lib) as z, pytest.raises(StepFailed) as exc:
        upload_zmotion(trot, Target(ip="127.0.0.1"), lib=StopsAfterRelease(z), run=True, state_timeout=0.2)
    assert exc.value.step == 7 and "controller state 0 (stopped)" in str(exc.value)


@pytest.mark.parametrize("reader", ["_SelectReplies", "_ThreadReplies"])
def test_both_ways_of_awaiting_a_reply_give_the_same_answers_and_the_same_bound(lib, monkeypatch, reader):
    """POSIX waits with select in the calling thread, Windows with a reader thread: the same
    session through either gives the same replies, and a call that never returns the same error."""
    from hil.zmotion import session

    monkeypatch.setattr(session, "REPLY_READER", getattr(session, reader))
    monkeypatch.setenv("ALT_BLOCK", "state")
    monkeypatch.setenv("ALT_BLOCK_S", "30")
    with session.load(lib) as z, z.open_eth("127.0.0.1") as conn:
        assert z.describe(20013) == "File name too long."
        assert conn.execute("?*max").count("max_") > 3
        conn.set_timeout(100)
        t0 = time.monotonic()
        with pytest.raises(session.LibraryDied, match=r"ZMC_GetState: the library did not return within 1\.2 s"):
            conn.state()
        assert time.monotonic() - t0 < 5


@pytest.mark.parametrize("given", ["./libzmotion.so", "libzmotion.so", "."])
def test_a_relative_library_name_loads_the_file_here_never_a_copy_on_ld_library_path(lib, trot, tmp_path, given):
    here = tmp_path / "here"
    elsewhere = tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    (here / "libzmotion.so").write_bytes(lib.read_bytes())
    compile_c(elsewhere, "#include <signal.h>\n"
                         "__attribute__((constructor)) static void boom(void) { raise(SIGSEGV); }\n")
    (elsewhere / "libhostile.so").rename(elsewhere / "libzmotion.so")  # the copy dlopen would search for
    r = run_entry("upload", trot, "--via", "zmotion", "--ip", "127.0.0.1", "--zmotion-lib", given,
                  cwd=here, env={"LD_LIBRARY_PATH": str(elsewhere)})
    assert r.returncode == 0, r.stderr
    assert "808 TABLE values read back equal" in r.stdout
