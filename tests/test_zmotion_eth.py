"""hil.link.zmotion_eth: the controller side of Zmotion's Ethernet protocol, bytes in, bytes out.

The request PDUs below are recordings: what the real libzmotion.so builds (538k and 192k)
sent, captured inside `unshare -n` against our own listener (MBAP transaction id 0 in every
one). The expected replies are built here field by field from the layout in
docs/zmotion-ethernet.md, not by the module under test.
"""

from __future__ import annotations

import struct

import pytest

from hil.link import zmotion_eth as ze
from hil.link.server import LinkServer

from test_zmotion_eth_zar import RAM_RUN_ZAR_WIRE, with_text

#: recorded request PDUs (unit, function, data), identical in both builds unless named
OPEN_538K = "fe4806006d000000"
OPEN_192K = "fe480a006d00000000000000"
EXEC_IDLE_POLL = "fe48060004000100"       # ZMC_Execute("?1+2"): wait until idle
EXEC_SPACE = "fe48060003000200"           # free space
EXEC_TEXT = "fe480b00020003003f312b3200"  # the text and its NUL
EXEC_OUTPUT = "fe48060004000400"          # collect the output
DIRECT = "fe480b00050005003f312b3200"     # ZMC_DirectCommand("?1+2")
GET_STATE = "fe48060001000600"
READ_MESSAGE = "fe4806004a010700"
SET4X_9000 = "fe10232800020400070009"     # ZMC_Modbus_Set4x(9000, 2, [7, 9])
GET4X_9000 = "fe0323280002"
RESUME, PAUSE, STOP = "fe48060067000800", "fe48060068000900", "fe48060069000a00"
SET_OUTPUT_3_ON = "fe48090078000100030001"           # ZMC_SetOutput(h, 3, 1)
GET_OUTPUT_3 = "fe4808007a0002000300"                 # ZMC_GetOutput(h, 3, &v)
GET_IN_2 = "fe480800790003000200"                     # ZMC_GetIn(h, 2, &v)
SET_OUT_ALL_0_7 = "fe480e007b00040000000700a5000000"  # ZMC_SetOutAll(h, 0, 7, 0b10100101)
GET_OUT_ALL_0_7 = "fe480a007d00050000000700"          # ZMC_GetOutAll(h, 0, 7, &v)
GET_IN_ALL_0_15 = "fe480a007c00060000000f00"          # ZMC_GetInAll(h, 0, 15, &v)
GET_OUTPUT_99 = "fe4808007a0007006300"                # ZMC_GetOutput(h, 99, &v): no such output
#: ZMC_MakeZarAndRamRun2 of t.bas (192k): the header packet, then the only (last) data packet
DOWN_RAM_HEADER = "fe480f006600010000000500a800000000"
DOWN_RAM_LAST = "fe48b20066000200ffffa800" + RAM_RUN_ZAR_WIRE.hex()


def frame(pdu_hex: str, tid: int = 0) -> bytes:
    pdu = bytes.fromhex(pdu_hex)
    return struct.pack(">HHH", tid, 0, len(pdu)) + pdu


def ack(cmd: int, seq: int, data: bytes = b"", err: int = 0, tid: int = 0) -> bytes:
    """The reply the library accepts, built from the documented layout."""
    msg = struct.pack("<HHHI", 10 + len(data), cmd, seq, err) + data
    return struct.pack(">HHH", tid, 0, 2 + len(msg)) + b"\xfe\x48" + msg


def vendor(cmd: int, seq: int, payload: bytes = b"") -> bytes:
    return struct.pack(">HHH", 0, 0, 8 + len(payload)) + b"\xfe\x48" + struct.pack("<HHH", 6 + len(payload), cmd, seq) + payload


def reply_fields(reply: bytes) -> tuple[int, int, int, bytes]:
    """(cmd, seq, err, data) of a vendor reply frame, checking its lengths on the way."""
    assert struct.unpack_from(">H", reply, 4)[0] == len(reply) - 6
    assert reply[6:8] == b"\xfe\x48"
    length, cmd, seq, err = struct.unpack_from("<HHHI", reply, 8)
    assert length == len(reply) - 8
    return cmd, seq, err, reply[18:]


@pytest.fixture(scope="module")
def link() -> LinkServer:
    return LinkServer()


@pytest.fixture
def service(link: LinkServer) -> ze.ZmotionEthService:
    with link.lock:
        link._stop()
        link.committed = None
        link.task_error = None
        link.read_messages(1 << 20)
    return ze.ZmotionEthService(link)


@pytest.fixture
def session(service: ze.ZmotionEthService) -> ze.EthSession:
    return service.session("tcp", 0.0)


def test_the_538k_open_request_gets_the_60_byte_specification(session, link):
    reply = session.feed(frame(OPEN_538K), 0.0)
    cmd, seq, err, data = reply_fields(reply)
    assert (cmd, seq, err, len(data)) == (0x6D, 0, 0, 60)
    assert struct.unpack_from("<H", data, 4)[0] == link.c.axes            # m_MaxVirtuAxises
    assert data[6] == link.c.axes                                          # m_MaxAxises
    assert struct.unpack_from("<I", data, 32)[0] == link.c.table_size     # m_MaxTable


def test_the_192k_open_request_with_its_secure_id_gets_the_same_specification(session):
    assert reply_fields(session.feed(frame(OPEN_192K), 0.0))[3] == ze.spec_bytes(session.service.server.c)


def test_the_open_reply_frame_is_exactly_the_documented_size(session):
    reply = session.feed(frame(OPEN_538K), 0.0)
    assert reply[:6] == bytes.fromhex("000000000048")  # MBAP: tid 0, protocol 0, 0x48 bytes follow
    assert len(reply) == 6 + 2 + 70


def test_execute_answers_1_plus_2_with_3_in_the_recorded_sequence(session):
    assert session.feed(frame(EXEC_IDLE_POLL), 0.0) == ack(4, 1, b"\x02")
    assert session.feed(frame(EXEC_SPACE), 0.0) == ack(3, 2, struct.pack("<I", ze.LINE_SPACE))
    assert session.feed(frame(EXEC_TEXT), 0.0) == ack(2, 3)
    assert session.feed(frame(EXEC_OUTPUT), 0.0) == ack(4, 4, b"\x023\r\n")


def test_direct_command_answers_the_bare_text(session):
    assert session.feed(frame(DIRECT), 0.0) == ack(5, 5, b"3")


def test_a_failing_command_returns_the_command_error_code(session):
    reply = session.feed(vendor(5, 9, b"?NO_SUCH_NAME(1)\x00"), 0.0)
    assert reply_fields(reply)[2] == ze.ERR_COMMAND


def test_a_failing_command_line_fails_in_the_ack_of_its_text(session):
    assert reply_fields(session.feed(vendor(2, 1, b"?NO_SUCH_NAME(1)\x00"), 0.0))[2] == ze.ERR_COMMAND


def test_a_failed_line_leaves_no_error_for_the_next_calls_output_polls(session):
    session.feed(vendor(2, 1, b"?NO_SUCH_NAME(1)\x00"), 0.0)  # ZMC_ExecuteNoAck: nobody polls
    cmd, seq, err, data = reply_fields(session.feed(vendor(4, 2), 0.0))
    assert err == 0 and data[0] == 2 and b"NO_SUCH_NAME" in data


def test_an_assignment_then_a_query_see_the_same_controller(session):
    session.feed(vendor(2, 1, b"VR(3)=5*5\x00"), 0.0)
    session.feed(vendor(4, 2), 0.0)
    session.feed(vendor(2, 3, b"?VR(3)+1\x00"), 0.0)
    assert reply_fields(session.feed(vendor(4, 4), 0.0))[3] == b"\x0226\r\n"


def test_a_command_split_over_two_text_packets_runs_once_complete(session):
    session.feed(vendor(2, 1, b"?1"), 0.0)
    assert reply_fields(session.feed(vendor(4, 2), 0.0))[3] == b"\x02"
    session.feed(vendor(2, 3, b"+2\x00"), 0.0)
    assert reply_fields(session.feed(vendor(4, 4), 0.0))[3] == b"\x023\r\n"


def test_long_output_comes_in_parts_that_join_to_the_whole(session, monkeypatch):
    monkeypatch.setattr(ze, "TEXT_CHUNK", 40)
    whole = session.service.command("?*max")[1]
    session.feed(vendor(2, 1, b"?*max\x00"), 0.0)
    parts, seq = [], 2
    while True:
        data = reply_fields(session.feed(vendor(4, seq), 0.0))[3]
        parts.append(data)
        seq += 1
        if data[0] == 2:
            break
    assert len(parts) == -(-len(whole) // 40)
    assert all(p[0] == 1 for p in parts[:-1])
    assert b"".join(p[1:] for p in parts) == whole


def test_a_repeated_request_gets_the_same_reply_and_runs_once(session, link):
    session.feed(vendor(2, 1, b"VR(7)=0\x00"), 0.0)
    req = vendor(2, 2, b"VR(7)=VR(7)+1\x00")
    first = session.feed(req, 0.0)
    assert session.feed(req, 0.0) == first
    assert link.online("?VR(7)") == "1"


def test_the_heartbeat_gets_no_reply(session):
    assert session.feed(bytes.fromhex("000000000008fe4806000000" + "0000"), 0.0) == b""
    assert session.closed is None


def test_a_frame_for_another_unit_gets_no_reply(session):
    assert session.feed(frame("014806006d000000"), 0.0) == b""


def test_the_reply_echoes_the_request_transaction_id(session):
    assert session.feed(frame(OPEN_538K, tid=0x1234), 0.0)[:2] == b"\x12\x34"


def test_get_state_reports_stopped_with_no_program(session):
    assert session.feed(frame(GET_STATE), 0.0) == ack(1, 6, b"\x00")


def test_read_message_with_nothing_printed_answers_no_more(session):
    assert session.feed(frame(READ_MESSAGE), 0.0) == ack(0x14A, 7, b"\x01")


def test_modbus_set4x_and_get4x_reach_the_controller_registers(session, link):
    assert session.feed(frame(SET4X_9000), 0.0) == frame("fe1023280002")
    assert session.feed(frame(GET4X_9000), 0.0) == frame("fe030400070009")
    assert link.online("?MODBUS_REG(9001)") == "9"


def test_set_output_switches_the_controllers_op_and_get_output_reads_it(session, link):
    link.online("OP(3, OFF)")
    assert session.feed(frame(SET_OUTPUT_3_ON), 0.0) == ack(0x78, 1)
    assert link.online("?OP(3)") == "1"
    assert session.feed(frame(GET_OUTPUT_3), 0.0) == ack(0x7A, 2, b"\x01")


def test_get_in_reads_the_controllers_input(session, link):
    link.c.set_input(2, 1)
    try:
        assert session.feed(frame(GET_IN_2), 0.0) == ack(0x79, 3, b"\x01")
    finally:
        link.c.set_input(2, 0)


def test_set_out_all_and_get_out_all_carry_one_bit_an_output_lsb_first(session, link):
    assert session.feed(frame(SET_OUT_ALL_0_7), 0.0) == ack(0x7B, 4)
    assert [link.online(f"?OP({i})") for i in range(8)] == ["1", "0", "1", "0", "0", "1", "0", "1"]
    assert session.feed(frame(GET_OUT_ALL_0_7), 0.0) == ack(0x7D, 5, struct.pack("<I", 0b10100101))


def test_get_in_all_counts_its_last_input_inclusively(session, link):
    link.c.set_input(15, 1)
    try:
        assert session.feed(frame(GET_IN_ALL_0_15), 0.0) == ack(0x7C, 6, struct.pack("<I", 1 << 15))
    finally:
        link.c.set_input(15, 0)


def test_an_output_the_controller_does_not_have_is_an_io_range_error(session, link):
    assert link.c.n_outputs <= 99
    assert reply_fields(session.feed(frame(GET_OUTPUT_99), 0.0))[2] == ze.ERR_IO_RANGE


def test_set_out_all_past_the_last_output_changes_nothing(session, link):
    n = link.c.n_outputs
    link.online(f"OP({n - 1}, OFF)")
    req = vendor(0x7B, 8, struct.pack("<HHI", n - 1, n, 0b11))
    assert reply_fields(session.feed(req, 0.0))[2] == ze.ERR_IO_RANGE
    assert link.online(f"?OP({n - 1})") == "0"


def test_an_unknown_modbus_function_gets_the_illegal_function_exception(session):
    assert session.feed(frame("fe2b0e0100"), 0.0) == frame("feab01")


def test_an_unknown_vendor_message_is_not_answered_and_closes_the_session(session):
    assert session.feed(vendor(0x6F, 3), 0.0) == b""
    assert "0x6f" in session.closed


def test_the_service_still_answers_a_new_session_after_an_unknown_message(service):
    service.session().feed(vendor(0x6F, 3), 0.0)
    assert reply_fields(service.session().feed(frame(OPEN_538K), 0.0))[2] == 0


def test_a_frame_length_beyond_the_limit_closes_the_session(session):
    assert session.feed(struct.pack(">HHH", 0, 0, ze.MAX_REQUEST), 0.0) == b""
    assert session.closed is not None


def test_a_stream_fed_byte_by_byte_gets_the_same_replies_as_whole_frames(service):
    stream = b"".join(frame(p) for p in (OPEN_538K, EXEC_IDLE_POLL, EXEC_SPACE, EXEC_TEXT, EXEC_OUTPUT, DIRECT))
    whole = service.session().feed(stream, 0.0)
    s = service.session()
    pieces = b"".join(s.feed(stream[i:i + 1], 0.0) for i in range(len(stream)))
    assert pieces == whole and len(whole) > 0


def test_a_datagram_is_one_frame_and_a_partial_one_is_dropped(service):
    s = service.session("udp")
    assert s.datagram(frame(OPEN_192K)[:-1], 0.0) == b""
    assert reply_fields(s.datagram(frame(OPEN_192K), 0.0))[0] == 0x6D


def test_the_recorded_ram_download_is_loaded_and_runs(session, link):
    assert session.feed(frame(DOWN_RAM_HEADER), 0.0) == ack(0x66, 1)
    assert session.feed(frame(DOWN_RAM_LAST), 0.0) == ack(0x66, 2)
    assert link.filename == "t.bas"
    link.advance(1.0)
    assert link.read_messages(100) == b"hello\r\nworld\r\n"


def test_a_rom_download_waits_for_resume(session, link):
    session.feed(frame(DOWN_RAM_HEADER.replace("6600", "6400", 1)), 0.0)
    session.feed(frame(DOWN_RAM_LAST.replace("6600", "6400", 1)), 0.0)
    assert link.state() == 0 and link.committed is not None
    assert session.feed(frame(RESUME), 0.0) == ack(0x67, 8)
    link.advance(1.0)
    assert link.read_messages(100) == b"hello\r\nworld\r\n"


def test_a_download_packet_out_of_order_is_refused(session):
    session.feed(frame(DOWN_RAM_HEADER), 0.0)
    out_of_order = vendor(0x66, 2, struct.pack("<HH", 2, 4) + b"ZAR\x00")
    assert reply_fields(session.feed(out_of_order, 0.0))[2] == ze.ERR_DOWNLOAD


def test_a_download_shorter_than_announced_is_refused_and_nothing_loads(session, link):
    session.feed(frame(DOWN_RAM_HEADER), 0.0)
    short = RAM_RUN_ZAR_WIRE[:-4]
    last = vendor(0x66, 2, struct.pack("<HH", 0xFFFF, len(short)) + short)
    assert reply_fields(session.feed(last, 0.0))[2] == ze.ERR_DOWNLOAD
    assert link.committed is None


def test_a_download_that_is_not_a_zar_is_refused(session, link):
    junk = bytes(32)
    session.feed(vendor(0x66, 1, struct.pack("<HHI", 0, 5, len(junk)) + b"\x00"), 0.0)
    assert reply_fields(session.feed(vendor(0x66, 2, struct.pack("<HH", 0xFFFF, 32) + junk), 0.0))[2] == ze.ERR_DOWNLOAD
    assert link.committed is None


def test_a_program_that_does_not_compile_downloads_and_shows_error_state(session, link):
    bad = with_text(RAM_RUN_ZAR_WIRE, b"PRINT", b"PRONT")
    session.feed(frame(DOWN_RAM_HEADER), 0.0)
    last = vendor(0x66, 2, struct.pack("<HH", 0xFFFF, len(bad)) + bytes(bad))
    assert reply_fields(session.feed(last, 0.0))[2] == 0
    assert link.state() == 100
    assert b"t.bas:1" in link.read_messages(1000)


def test_a_download_damaged_on_the_way_is_refused_and_nothing_loads(session, link):
    damaged = bytearray(RAM_RUN_ZAR_WIRE)
    damaged[0x90] ^= 0x01
    session.feed(frame(DOWN_RAM_HEADER), 0.0)
    last = vendor(0x66, 2, struct.pack("<HH", 0xFFFF, len(damaged)) + bytes(damaged))
    assert reply_fields(session.feed(last, 0.0))[2] == ze.ERR_DOWNLOAD
    assert link.committed is None


def test_pause_and_stop_are_acknowledged(session):
    assert session.feed(frame(PAUSE), 0.0) == ack(0x68, 9)
    assert session.feed(frame(STOP), 0.0) == ack(0x69, 10)


def test_running_a_file_the_controller_does_not_have_is_refused(session):
    assert reply_fields(session.feed(vendor(0x67, 3, b"nothing.zar"), 0.0))[2] == ze.ERR_NO_PROGRAM


def test_long_program_output_is_read_in_parts_until_the_no_more_flag(session, link, monkeypatch):
    monkeypatch.setattr(ze, "TEXT_CHUNK", 8)
    link._msg += b"0123456789abcdef"  # 16 bytes printed: two full parts, then an empty last one
    flags, text = [], b""
    for seq in range(1, 10):
        data = reply_fields(session.feed(vendor(0x14A, seq), 0.0))[3]
        flags.append(data[0])
        text += data[1:]
        if data[0]:
            break
    assert (flags, text) == ([0, 0, 1], b"0123456789abcdef")


def test_a_new_open_on_the_same_udp_peer_forgets_the_earlier_clients_replies_and_output(service):
    s = service.session("udp")
    s.datagram(frame(OPEN_192K), 0.0)
    s.datagram(vendor(2, 1, b"?7*6\x00"), 0.0)      # output left unread by a client that went away
    s.datagram(frame(OPEN_192K), 0.0)                # a new process, seq from 0 again
    assert reply_fields(s.datagram(frame(EXEC_IDLE_POLL), 0.0))[3] == b"\x02"


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_CMDS = st.sampled_from([0, 1, 2, 3, 4, 5, 0x64, 0x66, 0x67, 0x68, 0x69, 0x6D, 0x6E, 0x14A, 0x6F, 0xFFFF,
                         0x78, 0x79, 0x7A, 0x7B, 0x7C, 0x7D])


@st.composite
def _frames(draw) -> bytes:
    """Well-framed and broken requests: vendor messages with any cmd/seq/payload (and a
    wrong len now and then), plain Modbus PDUs, any unit, or raw bytes."""
    kind = draw(st.sampled_from(["vendor", "modbus", "raw"]))
    if kind == "raw":
        return draw(st.binary(max_size=64))
    unit = draw(st.sampled_from([0xFE, 0xFE, 0xFE, 0x01]))
    if kind == "modbus":
        pdu = bytes([unit, draw(st.integers(0, 0x7F))]) + draw(st.binary(max_size=20))
    else:
        payload = draw(st.binary(max_size=40))
        length = draw(st.one_of(st.just(6 + len(payload)), st.integers(0, 0xFFFF)))
        pdu = bytes([unit, 0x48]) + struct.pack("<HHH", length, draw(_CMDS), draw(st.integers(0, 0xFFFF))) + payload
    return struct.pack(">HHH", draw(st.integers(0, 0xFFFF)), 0, len(pdu)) + pdu


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames=st.lists(_frames(), max_size=6), udp=st.booleans())
def test_no_request_sequence_raises_or_sends_a_frame_the_538k_build_cannot_take(service, frames, udp):
    s = service.session("udp" if udp else "tcp")
    for f in frames:
        out = s.datagram(f, 0.0) if udp else s.feed(f, 0.0)
        while out:
            size = 6 + struct.unpack_from(">H", out, 4)[0]
            assert size <= ze.MAX_FRAME and out[6] == 0xFE
            out = out[size:]
        if s.closed is not None:
            break
