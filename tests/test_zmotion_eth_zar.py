"""hil.link.zar: the ZAR archive as the real packer (192k libzmotion.so) sends it.

RAM_RUN_ZAR_WIRE is a recording: the bytes ZMC_MakeOneFileZpj + ZMC_MakeZarAndRamRun2 of the
192k build sent for the three-line t.bas below (captured inside `unshare -n` against our own
listener). The offsets checked here are read from that recording by hand, not by the module.
"""

from __future__ import annotations

import struct

import pytest

from hil.link.zar import MASK_KEY, ZarError, decode_wire, parse_zar, text_checksum, unmask

#: t.bas as written on disk (CR LF line ends)
T_BAS = b'PRINT "hello"\r\nPRINT "world"\r\nEND\r\n'
#: the 168 bytes the real library sent for it (cmd 0x66, masked)
RAM_RUN_ZAR_WIRE = bytes.fromhex(
    "a8c1b0025a020202020201020202020202020202020202020202020202020202"
    "a8b2b802d1d4d202020202020102020202020202020202020202020202020202"
    "0202020202020202020202020202020202020202020202020202020202020202"
    "8ed4a0a18f0202020202020202020202020202020202020202020102de020202"
    "a38c4c22b2b0b9b4aee2e09a9d969693e0f8b2b0b9b4aee2e08b9390969ee0f8"
    "bdb4bef802bf02b6")


def test_the_wire_mask_is_two_minus_each_byte():
    assert unmask(bytes([0, 1, 2, 3, 0xFF])) == bytes([2, 1, 0, 0xFF, 3])
    assert all(unmask(bytes([b]))[0] == (MASK_KEY - b) % 256 for b in range(256))


def test_unmasking_twice_gives_the_wire_bytes_back():
    assert unmask(unmask(RAM_RUN_ZAR_WIRE)) == RAM_RUN_ZAR_WIRE


def test_the_recorded_archive_starts_with_its_tags_and_size():
    plain = unmask(RAM_RUN_ZAR_WIRE)
    assert plain[:4] == b"ZAR\x00"
    assert struct.unpack_from("<I", plain, 4)[0] == len(RAM_RUN_ZAR_WIRE) == 168
    assert plain[0x20:0x28] == b"ZPJ\x001.0\x00"


def test_the_recorded_archive_holds_one_basic_file_named_t_bas():
    zar = decode_wire(RAM_RUN_ZAR_WIRE)
    assert [(f.name, f.kind) for f in zar.files] == [("t.bas", 1)]
    assert not zar.inferred


def test_the_packed_text_is_the_source_with_lf_line_ends():
    (f,) = decode_wire(RAM_RUN_ZAR_WIRE).files
    assert f.text == T_BAS.replace(b"\r\n", b"\n")


def test_the_recorded_checksum_is_kept_as_sent():
    (f,) = decode_wire(RAM_RUN_ZAR_WIRE).files
    assert f.checksum == struct.unpack_from("<I", unmask(RAM_RUN_ZAR_WIRE), 0x80)[0]


def checksum_by_the_loop(text: bytes) -> int:
    """The packer's loop as disassembled (192k ZSecure_CalHash32): h = h * 5 + signed byte."""
    h = 0
    for b in text:
        h = (h * 5 + (b - 256 if b > 127 else b)) & 0xFFFFFFFF
    return h


def with_text(wire: bytes, old: bytes, new: bytes) -> bytes:
    """The recorded archive with ``old`` replaced by ``new`` (same length) in its text and the
    checksum field set again by the loop above (an edit the checksum agrees with)."""
    plain = bytearray(unmask(wire))
    at = plain.index(old, 0x84)
    plain[at:at + len(old)] = new
    text = bytes(plain[0x84:]).split(b"\x00", 1)[0]
    struct.pack_into("<I", plain, 0x80, checksum_by_the_loop(text))
    return unmask(bytes(plain))


def test_the_recorded_checksum_is_the_packers_loop_over_the_text():
    plain = unmask(RAM_RUN_ZAR_WIRE)
    assert struct.unpack_from("<I", plain, 0x80)[0] == checksum_by_the_loop(T_BAS.replace(b"\r\n", b"\n"))


@pytest.mark.parametrize("text", [b"", b"A", bytes(range(256)) * 40, "中文 PRINT".encode("gb18030")])
def test_the_vectorised_checksum_equals_the_loop(text):
    assert text_checksum(text) == checksum_by_the_loop(text)


def test_a_text_changed_on_the_way_is_refused_by_its_checksum():
    plain = bytearray(unmask(RAM_RUN_ZAR_WIRE))
    plain[0x84] ^= 0x20  # 'P' -> 'p'
    with pytest.raises(ZarError, match="checksum"):
        parse_zar(bytes(plain))


def test_an_edit_with_its_checksum_set_again_is_accepted():
    (f,) = decode_wire(with_text(RAM_RUN_ZAR_WIRE, b"hello", b"HELLO")).files
    assert f.text.startswith(b'PRINT "HELLO"')


def test_a_truncated_archive_is_refused_naming_the_size():
    with pytest.raises(ZarError, match="archive says 168 bytes, 167 arrived"):
        parse_zar(unmask(RAM_RUN_ZAR_WIRE)[:-1])


def test_bytes_that_were_not_unmasked_are_not_a_zar():
    with pytest.raises(ZarError, match="no ZAR tag"):
        parse_zar(RAM_RUN_ZAR_WIRE)


def _with_u32(plain: bytes, at: int, value: int) -> bytes:
    b = bytearray(plain)
    struct.pack_into("<I", b, at, value)
    return bytes(b)


def test_a_file_count_of_zero_is_refused():
    with pytest.raises(ZarError, match="0 files in the project"):
        parse_zar(_with_u32(unmask(RAM_RUN_ZAR_WIRE), 0x2C, 0))


def test_a_file_longer_than_the_archive_is_refused():
    with pytest.raises(ZarError, match="run past the end"):
        parse_zar(_with_u32(unmask(RAM_RUN_ZAR_WIRE), 0x7C, 1000))


def test_a_second_file_entry_past_the_end_is_refused():
    with pytest.raises(ZarError, match="file 1"):
        parse_zar(_with_u32(unmask(RAM_RUN_ZAR_WIRE), 0x2C, 2))


def test_a_missing_project_tag_is_refused():
    plain = bytearray(unmask(RAM_RUN_ZAR_WIRE))
    plain[0x20:0x24] = b"XXXX"
    with pytest.raises(ZarError, match="ZPJ"):
        parse_zar(bytes(plain))
