"""ZGL/1 framing, escaping, fault parsing and pacing (no controller needed)."""

from __future__ import annotations

import binascii

import pytest
from hypothesis import given, settings, strategies as st

from hil.link.errors import LinkError
from hil.link.faults import FaultConfig, Pacer, Wire
from hil.link.frames import LineSplitter, crc16, decode_frame, encode_frame, escape, unescape


def test_crc_is_ccitt_false_from_stdlib():
    assert crc16(b"123456789") == 0x29B1 == binascii.crc_hqx(b"123456789", 0xFFFF)


@given(st.binary(max_size=300))
def test_escape_roundtrip_and_no_terminators(data):
    e = escape(data)
    assert b"\n" not in e and b"\r" not in e
    assert unescape(e) == data


@given(st.binary(min_size=1, max_size=200))
def test_frame_roundtrip(body):
    body = escape(body)
    fr = encode_frame(body)
    assert fr.endswith(b"\n") and fr.count(b"\n") == 1
    assert decode_frame(fr[:-1]) == body


@settings(max_examples=100)
@given(st.binary(min_size=1, max_size=60), st.integers(0, 10_000), st.integers(1, 255))
def test_single_byte_corruption_is_detected(body, pos, xor):
    fr = bytearray(encode_frame(escape(body))[:-1])
    i = pos % len(fr)
    fr[i] ^= xor
    assert decode_frame(bytes(fr)) is None  # CRC-16 catches every burst of <= 16 bits


def test_splitter_handles_cr_lf_and_partial_lines():
    s = LineSplitter()
    assert s.feed(b"ab\r\ncd") == [b"ab"]
    assert s.feed(b"e\rf\n\n") == [b"cde", b"f"]
    assert s.feed(b"x" * 5000) == [b"x" * 4096]


def test_fault_spec_parsing():
    f = FaultConfig.parse("drop=0.01,corrupt=0.001,duplicate=0.002,cut-after=100,reset-after=7,regflip=3,seed=9")
    assert (f.drop, f.corrupt, f.duplicate, f.cut_after, f.reset_after, f.regflip, f.seed) == (
        0.01, 0.001, 0.002, 100, 7, 3, 9)
    for bad in ("drop=2", "nonsense=1", "drop", "cut-after=-1"):
        with pytest.raises(LinkError):
            FaultConfig.parse(bad)


def test_pacer_delivers_at_line_rate():
    p = Pacer(9600)  # 960 B/s: 1.0417 ms per byte
    p.push(b"x" * 96, now=0.0)
    assert p.pop_due(0.0) == b""
    assert len(p.pop_due(0.05)) == 48
    assert len(p.pop_due(0.1 + 1e-6)) == 48


def test_wire_is_reproducible_with_a_seed():
    def run():
        w = Wire(None, FaultConfig(drop=0.1, corrupt=0.1, duplicate=0.1, seed=5))
        w.from_host(bytes(range(256)) * 4, 0.0)
        return w.to_controller(1.0)
    assert run() == run() != bytes(range(256)) * 4


def test_cut_after_lets_earlier_bytes_through_then_nothing():
    w = Wire(None, FaultConfig(cut_after=10))
    w.from_host(b"0123456789abcdef", 0.0)
    assert w.to_controller(0.0) == b"0123456789"
    w.from_controller(b"reply", 0.0)
    assert w.to_host(0.0) == b""
    w.replug()
    w.from_host(b"again", 0.0)
    assert w.to_controller(0.0) == b"again"  # one cut only
