"""The Modbus register map shared by the host (hil.link.modbus) and the resident player program.

No manual gives these addresses: every value is **assumed**, a setting, and the one place
both sides read them (the ``player`` template gets them through :meth:`ModbusMap.as_template_vars`).
Register numbers are 0-based ``MODBUS_REG`` indices, used unchanged as Modbus holding-register
addresses (function codes 3, 6, 16). 32-bit values occupy two registers, **low word first**
(as ``MODBUS_LONG(i)`` reads them); negative values are two's complement.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ModbusMap:
    """Where the player program and the host meet in the ``MODBUS_REG`` space (all assumed)."""

    unit: int = 1                #: Modbus slave (station) address; serial default 1 (seen)
    start_flag: int = 0          #: host writes 1 after verifying the table; the player clears it to 0 when it starts
    status: int = 1              #: written by the player: see STATUS_* below
    rows: int = 2                #: int32 (2 regs): table rows, including the closing row (= first row)
    ticks_per_row: int = 4       #: int32 (2 regs): servo periods per row (the MOVE_PTABS tick count)
    cycles: int = 6              #: int32 (2 regs): cycles to play; 0 = until the host writes start_flag = 2 (stop)
    axes: int = 8                #: 1 reg: axes per row (columns of the table)
    cycles_done: int = 10        #: int32 (2 regs): written by the player, cycles completed
    row_done: int = 12           #: int32 (2 regs): written by the player, rows started in the current cycle
    table_start: int = 32        #: first register of the table: row r, axis a at table_start + 2*(r*axes + a)
    max_rows: int = 512          #: capacity in rows
    max_axes: int = 8            #: capacity in axes per row
    base_axis: int = 0           #: the player's BASE starts at this axis number

    STATUS_BOOT = 0     #: player not started (register still zero)
    STATUS_READY = 1    #: waiting for start_flag
    STATUS_PLAYING = 2  #: playing the table
    STATUS_DONE = 3     #: finished all cycles, back to waiting
    STATUS_ERROR = 4    #: header out of range (rows, axes, ticks)

    FLAG_CLEAR = 0
    FLAG_START = 1
    FLAG_STOP = 2

    @property
    def registers_needed(self) -> int:
        """Registers from 0 up to the end of a full table."""
        return self.table_start + 2 * self.max_rows * self.max_axes

    def table_register(self, row: int, axis: int, axes: int) -> int:
        """Holding register of the low word of ``row``, ``axis`` for a table of ``axes`` columns."""
        return self.table_start + 2 * (row * axes + axis)

    def as_template_vars(self) -> dict[str, int]:
        """Plain values for the player template (``modbus.start_flag`` etc.)."""
        d = asdict(self)
        d.update(
            status_boot=self.STATUS_BOOT, status_ready=self.STATUS_READY,
            status_playing=self.STATUS_PLAYING, status_done=self.STATUS_DONE,
            status_error=self.STATUS_ERROR, flag_clear=self.FLAG_CLEAR,
            flag_start=self.FLAG_START, flag_stop=self.FLAG_STOP,
            registers_needed=self.registers_needed,
        )
        return d


#: The map in force unless a caller passes another.
DEFAULT_MAP = ModbusMap()


def split_int32(value: int) -> tuple[int, int]:
    """int32 -> (low word, high word), two's complement."""
    if not -(2**31) <= value < 2**31:
        raise ValueError(f"{value} does not fit in int32")
    v = value & 0xFFFFFFFF
    return v & 0xFFFF, v >> 16


def join_int32(low: int, high: int) -> int:
    """(low word, high word) -> int32."""
    v = (high << 16) | low
    return v - (1 << 32) if v & 0x80000000 else v
