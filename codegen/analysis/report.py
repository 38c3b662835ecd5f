"""Text formats of samples and angles: CSV (``repr``-exact floats) and JSON."""

from __future__ import annotations

import json
import numpy as np

from codegen.motion.gait import GaitTrack
from codegen.motion.trajectory import Samples

SAMPLE_COLUMNS = ("t", "x", "y", "vx", "vy", "ax", "ay")
ANGLE_COLUMNS = ("t", "leg", "theta1", "theta2", "motor_hip", "motor_knee")


def _rows_csv(header: tuple[str, ...], columns: list[list]) -> str:
    lines = [",".join(header)]
    lines.extend(",".join(v if isinstance(v, str) else repr(v) for v in row) for row in zip(*columns))
    return "\n".join(lines) + "\n"


def samples_columns(s: Samples) -> list[list[float]]:
    return [np.asarray(getattr(s, c), dtype=float).tolist() for c in SAMPLE_COLUMNS]


def samples_csv(s: Samples) -> str:
    """CSV with header ``t,x,y,vx,vy,ax,ay`` (s, mm, mm/s, mm/s²), floats by ``repr``."""
    return _rows_csv(SAMPLE_COLUMNS, samples_columns(s))


def samples_json(s: Samples) -> str:
    """JSON object of column arrays with the same names as the CSV."""
    return json.dumps(dict(zip(SAMPLE_COLUMNS, samples_columns(s)))) + "\n"


def angles_columns(track: GaitTrack) -> list[list]:
    """Columns of the angles table: one row per leg per sample, time-major, legs in LF RF LH RH order, degrees."""
    names = list(track.legs)
    n = track.t.size
    t = np.repeat(track.t, len(names))
    leg = names * n

    def inter(attr: str) -> list[float]:
        deg = np.degrees(np.stack([getattr(track.legs[k], attr) for k in names], axis=1)).ravel()
        return (deg + 0.0).tolist()  # + 0.0 turns -0.0 into 0.0

    return [t.tolist(), leg, inter("theta1"), inter("theta2"), inter("motor_hip"), inter("motor_knee")]


def angles_csv(track: GaitTrack) -> str:
    """CSV with header ``t,leg,theta1,theta2,motor_hip,motor_knee`` (s, degrees)."""
    return _rows_csv(ANGLE_COLUMNS, angles_columns(track))


def angles_json(track: GaitTrack) -> str:
    cols = angles_columns(track)
    return json.dumps([dict(zip(ANGLE_COLUMNS, row)) for row in zip(*cols)]) + "\n"
