"""Synthetic tracker recordings from the MuJoCo walk (issue 13's test data; there is no tracker here).

:func:`foot_trace` walks the robot in MuJoCo with :mod:`codegen.analysis.physics`'s
public functions (the table, the servo commands, the model and ``simulate``)
and returns one foot's centre relative to its hip, in the body frame, as a
tracker would see it with the body on a stand (the paper's single-leg set-up):
the trajectory frame of the leg (x forward from the rest foot, y up from the
hip, z lateral).  A walk's stance loads are in it.

:func:`to_tracker` puts such a trace into a tracker's frame and clock: a known
rotation (possibly mirrored), translation, time offset, clock-rate ratio,
Gaussian noise and dropouts, sampled at the tracker's rate.
:func:`tracker_csv` writes it as a tracker export (missing values empty).

Units: mm and s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.motion.gait import Gait
from codegen.motion.kinematics import leg_frame_to_foot
from codegen.model.robot import Robot
from codegen.motion.trajectory import TrajectoryParams

MM = 1e-3


@dataclass(frozen=True)
class FootTrace:
    """One foot relative to its hip over a MuJoCo walk."""

    leg: str
    t: np.ndarray  #: s from the start of the walk (negative while the robot settles on row 0)
    points: np.ndarray  #: (n, 3) mm: x forward from the rest foot, y up from the hip, z lateral
    table_sha256: str  #: the pulse table the walk played (== the program's manifest sha256.pulses_csv)


def foot_trace(
    robot: Robot, kind: str, params: TrajectoryParams, gait: Gait, seconds: float, leg: str = "LH", *,
    settle_s: float = 0.5, dt: float = 0.01, friction: float | None = None,
) -> FootTrace:
    """Walk the robot in MuJoCo on the pulse table of ``kind`` and record ``leg``'s foot in its hip frame."""
    from scipy.spatial.transform import Rotation

    from codegen.analysis import physics

    plan = physics.plan_walk(robot, kind, params, gait, seconds, settle_s=settle_s, dt=dt)
    model = physics.build_model(robot, friction)
    lay = physics.sensor_layout(robot, model)
    servo, h = robot.controller.servo_period_s, robot.physics.timestep_s
    steps = physics._steps_per_tick(robot)  # the same divisibility check as walk_plans
    q0 = physics.initial_qpos(robot, model, plan.commands[0])
    sd = physics.simulate(model, q0, physics.actuator_controls(robot, plan.commands, plan.velocities), steps)
    i = [lg.name for lg in robot.legs].index(leg)
    lg = robot.leg_by_name(leg)
    body = sd[:, lay.body_pos:lay.body_pos + 3]
    quat = sd[:, lay.body_quat:lay.body_quat + 4]
    foot = sd[:, lay.foot_pos[i]:lay.foot_pos[i] + 3]
    rel = Rotation.from_quat(quat, scalar_first=True).inv().apply(foot - body) - np.array(
        physics.hip_position_m(robot, lg))
    rel = rel / MM
    side = -1.0 if lg.mirror_x else 1.0
    x = leg_frame_to_foot(lg, side * rel[:, 0], robot.leg)
    t = (np.arange(sd.shape[0]) + 1) * h - plan.settle_ticks * servo
    return FootTrace(leg, t, np.column_stack([x, rel[:, 2], rel[:, 1]]), plan.table.sha256)


@dataclass(frozen=True)
class TrackerTransform:
    """Leg frame to tracker frame and clock: ``p_tracker = rotation @ p_leg + translation``,
    ``t_tracker = time_offset_s + tau / clock_ratio`` (tau: plan time, s)."""

    rotation: np.ndarray  #: (3, 3) orthogonal (det -1: a mirrored tracker frame)
    translation: np.ndarray  #: (3,) mm
    time_offset_s: float  #: tracker time at plan time 0
    clock_ratio: float = 1.0  #: plan seconds per tracker second


def to_tracker(
    trace: FootTrace, transform: TrackerTransform, *, rate_hz: float = 200.0, noise_mm: float = 0.0,
    dropout: float = 0.0, start_s: float | None = None, end_s: float | None = None, seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample ``trace`` as a tracker would: (tracker times s, points (n, 3) mm in its frame, missing mask).

    The tracker samples every ``1/rate_hz`` of its own clock from plan time
    ``start_s`` to ``end_s`` (default: the whole trace); positions are linearly
    interpolated from the trace, then noise (Gaussian, ``noise_mm`` per axis)
    is added and a fraction ``dropout`` of the samples is lost, in short bursts.
    """
    noise_rng, drop_rng = np.random.default_rng([seed, 1]), np.random.default_rng([seed, 2])  # independent
    lo = trace.t[0] if start_s is None else start_s
    hi = trace.t[-1] if end_s is None else end_s
    r = transform.clock_ratio
    t_first = transform.time_offset_s + lo / r
    n = int(math.floor((hi - lo) / r * rate_hz)) + 1
    t_trk = t_first + np.arange(n) / rate_hz
    tau = (t_trk - transform.time_offset_s) * r
    tau = np.clip(tau, trace.t[0], trace.t[-1])
    p = np.column_stack([np.interp(tau, trace.t, trace.points[:, j]) for j in range(3)])
    p = p + noise_rng.normal(0.0, noise_mm, p.shape) if noise_mm > 0 else p
    out = p @ np.asarray(transform.rotation, dtype=float).T + np.asarray(transform.translation, dtype=float)
    missing = np.zeros(n, dtype=bool)
    if dropout > 0:
        starts = drop_rng.random(n) < dropout / 3.0  # bursts of 1..5 samples, about 3 long
        for i in np.flatnonzero(starts):
            missing[i:i + int(drop_rng.integers(1, 6))] = True
    return t_trk, out, missing


def tracker_csv(t: np.ndarray, points: np.ndarray, missing: np.ndarray, *, units: str = "mm",
                time_header: str = "time [s]") -> str:
    """A tracker export: ``time [s],X [mm],Y [mm],Z [mm]``, lost samples with empty x, y, z, LF line ends."""
    scale = {"mm": 1.0, "m": 1e-3}[units]
    lines = [f"{time_header},X [{units}],Y [{units}],Z [{units}]"]
    digits = 4 if units == "mm" else 7
    for ti, pi, lost in zip(t.tolist(), (points * scale).tolist(), missing.tolist()):
        lines.append(f"{ti:.6f},,," if lost else f"{ti:.6f},{pi[0]:.{digits}f},{pi[1]:.{digits}f},{pi[2]:.{digits}f}")
    return "\n".join(lines) + "\n"
