"""Gaits: per-leg phase offsets plus a duty factor (math.md §5).

A leg with offset ``phi`` (fraction of T) is at local time ``(t - phi·T) mod T``,
swing first.  :func:`gait_track` samples the foot of all four legs and solves
the eight motor angles.

Balance by design (issue 19): the trajectories of math.md §2 run their stance from
``x = S`` to ``x = 0`` (ahead of the hip).  The generator places every stroke on the
robot instead: :func:`stance_shift_mm` moves the foot path along x so that the stance
stroke's centre lies ``robot.gait.stance_centre_mm`` from the body's centre of mass
(``robot.body.com_x_mm``).  :func:`place` wraps a trajectory with that shift;
:func:`gait_track` (and so every pulse table) always plays the placed path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.errors import ParameterError
from codegen.motion.kinematics import LegSolution, solve_leg
from codegen.model.robot import LEG_NAMES, Robot
from codegen.motion.trajectory import Samples, Trajectory, TrajectoryParams


@dataclass(frozen=True)
class Gait:
    """A gait: phase offset per leg (fractions of T, in LF RF LH RH order) and its usual duty factor."""

    name: str
    offsets: tuple[float, float, float, float]
    duty: float
    description: str = ""

    def offset(self, leg: str) -> float:
        return self.offsets[LEG_NAMES.index(leg)]


#: The table of common gaits.
GAITS: dict[str, Gait] = {
    g.name: g
    for g in (
        Gait("trot", (0.0, 0.5, 0.5, 0.0), 0.5, "diagonal pairs LF+RH and RF+LH half a cycle apart"),
        Gait("pace", (0.0, 0.5, 0.0, 0.5), 0.5, "lateral pairs LF+LH and RF+RH half a cycle apart"),
        Gait("bound", (0.0, 0.0, 0.5, 0.5), 0.5, "front pair and hind pair half a cycle apart"),
        Gait("walk", (0.25, 0.75, 0.0, 0.5), 0.75, "one leg at a time: LH, LF, RH, RF"),
    )
}


def get_gait(name: str) -> Gait:
    try:
        return GAITS[name]
    except KeyError:
        raise ParameterError(f"gait must be one of {', '.join(GAITS)}, got {name!r}") from None


@dataclass(frozen=True)
class GaitTrack:
    """Foot samples and motor solutions of all four legs at the times ``t`` (s)."""

    gait: Gait
    t: np.ndarray
    feet: dict[str, Samples]
    legs: dict[str, LegSolution]

    def motor_angles(self, robot: Robot) -> np.ndarray:
        """Crank angles (radians, each leg's own frame) as an array (n, 8) ordered by axis number."""
        out = np.empty((self.t.size, len(robot.motors)))
        for col, m in enumerate(robot.motors):
            sol = self.legs[m.leg]
            out[:, col] = sol.motor_hip if m.joint == "hip" else sol.motor_knee
        return out


def default_duty(robot: Robot, gait: Gait) -> float:
    """The duty factor used when none is given: ``robot.gait.trot_duty`` for the trot, else the gait's own."""
    return robot.gait.trot_duty if gait.name == "trot" else gait.duty


def stance_shift_mm(robot: Robot, params: TrajectoryParams) -> float:
    """Shift of the foot path along x (mm, + = forward) that places the stance on the robot.

    The stance of every trajectory kind runs from ``x = S`` to ``0``, centre ``S/2``; the shift
    puts that centre at ``body.com_x_mm + gait.stance_centre_mm`` from the hip.
    """
    return robot.body.com_x_mm + robot.gait.stance_centre_mm - params.step / 2.0


class PlacedTrajectory(Trajectory):
    """A trajectory shifted by ``shift_mm`` along x (the path the robot's feet play), same timing."""

    def __init__(self, inner: Trajectory, shift_mm: float) -> None:
        super().__init__(inner.params)
        self.inner = inner
        self.shift_mm = float(shift_mm)
        self.name = inner.name  # type: ignore[misc]
        self.label = inner.label  # type: ignore[misc]

    def sample(self, t: np.ndarray) -> Samples:
        s = self.inner.sample(t)
        return Samples(s.t, s.x + self.shift_mm, s.y, s.vx, s.vy, s.ax, s.ay, s.jx, s.jy)

    def position(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y = self.inner.position(t)
        return x + self.shift_mm, y


def place(robot: Robot, trajectory: Trajectory) -> PlacedTrajectory:
    """``trajectory`` placed on ``robot`` (:func:`stance_shift_mm`); an already placed one is returned as it is."""
    if isinstance(trajectory, PlacedTrajectory):
        return trajectory
    return PlacedTrajectory(trajectory, stance_shift_mm(robot, trajectory.params))


def leg_times(t: np.ndarray, offset: float, period: float) -> np.ndarray:
    """Local time of a leg with phase ``offset``: ``(t - offset·T) mod T``, s."""
    return np.mod(np.asarray(t, dtype=float) - offset * period, period)


def gait_track(
    robot: Robot, trajectory: Trajectory, gait: Gait, t: np.ndarray, *, derivatives: bool = True
) -> GaitTrack:
    """Foot track and motor angles of all four legs at times ``t`` (s).

    With ``derivatives=False`` only positions are evaluated (the feet's velocity,
    acceleration and jerk arrays are then empty), the fast path for pulse tables.
    The feet play the placed path (:func:`place`); ``feet`` holds it (x from the rest foot).
    """
    trajectory = place(robot, trajectory)
    t = np.asarray(t, dtype=float)
    period = trajectory.params.period
    feet: dict[str, Samples] = {}
    legs: dict[str, LegSolution] = {}
    empty = np.empty(0)
    for leg in robot.legs:
        local = leg_times(t, gait.offset(leg.name), period)
        if derivatives:
            s = trajectory.sample(local)
            s = Samples(t, s.x, s.y, s.vx, s.vy, s.ax, s.ay, s.jx, s.jy)
        else:
            x, y = trajectory.position(local)
            s = Samples(t, x, y, empty, empty, empty, empty, empty, empty)
        feet[leg.name] = s
        legs[leg.name] = solve_leg(robot, leg, s.x, s.y, t)
    return GaitTrack(gait, t, feet, legs)
