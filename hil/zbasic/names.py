"""Built-in names of the ZBasic subset: constants, functions, axis parameters and commands.

Everything here is data the compiler and the simulated controller share.  Names
are upper case; the language is case-insensitive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Named constants.  ``ON``/``OFF`` are 1/0 (as ``IN(n)`` returns); truth values
#: produced by comparisons are -1 (true) and 0 (false), as on the controller.
CONSTANTS: dict[str, float] = {
    "ON": 1.0,
    "OFF": 0.0,
    "TRUE": -1.0,
    "FALSE": 0.0,
    "PI": math.pi,
}

#: Pure numeric functions: name -> (min args, max args, helper name in the run-time environment).
FUNCTIONS: dict[str, tuple[int, int, str]] = {
    "ABS": (1, 1, "abs"),
    "SQR": (1, 1, "_sqrt"),
    "SIN": (1, 1, "_sin"),
    "COS": (1, 1, "_cos"),
    "TAN": (1, 1, "_tan"),
    "ASIN": (1, 1, "_asin"),
    "ACOS": (1, 1, "_acos"),
    "ATAN": (1, 1, "_atan"),
    "ATAN2": (2, 2, "_atan2"),
    "INT": (1, 1, "_int"),
    "FRAC": (1, 1, "_frac"),
    "EXP": (1, 1, "_exp"),
    "LN": (1, 1, "_ln"),
    "SGN": (1, 1, "_sgn"),
    "MIN": (2, 16, "_min"),
    "MAX": (2, 16, "_max"),
}

#: Functions reading controller state: name -> (min args, max args, helper name).
STATE_FUNCTIONS: dict[str, tuple[int, int, str]] = {
    "IN": (1, 1, "_in"),
    "OP": (1, 1, "_op"),
    "TABLE": (1, 1, "_tab"),
    "MODBUS_REG": (1, 1, "_mreg"),
    "MODBUS_LONG": (1, 1, "_mlong"),
}


@dataclass(frozen=True)
class AxisParam:
    """An axis parameter (one value per axis)."""

    name: str
    pid: int
    writable: bool
    #: 0: changes only when a task writes it; 1: changes at motion events
    #: (segment ends); 2: changes every servo tick while moving.
    dep: int
    default: float
    doc: str


_PARAM_LIST = [
    ("ATYPE", True, 0, 0.0, "axis type (stored; every axis is simulated as an ideal pulse axis)"),
    ("UNITS", True, 0, 1.0, "pulses per user unit"),
    ("SPEED", True, 0, 100.0, "programmed speed, units/s"),
    ("ACCEL", True, 0, 1000.0, "acceleration, units/s^2 (<= 0: infinite)"),
    ("DECEL", True, 0, 1000.0, "deceleration, units/s^2 (<= 0: infinite)"),
    ("SRAMP", True, 0, 0.0, "S-curve time, ms (stored, not modelled)"),
    ("MERGE", True, 0, 0.0, "merge consecutive moves of the group whose base axis this is"),
    ("LSPEED", True, 0, 0.0, "start speed (stored, not modelled)"),
    ("CREEP", True, 0, 0.0, "homing creep speed (stored, not modelled)"),
    ("FS_LIMIT", True, 0, 2.0e9, "forward soft limit (stored, not enforced)"),
    ("RS_LIMIT", True, 0, -2.0e9, "reverse soft limit (stored, not enforced)"),
    ("AXIS_ENABLE", True, 0, 1.0, "axis enable (stored)"),
    ("FASTDEC", True, 0, 0.0, "fast deceleration, units/s^2 (stored; stops are instantaneous)"),
    ("MAX_SPEED", True, 0, 2.0e6, "pulse rate limit, pulses/s (stored, not enforced)"),
    ("DATUM_IN", True, 0, -1.0, "home input number (stored)"),
    ("FWD_IN", True, 0, -1.0, "forward limit input number (stored)"),
    ("REV_IN", True, 0, -1.0, "reverse limit input number (stored)"),
    ("ALM_IN", True, 0, -1.0, "alarm input number (stored)"),
    ("INVERT_STEP", True, 0, 0.0, "pulse output mode (stored)"),
    ("DPOS", True, 2, 0.0, "demand position, units"),
    ("MPOS", True, 2, 0.0, "measured position, units (= DPOS, ideal axis)"),
    ("IDLE", False, 1, 0.0, "-1 when the axis has no current or buffered move, else 0"),
]

AXIS_PARAMS: dict[str, AxisParam] = {
    name: AxisParam(name, i, w, dep, d, doc) for i, (name, w, dep, d, doc) in enumerate(_PARAM_LIST)
}
PARAM_BY_ID: list[AxisParam] = [AXIS_PARAMS[n] for n, *_ in _PARAM_LIST]
PID = {name: p.pid for name, p in AXIS_PARAMS.items()}

#: Commands used as statements: name -> (min args, max args, AXIS(n) suffix allowed).
COMMANDS: dict[str, tuple[int, int, bool]] = {
    "MOVE": (1, 64, True),
    "MOVEABS": (1, 64, True),
    "MOVE_PT": (2, 65, True),
    "MOVE_PTABS": (2, 65, True),
    "MOVE_DELAY": (1, 1, True),
    "BASE": (1, 64, False),
    "DELAY": (1, 1, False),
    "OP": (2, 2, False),
    "RAPIDSTOP": (0, 1, False),
    "CANCEL": (0, 1, True),
    "DATUM": (1, 1, True),
    "TABLE": (2, 100_000, False),
    "TRIGGER": (0, 0, False),
}

MOVE_COMMANDS = ("MOVE", "MOVEABS", "MOVE_PT", "MOVE_PTABS", "MOVE_DELAY")

#: Every reserved built-in name (cannot be declared as a variable, array or SUB).
BUILTIN_NAMES: frozenset[str] = frozenset(
    set(CONSTANTS) | set(FUNCTIONS) | set(STATE_FUNCTIONS) | set(AXIS_PARAMS) | set(COMMANDS)
)
