"""Fault injection: noise, cut cable, controller reset, corruption the CRC misses; and the
invariant that no committed program ever has a different checksum."""

from __future__ import annotations

import hashlib

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from hil.link import server as server_mod
from hil.link.client import upload
from hil.link.errors import ControllerResetError, LinkError, NoReplyError
from hil.link.faults import FaultConfig

from link_support import generated, make_sim, small_program

FAST = dict(timeout=0.15, retries=12)


@pytest.mark.parametrize("seed", [1, 2])
def test_noisy_line_upload_completes_and_verifies(seed):
    url, ep = make_sim(faults=FaultConfig(drop=0.01, corrupt=0.001, seed=seed))
    bas = generated()["bas"]
    r = upload(bas, url, **FAST)
    assert r.committed == hashlib.sha256(bas.encode()).hexdigest() == ep.server.committed_sha
    assert ep.server.committed == bas.encode()
    assert r.retries > 0 and ep.wire.stats["dropped"] > 0


def test_noisy_line_at_line_rate_upload_completes():
    """Paced at 115200 baud, as `sim serve --baud 115200 --faults drop=0.01,corrupt=0.001` runs:
    frames stay in flight for a while, so a NAK (for any bad frame) or the ACK of a copy sent
    before a retransmission must not count as another loss of a frame still on the line (that
    used to exhaust the retries of one frame in most runs)."""
    url, ep = make_sim(baud=115200, faults=FaultConfig(drop=0.01, corrupt=0.001, seed=3))
    try:
        bas = generated()["bas"]
        r = upload(bas, url, baud=115200, timeout=0.2, retries=16)
        assert ep.server.committed == bas.encode() and r.committed == ep.server.committed_sha
        assert r.retries < 10 * r.frames  # a few per frame, not a cascade of spurious resends (~22x before)
    finally:
        ep.stop()


def test_cut_cable_keeps_previous_program_and_second_run_resumes():
    url, ep = make_sim(faults=FaultConfig(cut_after=4000))
    old = small_program(3, tag=1)
    ep.server.load_program(old)
    bas = generated()["bas"]
    with pytest.raises(NoReplyError) as err:
        upload(bas, url, **FAST)
    msg = str(err.value)
    assert "\n" not in msg and "previous program" in msg and "resume" in msg
    assert err.value.exit_code == 2
    assert ep.server.committed == old.encode()
    r = upload(bas, url, **FAST)
    assert r.resumed_from > 0 and r.resumed_line > 0
    assert r.bytes_sent == len(bas) - r.resumed_from
    assert ep.server.committed == bas.encode()


def test_controller_reset_mid_upload_is_detected():
    url, ep = make_sim(faults=FaultConfig(reset_after=3000))
    old = small_program(3, tag=1)
    ep.server.load_program(old)
    boot = ep.server.boot
    bas = generated()["bas"]
    with pytest.raises(ControllerResetError, match="restarted during the upload .*previous program") as err:
        upload(bas, url, **FAST)
    assert err.value.exit_code == 1 and ep.server.boot != boot
    assert ep.server.committed == old.encode()
    r = upload(bas, url, **FAST)  # staged data was lost with the reset: starts again
    assert r.resumed_from == 0 and ep.server.committed == bas.encode()


def test_corruption_that_passes_the_line_crc_is_caught_by_the_program_hash(monkeypatch):
    url, ep = make_sim()
    orig = server_mod.Staging.put
    state = {"done": False}

    def put(self, off, data):
        if off > 0 and not state["done"]:
            state["done"] = True
            data = bytes([data[0] ^ 0x20]) + data[1:]
        orig(self, off, data)

    monkeypatch.setattr(server_mod.Staging, "put", put)
    prog = small_program(30)
    r = upload(prog, url, **FAST)
    assert state["done"] and ep.server.stats["refused"] == 1  # first commit refused: hash mismatch
    assert ep.server.committed == prog.encode() and r.committed == ep.server.committed_sha


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(drop=st.sampled_from([0.0, 0.005, 0.03]), corrupt=st.sampled_from([0.0, 0.002, 0.02]),
       duplicate=st.sampled_from([0.0, 0.01]), cut=st.one_of(st.none(), st.integers(0, 3000)),
       reset=st.one_of(st.none(), st.integers(0, 3000)), sneak=st.floats(0.0, 0.05),
       seed=st.integers(0, 2**16), window=st.sampled_from([1, 4, 16]))
def test_no_fault_sequence_commits_a_different_program(drop, corrupt, duplicate, cut, reset, sneak,
                                                        seed, window):
    import random

    rng = random.Random(seed)
    url, ep = make_sim(faults=FaultConfig(drop=drop, corrupt=corrupt, duplicate=duplicate,
                                          cut_after=cut, reset_after=reset, seed=seed))
    old = small_program(2, tag=9).encode()
    ep.server.load_program(old)
    new = small_program(25, tag=seed % 1000).encode()
    # sneak: corruption behind the CRC (as if a CRC collision), caught only by the SHA-256
    real_put = server_mod.Staging.put

    def sneaky(self, off, data):
        if rng.random() < sneak:
            data = bytes([data[0] ^ 0x01]) + data[1:]
        real_put(self, off, data)

    server_mod.Staging.put = sneaky
    try:
        for _attempt in range(2):
            try:
                r = upload(new, url, baud=10_000_000, window=window, timeout=0.03, retries=5,
                           long_timeout=0.2)
            except LinkError:
                pass
            else:
                assert r.committed == hashlib.sha256(new).hexdigest()
            committed = ep.server.committed
            assert committed in (old, new)
            assert ep.server.committed_sha == hashlib.sha256(committed).hexdigest()
            if committed == new:
                break
    finally:
        server_mod.Staging.put = real_put
        ep.stop()


def test_a_frame_that_never_gets_through_exhausts_its_retries(monkeypatch):
    from hil.link.errors import RetriesExhaustedError
    from hil.link.protocol import ErrorCode

    url, ep = make_sim()
    old = small_program(2, tag=4)
    ep.server.load_program(old)
    real = server_mod.LinkServer._data

    def data(self, fr):  # the frame at offset 0 always arrives damaged
        if fr.rest.startswith(b"0 "):
            self.stats["bad_frames"] += 1
            return self._nak(ErrorCode.BAD_FRAME, 0)
        return real(self, fr)

    monkeypatch.setattr(server_mod.LinkServer, "_data", data)
    with pytest.raises(RetriesExhaustedError, match=r"not acknowledged after 4 retries .*previous program") as err:
        upload(small_program(20), url, timeout=0.05, retries=4)
    assert err.value.exit_code == 1 and ep.server.committed == old.encode()
