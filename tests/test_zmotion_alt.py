"""upload --via zmotion against a SECOND, independent fake libzmotion.so (tests/fake_zmotion_alt/,
plain C written from the vendor facts alone, no simulator behind it), in each of the ways a
real library or another fake may plausibly behave: ``?*max`` and ``?TABLE`` replies in other
layouts, the banner among other lines and split over reads, a state that is 0 for a while, a
library that never answers, partial libraries, error codes without descriptions.

Every upload runs through the real entry point ``cli.entry`` (in-process). The variants are
environment variables the fake reads at each call (see the head of alt_zmotion.c).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cli_entry import run_entry
from fake_zmotion_alt import build as alt

pytestmark = pytest.mark.skipif(alt.compiler() is None,
                                reason="no C compiler (cc/gcc/clang) to build the alternative fake libzmotion.so")

@pytest.fixture(scope="module")
def libdir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("altzmotion")
    alt.build(d)
    alt.build(d, "noeth.so", ("ALT_OMIT_OPENETH",))
    return d


@pytest.fixture(scope="module")
def lib(libdir) -> Path:
    return libdir / "libzmotion.so"


@pytest.fixture(scope="module")
def trot(tmp_path_factory) -> Path:
    return alt.generated_trot(tmp_path_factory.mktemp("altbundle"), "trot.bas")


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    alt.clear_variants(monkeypatch)


def upload(lib: Path, bas: Path, *extra: object, env: dict[str, str] | None = None,
           target: tuple[str, str] = ("--ip", "127.0.0.1")):
    return run_entry("upload", bas, "--via", "zmotion", *target, "--zmotion-lib", lib, *extra,
                     env={k: str(v) for k, v in (env or {}).items()})


def ok(r) -> str:
    assert r.returncode == 0, r.stderr
    assert "808 TABLE values read back equal" in r.stdout
    return r.stdout


def failed(r, step: int, code: int = 1) -> str:
    assert r.returncode == code, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    if step:
        assert f"upload step {step} " in lines[0], lines[0]
        assert "the gait was not released" in lines[0]
    return lines[0]


# ----------------------------------------------------------------------------- the happy path
def test_the_generated_trot_is_downloaded_verified_and_released(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    out = ok(upload(lib, trot, "--run", env={"ALT_LOG": log}))
    assert "released, running" in out
    calls = log.read_text().splitlines()
    names = [c.split(" ")[0] for c in calls]
    # the load packs a test file before anything is opened (a build that cannot is refused)
    assert names.index("ZMC_MakeOneFileZpj") < names.index("open")
    # ZAux_BasDown's calls, in its order, from a short folder under the controller's name
    i = len(names) - 1 - names[::-1].index("ZMC_MakeOneFileZpj")
    assert names[i + 1:i + 3] == ["ZMC_MakeZarAndRamRun2", "ZMC_Resume"]
    staged = Path(calls[i].split(" ", 1)[1])
    assert staged.name == "trot.bas" and staged.parent != trot.parent and len(str(staged)) < 200
    assert not staged.exists()  # the temporary folder is gone after the upload
    assert "ZMC_Execute MODBUS_REG(9000)=1" in calls
    assert sum(c.startswith("ZMC_DirectCommand ?TABLE(") for c in calls) == 54  # ceil(808/15), as ZAux_Direct_GetTable
    assert names[-1] == "ZMC_Close"


def test_without_run_the_start_flag_is_never_set(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    out = ok(upload(lib, trot, env={"ALT_LOG": log}))
    assert "waiting for its start flag" in out
    assert not any("MODBUS_REG(9000)=1" in c for c in log.read_text().splitlines())


def test_a_banner_printed_while_the_state_still_read_zero_is_not_lost(lib, trot):
    # the state check polls messages: a banner read there must still count for step 5
    ok(upload(lib, trot, env={"ALT_STATE_ZERO": 3}))


def test_rom_download_is_started_with_resume(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    out = ok(upload(lib, trot, "--rom", "--run", env={"ALT_LOG": log}))
    assert "to ROM" in out and "released, running" in out
    names = [c.split(" ")[0] for c in log.read_text().splitlines()]
    assert "ZMC_MakeZarAndDown2" in names and "ZMC_MakeZarAndRamRun2" not in names


def test_the_serial_route_opens_the_com_number_after_setting_the_baud(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    ok(upload(lib, trot, "--baud", "9600", env={"ALT_LOG": log}, target=("--port", "3")))
    calls = log.read_text().splitlines()
    assert calls.index("ZMC_SetComDefaultBaud ") < calls.index("open /dev/ttyS3")


def test_a_zpj_handed_back_as_a_file_path_downloads_too(lib, trot):
    ok(upload(lib, trot, env={"ALT_ZPJ": "path"}))


def test_a_library_that_refuses_to_resume_a_running_program_still_uploads(lib, trot):
    ok(upload(lib, trot, "--run", env={"ALT_RESUME": "refuse_running"}))


def test_a_refused_resume_is_shown_when_the_program_does_not_run(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_RESUME": "refuse_running", "ALT_STATE": "stuck0"}), 4)
    assert "controller state 0 (stopped)" in line


def test_basdir_is_filled_for_a_library_that_leaves_it_to_the_caller(lib, trot):
    ok(upload(lib, trot, env={"ALT_BASDIR": "caller"}))


def test_a_refused_set_timeout_is_not_fatal(lib, trot):
    ok(upload(lib, trot, env={"ALT_SETTIMEOUT": "refuse"}))


def test_a_state_that_reads_zero_now_and_then_while_running_is_not_a_failure(lib, trot):
    ok(upload(lib, trot, "--run", env={"ALT_STATE": "flicker"}))


# ----------------------------------------------------------------------------- ?*max layouts
@pytest.mark.parametrize("layout", ["colon", "colon_nospace", "equals_line", "tabs", "unknown"])
def test_every_max_layout_is_read_and_checked(lib, trot, layout):
    out = ok(upload(lib, trot, env={"ALT_MAX": layout}))
    unknown = out.partition("(unknown, not checked):")[2]
    assert "max_axis" not in unknown and "max_table" not in unknown and "max_movebuff" not in unknown


@pytest.mark.parametrize("layout", ["notable", "empty"])
def test_a_limit_the_controller_does_not_print_is_reported_unknown_not_failed(lib, trot, layout):
    out = ok(upload(lib, trot, env={"ALT_MAX": layout}))
    assert "limits not reported by ?*max (unknown, not checked)" in out and "max_table" in out


@pytest.mark.parametrize("layout, says", [("small_axes", "beyond the controller's axes 0..3"),
                                          ("small_table", "TABLE(0..807) does not fit")])
def test_a_controller_too_small_by_max_stops_at_step_2(lib, trot, tmp_path, layout, says):
    log = tmp_path / "calls.log"
    line = failed(upload(lib, trot, env={"ALT_MAX": layout, "ALT_LOG": log}), 2)
    assert says in line
    names = [c.split(" ")[0] for c in log.read_text().splitlines()]
    assert "ZMC_MakeZarAndRamRun2" not in names and names[-1] == "ZMC_Close"


# ----------------------------------------------------------------------------- TABLE reply layouts
@pytest.mark.parametrize("fmt", ["dec4", "tab", "crlf", "int", "lines", "prompt"])
def test_table_values_are_read_back_in_every_reply_layout(lib, trot, fmt):
    ok(upload(lib, trot, env={"ALT_TABLE_FMT": fmt}))


def test_table_is_read_with_execute_when_direct_command_is_refused(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    ok(upload(lib, trot, env={"ALT_DIRECT": "refuse", "ALT_LOG": log}))
    calls = log.read_text().splitlines()
    assert sum(c.startswith("ZMC_Execute ?TABLE(") for c in calls) == 54


def test_table_is_read_one_value_a_command_when_a_query_answers_only_its_first_item(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    ok(upload(lib, trot, env={"ALT_QUERY": "first", "ALT_LOG": log}))
    assert "ZMC_DirectCommand ?TABLE(807)" in log.read_text().splitlines()


def test_replies_that_echo_the_command_are_read(lib, trot):
    out = ok(upload(lib, trot, env={"ALT_QUERY": "echo"}))
    assert "no-motion check" not in out


def off_by_one(trot: Path, index: int) -> str:
    """What step 6 says when the controller holds TABLE(index) one more than the pulse table
    (the table's own value, read here from the bundle; TABLE starts at 0 in the trot)."""
    import numpy as np

    from codegen.program.bundle import load_bundle

    pos = load_bundle(trot, require_table=True).table.positions
    v = float(np.float32(pos.ravel()[index]))
    row, col = divmod(index, pos.shape[1])
    return f"TABLE({index}) = {v + 1:g} on the controller, the pulse table has {v:g} (row {row}, axis column {col})"


def test_one_table_value_off_by_one_is_found_in_single_value_mode_too(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_QUERY": "first", "ALT_TABLE_BAD": 800}), 6)
    assert off_by_one(trot, 800) in line


def test_one_table_value_off_by_one_stops_at_step_6_naming_it(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_TABLE_BAD": 17}), 6)
    assert off_by_one(trot, 17) in line


# ----------------------------------------------------------------------------- messages
def test_the_banner_is_found_among_other_lines_one_byte_a_read_after_empty_reads(lib, trot):
    ok(upload(lib, trot, env={"ALT_MSG_CHUNK": 1, "ALT_MSG_EMPTY": 5, "ALT_MSG_PRE": 1, "ALT_MSG_CRLF": 1}))


def test_a_message_buffer_without_nul_is_read_up_to_nread(lib, trot):
    ok(upload(lib, trot, env={"ALT_MSG_NONUL": 1, "ALT_MSG_CHUNK": 13}))


def test_a_wrong_banner_hash_stops_at_step_5(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_BANNER_BAD": 1}), 5)
    assert "is not the manifest's pulse table sha256" in line


def test_a_refusal_line_stops_the_upload_and_is_quoted(lib, trot):
    line = failed(upload(lib, trot, "--run", env={"ALT_REFUSE": 1}), 4)
    assert "zmc-gait: refused: EtherCAT found 1 nodes, robot file needs 2" in line


# ----------------------------------------------------------------------------- state
def test_a_state_that_stays_zero_stops_at_step_4(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_STATE": "stuck0"}), 4)  # after the 1 s settle wait
    assert "controller state 0 (stopped), not 1 (running)" in line


def test_an_error_state_stops_at_step_4(lib, trot):
    assert "state 100 (error)" in failed(upload(lib, trot, env={"ALT_STATE": "error"}), 4)


# ----------------------------------------------------------------------------- error codes
def test_an_open_error_carries_its_code_and_description(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_OPEN_ERR": 30000}), 2)
    assert "ZMC_OpenEth returned error 30000: no acknowledgement from the controller (zmc-gait's words" in line


def test_a_download_error_carries_its_code_and_closes(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    line = failed(upload(lib, trot, env={"ALT_DOWN_ERR": 30001, "ALT_LOG": log}), 3)
    assert "ZMC_MakeZarAndRamRun2 returned error 30001: acknowledgement error (zmc-gait's words" in line
    assert log.read_text().splitlines()[-1].startswith("ZMC_Close")


def test_a_code_without_description_is_shown_by_number(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_DOWN_ERR": 30077, "ALT_NODESC": 1}), 3)
    assert "returned error 30077: error 30077" in line


@pytest.mark.parametrize("code, words", [(20003, "the command or its reply timed out"),
                                         (20009, "invalid handle"), (20030, "the message buffer is too small")])
def test_a_code_the_library_has_no_text_for_gets_our_own_words(lib, trot, code, words):
    line = failed(upload(lib, trot, env={"ALT_DOWN_ERR": code, "ALT_NODESC": 1}), 3)
    assert f"returned error {code}: {words}" in line and "zmc-gait's words" in line


def test_an_online_command_error_stops_at_step_2(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_EXEC_ERR": 2033}), 2)
    assert "ZMC_Execute returned error 2033: error 2033 ('?*max'" in line  # no text for it: the code


def test_the_release_uses_modbus_set4x_when_the_online_assignment_is_refused(lib, trot, tmp_path):
    out = ok(upload(lib, trot, "--run", env={"ALT_ASSIGN": "refuse"}))
    assert "released, running" in out


def test_the_release_is_written_again_over_modbus_when_the_assignment_is_dropped(lib, trot, tmp_path):
    out = ok(upload(lib, trot, "--run", env={"ALT_ASSIGN": "ignore"}))
    assert "released, running" in out


# ----------------------------------------------------------------------------- the no-motion check
def test_axes_are_read_one_by_one_when_star_dpos_is_unknown(lib, trot, tmp_path):
    log = tmp_path / "calls.log"
    out = ok(upload(lib, trot, env={"ALT_DPOS": "star", "ALT_LOG": log}))
    assert "no-motion check" not in out
    assert "ZMC_Execute ?DPOS(0) DPOS(1) DPOS(2) DPOS(3) DPOS(4) DPOS(5) DPOS(6) DPOS(7)" in log.read_text()


def test_a_controller_that_answers_no_dpos_is_reported_as_not_checked_for_motion(lib, trot):
    out = ok(upload(lib, trot, env={"ALT_DPOS": "none"}))
    assert "no-motion check not made: ?*DPOS: ZMC_Execute returned error 2033" in out


# ----------------------------------------------------------------------------- never answering
def test_a_library_that_answers_no_ack_stops_at_step_2(lib, trot):
    line = failed(upload(lib, trot, env={"ALT_NOANSWER": "execute"}), 2)
    assert "error 30000" in line


def test_messages_that_never_come_fail_step_5_within_the_banner_wait(lib, trot, monkeypatch):
    from hil.zmotion.session import load
    from hil.zmotion.upload import StepFailed, Target, upload_zmotion

    monkeypatch.setenv("ALT_NOANSWER", "message")
    with load(lib) as z, pytest.raises(StepFailed) as exc:
        upload_zmotion(trot, Target(ip="127.0.0.1"), lib=z, banner_timeout=0.3)
    assert exc.value.step == 5 and "no banner within 0.3 s" in str(exc.value)


@pytest.mark.parametrize("call, step", [("execute", 2), ("state", 4)])
def test_a_library_call_that_never_returns_is_given_up_within_its_bound(lib, trot, monkeypatch, call, step):
    from hil.zmotion.session import load
    from hil.zmotion.upload import StepFailed, Target, upload_zmotion

    monkeypatch.setenv("ALT_BLOCK", call)
    monkeypatch.setenv("ALT_BLOCK_S", "3")
    # the library would return after 3 s and the upload then pass: failing proves the bound
    # (2 x 100 ms + 1 s) fired first
    with load(lib) as z:
        with pytest.raises(StepFailed) as exc:
            upload_zmotion(trot, Target(ip="127.0.0.1"), lib=z, timeout_ms=100)
        assert z.child.proc.poll() is not None  # the library's process was stopped
    assert exc.value.step == step, str(exc.value)
    assert "did not return within 1.2 s; its process was stopped" in str(exc.value)


# ----------------------------------------------------------------------------- the library itself
def test_a_folder_without_the_library_exits_2_saying_what_to_install(libdir, trot, tmp_path):
    line = failed(upload(tmp_path, trot), 0, code=2)
    assert "no libzmotion.so in" in line and "--zmotion-lib PATH or ZMOTION_LIB=PATH" in line


def test_a_folder_holding_libzmotion_so_is_accepted(libdir, trot):
    ok(upload(libdir, trot))


def test_a_file_that_is_not_a_shared_object_exits_2(tmp_path, trot):
    bad = tmp_path / "libzmotion.so"
    bad.write_text("not an ELF file\n")
    line = failed(upload(bad, trot), 0, code=2)
    assert "cannot load the Zmotion PC library" in line


def test_a_library_without_the_core_calls_exits_2_naming_them(tmp_path, trot):
    src = tmp_path / "partial.c"
    src.write_text("int ZMC_Execute(void) { return 0; }\n")
    so = tmp_path / "partial.so"
    import subprocess

    subprocess.run([alt.compiler(), "-shared", "-fPIC", "-o", str(so), str(src)], check=True, timeout=60)
    line = failed(upload(so, trot), 0, code=2)
    assert "does not export ZMC_Close, ZMC_ReadMessage, ZMC_GetState, ZMC_MakeOneFileZpj" in line


def test_a_library_without_the_routes_open_call_exits_2_naming_it(libdir, trot):
    line = failed(upload(libdir / "noeth.so", trot), 0, code=2)
    assert "does not export ZMC_OpenEth" in line
    ok(upload(libdir / "noeth.so", trot, target=("--port", "1")))


def test_zmotion_lib_pointing_nowhere_exits_2(trot):
    r = run_entry("upload", trot, "--via", "zmotion", "--ip", "127.0.0.1",
                  env={"ZMOTION_LIB": "/nonexistent/libzmotion.so"})
    line = failed(r, 0, code=2)
    assert "ZMOTION_LIB=/nonexistent/libzmotion.so: no such file" in line


@pytest.mark.parametrize("target", [("--ip", "127.0.0.1", "--port", "3"), ()])
def test_port_and_ip_both_or_neither_is_a_usage_error(lib, trot, target):
    r = run_entry("upload", trot, "--via", "zmotion", *target, "--zmotion-lib", lib)
    assert "exactly one of --port N" in failed(r, 0, code=2)


def test_the_binding_passes_writable_buffers_and_the_handle_by_reference():
    import ctypes

    from hil.zmotion.binding import CORE_CALLS, SIGNATURES

    assert SIGNATURES["ZMC_OpenEth"][1][1] == ctypes.POINTER(ctypes.c_void_p)
    assert SIGNATURES["ZMC_OpenCom"][1][1] == ctypes.POINTER(ctypes.c_void_p)
    assert SIGNATURES["ZMC_LinuxLibInit"][0] is ctypes.c_bool
    assert SIGNATURES["ZMC_Modbus_Get4x"][0] is ctypes.c_uint32
    assert all(SIGNATURES[n][1][0] is ctypes.c_void_p for n in ("ZMC_Execute", "ZMC_Close", "ZMC_GetState"))
    assert set(CORE_CALLS) <= set(SIGNATURES)


def test_the_run_watcher_reads_axes_one_by_one_when_star_dpos_is_unknown(lib, trot, monkeypatch):
    import math

    from hil.link.watch import ZmotionSource
    from hil.zmotion.session import load

    monkeypatch.setenv("ALT_DPOS", "star")
    with load(lib) as z, z.open_eth("127.0.0.1") as conn:
        conn.bas_down(trot)
        src = ZmotionSource(conn, axes=[0, 1, 6, 7])
        got = src.read()  # each value at its axis's index; axes not asked are NaN
        assert [got[a] for a in (0, 1, 6, 7)] == [0.0, 0.0, 0.0, 0.0]
        assert len(got) == 8 and all(math.isnan(got[a]) for a in (2, 3, 4, 5))
        assert src.name == "zmotion ?DPOS(0) DPOS(1) DPOS(6) DPOS(7)"


def test_the_run_watcher_joins_message_lines_split_over_reads(lib, trot, monkeypatch):
    from hil.link.watch import ZmotionSource
    from hil.zmotion.session import load

    monkeypatch.setenv("ALT_MSG_CHUNK", "9")
    monkeypatch.setenv("ALT_MSG_CRLF", "1")
    with load(lib) as z, z.open_eth("127.0.0.1") as conn:
        conn.bas_down(trot)
        src = ZmotionSource(conn)
        for _ in range(40):
            src._read_messages()
        assert [m for m in src.messages if m.startswith("zmc-gait banner v1 sha256=")] == \
            [m for m in src.messages if "banner" in m] and len(src.messages) == 1


def test_a_release_whose_line_never_comes_counts_when_the_flag_reads_back_1(lib, trot, monkeypatch):
    from hil.zmotion.session import load
    from hil.zmotion.upload import Target, upload_zmotion

    monkeypatch.setenv("ALT_RELEASED", "silent")
    with load(lib) as z:
        r, _ = upload_zmotion(trot, Target(ip="127.0.0.1"), lib=z, run=True, release_timeout=0.3)
    assert r.released
    assert "MODBUS_REG(9000) reads 1 and the program runs, but its 'zmc-gait: released' line did not " \
           "arrive within 0.3 s" in r.summary()


def test_an_open_that_never_returns_is_given_up_at_the_open_bound(lib, trot, monkeypatch):
    from hil.zmotion import session
    from hil.zmotion.upload import StepFailed, Target, upload_zmotion

    monkeypatch.setenv("ALT_BLOCK", "open")
    monkeypatch.setenv("ALT_BLOCK_S", "2")
    monkeypatch.setattr(session, "OPEN_LIMIT_S", 0.3)
    with session.load(lib) as z, pytest.raises(StepFailed) as exc:
        upload_zmotion(trot, Target(ip="127.0.0.1"), lib=z)
    assert exc.value.step == 2
    assert "cannot open 127.0.0.1: ZMC_OpenEth: the library did not return within 0.3 s; its process was stopped" \
        in str(exc.value)


# ----------------------------------------------------------------------------- reply parsing
@pytest.mark.parametrize("text", ["MAX_AXIS 32 MAX_TABLE 320000", "max_axis: 32 (axes)\r\nmax_table:320000",
                                  "Max_Axis=32,Max_Table=320000", "junk\r\nmax_axis\t32\r\n\x00max_table = 320000\r\n"])
def test_max_replies_in_any_layout_give_the_same_limits(text):
    from codegen.model.controller_model import ControllerModel
    from hil.zmotion.upload import normalise_max

    m = ControllerModel.from_max_text(normalise_max(text))
    assert (m.max_axes, m.table_size) == (32, 320000)


@pytest.mark.parametrize("text, values", [("1234.0000\t-5.5000\r\n>>", [1234.0, -5.5]), ("1,2, 3\r\n", [1, 2, 3]),
                                          ("-3.987e+03\n", [-3987.0]), ("", [])])
def test_reply_numbers_are_read_in_any_separator_layout(text, values):
    from hil.zmotion.upload import parse_numbers

    assert parse_numbers(text) == values


@pytest.mark.parametrize("text", ["0 0 ERROR 2033", "1 2 nan?", "TABLE(0)=5"])
def test_a_reply_with_anything_but_numbers_is_an_error_not_a_guess(text):
    from hil.zmotion.binding import ZmotionError
    from hil.zmotion.upload import parse_numbers

    with pytest.raises(ZmotionError, match="not a number"):
        parse_numbers(text)


def test_an_earlier_programs_banner_left_in_the_message_buffer_is_not_taken_for_this_one(lib, trot):
    ok(upload(lib, trot, "--run", env={"ALT_MSG_STALE": 1}))


def test_a_message_buffer_that_refuses_before_any_download_is_not_a_failure(lib, trot):
    ok(upload(lib, trot, env={"ALT_MSG_NOPROG": 1}))
