"""upload --via zmotion and hil serial --via zmotion against the fake libzmotion.so (built from C
by the system compiler) and the simulated controller behind it (hil.link.zmotion_door).

Every command runs through the real entry point ``cli.entry`` (in-process, so the test suite
stays fast; one test runs the console script as a subprocess). The door's clock is driven by
the calls (1 simulated ms per call), not by wall time, so no outcome depends on machine load;
the only wall-clock bounds are the pipeline's own waits (banner 10 s, release 5 s), generous
for a simulator that answers in well under a millisecond.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fake_zmotion import support
from link_support import entry_run

pytestmark = pytest.mark.skipif(support.compiler() is None,
                                reason="no C compiler (cc/gcc/clang) to build the fake libzmotion.so")


@pytest.fixture(scope="module")
def fake_lib(tmp_path_factory) -> Path:
    return support.build_fake(tmp_path_factory.mktemp("fakezmotion"))


@pytest.fixture(scope="module")
def bundles(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bundles")
    return {"trot": support.c1_program(d, "trot", cycles=1),
            "leg": support.c1_program(d, "leg", cycles=1, template="single-leg")}


def entry(*args: object, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    """Run ``cli.entry()`` with ``args`` (and extra environment ``env``); returns (exit code, stdout, stderr)."""
    r = entry_run(*args, env=env)
    return r.exit_code, r.stdout, r.stderr


def upload(door, lib: Path, bas: Path, *extra: object) -> tuple[int, str, str]:
    return entry("upload", bas, "--via", "zmotion", "--port", "10", "--zmotion-lib", lib, *extra,
                 env={"ZMOTION_FAKE_ADDR": door.address})


def nothing_moved(door) -> bool:
    """No axis of the door's controller ever left its position, and the start flag is clear."""
    c = door.server.c
    d = np.asarray(c.trace.dpos)
    return bool(np.all(d == d[0])) and int(c.modbus_regs[9000]) == 0


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# ----------------------------------------------------------------------------- the library
def test_library_missing_exits_2_saying_what_to_install_and_where_to_point(bundles):
    env = {k: v for k, v in os.environ.items() if k != "ZMOTION_LIB"}
    r = subprocess.run([sys.executable, "-c", "import cli; cli.entry()", "upload", str(bundles["leg"]),
                        "--via", "zmotion", "--port", "10"], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2
    line = one_line(r.stderr)
    assert "libzmotion.so" in line and "--zmotion-lib" in line and "ZMOTION_LIB" in line


def test_library_path_that_does_not_exist_is_named(tmp_path, bundles):
    code, _, err = entry("upload", bundles["leg"], "--via", "zmotion", "--port", "10",
                         "--zmotion-lib", tmp_path / "nowhere" / "libzmotion.so")
    assert code == 2
    assert "nowhere" in one_line(err)


def test_library_found_through_the_environment_variable_as_a_folder(fake_lib):
    from hil.zmotion.binding import locate

    loc = locate(None, env={"ZMOTION_LIB": str(fake_lib.parent)}, platform="linux")
    assert loc.main == fake_lib and not loc.windows


def test_windows_needs_only_zmotion_dll_not_zauxdll(tmp_path):
    from hil.zmotion.binding import LibraryMissingError, locate

    with pytest.raises(LibraryMissingError, match="no zmotion.dll in"):
        locate(tmp_path, env={}, platform="win32")
    (tmp_path / "zmotion.dll").write_bytes(b"MZ")  # every ZMC_* call the binding uses is in it
    loc = locate(tmp_path, env={}, platform="win32")
    assert loc.windows and loc.main == tmp_path / "zmotion.dll"


def test_one_stop_bit_is_0_on_windows_and_1_on_linux():
    from hil.zmotion.binding import stop_bits_value

    assert stop_bits_value(windows=True) == 0  # Win32 ONESTOPBIT; 1 would be 1.5 stop bits
    assert stop_bits_value(windows=False) == 1


@pytest.mark.parametrize("given", ["./libzmotion.so", "libzmotion.so", "."])
def test_a_relative_or_bare_library_name_is_made_absolute_never_searched(fake_lib, monkeypatch, given):
    from hil.zmotion.binding import locate

    monkeypatch.chdir(fake_lib.parent)
    loc = locate(given, env={}, platform="linux")
    assert loc.main.is_absolute() and loc.main == fake_lib


def test_a_bare_name_not_in_the_current_folder_is_not_looked_up_in_ld_library_path(fake_lib, tmp_path,
                                                                                    monkeypatch):
    from hil.zmotion.binding import LibraryMissingError, locate

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LD_LIBRARY_PATH", str(fake_lib.parent))
    with pytest.raises(LibraryMissingError, match="no such file"):
        locate("libzmotion.so", env={}, platform="linux")


def test_library_errors_carry_the_code_and_what_the_controller_answered(fake_lib, monkeypatch):
    from hil.zmotion.binding import ZmotionError
    from hil.zmotion.session import load

    with support.serve() as door:
        monkeypatch.setenv("ZMOTION_FAKE_ADDR", door.address)
        with load(fake_lib) as lib, lib.open_com(10, baud=115200) as conn:
            with pytest.raises(ZmotionError) as info:
                conn.execute("?NO_SUCH_NAME")
            assert info.value.code == 2033
            # the library has no text for a controller's code (as the real one): its reply says why
            msg = str(info.value)
            assert msg.startswith("ZMC_Execute returned error 2033: error 2033 ('?NO_SUCH_NAME': ")
            assert "NO_SUCH_NAME" in info.value.detail.partition(":")[2]
            assert lib.describe(20011) == "file error."  # and the library's own text where it has one
        assert door.opens == [("com", "/dev/ttyS10", "115200 8 0 1")]


def test_messages_longer_than_the_reply_buffer_arrive_whole_in_order(fake_lib, monkeypatch):
    from hil.zmotion.binding import REPLY_BYTES
    from hil.zmotion.session import load

    lines = [f"line {i:04d} " + "x" * 40 for i in range(150)]  # ~7.5 kB > 2048-byte buffer
    with support.serve() as door:
        door.server.load_program("\r\n".join(f'PRINT "{t}"' for t in lines) + "\r\n", run=True, now=0.0)
        monkeypatch.setenv("ZMOTION_FAKE_ADDR", door.address)
        with load(fake_lib) as z, z.open_eth("192.168.0.11") as conn:
            got, sizes = "", []
            for _ in range(200):
                chunk = conn.read_message()
                sizes.append(len(chunk))
                got += chunk
                if len(got.splitlines()) >= len(lines) and conn.state() == 0:
                    break
    assert got.splitlines()[:len(lines)] == lines
    assert max(sizes) <= REPLY_BYTES and max(sizes) > REPLY_BYTES // 2


def test_command_longer_than_1000_characters_is_refused_before_sending(fake_lib, monkeypatch):
    from hil.zmotion.binding import ZmotionError
    from hil.zmotion.session import load

    with support.serve() as door:
        monkeypatch.setenv("ZMOTION_FAKE_ADDR", door.address)
        with load(fake_lib) as z, z.open_com(3) as conn:
            n_calls = len(door.calls)
            with pytest.raises(ZmotionError, match="20002"):
                conn.execute("?" + "+".join(["1"] * 600))
            assert len(door.calls) == n_calls


# ----------------------------------------------------------------------------- upload: success
def test_upload_downloads_verifies_and_releases_through_the_library(fake_lib, bundles):
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bundles["trot"], "--run")
        assert code == 0, err
        assert "released, running" in out and "808 TABLE values read back equal" in out
        assert [d[0] for d in door.downloads] == ["ram"]
        assert door.downloads[0][2] == bundles["trot"].read_bytes()
        assert door.calls.count("DOWN") == 1 and "RESUME" in door.calls  # as ZAux_BasDown
        assert int(door.server.c.modbus_regs[9000]) == 1
        assert door.server.state() == 1
        # TABLE read back: ceil(808 / 15) commands of at most 15 values, with ZMC_DirectCommand
        # as the vendor's ZAux_Direct_GetTable
        assert door.calls.count("DIRECT") >= 54


def test_upload_without_run_verifies_and_leaves_the_gait_waiting(fake_lib, bundles):
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bundles["trot"])
        assert code == 0, err
        assert "waiting for its start flag" in out
        for _ in range(50):
            door._tick()
        assert nothing_moved(door) and door.server.state() == 1


def test_upload_rom_uses_make_zar_and_down2_then_resume(fake_lib, bundles):
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bundles["leg"], "--rom")
        assert code == 0, err
        assert [d[0] for d in door.downloads] == ["rom"]
        assert door.server.autorun and door.server.state() == 1


# ----------------------------------------------------------------------------- upload: each failure
@pytest.mark.parametrize("faults, step, words", [
    ("open=20005", 2, "ZMC_OpenCom returned error 20005: Connect too many."),
    ("max_table=100", 2, "does not fit"),
    ("download=20031", 3, "ZMC_MakeZarAndRamRun2 returned error 20031: Controller is Locked."),
    ("state=0", 4, "controller state 0 (stopped), not 1 (running)"),
    ("banner=bad", 5, "is not the manifest's pulse table sha256="),
    ("table=17:1", 6, "TABLE(17) = "),
])
def test_each_failing_step_exits_1_names_itself_and_nothing_moves(fake_lib, bundles, faults, step, words):
    with support.serve(faults) as door:
        code, out, err = upload(door, fake_lib, bundles["trot"], "--run")
        line = one_line(err)
        assert code == 1, err
        assert f"upload step {step} (" in line and words in line and "not released" in line
        assert nothing_moved(door)


def test_open_fails_when_no_controller_answers(fake_lib, bundles):
    code, _, err = entry("upload", bundles["leg"], "--via", "zmotion", "--ip", "192.168.0.11",
                         "--zmotion-lib", fake_lib, env={"ZMOTION_FAKE_ADDR": "127.0.0.1:1"})
    assert code == 1
    line = one_line(err)
    assert "upload step 2" in line and \
        "ZMC_OpenEth returned error 20010: the connection to the controller could not be made" in line


def test_a_drive_missing_on_the_bus_is_refused_by_the_program_and_nothing_moves(fake_lib, bundles):
    with support.serve(missing_drives=(1,)) as door:
        code, _, err = upload(door, fake_lib, bundles["trot"], "--run")
        line = one_line(err)
        assert code == 1
        # the generated program ends at once (step 4 sees it stopped) or after its banner (step 5)
        assert ("upload step 4" in line or "upload step 5" in line), line
        assert "the program refused to start: zmc-gait: refused: EtherCAT found 1 nodes" in line
        assert nothing_moved(door)


def _dying(tmp_path: Path, delay_ms: int) -> Path:
    """A C1 program that divides by zero ``delay_ms`` after its release (manifest updated)."""
    import hashlib
    import json

    bas = support.c1_program(tmp_path, "dies", cycles=1, template="single-leg")
    text = bas.read_text().replace('PRINT "zmc-gait: released"', 'PRINT "zmc-gait: released"\r\nzc_x = 0\r\n'
                                   f'DELAY({delay_ms})\r\nzc_y = 1 / zc_x', 1)
    bas.write_text(text)
    man = json.loads(bas.with_name("dies.manifest.json").read_text())
    man["sha256"]["bas"] = hashlib.sha256(text.encode()).hexdigest()
    bas.with_name("dies.manifest.json").write_text(json.dumps(man))
    return bas


def test_hil_serial_via_zmotion_shows_a_later_run_time_error(fake_lib, tmp_path):
    bas = _dying(tmp_path, 300)
    with support.serve() as door:
        code, out, err = entry("hil", "serial", bas, "--via", "zmotion", "--port", "10",
                               "--zmotion-lib", fake_lib, env={"ZMOTION_FAKE_ADDR": door.address})
    assert code in (1, 2) and "division by zero" in out + err and "Traceback" not in err


def test_a_program_that_dies_after_the_release_is_not_reported_running(fake_lib, tmp_path, bundles):
    bas = _dying(tmp_path, 3)
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bas, "--run")
        line = one_line(err)
        assert code == 1 and "upload step 7" in line and "division by zero" in line
        assert door.server.state() == 100  # the door kept serving and reports the error state


def test_a_program_that_does_not_parse_stops_at_step_1_before_opening(fake_lib, tmp_path, bundles):
    bad = tmp_path / "bad.bas"
    bad.write_text("MOVE(\r\n")
    with support.serve() as door:
        code, _, err = upload(door, fake_lib, bad)
        assert code == 1 and "upload step 1 (parse locally)" in one_line(err)
        assert "OPEN" not in door.calls


def test_port_that_is_not_a_number_is_a_usage_error(fake_lib, bundles):
    code, _, err = entry("upload", bundles["leg"], "--via", "zmotion", "--port", "/dev/ttyUSB0",
                         "--zmotion-lib", fake_lib)
    assert code == 2
    assert "ln -s /dev/ttyUSB0 /dev/ttyS10" in one_line(err)


# ----------------------------------------------------------------------------- hil serial --via zmotion
def test_hil_serial_via_zmotion_validates_the_run(fake_lib, bundles, tmp_path):
    with support.serve() as door:
        code, out, err = entry("hil", "serial", bundles["trot"], "--via", "zmotion", "--port", "10",
                               "--zmotion-lib", fake_lib, "--report", tmp_path / "r.json",
                               env={"ZMOTION_FAKE_ADDR": door.address})
        assert code == 0, out + err
    assert "pass  samples_match_replay" in out and "pass  samples_cover_plan" in out
    assert "pass  segment_ends" in out and "aligned by monotone matching" in out
    assert "read resolution" in out


def test_hil_serial_via_zmotion_catches_a_controller_that_moves_differently(fake_lib, bundles, monkeypatch):
    """The door's controller gets a different motion buffer content: a sample off the plan fails."""
    with support.serve() as door:
        orig = door.server.online

        def skewed(cmd: str) -> str:
            text = orig(cmd)
            if cmd == "?*DPOS" and door.server.c.tick > 600:
                vals = text.split()
                vals[0] = str(float(vals[0]) + 3)
                text = " ".join(vals)
            return text

        door.server.online = skewed
        code, out, err = entry("hil", "serial", bundles["trot"], "--via", "zmotion", "--port", "10",
                               "--zmotion-lib", fake_lib, env={"ZMOTION_FAKE_ADDR": door.address})
    assert code == 1
    assert "FAIL  samples_match_replay" in out and "axis 0" in out


def test_hil_serial_via_zmotion_fails_a_controller_that_answers_4_of_8_axes_naming_axis_4(fake_lib, bundles):
    """?*DPOS gives axes 0-3 only, while the controller plays another table on axis 4: the
    samples must not be compared on the four it answered and pass."""
    with support.serve("dpos_axes=4") as door:
        orig = door.server.online
        seen = []

        def other_table_on_axis_4(cmd: str) -> str:
            text = orig(cmd)
            if cmd == "?*DPOS":
                vals = text.split()
                vals[4] = str(float(vals[4]) + 1000.0)  # dropped by the 4-axis answer: never seen
                seen.append(len(vals))
                text = " ".join(vals)
            return text

        door.server.online = other_table_on_axis_4
        code, out, err = entry("hil", "serial", bundles["trot"], "--via", "zmotion", "--port", "10",
                               "--zmotion-lib", fake_lib, env={"ZMOTION_FAKE_ADDR": door.address})
    assert code == 1, out + err
    assert seen and min(seen) == 8  # the controller had all 8 and answered 4
    assert "FAIL  samples_hold_every_axis" in out
    assert "has no value for axis 4, which the program drives: the controller answered 4 of 8 axes" in out


def test_the_upload_checks_nothing_moved_on_every_axis_when_star_dpos_answers_fewer(fake_lib, bundles):
    with support.serve("dpos_axes=4") as door:
        code, out, err = upload(door, fake_lib, bundles["trot"])
        assert code == 0, err
        asked = [e for e in door.calls if e in ("EXEC", "DIRECT")]
    assert "no-motion check" not in out and len(asked) > 2  # checked through ?DPOS(0) ... DPOS(7)


def test_a_program_named_over_25_bytes_is_downloaded_under_the_name_the_controller_shows(fake_lib, tmp_path):
    bas = support.c1_program(tmp_path, "quadruped-trot-quintic")  # 26 bytes: 20013 if handed over as is
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bas)
        assert code == 0, err
        (mode, name, data), = door.downloads
    assert name == "quadruped-trot-quinti.bas" and data == bas.read_bytes() and mode == "ram"
    assert "downloaded quadruped-trot-quintic.bas as quadruped-trot-quinti.bas to RAM" in out


def test_the_library_stdout_line_does_not_reach_ours(fake_lib, bundles):
    """A real process (the library's printf goes to file descriptor 1, which an in-process run
    would not capture): zmc-gait's stdout holds its summary line and nothing else."""
    with support.serve() as door:
        r = subprocess.run([sys.executable, "-c", "import cli; cli.entry()", "upload", str(bundles["trot"]), "--via",
                            "zmotion", "--port", "10", "--zmotion-lib", str(fake_lib)], capture_output=True, text=True,
                           env={**os.environ, "ZMOTION_FAKE_ADDR": door.address}, timeout=120,
                           cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr
    assert "DebugSwitch" not in r.stdout + r.stderr
    assert r.stdout.startswith("downloaded trot.bas") and len(r.stdout.splitlines()) == 1


def test_the_matcher_compares_the_axes_a_sample_holds_but_requires_every_driven_one():
    import numpy as np

    from hil.link.watch import Matcher

    replay = np.array([[0.0, 0.0, 5.0], [1.0, 2.0, 5.0], [2.0, 4.0, 5.0]])
    nan = float("nan")
    m = Matcher(replay, 0.0, required=[0, 1])
    assert m.add(np.array([1.0, 2.0, nan]), 0.0) and m.ticks == [1]  # axis 2 not asked: not compared
    assert m.add(np.array([2.0, 4.0]), 0.0) and m.ticks == [1, 2]    # shorter than the replay: fine
    assert not m.add(np.array([2.0, nan, 5.0]), 0.0)                   # axis 1 is driven: missing
    assert m.missing == (2, [1], 2) and m.unmatched == 2
    short = Matcher(replay, 0.0, required=[0, 1, 2])
    assert not short.add(np.array([0.0, 0.0]), 0.0) and short.missing == (0, [2], 2)


def test_the_simulator_answers_star_max_and_it_parses_leniently(fake_lib, monkeypatch):
    from codegen.model.controller_model import ControllerModel
    from hil.zmotion.session import load

    with support.serve("max_table=4096") as door:
        monkeypatch.setenv("ZMOTION_FAKE_ADDR", door.address)
        with load(fake_lib) as z, z.open_com(10) as conn:
            text = conn.execute("?*max")
    m = ControllerModel.from_max_text(text)
    c = door.server.c
    assert (m.max_axes, m.motion_buffer, m.table_size, m.max_tasks) == (c.axes, c.buffer_capacity, 4096, c.max_tasks)
    assert m.modbus_regs == 10000 and m.inputs == c.n_inputs and m.outputs == c.n_outputs


def test_the_player_is_verified_by_its_banner_and_has_no_table_to_read_back(fake_lib, tmp_path):
    bas = support.c1_program(tmp_path, "player", template="player")
    with support.serve() as door:
        code, out, err = upload(door, fake_lib, bas, "--run")
        assert code == 0, err
        assert "a player: its table comes over Modbus" in out
        assert door.calls.count("EXEC") + door.calls.count("DIRECT") < 8  # ?*max, ?*DPOS twice, the release: no ?TABLE reads
        assert int(door.server.c.modbus_regs[9000]) == 1 and door.server.state() == 1


def test_a_file_that_is_not_the_library_is_refused_with_one_line(tmp_path, bundles):
    junk = tmp_path / "libzmotion.so"
    junk.write_text("not a shared object\n")
    code, _, err = entry("upload", bundles["leg"], "--via", "zmotion", "--port", "10", env={"ZMOTION_LIB": str(junk)})
    assert code == 2 and "cannot load the Zmotion PC library" in one_line(err)


def test_modbus_registers_through_the_library_round_trip_and_show_dpos(fake_lib, monkeypatch):
    from hil.link.modbus_slave import registers_float
    from hil.zmotion.binding import ZmotionError
    from hil.zmotion.session import load

    with support.serve() as door:
        door.server.load_program("DPOS(2) = -1234.25\r\n", run=True, now=0.0)
        monkeypatch.setenv("ZMOTION_FAKE_ADDR", door.address)
        with load(fake_lib) as z, z.open_eth("192.168.0.11") as conn:
            conn.set4x(100, [1, 65535, 300])
            assert conn.get4x(100, 3) == [1, 65535, 300]
            r = conn.get4x(10004, 2)
            with pytest.raises(ZmotionError, match="ZMC_Modbus_Set4x"):
                conn.set4x(10000, [0])  # DPOS is read-only
    assert registers_float(*r) == -1234.25
    assert list(door.server.c.modbus_regs[100:103]) == [1, 65535, 300]


def test_one_banner_parser_reads_a_console_line_or_checks_an_exact_one():
    from codegen.program.banner import Banner, banner_line, match_banner

    sha = "ab" * 32
    line = banner_line(sha, 3, 8, 0, 9000)
    b = Banner.parse("> " + line.replace(sha, sha.upper()) + "\r")  # console: prompt, CR, upper-case hex
    assert (b.sha256, b.rows, b.axes, b.table_start, b.start_reg) == (sha, 3, 8, 0, 9000)
    assert Banner.parse(banner_line(None, 3, 8, 16, 9000)).sha256 is None
    assert match_banner(line, exact=True)["reg"] == "9000" and match_banner(line + "\n", exact=True)
    for bad in ("> " + line, line + " ", line.replace(sha, sha.upper()), line + "\r"):  # hil sim: the line itself
        assert match_banner(bad, exact=True) is None and match_banner(bad) is not None
    assert Banner.parse("zmc-gait banner v1 sha256=none rows=3") is None


def test_the_upload_reads_a_program_as_hil_sim_does_bom_and_gbk(tmp_path):
    from hil.project import decode_source
    from hil.zmotion.upload import StepFailed, _read_program

    for data in ("'主程序\r\nPRINT 1\r\n".encode("gbk"), b"\xef\xbb\xbfPRINT 1\r\n", "'状态\r\n".encode("gbk")):
        p = tmp_path / "p.bas"
        p.write_bytes(data)
        assert _read_program(p) == (decode_source(data)[0], data)  # the text, and the bytes to download
        assert not _read_program(p)[0].startswith("\ufeff")
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(StepFailed, match="p.bas"):
        _read_program(p)
