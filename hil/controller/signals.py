"""Timers, input scans and bit functions of the simulated controller.

* ``TIMER_START(n, ms)``, ``TIMER_STOP(n)``, ``TIMER_IFEND(n)`` [manual p.186]: three system timers
  (0..2; the manual's ONTIMER entry says there are 3).  A timer runs whole servo ticks
  (``round(ms / servo period)``); ``TIMER_IFEND`` is TRUE (-1) once it ran out, else 0, also when it
  was never started or was stopped (assumed: the manual does not give the values).  The interrupt
  routine ``ONTIMERn`` is not modelled (``INT_ENABLE`` is refused).  A running timer's end is an event
  of the scheduler, so ``WAIT UNTIL TIMER_IFEND(n)`` wakes at the right tick.
* ``IN_SCAN(first[, last])`` and ``IN_EVENT(n)`` [p.151]: a scan compares the inputs with those of the
  previous scan of the same inputs and keeps an event per input: 1 rising, -1 falling, 0 none; it is
  TRUE when any input of the range changed.  The first scan of an input records its level (no event;
  assumed).  ``IN_EVENT`` of an input no scan covered is a run-time error.
* ``READ_BIT(bit, vr)``, ``READ_BIT2(bit, value)`` [p.116]: bit 0..31 of the integer part of ``VR(vr)``
  / of ``value`` (two's complement for negative values), 1 or 0.
* ``CRC16(array, index, size[, init[, poly]])`` [p.113-114]: the Modbus CRC-16 (polynomial $A001,
  ``init`` default $FFFF) over ``size`` bytes (one byte per element, the low 8 bits) of TABLE or an
  array from ``index``, as the manual's example gives it: high byte first is the order the bytes go on
  the wire (FE 48 06 00 6D 00 00 00 -> $1A0D).  The manual also allows $1021 (CCITT) but shows no
  result for it (bit and byte order): refused.

State (created by :meth:`SignalsMixin._signals_reset`): ``_timers`` (timer -> end tick),
``_scan_prev`` (input -> level at its last scan), ``_scan_ev`` (input -> event of its last scan).
"""

from __future__ import annotations

from typing import Any, Callable

from hil.zbasic.runtime_math import BasicRuntimeError, format_number

__all__ = ["N_TIMERS", "SignalsMixin", "crc16_modbus"]

#: system timers [manual p.186]
N_TIMERS = 3
#: the polynomials the manual lists for CRC16 [p.114]: Modbus (modelled) and CCITT (refused)
CRC_MODBUS, CRC_CCITT = 0xA001, 0x1021


def crc16_modbus(data: bytes, init: int = 0xFFFF) -> int:
    """Modbus CRC-16 of ``data`` (reflected polynomial $A001 from register ``init``), returned as CRC16
    does: the byte sent first in the high byte (the register byte-swapped)."""
    crc = init & 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ CRC_MODBUS if crc & 1 else crc >> 1
    return (crc & 0xFF) << 8 | crc >> 8


def _bit(bit: float, value: float) -> float:
    n = int(bit)
    if not 0 <= n <= 31:
        raise BasicRuntimeError(f"bit number {n} out of range 0..31 (manual p.116)")
    if value != value or abs(value) >= 2.0 ** 63:
        raise BasicRuntimeError(f"READ_BIT of {format_number(value)}: not an integer value")
    return float((int(value) & 0xFFFFFFFF) >> n & 1)


class SignalsMixin:
    """Timers, IN_SCAN / IN_EVENT, READ_BIT and CRC16 of :class:`hil.controller.SimulatedController`."""

    def _signals_reset(self) -> None:
        self._timers: dict[int, int] = {}
        self._scan_prev: dict[int, int] = {}
        self._scan_ev: dict[int, int] = {}

    def _signal_fns(self) -> dict[str, Callable[..., float]]:
        """Function name -> ``f(*args) -> value`` for ``_fn``."""
        return {"TIMER_IFEND": self._timer_ifend, "IN_SCAN": self._in_scan, "IN_EVENT": self._in_event,
                "READ_BIT": self._read_bit, "READ_BIT2": _bit, "CRC16": self._crc16}

    # -- timers ----------------------------------------------------------------------------------
    @staticmethod
    def _timer_no(n: float) -> int:
        k = int(n)
        if not 0 <= k < N_TIMERS:
            raise BasicRuntimeError(f"timer {k} out of range 0..{N_TIMERS - 1} (manual p.186: 3 timers)")
        return k

    def _timer_start(self, n: float, ms: float) -> None:
        if not ms >= 0:
            raise BasicRuntimeError(f"TIMER_START time {format_number(ms)} ms must be >= 0")
        self._timers[self._timer_no(n)] = self.tick + int(round(ms * 1e-3 / self.servo_period))

    def _timer_stop(self, n: float) -> None:
        self._timers.pop(self._timer_no(n), None)

    def _timer_ifend(self, n: float) -> float:
        end = self._timers.get(self._timer_no(n))
        return -1.0 if end is not None and self.tick >= end else 0.0

    def _next_timer(self) -> int | None:
        """The earliest tick after now at which a running timer runs out (None: none)."""
        ends = [e for e in self._timers.values() if e > self.tick]
        return min(ends) if ends else None

    # -- input scans -----------------------------------------------------------------------------
    def _scan_range(self, name: str, args: tuple) -> range:
        a = int(args[0])
        b = int(args[1]) if len(args) > 1 else a
        if not 0 <= a <= b < self.n_inputs:
            raise BasicRuntimeError(f"{name}({a}, {b}): inputs first <= last within 0..{self.n_inputs - 1}")
        return range(a, b + 1)

    def _in_scan(self, *args: float) -> float:
        changed = False
        for i in self._scan_range("IN_SCAN", args):
            level = int(self.inputs[i])
            before = self._scan_prev.get(i, level)
            self._scan_prev[i] = level
            self._scan_ev[i] = level - before
            changed = changed or level != before
        return -1.0 if changed else 0.0

    def _in_event(self, n: float) -> float:
        i = int(n)
        ev = self._scan_ev.get(i)
        if ev is None:
            raise BasicRuntimeError(f"IN_EVENT({i}): no IN_SCAN covered input {i}")
        return float(ev)

    # -- bits and CRC ----------------------------------------------------------------------------
    def _read_bit(self, bit: float, vr: float) -> float:
        slot = self._program.global_arrays.get("__VR")
        regs: Any = self._G[slot[0]] if slot is not None else []
        j = int(vr)
        if not 0 <= j < len(regs):
            raise BasicRuntimeError(f"READ_BIT: VR({j}) out of range 0..{max(len(regs), 1) - 1}")
        return _bit(bit, regs[j])

    def _crc16(self, mem: Any, index: float, size: float, init: float = 0xFFFF, poly: float = CRC_MODBUS) -> float:
        data = self.table if isinstance(mem, str) else mem
        i, n = int(index), int(size)
        if not (0 <= i and 0 <= n and i + n <= len(data)):
            raise BasicRuntimeError(f"CRC16 of {n} bytes from {i}: outside the {len(data)} elements")
        if int(poly) == CRC_CCITT:
            raise BasicRuntimeError("CRC16 with polynomial $1021 (CCITT): manual p.114 shows no result for it "
                                    "(bit and byte order), not modelled; $A001 (Modbus) is")
        if int(poly) != CRC_MODBUS:
            raise BasicRuntimeError(f"CRC16 polynomial {int(poly)}: the manual allows only $A001 and $1021")
        return float(crc16_modbus(bytes(int(v) & 0xFF for v in data[i:i + n]), int(init)))
