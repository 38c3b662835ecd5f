"""The simulated controller's Modbus RTU slave, built from pymodbus's server-side parts.

pymodbus's own server transports open a port by name; the simulated controller owns the
*master* side of a pty (which has no name) and shares that byte stream with the ZGL line
protocol. So the slave uses pymodbus for everything but the byte pump: the RTU frame size
and CRC (``FramerRTU``), request decoding (``DecodePDU(is_server=True)``), request execution
(each PDU's ``datastore_update``) against a datastore that reads and writes
``controller.modbus_regs``, and response encoding (``FramerRTU.buildFrame``). No Modbus
framing or CRC is written here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Callable

from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU

#: Function codes the slave answers (holding/input registers).
SUPPORTED_FC = (3, 4, 6, 16, 22, 23)


def _run_sync(coro: Any) -> Any:
    """Drive a coroutine that never really suspends (our datastore is synchronous)."""
    try:
        coro.send(None)
    except StopIteration as stop:
        return stop.value
    coro.close()
    raise RuntimeError("datastore coroutine suspended")


class RegisterContext:
    """A pymodbus server context over a uint16 register array (``controller.modbus_regs``).

    It implements the interface pymodbus PDUs call in ``datastore_update``
    (``async_getValues``/``async_setValues``/``device_ids``). ``on_write`` may alter the
    values being stored (fault injection); it gets (address, values) and returns values.
    """

    def __init__(self, regs: Callable[[], Any], unit: int = 1,
                 on_write: Callable[[int, list[int]], list[int]] | None = None) -> None:
        self._regs = regs
        self.unit = unit
        self.on_write = on_write
        self.writes = 0  #: registers written so far

    def device_ids(self) -> list[int]:
        return [self.unit]

    async def async_getValues(self, device_id: int, func_code: int, address: int,
                              count: int = 1) -> list[int] | ExcCodes:
        regs = self._regs()
        if func_code not in SUPPORTED_FC:
            return ExcCodes.ILLEGAL_FUNCTION
        if address < 0 or count < 0 or address + count > len(regs):
            return ExcCodes.ILLEGAL_ADDRESS
        return [int(v) for v in regs[address:address + count]]

    async def async_setValues(self, device_id: int, func_code: int, address: int,
                              values: Sequence[int] | Sequence[bool]) -> ExcCodes | None:
        regs = self._regs()
        if func_code not in SUPPORTED_FC:
            return ExcCodes.ILLEGAL_FUNCTION
        vals = [int(v) & 0xFFFF for v in values]
        if address < 0 or address + len(vals) > len(regs):
            return ExcCodes.ILLEGAL_ADDRESS
        if self.on_write is not None:
            vals = self.on_write(address, vals)
        regs[address:address + len(vals)] = vals
        self.writes += len(vals)
        return None


class ModbusSlave:
    """Decodes RTU requests addressed to ``unit`` from a byte buffer and answers them."""

    def __init__(self, context: RegisterContext) -> None:
        self.context = context
        self.decoder = DecodePDU(is_server=True)
        self.framer = FramerRTU(self.decoder)
        self.requests = 0
        self.crc_errors = 0

    def looks_like_request(self, buf: bytes | bytearray) -> bool | None:
        """True if ``buf`` starts like a request to our unit, False if not, None if too short."""
        if not buf:
            return None
        if buf[0] != self.context.unit:
            return False
        if len(buf) < 2:
            return None
        return buf[1] in SUPPORTED_FC

    def try_frame(self, buf: bytes) -> tuple[int, bytes | None]:
        """Handle one request at the start of ``buf``.

        Returns (bytes consumed, response frame or None); (0, None) means "need more bytes".
        A frame with a bad CRC is consumed without a reply (the master times out and retries).
        """
        pdu_class = self.decoder.lookupPduClass(buf)
        if pdu_class is None:
            return 1, None
        size = pdu_class.calculateRtuFrameSize(buf)
        if not size or len(buf) < size:
            return 0, None
        frame = buf[:size]
        crc = (frame[-2] << 8) | frame[-1]
        if not FramerRTU.check_CRC(frame[:-2], crc):
            self.crc_errors += 1
            return size, None
        try:
            pdu = self.decoder.decode(frame[1:-2])
        except Exception:  # malformed request body: drop it like a bad CRC
            pdu = None
        if pdu is None:
            self.crc_errors += 1
            return size, None
        pdu.dev_id = frame[0]
        self.requests += 1
        response = _run_sync(pdu.datastore_update(self.context, pdu.dev_id))
        response.dev_id = pdu.dev_id
        response.transaction_id = 0
        return size, self.framer.buildFrame(response)
