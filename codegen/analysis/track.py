"""Measured foot paths against the plan: tracker CSV import, frame and time alignment, deviation report (issue 13).

A laser tracker or a motion-capture marker on the foot gives time-stamped 3-D
points in the instrument's own frame and clock.  :func:`track` holds them
against the foot path that the program's pulse table really produces:

1. **Input** (:func:`read_measured`): a CSV with a header; the time, x, y, z
   columns are given (``columns``) or detected from the header, the units given
   or read from it (``x [mm]``, ``X (m)``, ``x_mm``; default mm), rows with a
   missing value (the tracker lost the target) are skipped and counted.
2. **Plan** (:func:`load_plan`): ``NAME.pulses.csv`` + ``NAME.manifest.json``
   beside ``NAME.bas`` (read by :func:`codegen.program.bundle.load_bundle`); the leg's two pulse columns, linearly interpolated as
   ``MOVE_PTABS`` plays them, decoded (:func:`codegen.program.pulses.crank_angles`, the
   validator's decoding) and sent through the inverse linkage and FK
   (:func:`codegen.motion.kinematics.motors_to_foot`).  The plan frame is the
   trajectory frame of the leg: x forward from the rest foot, y up from the hip
   (the ground is at ``y = -h1``), z lateral (the plan lies in ``z = 0``).
   Before the gait and after its last cycle the plan holds the table's first row.
3. **Alignment** (:func:`align`): a coarse time offset from the foot speed
   (invariant under any rigid motion or mirror of the tracker frame), matched
   by FFT correlation (``scipy.signal``); then ``scipy.optimize.least_squares``
   over the time offset and the clock-rate ratio, with the rigid transform
   solved in closed form at every step (Kabsch, ``Rotation.align_vectors``).
   A mirrored tracker frame is tried as well; for a planar plan the two
   handednesses fit equally (a mirror across the leg plane is a rotation of
   the in-plane path), which the result says.  The clock-rate ratio is kept
   only when it differs from 1 by more than :data:`RATE_SIGNIFICANCE` standard
   errors.  A constant lag of the robot behind its plan and a constant offset
   of the whole path cannot be told from the clock offset and the tracker's
   placement: both are absorbed by the fit, the deviation is what remains.
4. **Trust** (:func:`_refusal`): no deviation is reported when the fit did
   not converge, the measured path is not the plan's size (wrong units or leg),
   the residual is large against the path's size, the clock ratio is
   implausible, the time offset is ill-determined, no whole cycle is covered,
   or another leg of the table fits the whole recording clearly better
   (:func:`_other_leg_refusal`: inside the gait a leg out of phase fits as
   well after a time shift; the row-0 holds before and after the gait tell
   the legs apart).
5. **Report**: per leg cycle (lift-off to lift-off) and overall (over the
   whole cycles only), max and RMS deviation in x, y and as a distance, the deviation at lift-off and
   touchdown, step length, lift height, backswing and retraction measured
   against planned.

Units: mm and s everywhere unless a name says otherwise.  The library never
prints; bad input raises :class:`ParameterError` (one line), a file that cannot be
read :class:`~codegen.errors.InputError` (one line).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from codegen.checks import show_value
from codegen.errors import ParameterError
from codegen.fileio import read_bytes
from codegen.motion.kinematics import motors_to_foot
from codegen.program.pulses import PulseTable, crank_angles
from codegen.model.robot import LEG_NAMES, Robot
from codegen.model.robotfile import robot_from_manifest
from codegen.motion.trajectory import TrajectoryParams

#: Largest measured file read, bytes.
MAX_BYTES = 64 * 1024 * 1024
#: Most data rows read.
MAX_ROWS = 2_000_000
#: Fewest usable points per plan cycle the alignment needs.
MIN_POINTS_PER_CYCLE = 20
#: Bounds on what a recording may hold (a tracker or motion-capture export never comes near them):
#: |time| in s, |coordinate| in mm after the unit, and the recording's duration in s.
MAX_ABS_TIME_S = 1.0e7
MAX_ABS_COORD_MM = 1.0e9
MAX_DURATION_S = 86_400.0
#: Length units accepted (factor to mm).
LENGTH_UNITS: dict[str, float] = {"mm": 1.0, "m": 1000.0}
#: Time units accepted in a header (factor to s).
TIME_UNITS: dict[str, float] = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}
#: Unit tokens recognised after an underscore (``x_mm``); anything in brackets is a unit too.
_UNIT_TOKENS = set(LENGTH_UNITS) | set(TIME_UNITS) | {"cm", "um", "µm", "in", "inch", "ft", "min", "h"}
#: Cell texts that mean "no value" (the tracker lost the target).
MISSING = {"", "nan", "na", "n/a", "null", "none", "-", "--", "lost", "?"}

#: The clock-rate ratio is fitted only when it differs from 1 by more than this many standard errors.
RATE_SIGNIFICANCE = 4.0
#: Refuse when the fitted similarity scale differs from 1 by more than this (wrong units, wrong leg).
MAX_SCALE_ERROR = 0.30
#: Refuse when the RMS residual exceeds this fraction of the plan's RMS radius about its centroid.
MAX_RESIDUAL_FRACTION = 0.25
#: Refuse when the clock-rate ratio differs from 1 by more than this.
MAX_RATE_ERROR = 0.01
#: Refuse when the time offset's standard error exceeds this fraction of the cycle.
MAX_OFFSET_SIGMA_FRACTION = 0.01
#: Planned backswing / retraction below this are "not in the trajectory", mm.
FEATURE_MIN_MM = 0.5
#: The paper's tracking result: measured within this of the plan, mm.
PAPER_DEVIATION_MM = 5.0


# ----------------------------------------------------------------------------- measured input


@dataclass(frozen=True)
class Measured:
    """Time-stamped foot points as read: tracker clock (s) and tracker frame (mm)."""

    t: np.ndarray  #: (n,) s, strictly increasing
    points: np.ndarray  #: (n, 3) mm
    points_skipped: int  #: rows with a missing value
    columns: tuple[str, ...]  #: header names used (time first, or x, y, z with ``rate``)
    units: str  #: length unit of the file
    units_source: str  #: "header", "given" or "default"
    rate_hz: float | None = None  #: the fixed sample rate times were made from, if any


def _split_unit(name: str) -> tuple[str, str | None]:
    """A header cell to (bare lower-case name, unit or None): ``X [mm]``, ``x (m)``, ``x_mm``, ``t/s``."""
    s = name.strip().lower()
    m = re.fullmatch(r"(.*?)\s*[\(\[\{]\s*([^\)\]\}]*?)\s*[\)\]\}]\s*", s)
    if m:
        return m.group(1).strip(), m.group(2)
    m = re.fullmatch(r"(.*?)\s*[_ /]\s*([a-zµ]+)", s)
    if m and m.group(1) and m.group(2) in _UNIT_TOKENS:
        return m.group(1).strip(), m.group(2)
    return s, None


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", name) if t]


def _is_time(name: str) -> bool:
    tok = _tokens(name)
    return bool(tok) and (tok[0] in ("t", "time", "timestamp", "elapsed") or tok[-1] in ("time", "timestamp"))


def _is_axis(name: str, axis: str) -> bool:
    tok = _tokens(name)
    return bool(tok) and (tok[-1] == axis or tok[-1] in (f"p{axis}", f"pos{axis}"))


_COLUMN_TESTS = {"time": _is_time, "x": lambda n: _is_axis(n, "x"), "y": lambda n: _is_axis(n, "y"),
                 "z": lambda n: _is_axis(n, "z")}


def _detect_columns(header: list[str], source: str, wanted: tuple[str, ...] = ("time", "x", "y", "z")) -> list[int]:
    """Indices of the ``wanted`` columns (time, x, y, z) found by their header names."""
    bare = [_split_unit(h)[0] for h in header]
    out = []
    for what in wanted:
        test = _COLUMN_TESTS[what]
        hits = [i for i, n in enumerate(bare) if test(n)]
        if not hits:
            if what == "time":
                raise ParameterError(f"{source}: no time column in the header {','.join(header)!r} "
                                     f"(name it t or time, give --columns t,x,y,z, or --rate HZ for a fixed rate)")
            raise ParameterError(f"{source}: no {what} column in the header {','.join(header)!r} "
                                 f"(give --columns t,x,y,z)")
        if len(hits) > 1:
            raise ParameterError(f"{source}: {len(hits)} columns look like {what} "
                                 f"({', '.join(header[i] for i in hits)}); choose with --columns t,x,y,z")
        out.append(hits[0])
    return out


def _named_columns(header: list[str], names: tuple[str, ...], source: str) -> list[int]:
    raw = [h.strip().lower() for h in header]
    bare = [_split_unit(h)[0] for h in header]
    out = []
    for n in names:
        key = n.strip().lower()
        if key.isdigit() and 1 <= int(key) <= len(header):
            out.append(int(key) - 1)
        elif key in raw:
            out.append(raw.index(key))
        elif key in bare and bare.count(key) == 1:
            out.append(bare.index(key))
        else:
            raise ParameterError(f"{source}: --columns names {n!r}, which is not in the header "
                                 f"{','.join(header)!r} (names or 1-based column numbers)")
    return out


def _length_unit(header: list[str], cols: list[int], units: str | None, source: str) -> tuple[str, str]:
    found = {header[i]: _split_unit(header[i])[1] for i in cols}
    for name, u in found.items():
        if u is not None and u not in LENGTH_UNITS:
            raise ParameterError(f"{source}: unknown unit {u!r} in column {name!r} (allowed: {', '.join(LENGTH_UNITS)})")
    seen = {u for u in found.values() if u is not None}
    if len(seen) > 1:
        raise ParameterError(f"{source}: the x, y, z columns have different units ({', '.join(sorted(seen))})")
    if units is not None:
        if units not in LENGTH_UNITS:
            raise ParameterError(f"unknown unit {units!r} (allowed: {', '.join(LENGTH_UNITS)})")
        if seen and seen != {units}:
            raise ParameterError(f"{source}: --units {units} contradicts the header's {seen.pop()!r}")
        return units, "given"
    if seen:
        return seen.pop(), "header"
    return "mm", "default"


def _time_unit(name: str, source: str) -> float:
    u = _split_unit(name)[1]
    if u is None:
        return 1.0
    if u not in TIME_UNITS:
        raise ParameterError(f"{source}: unknown time unit {u!r} in column {name!r} "
                             f"(allowed: {', '.join(TIME_UNITS)})")
    return TIME_UNITS[u]


def read_measured(
    text: str, *, columns: tuple[str, ...] | None = None, units: str | None = None,
    rate_hz: float | None = None, source: str = "measured CSV",
) -> Measured:
    """Parse a tracker CSV (see the module docstring).

    ``columns``: ``(t, x, y, z)`` header names or 1-based numbers (with
    ``rate_hz``: ``(x, y, z)``, or four with the time ignored).  ``rate_hz``:
    the file is sampled at this fixed rate; row ``k`` (counting skipped rows) is
    at ``k / rate_hz`` s and any time column is ignored.  Lines starting with
    ``#`` are comments; the delimiter is ``,``, ``;`` or a tab (from the header).
    Raises :class:`ParameterError` with one line naming the problem.
    """
    if len(text) > MAX_BYTES:
        raise ParameterError(f"{source}: larger than {MAX_BYTES // (1024 * 1024)} MiB")
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError(f"--rate must be > 0 Hz, got {rate_hz!r}")
    lines = [(i, ln) for i, ln in enumerate(text.lstrip("\ufeff").splitlines(), start=1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(f"{source}: empty (expected a header line and data rows)")
    head_no, head = lines[0]
    delim = "\t" if "\t" in head else (";" if ";" in head and "," not in head else ",")
    header = next(csv.reader([head], delimiter=delim))
    if rate_hz is not None:
        if columns is not None and len(columns) not in (3, 4):
            raise ParameterError(f"--columns needs x,y,z or t,x,y,z, got {len(columns)} names")
        if columns is not None:
            xyz = _named_columns(header, tuple(columns[-3:]), source)
        else:  # any time column is ignored, as --help says
            xyz = _detect_columns(header, source, ("x", "y", "z"))
        tcol = None
    else:
        if columns is not None and len(columns) != 4:
            raise ParameterError(f"--columns needs four names t,x,y,z, got {len(columns)}")
        cols = _named_columns(header, columns, source) if columns is not None else _detect_columns(header, source)
        tcol, xyz = cols[0], cols[1:]
    if len(set(xyz + ([tcol] if tcol is not None else []))) != len(xyz) + (tcol is not None):
        raise ParameterError(f"{source}: a column is used twice in t,x,y,z")
    unit, unit_source = _length_unit(header, xyz, units, source)
    t_scale = _time_unit(header[tcol], source) if tcol is not None else 1.0
    need = [*( [tcol] if tcol is not None else []), *xyz]
    ncols = max(need) + 1
    rows = list(csv.reader([ln for _, ln in lines[1:]], delimiter=delim))
    if len(rows) > MAX_ROWS:
        raise ParameterError(f"{source}: {len(rows)} data rows, at most {MAX_ROWS} are read")
    t_out: list[float] = []
    p_out: list[tuple[float, float, float]] = []
    skipped = 0
    for k, (row, (line_no, _)) in enumerate(zip(rows, lines[1:])):
        if len(row) < ncols:
            skipped += 1
            continue
        vals = []
        for c in need:
            cell = row[c].strip()
            if cell.lower() in MISSING:
                vals = None
                break
            try:
                v = float(cell)
            except ValueError:
                raise ParameterError(f"{source} line {line_no}: {show_value(cell)} in column {header[c]!r} is not a number "
                                     f"(a missing value may be empty or NaN)") from None
            if math.isnan(v):
                vals = None
                break
            if not math.isfinite(v):
                raise ParameterError(f"{source} line {line_no}: {show_value(cell)} in column {header[c]!r} is not finite")
            is_time = tcol is not None and c == tcol
            mag, limit, what = ((abs(v) * t_scale, MAX_ABS_TIME_S, "s") if is_time
                                else (abs(v) * LENGTH_UNITS[unit], MAX_ABS_COORD_MM, "mm"))
            if mag > limit:
                raise ParameterError(f"{source} line {line_no}: {show_value(cell)} in column {header[c]!r} is out of range "
                                     f"(allowed: |value| <= {limit:g} {what})")
            vals.append(v)
        if vals is None:
            skipped += 1
            continue
        if tcol is None:
            t_out.append(k / rate_hz)
            p_out.append((vals[0], vals[1], vals[2]))
        else:
            t = vals[0] * t_scale
            if t_out and not t > t_out[-1]:
                raise ParameterError(f"{source} line {line_no}: time not increasing ({vals[0]!r} after "
                                     f"{t_out[-1] / t_scale!r} in column {header[tcol]!r})")
            t_out.append(t)
            p_out.append((vals[1], vals[2], vals[3]))
    if len(t_out) > 1 and t_out[-1] - t_out[0] > MAX_DURATION_S:
        raise ParameterError(f"{source}: the recording lasts {t_out[-1] - t_out[0]:.6g} s "
                             f"(allowed: at most {MAX_DURATION_S:g} s)")
    names = tuple(header[i] for i in need)
    points = np.array(p_out, dtype=float).reshape(-1, 3) * LENGTH_UNITS[unit]
    return Measured(np.array(t_out, dtype=float), points, skipped, names, unit, unit_source, rate_hz)


def load_measured(path: str | Path, **kw: Any) -> Measured:
    """Read a tracker CSV file with :func:`read_measured`.

    The file is read by :func:`codegen.fileio.read_bytes` (a regular file of at most
    :data:`MAX_BYTES`, else :class:`~codegen.errors.InputError`); text that is not UTF-8 is
    read as Latin-1.
    """
    p = Path(path)
    raw = read_bytes(p, "measured file", MAX_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return read_measured(text, source=str(p), **kw)


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class PlannedPath:
    """The foot path one leg's pulse columns produce, as a function of plan time (s from the gait's start).

    ``pulses`` (rows, 2) are the leg's hip and knee columns of one cycle plus
    the closing row; ``cycles`` 0 means the program loops until stopped.
    """

    robot: Robot
    leg: str
    pulses: np.ndarray
    dt_ticks: int
    servo_period: float
    cycles: int
    offset: float  #: the leg's phase offset as played, fraction of T
    params: TrajectoryParams
    kind: str
    program: str = ""

    @property
    def period(self) -> float:
        """Cycle T, s (the table's own length)."""
        return (self.pulses.shape[0] - 1) * self.dt_ticks * self.servo_period

    @property
    def t_swing(self) -> float:
        """Swing duration, s."""
        return self.params.t_swing

    @property
    def gait_end(self) -> float:
        """Plan time the gait ends, s (infinite for an endless program)."""
        return self.cycles * self.period if self.cycles else math.inf

    @functools.cached_property
    def _ticks(self) -> np.ndarray:
        """The foot at every servo tick of one cycle (ticks + 1, 2) mm: the positions the controller really
        commands (``MOVE_PTABS`` steps every axis linearly between rows, once per servo tick), through FK."""
        n = (self.pulses.shape[0] - 1) * self.dt_ticks
        k = np.arange(n + 1)
        row = np.minimum(k // self.dt_ticks, self.pulses.shape[0] - 2)
        frac = ((k - row * self.dt_ticks) / self.dt_ticks)[:, None]
        p = self.pulses[row] + (self.pulses[row + 1] - self.pulses[row]) * frac
        leg = self.robot.leg_by_name(self.leg)
        ang = crank_angles(self.robot, (leg.hip.axis, leg.knee.axis), p)
        x, y = motors_to_foot(self.robot, leg, ang[:, 0], ang[:, 1])
        return np.column_stack([x, y])

    def position(self, tau: np.ndarray) -> np.ndarray:
        """Planned foot (n, 3) mm at plan times ``tau`` (s): x forward, y up from the hip, z = 0.

        The FK of the commanded pulses at every servo tick, linear between ticks
        (:attr:`_ticks`); row 0 is held before the gait and after its last cycle.
        """
        tau = np.asarray(tau, dtype=float)
        T = self.period
        inside = (tau >= 0) & (tau <= self.gait_end)
        local = np.where(inside, np.mod(tau, T), 0.0)
        local = np.where(inside & (local == 0) & (tau > 0) & (tau == self.gait_end), T, local)
        ticks = self._ticks
        s = local / self.servo_period
        k = np.clip(np.floor(s).astype(np.int64), 0, ticks.shape[0] - 2)
        w = (s - k)[:, None]
        xy = ticks[k] + (ticks[k + 1] - ticks[k]) * w
        return np.column_stack([xy, np.zeros(tau.shape[0])])

    def leg_cycle_starts(self, until: float | None = None) -> np.ndarray:
        """Plan times of the leg's lift-offs that begin a whole cycle inside the gait (and end by ``until``), s."""
        T = self.period
        first = (self.offset % 1.0) * T
        end = min(self.gait_end, math.inf if until is None else until)
        if not math.isfinite(end):
            raise ParameterError("an endless program needs an end time for its cycles")
        n = int(math.floor((end - first) / T + 1e-9))
        return first + T * np.arange(max(n, 0))


def _manifest_plan(manifest: dict[str, Any], source: str) -> tuple[str, TrajectoryParams, tuple[float, ...], int, Any]:
    try:
        inputs = manifest["inputs"]
        kind = str(inputs["trajectory"])
        params = TrajectoryParams(**inputs["params"])
        offsets = tuple(float(o) for o in inputs.get("played_offsets", inputs["gait"]["offsets"]))
        cycles = inputs.get("cycles", 0)
        leg = inputs.get("leg")
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"{source}: missing or bad key in inputs (trajectory, params, gait, cycles): "
                             f"{show_value(str(exc))}") from None
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 0:
        raise ParameterError(f"{source}: inputs.cycles must be an integer >= 0, got {cycles!r}")
    if len(offsets) != len(LEG_NAMES):
        raise ParameterError(f"{source}: inputs.played_offsets needs {len(LEG_NAMES)} values, got {len(offsets)}")
    return kind, params, offsets, cycles, leg


def _load_bundle(program: Path) -> tuple[PulseTable, dict[str, Any], Robot]:
    """The program's table, manifest and the robot the manifest recorded, through :mod:`codegen.program.bundle`."""
    from codegen.program.bundle import load_bundle

    loaded = load_bundle(program, require_table=True)
    manifest = loaded.manifest
    if manifest is None or not isinstance(manifest.get("robot"), dict):
        raise ParameterError(f"{program}: no manifest with the robot record beside the program "
                             f"(NAME.manifest.json, written by zmc-gait generate): the plan is unknown")
    robot = robot_from_manifest(manifest["robot"])
    table = loaded.table
    if table is None:  # pragma: no cover - require_table=True raises instead
        raise ParameterError(f"{program}: no pulse table beside the program")
    if table.servo_period != robot.controller.servo_period_s:
        table = PulseTable(table.ticks, table.positions, table.dt_ticks, robot.controller.servo_period_s,
                           table.motors, table.axes)
    return table, manifest, robot


def _table_legs(robot: Robot, table: PulseTable) -> list[str]:
    """Legs whose hip and knee are both columns of ``table``, in LEG_NAMES order."""
    have = set(table.axes)
    return [n for n in LEG_NAMES if {robot.leg_by_name(n).hip.axis, robot.leg_by_name(n).knee.axis} <= have]


def load_plans(program: str | Path, leg: str | None = None) -> tuple[PlannedPath, tuple[PlannedPath, ...]]:
    """The planned path of ``leg`` (default: the manifest's leg, else LH) from the program's bundle, and
    those of the other legs the table drives (:func:`track` checks the recording is not one of theirs)."""
    program = Path(program)
    table, manifest, robot = _load_bundle(program)
    kind, params, offsets, cycles, mleg = _manifest_plan(manifest, f"manifest of {program.name}")
    name = leg or (mleg if isinstance(mleg, str) else None) or "LH"
    if name not in LEG_NAMES:
        raise ParameterError(f"--leg must be one of {', '.join(LEG_NAMES)}, got {name!r}")
    legs = _table_legs(robot, table)
    if name not in legs:
        raise ParameterError(f"{program.name}: the pulse table has no columns for leg {name} "
                             f"(it drives {', '.join(legs) or 'no whole leg'}); choose --leg")

    def plan_of(n: str) -> PlannedPath:
        lg = robot.leg_by_name(n)
        cols = [table.column(lg.hip.axis), table.column(lg.knee.axis)]
        return PlannedPath(robot, n, np.asarray(table.positions[:, cols], dtype=float), int(table.dt_ticks),
                           float(table.servo_period), cycles, offsets[LEG_NAMES.index(n)], params, kind, program.name)

    plan = plan_of(name)
    if abs(plan.period - params.period) > 1e-9 * params.period:
        raise ParameterError(f"{program.name}: the table lasts {plan.period:g} s, the manifest's period is "
                             f"{params.period:g} s")
    return plan, tuple(plan_of(n) for n in legs if n != name)


def load_plan(program: str | Path, leg: str | None = None) -> PlannedPath:
    """The planned path of ``leg`` (default: the manifest's leg, else LH) from the program's bundle."""
    return load_plans(program, leg)[0]


# ----------------------------------------------------------------------------- alignment


@dataclass(frozen=True)
class Alignment:
    """Tracker frame and clock to the plan: ``leg = rotation @ p + translation``, ``tau = (t - time_offset_s)·clock_ratio``."""

    rotation: np.ndarray  #: (3, 3), orthogonal; det -1 when ``mirrored``
    translation: np.ndarray  #: (3,) mm
    mirrored: bool | None  #: None: the two handednesses fit equally (a planar path)
    time_offset_s: float  #: tracker time at plan time 0 (the start of the gait)
    time_offset_sigma_s: float
    time_offset_ambiguous: bool  #: the recording shows neither start nor end: known modulo T
    clock_ratio: float  #: plan seconds per tracker second
    clock_ratio_sigma: float
    clock_ratio_fitted: bool  #: differs measurably from 1 (else fixed at 1)
    scale: float  #: best similarity scale of the fit (1 = same size)
    residual_rms_mm: float
    residual_max_mm: float
    points_fitted: int
    converged: bool
    message: str

    def plan_time(self, t: np.ndarray) -> np.ndarray:
        """Plan time (s) of tracker times ``t`` (s)."""
        return (np.asarray(t, dtype=float) - self.time_offset_s) * self.clock_ratio

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Tracker points (n, 3) to the plan frame, mm."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    @property
    def rotation_deg(self) -> float:
        """Angle of the proper part of the rotation, degrees."""
        from scipy.spatial.transform import Rotation

        r = self.rotation if np.linalg.det(self.rotation) > 0 else self.rotation @ np.diag([1.0, 1.0, -1.0])
        return float(np.degrees(Rotation.from_matrix(r).magnitude()))


_FLIP = np.diag([1.0, 1.0, -1.0])


def _kabsch(planned: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Proper rotation R and translation c minimising |R m + c - p| (Kabsch); returns (R, c, residual vectors).

    ``scipy.linalg.orthogonal_procrustes`` gives the best orthogonal map; the plan
    lies in z = 0, so an improper one becomes proper at no cost by flipping the
    plan frame's z (which leaves every planned point where it is).
    """
    from scipy.linalg import orthogonal_procrustes

    pc, mc = planned.mean(axis=0), measured.mean(axis=0)
    q, _ = orthogonal_procrustes(measured - mc, planned - pc)  # (m - mc) @ q ~ p - pc
    R = q.T
    if np.linalg.det(R) < 0:
        R = _FLIP @ R
    c = pc - mc @ R.T
    return R, c, measured @ R.T + c - planned


def _resample(t: np.ndarray, p: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
    return grid, np.column_stack([np.interp(grid, t, p[:, j]) for j in range(p.shape[1])])


def _speed(p: np.ndarray, dt: float, window: int) -> np.ndarray:
    from scipy.signal import savgol_filter

    w = min(window, p.shape[0] - (1 - p.shape[0] % 2))
    if w < 5:
        return np.linalg.norm(np.gradient(p, dt, axis=0), axis=1)
    return np.linalg.norm(savgol_filter(p, w, 2, deriv=1, delta=dt, axis=0, mode="interp"), axis=1)


def _coarse_offset(plan: PlannedPath, t: np.ndarray, p: np.ndarray) -> tuple[float, bool]:
    """Tracker time of plan time 0 from the foot speed (rigid-motion and mirror invariant), and ambiguity mod T."""
    from scipy.signal import correlate

    T = plan.period
    duration = t[-1] - t[0]
    dt = max(float(np.median(np.diff(t))), duration / 200_000, T / 5000)
    tg, pg = _resample(t, p, dt)
    window = 2 * int(round(T / 50 / dt / 2)) + 1
    sm = _speed(pg, dt, window)
    end = plan.gait_end if plan.cycles else duration + 2 * T
    lo = -duration - T
    tau = lo + dt * np.arange(int(math.ceil((end + duration + T - lo) / dt)) + 1)
    sp = _speed(plan.position(tau), dt, window)
    # match the speeds' scale first (a file in the wrong unit still finds its time, then is refused for its size)
    gait = (tau >= 0) & (tau <= min(end, T * 10))
    ref, got = float(np.percentile(sp[gait], 90)), float(np.percentile(sm, 90))
    if got > 0 and ref > 0:
        sm = sm * (ref / got)
    m = sm.size
    if sp.size < m:
        raise ParameterError("the plan is shorter than the measurement")  # pragma: no cover (lo covers it)
    cross = correlate(sp, sm, mode="valid", method="fft")
    c2 = np.concatenate([[0.0], np.cumsum(sp * sp)])
    energy = c2[m:] - c2[:-m]
    ssd = float(sm @ sm) + energy - 2 * cross
    j = int(np.argmin(ssd))
    per = T / dt
    cycles_seen = max(duration / T, 1.0)
    tie = 0.25 * float(sm @ sm) / cycles_seen
    tied = [j]
    for q in range(-int(ssd.size / per) - 1, int(ssd.size / per) + 2):
        k = int(round(j + q * per))
        if q and 0 <= k < ssd.size and ssd[k] - ssd[j] < tie:
            tied.append(k)
    jj = min(tied)  # the latest gait start the recording allows
    return float(tg[0] - (lo + jj * dt)), len(tied) > 1


def _correlation_factor(res: np.ndarray) -> float:
    """Variance inflation ``1 + 2·sum(rho_k)`` for serially correlated residuals (n, 3), summed while rho_k > 0.

    A systematic deviation (a lag that drifts, a path that sags under load) leaves
    residuals correlated over many samples; treating them as independent would
    understate every standard error by the square root of this factor.
    """
    e = res - res.mean(axis=0)
    n = e.shape[0]
    if n < 8:
        return 1.0
    from scipy.signal import correlate

    ac = sum(correlate(e[:, j], e[:, j], mode="full", method="fft")[n - 1:] for j in range(e.shape[1]))
    if not ac[0] > 0:
        return 1.0
    rho = ac[1:n // 4] / ac[0]
    stop = np.flatnonzero(rho <= 0)
    rho = rho[: stop[0]] if stop.size else rho
    return float(1.0 + 2.0 * rho.sum())


def _fit_window(plan: PlannedPath, tau: np.ndarray) -> np.ndarray:
    margin = 2 * plan.dt_ticks * plan.servo_period
    return (tau >= margin) & (tau <= plan.gait_end - margin)


#: Clock-rate handling of :func:`align`.
CLOCK_MODES = ("auto", "fit", "fixed")


def align(plan: PlannedPath, measured: Measured, clock: str = "auto") -> Alignment:
    """Fit the tracker frame and clock to the plan (see the module docstring); raises on too little data.

    ``clock``: ``auto`` fits the clock-rate ratio and keeps it only when it differs
    from 1 by more than :data:`RATE_SIGNIFICANCE` standard errors; ``fit`` always
    keeps it; ``fixed`` holds it at 1.
    """
    from scipy.optimize import least_squares

    if clock not in CLOCK_MODES:
        raise ParameterError(f"clock must be one of {', '.join(CLOCK_MODES)}, got {clock!r}")

    t, p = measured.t, measured.points
    T = plan.period
    if t.size < MIN_POINTS_PER_CYCLE or t[-1] - t[0] < T:
        span = t[-1] - t[0] if t.size > 1 else 0.0
        raise ParameterError(f"fewer points than a cycle: {t.size} usable points over {span:.6g} s, the plan's cycle "
                             f"is {T:g} s (at least {MIN_POINTS_PER_CYCLE} points over one cycle are needed)")
    step = float(np.median(np.diff(t)))
    if step > T / MIN_POINTS_PER_CYCLE:
        raise ParameterError(f"the recording samples the foot every {step:.6g} s (median), the plan's cycle is {T:g} s: "
                             f"at least {MIN_POINTS_PER_CYCLE} points per cycle are needed")
    t0, ambiguous = _coarse_offset(plan, t, p)
    tc = float(t.mean())

    def taus(x: np.ndarray, fit_rate: bool) -> np.ndarray:
        rate = math.exp(x[1]) if fit_rate else 1.0
        return (t - tc) * rate + x[0]

    def window(x0: np.ndarray, fit_rate: bool) -> np.ndarray:
        """The measured points inside the gait (:func:`_fit_window`) at ``x0``; raises if fewer than a cycle's."""
        sel = _fit_window(plan, taus(x0, fit_rate))
        if int(sel.sum()) < MIN_POINTS_PER_CYCLE:
            raise ParameterError(f"fewer points than a cycle inside the gait: {int(sel.sum())} measured points fall "
                                 f"inside the program's {plan.cycles or 'endless'} cycles of {T:g} s")
        return sel

    x = np.array([tc - t0, 0.0])
    sel = window(x, False)
    # handedness: a mirrored tracker frame is the plain one with z flipped, then rotated
    planned = plan.position(taus(x, False)[sel])
    r_plain = float(np.sqrt(np.mean(np.sum(_kabsch(planned, p[sel])[2] ** 2, axis=1))))
    r_flip = float(np.sqrt(np.mean(np.sum(_kabsch(planned, p[sel] @ _FLIP)[2] ** 2, axis=1))))
    spread = math.sqrt(float(np.mean(np.sum((planned - planned.mean(axis=0)) ** 2, axis=1))))
    undetermined = abs(r_plain - r_flip) <= 1e-6 * max(spread, 1.0)
    flip = r_flip < r_plain and not undetermined
    mirror_state: bool | None = None if undetermined else bool(flip)
    pf = p @ _FLIP if flip else p

    def solve(x0: np.ndarray, fit_rate: bool) -> tuple[Any, np.ndarray, np.ndarray]:
        """least_squares over (offset[, log rate]) on the gait window at ``x0``; returns (result, x, sigma)."""
        sel = window(x0, fit_rate)
        ts, pm = t[sel] - tc, pf[sel]

        def fun(v: np.ndarray) -> np.ndarray:
            rate = math.exp(v[1]) if fit_rate else 1.0
            return _kabsch(plan.position(ts * rate + v[0]), pm)[2].ravel()

        v0 = x0 if fit_rate else x0[:1]
        scale = np.array([T / 100, 1e-4])[: v0.size]
        res = least_squares(fun, v0, x_scale=scale, method="trf", jac="3-point", ftol=1e-10, xtol=1e-10)
        dof = max(res.fun.size - res.x.size - 6, 1)
        s2 = 2.0 * float(res.cost) / dof * _correlation_factor(res.fun.reshape(-1, 3))
        try:
            cov = np.linalg.inv(res.jac.T @ res.jac) * s2
            sig = np.sqrt(np.abs(np.diag(cov)))
        except np.linalg.LinAlgError:
            sig = np.full(res.x.size, np.inf)
        xv = res.x if fit_rate else np.array([res.x[0], 0.0])
        return res, xv, sig

    result, x, sig = solve(x, True)             # pass 1: offset and rate on the coarse window
    result, x, sig = solve(x, True)             # pass 2: on the refined window
    fit_rate = clock == "fit" or (clock == "auto" and abs(x[1]) > RATE_SIGNIFICANCE * sig[1])
    sig_rate = float(math.exp(x[1]) * sig[1])
    if not fit_rate:                            # not measurably different from 1: fix it, refit the offset
        result, x, sig1 = solve(np.array([x[0], 0.0]), False)
        sig = np.array([sig1[0], sig[1]])
    rate = math.exp(x[1]) if fit_rate else 1.0
    sig_theta = float(sig[0])
    sel = _fit_window(plan, taus(x, fit_rate))
    planned = plan.position(taus(x, fit_rate)[sel])
    pm = pf[sel]
    R, c, res = _kabsch(planned, pm)
    A = R @ _FLIP if flip else R
    d = np.linalg.norm(res, axis=1)
    aligned = pm @ R.T + c
    pc = planned - planned.mean(axis=0)
    ac = aligned - aligned.mean(axis=0)
    scale = float(np.sum(pc * ac) / max(float(np.sum(ac * ac)), 1e-300))
    t_offset = tc - x[0] / rate  # tau = (t - tc)·rate + theta = 0; its sigma is sigma(theta)/rate
    return Alignment(
        rotation=A, translation=c, mirrored=mirror_state, time_offset_s=float(t_offset),
        time_offset_sigma_s=float(sig_theta / rate), time_offset_ambiguous=bool(ambiguous),
        clock_ratio=float(rate), clock_ratio_sigma=sig_rate, clock_ratio_fitted=bool(fit_rate),
        scale=scale, residual_rms_mm=float(np.sqrt(np.mean(d * d))), residual_max_mm=float(d.max()),
        points_fitted=int(sel.sum()), converged=bool(result.status > 0), message=str(result.message),
    )


# ----------------------------------------------------------------------------- report


@dataclass(frozen=True)
class Stats:
    """Max and RMS of |dx|, |dy| and the distance, mm."""

    max_x: float
    rms_x: float
    max_y: float
    rms_y: float
    max_d: float
    rms_d: float

    @classmethod
    def of(cls, dev: np.ndarray) -> "Stats":
        d = np.linalg.norm(dev, axis=1)
        ax, ay = np.abs(dev[:, 0]), np.abs(dev[:, 1])
        rms = lambda v: float(np.sqrt(np.mean(v * v)))  # noqa: E731
        return cls(float(ax.max()), rms(ax), float(ay.max()), rms(ay), float(d.max()), rms(d))


@dataclass(frozen=True)
class CycleReport:
    """One leg cycle (lift-off to the next lift-off), plan times in s, lengths in mm."""

    index: int
    start_s: float
    points: int
    stats: Stats
    liftoff_mm: float | None  #: deviation distance at lift-off (None: no samples close to it)
    touchdown_mm: float | None
    step_mm: float | None  #: measured step length: x at touchdown - x at the next lift-off
    lift_mm: float | None  #: measured lift: highest swing point above the mean stance height
    backswing_mm: float | None
    retraction_mm: float | None


@dataclass(frozen=True)
class Planned:
    """The plan's own step, lift, backswing and retraction (None when the trajectory has none), mm."""

    step_mm: float
    lift_mm: float
    backswing_mm: float | None
    retraction_mm: float | None


@dataclass(frozen=True)
class TrackResult:
    """Everything :func:`track` found; deviations are None when ``refusal`` says why they are not reported."""

    plan: PlannedPath
    measured: Measured
    alignment: Alignment
    refusal: str | None
    planned: Planned
    cycles: tuple[CycleReport, ...]
    overall: Stats | None
    points_used: int
    points_outside: int
    tau: np.ndarray = field(repr=False)  #: plan times of the used points, s
    aligned: np.ndarray = field(repr=False)  #: measured points in the plan frame, (n, 3) mm
    planned_points: np.ndarray = field(repr=False)  #: plan at ``tau``, (n, 3) mm

    @property
    def trusted(self) -> bool:
        return self.refusal is None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report (no arrays beyond the 3×3 rotation); deviation keys are null when refused."""
        al = self.alignment
        ok = self.trusted
        ov = self.overall

        def num(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        def events(key: str) -> float | None:
            vals = [getattr(c, key) for c in self.cycles if getattr(c, key) is not None]
            return max(vals) if vals and ok else None

        def mean(key: str) -> float | None:
            vals = [getattr(c, key) for c in self.cycles if getattr(c, key) is not None]
            return float(np.mean(vals)) if vals and ok else None

        return {
            "program": self.plan.program, "leg": self.plan.leg, "trajectory": self.plan.kind,
            "trusted": ok, "refusal": self.refusal,
            "max_deviation_mm": num(ov.max_d) if ok and ov else None,
            "rms_deviation_mm": num(ov.rms_d) if ok and ov else None,
            "max_deviation_x_mm": num(ov.max_x) if ok and ov else None,
            "rms_deviation_x_mm": num(ov.rms_x) if ok and ov else None,
            "max_deviation_y_mm": num(ov.max_y) if ok and ov else None,
            "rms_deviation_y_mm": num(ov.rms_y) if ok and ov else None,
            "liftoff_deviation_max_mm": events("liftoff_mm"),
            "touchdown_deviation_max_mm": events("touchdown_mm"),
            "step_length_mm": {"measured": mean("step_mm"), "planned": self.planned.step_mm},
            "lift_height_mm": {"measured": mean("lift_mm"), "planned": self.planned.lift_mm},
            "backswing_mm": {"measured": mean("backswing_mm"), "planned": self.planned.backswing_mm},
            "retraction_mm": {"measured": mean("retraction_mm"), "planned": self.planned.retraction_mm},
            "paper_deviation_mm": PAPER_DEVIATION_MM,
            "time_offset_s": al.time_offset_s, "time_offset_sigma_s": num(al.time_offset_sigma_s),
            "time_offset_ambiguous": al.time_offset_ambiguous,
            "clock_ratio": al.clock_ratio, "clock_ratio_sigma": num(al.clock_ratio_sigma),
            "clock_ratio_fitted": al.clock_ratio_fitted,
            "alignment_residual_mm": al.residual_rms_mm, "alignment_residual_max_mm": al.residual_max_mm,
            "alignment_scale": al.scale, "mirrored": al.mirrored,
            "rotation": [[float(v) for v in row] for row in al.rotation],
            "rotation_deg": al.rotation_deg,
            "translation_mm": [float(v) for v in al.translation],
            "converged": al.converged,
            "cycles": len(self.cycles) if ok else 0,
            "points_used": self.points_used, "points_skipped": self.measured.points_skipped,
            "points_outside_gait": self.points_outside,
            "units": self.measured.units, "units_source": self.measured.units_source,
            "columns": list(self.measured.columns),
            "per_cycle": [] if not ok else [
                {"index": c.index, "start_s": c.start_s, "points": c.points,
                 "max_deviation_mm": c.stats.max_d, "rms_deviation_mm": c.stats.rms_d,
                 "max_deviation_x_mm": c.stats.max_x, "rms_deviation_x_mm": c.stats.rms_x,
                 "max_deviation_y_mm": c.stats.max_y, "rms_deviation_y_mm": c.stats.rms_y,
                 "liftoff_deviation_mm": c.liftoff_mm, "touchdown_deviation_mm": c.touchdown_mm,
                 "step_length_mm": c.step_mm, "lift_height_mm": c.lift_mm,
                 "backswing_mm": c.backswing_mm, "retraction_mm": c.retraction_mm}
                for c in self.cycles],
        }


def report_json(result: TrackResult) -> str:
    """:meth:`TrackResult.to_dict` as stable JSON text (sorted keys, LF, trailing newline)."""
    return json.dumps(result.to_dict(), indent=2, sort_keys=True, allow_nan=False) + "\n"


def _planned_features(plan: PlannedPath) -> Planned:
    T, tsw = plan.period, plan.t_swing
    start = (plan.offset % 1.0) * T
    tau = start + np.linspace(0.0, T, int(round(T / plan.servo_period)) + 1)
    q = plan.position(tau)
    swing = tau <= start + tsw
    f = _features(tau, q, start, tsw, T, swing, None)
    back = f["backswing"] if f["backswing"] is not None and f["backswing"] > FEATURE_MIN_MM else None
    ret = f["retraction"] if f["retraction"] is not None and f["retraction"] > FEATURE_MIN_MM else None
    return Planned(float(f["step"]), float(f["lift"]), back, ret)


def _at(tau: np.ndarray, values: np.ndarray, when: float, max_gap: float | None) -> np.ndarray | None:
    """Values (n, k) linearly interpolated at plan time ``when``; None when no sample pair brackets it closely."""
    i = int(np.searchsorted(tau, when))
    if i <= 0 or i >= tau.size:
        if i < tau.size and abs(tau[i] - when) < 1e-12:
            return values[i]
        return None
    if max_gap is not None and tau[i] - tau[i - 1] > max_gap:
        return None
    w = (when - tau[i - 1]) / (tau[i] - tau[i - 1])
    return values[i - 1] + (values[i] - values[i - 1]) * w


def _features(tau: np.ndarray, q: np.ndarray, start: float, tsw: float, T: float, swing: np.ndarray,
              max_gap: float | None) -> dict[str, float | None]:
    lo, td, end = _at(tau, q, start, max_gap), _at(tau, q, start + tsw, max_gap), _at(tau, q, start + T, max_gap)
    stance = ~swing
    out: dict[str, float | None] = {"step": None, "lift": None, "backswing": None, "retraction": None}
    if td is not None and end is not None:
        out["step"] = float(td[0] - end[0])
    if swing.any() and stance.any():
        out["lift"] = float(q[swing, 1].max() - q[stance, 1].mean())
    if lo is not None and swing.any():
        out["backswing"] = float(lo[0] - min(q[swing, 0].min(), lo[0]))
    if td is not None and swing.any():
        out["retraction"] = float(max(q[swing, 0].max(), td[0]) - td[0])
    return out


def _units_hint(al: Alignment, measured: Measured) -> str:
    """``; a file in m read as mm? give --units m`` when the size ratio is a unit factor and the unit
    was only the default; nothing when the header or --units named the unit (it is not the units then)."""
    if measured.units_source != "default":
        return ""
    for v, g in LENGTH_UNITS.items():
        f = LENGTH_UNITS[measured.units]
        if v != measured.units and abs(al.scale * f / g - 1) < MAX_SCALE_ERROR:
            return f"; a file in {v} read as {measured.units}? give --units {v}"
    return ""


def _size_refusal(al: Alignment, measured: Measured) -> str:
    hint = _units_hint(al, measured)
    causes = "wrong units, leg or program" if hint else "wrong leg or program"
    if measured.units_source != "default":
        causes += f"; the unit {measured.units} is from the {'header' if measured.units_source == 'header' else '--units'}"
    return f"the measured path is {1 / al.scale:.4g} times the size of the planned one ({causes}{hint})"


def _rate_refusal(al: Alignment, measured: Measured) -> str:
    if measured.rate_hz is not None:
        why = f"wrong --rate {measured.rate_hz:g} Hz, or a different program?"
    else:
        why = "a time column in another unit than its header says, or a different program?"
    return f"the clock-rate ratio {al.clock_ratio:.6g} differs from 1 by more than {MAX_RATE_ERROR:g} ({why})"


def _refusal(plan: PlannedPath, al: Alignment, n_cycles: int, measured: Measured) -> str | None:
    """Why the alignment is not trustworthy, or None."""
    T = plan.period
    tau = np.linspace(0.0, T, 1001)
    q = plan.position((plan.offset % 1.0) * T + tau)
    size = math.sqrt(float(np.mean(np.sum((q - q.mean(axis=0)) ** 2, axis=1))))
    if abs(al.scale - 1.0) > MAX_SCALE_ERROR:
        return _size_refusal(al, measured)
    if not al.converged:
        return f"the alignment did not converge ({al.message})"
    if al.residual_rms_mm > MAX_RESIDUAL_FRACTION * size:
        return (f"the best rigid fit leaves {al.residual_rms_mm:.3g} mm RMS, more than {MAX_RESIDUAL_FRACTION:g} of "
                f"the planned path's {size:.3g} mm RMS radius: the measured path does not have the planned shape "
                f"(wrong leg, program or columns?)")
    if abs(al.clock_ratio - 1.0) > MAX_RATE_ERROR:
        return _rate_refusal(al, measured)
    if not al.time_offset_sigma_s <= MAX_OFFSET_SIGMA_FRACTION * T:
        return (f"the time offset is ill-determined (standard error {al.time_offset_sigma_s:.3g} s, more than "
                f"{MAX_OFFSET_SIGMA_FRACTION:g} of the {T:g} s cycle)")
    if n_cycles < 1:
        return "the recording covers no whole leg cycle (lift-off to lift-off) inside the gait"
    return None


#: A recording is refused for its leg when another leg of the table fits the whole recording (holds
#: before and after the gait included) with less than this fraction of its RMS deviation.
OTHER_LEG_FRACTION = 0.5


def whole_recording_rms(plan: PlannedPath, al: Alignment, measured: Measured) -> float:
    """RMS distance (mm) of every measured point from the plan under ``al``: the gait and the row-0
    holds before and after it (where a recording of another leg shows that leg's own phase)."""
    dev = al.apply(measured.points) - plan.position(al.plan_time(measured.t))
    return float(np.sqrt(np.mean(np.sum(dev * dev, axis=1))))


def _other_leg_refusal(plan: PlannedPath, al: Alignment, measured: Measured, others: tuple[PlannedPath, ...],
                       clock: str) -> str | None:
    """The refusal when another leg's plan explains the recording clearly better than ``plan``'s."""
    ours = whole_recording_rms(plan, al, measured)
    fits: dict[str, float] = {}
    for other in others:
        try:
            fits[other.leg] = whole_recording_rms(other, align(other, measured, clock), measured)
        except ParameterError:  # too few of its points inside that leg's gait: no better fit
            continue
    if not fits or min(fits.values()) >= OTHER_LEG_FRACTION * ours:
        return None
    best = min(fits.values())
    legs = sorted(n for n, v in fits.items() if v <= 1.25 * best)  # legs in step with each other fit alike
    return (f"the recording fits leg {' or '.join(legs)} better than leg {plan.leg} ({best:.3g} mm RMS over the "
            f"whole recording against {ours:.3g} mm): a recording of leg {' or '.join(legs)}? give --leg {legs[0]}")


def _cycle_reports(plan: PlannedPath, tau: np.ndarray, aligned: np.ndarray, dev: np.ndarray, max_gap: float,
                   planned: Planned) -> tuple[list[CycleReport], np.ndarray]:
    """The whole leg cycles the samples cover densely, and the mask of the samples inside them."""
    T, tsw = plan.period, plan.t_swing
    cycles: list[CycleReport] = []
    whole = np.zeros(tau.shape, dtype=bool)
    if not tau.size:
        return cycles, whole
    for k, start in enumerate(plan.leg_cycle_starts(until=float(tau[-1]))):
        if start < tau[0] or start + T > tau[-1]:
            continue
        sel = (tau >= start) & (tau < start + T)
        ts = tau[sel]
        gaps = np.diff(np.concatenate([[start], ts, [start + T]]))
        if ts.size < MIN_POINTS_PER_CYCLE or gaps.max() > T / 10:
            continue
        whole |= sel
        swing = ts <= start + tsw
        wide = (tau >= start - max_gap) & (tau <= start + T + max_gap)
        f = _features(tau[wide], aligned[wide], start, tsw, T, (tau[wide] <= start + tsw) & (tau[wide] >= start),
                      max_gap)
        f["lift"] = float(aligned[sel][swing, 1].max() - aligned[sel][~swing, 1].mean()) \
            if swing.any() and (~swing).any() else None
        lo = _at(tau, dev, start, max_gap)
        td = _at(tau, dev, start + tsw, max_gap)
        cycles.append(CycleReport(
            index=k, start_s=float(start), points=int(sel.sum()), stats=Stats.of(dev[sel]),
            liftoff_mm=None if lo is None else float(np.linalg.norm(lo)),
            touchdown_mm=None if td is None else float(np.linalg.norm(td)),
            step_mm=f["step"], lift_mm=f["lift"],
            backswing_mm=f["backswing"] if planned.backswing_mm is not None else None,
            retraction_mm=f["retraction"] if planned.retraction_mm is not None else None,
        ))
    return cycles, whole


def track(plan: PlannedPath, measured: Measured, clock: str = "auto",
          others: tuple[PlannedPath, ...] = ()) -> TrackResult:
    """Align ``measured`` to ``plan`` (``clock`` as :func:`align`) and report the deviations (module docstring).

    The overall figures come from the whole cycles only (the partial cycles at the recording's
    edges are in neither). ``others``: the plans of the table's other legs; a recording that one
    of them fits clearly better (:data:`OTHER_LEG_FRACTION`) is refused, naming that leg.
    """
    al = align(plan, measured, clock)
    tau_all = al.plan_time(measured.t)
    inside = (tau_all >= 0) & (tau_all <= plan.gait_end)
    tau = tau_all[inside]
    aligned = al.apply(measured.points[inside])
    planned_pts = plan.position(tau)
    dev = aligned - planned_pts
    dt_med = float(np.median(np.diff(measured.t))) * al.clock_ratio if measured.t.size > 1 else plan.period
    planned = _planned_features(plan)
    cycles, whole = _cycle_reports(plan, tau, aligned, dev, 3.0 * dt_med, planned)
    refusal = _refusal(plan, al, len(cycles), measured)
    other = _other_leg_refusal(plan, al, measured, others, clock) if others else None
    if other is not None:
        refusal = other if refusal is None else f"{refusal}; {other}"
    return TrackResult(plan, measured, al, refusal, planned, tuple(cycles),
                       Stats.of(dev[whole]) if whole.any() and refusal is None else None,
                       int(inside.sum()), int((~inside).sum()), tau, aligned, planned_pts)


def track_files(program: str | Path, measured: str | Path, *, leg: str | None = None,
                columns: tuple[str, ...] | None = None, units: str | None = None,
                rate_hz: float | None = None) -> TrackResult:
    """:func:`load_plans` + :func:`load_measured` + :func:`track`: what ``zmc-gait track`` runs."""
    plan, others = load_plans(program, leg)
    return track(plan, load_measured(measured, columns=columns, units=units, rate_hz=rate_hz), others=others)


def parse_columns(text: str) -> tuple[str, ...]:
    """``--columns t,x,y,z`` into names; :class:`ParameterError` when a name is empty."""
    names = tuple(s.strip() for s in text.split(","))
    if any(not n for n in names) or len(names) not in (3, 4):
        raise ParameterError(f"--columns needs t,x,y,z (four names, or x,y,z with --rate), got {text!r}")
    return names


# ----------------------------------------------------------------------------- text and figure


def _f(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, fmt)


def format_report(result: TrackResult) -> str:
    """The report as text: input, alignment, per-cycle table, overall, the paper's figure beside ours."""
    al, m, plan = result.alignment, result.measured, result.plan
    lines = [
        f"track {plan.leg} of {plan.program} ({plan.kind}, T = {plan.period:g} s, "
        f"{plan.cycles or 'endless'} cycles) against {len(m.t)} points "
        f"({m.units} from the {m.units_source}, columns {','.join(m.columns)})",
        f"points: {result.points_used} used, {m.points_skipped} skipped (missing values), "
        f"{result.points_outside} outside the gait",
        f"alignment: residual {al.residual_rms_mm:.3f} mm RMS (max {al.residual_max_mm:.3f} mm) over "
        f"{al.points_fitted} points, scale {al.scale:.5f}, rotation {al.rotation_deg:.2f} deg, "
        f"translation ({', '.join(f'{v:.1f}' for v in al.translation)}) mm, mirror "
        + ("undetermined (planar path: a mirror across the leg plane fits as well)" if al.mirrored is None
           else ("yes" if al.mirrored else "no")),
        f"time: gait starts at tracker t = {al.time_offset_s:.5f} s (+- {al.time_offset_sigma_s * 1e3:.3f} ms)"
        + (" modulo the cycle (the recording shows neither start nor end of the gait)" if al.time_offset_ambiguous
           else "")
        + (f", clock ratio {al.clock_ratio:.7f} (+- {al.clock_ratio_sigma * 1e6:.1f} ppm, fitted)"
           if al.clock_ratio_fitted else ", clock ratio 1 (not measurably different)"),
    ]
    if result.refusal is not None:
        lines.append(f"REFUSED: no deviation reported: {result.refusal}")
        return "\n".join(lines) + "\n"
    pl = result.planned
    lines.append("")
    lines.append(f"{'cycle':>5} {'start s':>8} {'max|dx|':>8} {'rms|dx|':>8} {'max|dy|':>8} {'rms|dy|':>8} "
                 f"{'max|d|':>8} {'rms|d|':>8} {'liftoff':>8} {'tchdown':>8} {'step':>7} {'lift':>6} "
                 f"{'backsw':>6} {'retract':>7}")
    for c in result.cycles:
        s = c.stats
        lines.append(f"{c.index:>5} {c.start_s:>8.3f} {s.max_x:>8.3f} {s.rms_x:>8.3f} {s.max_y:>8.3f} "
                     f"{s.rms_y:>8.3f} {s.max_d:>8.3f} {s.rms_d:>8.3f} {_f(c.liftoff_mm, '.3f'):>8} "
                     f"{_f(c.touchdown_mm, '.3f'):>8} {_f(c.step_mm):>7} {_f(c.lift_mm):>6} "
                     f"{_f(c.backswing_mm):>6} {_f(c.retraction_mm):>7}")
    d = result.to_dict()
    ov = result.overall
    assert ov is not None
    lines += [
        "",
        f"overall ({len(result.cycles)} whole cycles, {result.points_used} points): max {ov.max_d:.3f} mm, "
        f"RMS {ov.rms_d:.3f} mm (x: max {ov.max_x:.3f}, RMS {ov.rms_x:.3f}; y: max {ov.max_y:.3f}, "
        f"RMS {ov.rms_y:.3f})",
        f"at lift-off: max {_f(d['liftoff_deviation_max_mm'], '.3f')} mm, at touchdown: max "
        f"{_f(d['touchdown_deviation_max_mm'], '.3f')} mm",
        f"step length {_f(d['step_length_mm']['measured'])} mm (planned {pl.step_mm:.2f}), lift height "
        f"{_f(d['lift_height_mm']['measured'])} mm (planned {pl.lift_mm:.2f})"
        + (f", backswing {_f(d['backswing_mm']['measured'])} mm (planned {pl.backswing_mm:.2f})"
           if pl.backswing_mm is not None else "")
        + (f", retraction {_f(d['retraction_mm']['measured'])} mm (planned {pl.retraction_mm:.2f})"
           if pl.retraction_mm is not None else ""),
        f"paper (laser tracker on the prototype): deviation < {PAPER_DEVIATION_MM:g} mm; here: max "
        f"{ov.max_d:.2f} mm",
    ]
    return "\n".join(lines) + "\n"


def track_figure(result: TrackResult) -> Any:
    """Planned and measured foot path, x and height against time, and the deviation (the paper's tracking
    figure).  A :class:`matplotlib.figure.Figure` (Agg, no pyplot)."""
    from codegen.analysis import plots  # noqa: F401  (selects Agg)
    from matplotlib.figure import Figure

    plan = result.plan
    h1 = plan.params.h1
    fig = Figure(figsize=(8.0, 8.0), dpi=120, layout="constrained")
    ax_path, ax_time, ax_dev = fig.subplots(3, 1, gridspec_kw={"height_ratios": [3, 2, 2]})
    T = plan.period
    dense = np.linspace(0.0, T, 2001) + (plan.offset % 1.0) * T
    q = plan.position(dense)
    ax_path.plot(q[:, 0], q[:, 1] + h1, color="black", lw=1.8, label="planned (pulse table → FK)", zorder=3)
    if result.aligned.size:
        ax_path.plot(result.aligned[:, 0], result.aligned[:, 1] + h1, ".", ms=2, color="#1f77b4", alpha=0.5,
                     label="measured (aligned)")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("x, forward (mm)")
    ax_path.set_ylabel("foot height above ground (mm)")
    al = result.alignment
    ax_path.set_title(f"{plan.leg} foot: {plan.kind}, {result.points_used} points, "
                      f"fit residual {al.residual_rms_mm:.2f} mm RMS")
    ax_path.legend(loc="lower center", ncol=2)
    tau, meas, pl = result.tau, result.aligned, result.planned_points
    if tau.size:
        show = tau <= tau[0] + 3 * T
        ax_time.plot(tau[show], pl[show, 0], color="black", lw=1.2, label="x planned")
        ax_time.plot(tau[show], meas[show, 0], ".", ms=2, color="#1f77b4", label="x measured")
        ax_time.plot(tau[show], pl[show, 1] + h1, color="0.45", lw=1.2, label="height planned")
        ax_time.plot(tau[show], meas[show, 1] + h1, ".", ms=2, color="#ff7f0e", label="height measured")
        ax_time.set_ylabel("mm")
        ax_time.set_xlabel("plan time (s from the start of the gait)")
        lo, hi = ax_time.get_ylim()
        ax_time.set_ylim(lo, hi + 0.45 * (hi - lo))  # room for the legend above the curves
        ax_time.legend(loc="upper center", ncol=4, fontsize=8)
        dev = meas - pl
        ax_dev.plot(tau, dev[:, 0], lw=0.7, color="#1f77b4", label="dx")
        ax_dev.plot(tau, dev[:, 1], lw=0.7, color="#ff7f0e", label="dy")
        ax_dev.plot(tau, np.linalg.norm(dev, axis=1), lw=1.0, color="#d62728", label="|d|")
        ax_dev.axhline(PAPER_DEVIATION_MM, color="0.3", ls="--", lw=1, label=f"paper: < {PAPER_DEVIATION_MM:g} mm")
        for c in result.cycles:
            ax_dev.axvline(c.start_s, color="0.6", lw=0.6, ls=":")
        ax_dev.set_xlabel("plan time (s from the start of the gait)")
        ax_dev.set_ylabel("deviation (mm)")
        lo, hi = ax_dev.get_ylim()
        ax_dev.set_ylim(lo, hi + 0.3 * (hi - lo))
        title = "deviation from the plan" if result.trusted else f"NOT TRUSTED: {result.refusal}"
        ax_dev.set_title(title if len(title) < 90 else title[:87] + "...")
        ax_dev.legend(loc="upper center", ncol=4, fontsize=8)
    return fig


def save_track_figure(result: TrackResult, path: str | Path) -> None:
    """Render :func:`track_figure` and write it atomically (``.png`` or ``.svg`` by suffix)."""
    from codegen.analysis import plots
    from codegen.fileio import atomic_write

    fmt = plots.format_for(path)
    atomic_write(Path(path), plots.figure_bytes(track_figure(result), fmt))
