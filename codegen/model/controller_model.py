"""What a controller can hold, and whether a program fits it.

:class:`ControllerModel` is the controller's limits: from the robot file
(:meth:`ControllerModel.from_robot`, the ``[controller]`` section, most values
assumed) or from a real controller's ``?*max`` reply
(:meth:`ControllerModel.from_max_text`, lenient; a limit it does not print is
``None`` = unknown and is not checked).  :class:`ProgramRequirements` is what one
generated program uses (axes with their ATYPE and bus node, TABLE range, inputs,
outputs, Modbus registers, tasks, EtherCAT nodes); it is computed by
``codegen.program.render.generate`` and stored in the manifest under ``"requirements"``.

``model.fits(requirements)`` returns the problems, one line each, naming the
setting and what the controller allows (empty list: it fits).  ``generate``
refuses a program with a problem against the robot file's model; ``upload``
checks the same requirements against the controller's own ``?*max``.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, fields
from typing import Any

from codegen.model.robot import BUS_ATYPES, PULSE_ATYPES, Robot

#: ``?*max`` names (lower case) to :class:`ControllerModel` fields.  ``max_motor`` is deliberately not
#: read as ``local_pulse_axes``: its meaning (local pulse axes, or every axis that can drive a motor,
#: EtherCAT included) is not documented, and reading it wrongly would accept pulse ATYPEs on axes
#: without pulse outputs.  It stays in ``extra``; ``local_pulse_axes`` from ``?*max`` is unknown
#: and the robot file's ``controller.local_pulse_axes`` (checked at ``generate``) decides.
MAX_NAMES: dict[str, str] = {
    "max_axis": "max_axes",
    "max_movebuff": "motion_buffer",
    "max_table": "table_size",
    "max_vr": "vr_size",
    "max_modbusreg": "modbus_regs",
    "max_task": "max_tasks",
    "max_in": "inputs",
    "max_out": "outputs",
}


@dataclass(frozen=True)
class ControllerModel:
    """A controller's limits (counts; ``None`` = unknown, not checked).

    ``local_pulse_axes``: axes ``0..n-1`` have local pulse outputs (ATYPE 1/4/7);
    ``max_axes``: axis numbers ``0..n-1`` exist at all; ``table_size``: TABLE
    entries ``0..n-1``; ``vr_size``: VR registers; ``modbus_regs``: MODBUS_REG
    ``0..n-1``; ``max_tasks``: task numbers ``0..n-1``; ``motion_buffer``:
    buffered moves per axis group; ``inputs``/``outputs``: ``IN(0..n-1)``,
    ``OP(0..n-1)``; ``bus_nodes``: EtherCAT nodes on the bus.  ``extra`` keeps the
    ``?*max`` names this model does not use, as (name, text) pairs.
    """

    model: str | None = "ZMC432-V2"
    local_pulse_axes: int | None = 6
    max_axes: int | None = 32
    table_size: int | None = 320_000
    vr_size: int | None = 1024
    modbus_regs: int | None = 10_000
    max_tasks: int | None = 22
    motion_buffer: int | None = 128
    inputs: int | None = 24
    outputs: int | None = 12
    bus_nodes: int | None = None
    extra: tuple[tuple[str, str], ...] = ()

    @classmethod
    def from_robot(cls, robot: Robot) -> "ControllerModel":
        """The model a robot file declares (``[controller]``; bus nodes derived from the motors if -1)."""
        c = robot.controller
        return cls(
            model=c.model, local_pulse_axes=c.local_pulse_axes, max_axes=c.max_axes, table_size=c.table_size,
            vr_size=c.vr_size, modbus_regs=c.modbus_regs, max_tasks=c.max_tasks, motion_buffer=c.motion_buffer,
            inputs=c.inputs, outputs=c.outputs, bus_nodes=robot.bus_nodes,
        )

    @classmethod
    def from_max_text(cls, text: str) -> "ControllerModel":
        """Parse a ``?*max`` reply leniently.

        Accepts ``name: value``, ``name=value`` and ``name value`` (several pairs on a line
        are fine), any case, blank and junk lines.  Names in :data:`MAX_NAMES` fill the
        model; others are kept in ``extra``.  A limit that is missing, or whose value is
        not a non-negative whole number, is ``None`` (unknown).  ``model`` is ``None``
        unless a ``model`` line gives it; ``bus_nodes`` is always ``None`` here.
        """
        values: dict[str, Any] = {f.name: None for f in fields(cls) if f.name != "extra"}
        extra: list[tuple[str, str]] = []
        for name, value in _pairs(text):
            key = name.lower().strip()
            if key in ("model", "controller", "type"):
                values["model"] = value
                continue
            target = MAX_NAMES.get(key)
            if target is None:
                extra.append((name.strip(), value))
                continue
            values[target] = _count(value)
        return cls(**values, extra=tuple(extra))

    def fits(self, req: "ProgramRequirements") -> list[str]:
        """Every way ``req`` does not fit this controller, one line each (empty: it fits)."""
        out: list[str] = []
        name = self.model or "the controller"
        seen: dict[int, str] = {}
        for a in req.axes:
            if a.axis in seen:
                out.append(f"axis {a.axis} is used by {seen[a.axis]} and {a.motor} (each motor needs its own axis)")
            seen[a.axis] = a.motor
            if self.max_axes is not None and not 0 <= a.axis < self.max_axes:
                out.append(f"axis {a.axis} ({a.motor}) is beyond {name}'s axes 0..{self.max_axes - 1} "
                           f"(controller.max_axes = {self.max_axes})")
            elif (a.atype in PULSE_ATYPES and self.local_pulse_axes is not None
                  and not 0 <= a.axis < self.local_pulse_axes):
                out.append(f"axis {a.axis} ({a.motor}) has pulse ATYPE {a.atype}, but {name} has local pulse outputs "
                           f"on axes 0..{self.local_pulse_axes - 1} only (controller.local_pulse_axes = "
                           f"{self.local_pulse_axes}); drive it over EtherCAT (atype = 65 and a bus_node)")
            if a.atype in BUS_ATYPES and self.bus_nodes is not None and not 0 <= a.bus_node < self.bus_nodes:
                out.append(f"axis {a.axis} ({a.motor}) is on EtherCAT node {a.bus_node}, but the bus has "
                           f"{self.bus_nodes} node(s) (0..{self.bus_nodes - 1})")
        if self.bus_nodes is not None and req.bus_nodes and self.bus_nodes < req.bus_nodes:
            out.append(f"the program needs {req.bus_nodes} EtherCAT node(s), the controller has {self.bus_nodes}")
        if req.table_entries and self.table_size is not None:
            end = req.table_start + req.table_entries
            if req.table_start < 0 or end > self.table_size:
                out.append(f"TABLE({req.table_start}..{end - 1}) does not fit {name}'s TABLE of {self.table_size} "
                           f"entries (controller.table_start + {req.table_entries} entries must be <= "
                           f"controller.table_size = {self.table_size})")
        for key, n in req.inputs:
            if self.inputs is not None and not 0 <= n < self.inputs:
                out.append(f"{key} = {n} is beyond {name}'s inputs IN(0..{self.inputs - 1})")
        for key, n in req.outputs:
            if self.outputs is not None and not 0 <= n < self.outputs:
                out.append(f"{key} = {n} is beyond {name}'s outputs OP(0..{self.outputs - 1})")
        for key, lo, hi in req.modbus_ranges:
            if self.modbus_regs is not None and not (0 <= lo and hi < self.modbus_regs):
                where = f"MODBUS_REG({lo})" if lo == hi else f"MODBUS_REG({lo}..{hi})"
                out.append(f"{key}: {where} is beyond {name}'s registers MODBUS_REG(0..{self.modbus_regs - 1}) "
                           f"(controller.modbus_regs = {self.modbus_regs})")
        for (k1, lo1, hi1), (k2, lo2, hi2) in _pairs_of(req.modbus_ranges):
            if lo1 <= hi2 and lo2 <= hi1:
                out.append(f"{k1} (MODBUS_REG({lo1}..{hi1})) overlaps {k2} (MODBUS_REG({lo2}..{hi2}))")
        if self.max_tasks is not None and req.tasks and max(req.tasks) >= self.max_tasks:
            out.append(f"the program uses task {max(req.tasks)}, {name} has tasks 0..{self.max_tasks - 1}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``extra`` as a list of [name, text])."""
        d = asdict(self)
        d["extra"] = [list(p) for p in self.extra]
        return d


@dataclass(frozen=True)
class AxisUse:
    """One axis a program drives: number, ATYPE, EtherCAT node (-1 local) and motor name."""

    axis: int
    atype: int
    bus_node: int
    motor: str


@dataclass(frozen=True)
class ProgramRequirements:
    """What one generated program needs from its controller.

    ``table_start``/``table_entries``: the TABLE range it fills (0 entries: none);
    ``inputs``/``outputs``: (setting, number) pairs; ``modbus_ranges``: (what, first,
    last) register ranges, inclusive; ``tasks``: task numbers; ``bus_nodes``: EtherCAT
    nodes the program checks for (``NODE_COUNT(0)``), 0 when it does not start the bus.
    """

    axes: tuple[AxisUse, ...]
    table_start: int = 0
    table_entries: int = 0
    inputs: tuple[tuple[str, int], ...] = ()
    outputs: tuple[tuple[str, int], ...] = ()
    modbus_ranges: tuple[tuple[str, int, int], ...] = ()
    tasks: tuple[int, ...] = ()
    bus_nodes: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the manifest's ``"requirements"``)."""
        return {
            "axes": [asdict(a) for a in self.axes],
            "table_start": self.table_start,
            "table_entries": self.table_entries,
            "inputs": [list(p) for p in self.inputs],
            "outputs": [list(p) for p in self.outputs],
            "modbus_ranges": [list(p) for p in self.modbus_ranges],
            "tasks": list(self.tasks),
            "bus_nodes": self.bus_nodes,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ProgramRequirements":
        """Inverse of :meth:`to_dict` (a manifest's ``"requirements"``).

        Raises ``ValueError``/``KeyError``/``TypeError`` on a malformed dict; callers
        reading untrusted manifests turn those into their one-line errors.
        """
        return cls(
            axes=tuple(AxisUse(_int(a["axis"]), _int(a["atype"]), _int(a["bus_node"]), str(a["motor"]))
                       for a in d["axes"]),
            table_start=_int(d["table_start"]),
            table_entries=_int(d["table_entries"]),
            inputs=tuple((str(k), _int(v)) for k, v in d["inputs"]),
            outputs=tuple((str(k), _int(v)) for k, v in d["outputs"]),
            modbus_ranges=tuple((str(k), _int(lo), _int(hi)) for k, lo, hi in d["modbus_ranges"]),
            tasks=tuple(_int(t) for t in d["tasks"]),
            bus_nodes=_int(d["bus_nodes"]),
        )


# ----------------------------------------------------------------------------- helpers

_PAIR = re.compile(r"([A-Za-z_][A-Za-z0-9_ ]*?)\s*[:=]\s*([^\s:=,;]+)")
_SPACED = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s+([^\s:=,;]+)\s*$")


def _pairs(text: str) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for line in str(text).replace("\r", "\n").split("\n"):
        if ":" in line or "=" in line:
            out.extend((m.group(1), m.group(2)) for m in _PAIR.finditer(line))
        else:
            m = _SPACED.match(line)
            if m:
                out.append((m.group(1), m.group(2)))
    return out


def _count(text: str) -> int | None:
    """A non-negative whole number (``16``, ``16.0``, ``0x10``), else None."""
    t = text.strip()
    try:
        v = int(t, 16) if t.lower().startswith("0x") else float(t)
    except ValueError:
        return None
    if isinstance(v, float):
        if not (v == v and abs(v) < 2**53 and v.is_integer()):
            return None
        v = int(v)
    return v if v >= 0 else None


def _int(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {v!r}")
    return v


def _pairs_of(items: tuple[Any, ...]) -> list[tuple[Any, Any]]:
    return [(items[i], items[j]) for i in range(len(items)) for j in range(i + 1, len(items))]


__all__ = ["MAX_NAMES", "AxisUse", "ControllerModel", "ProgramRequirements"]
