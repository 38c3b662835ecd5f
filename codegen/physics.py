"""MuJoCo physics check: walk the robot on the program's pulse table (issue 6).

The model (:func:`build_mjcf`) is built from the robot file: a box body, four
two-link legs with hip and knee hinges about the lateral axis, foot spheres that
touch a floor plane, and position servos on the joints.  Every value the paper
does not give comes from ``robot.physics`` (all listed as assumed) or is one of
the fixed model choices in :data:`MODEL_CHOICES`; :func:`assumptions` lists both.

The robot is driven with what the controller would output (:func:`servo_commands`):
the pulse table rows, linearly interpolated at every servo tick (the controller's
``MOVE_PTABS``), decoded through ``pulses_to_angles`` and the inverse linkage into
joint angles.  :func:`run_physics` walks it and measures displacement, foot slip
and body motion (:class:`PhysicsResult`).

Frames: a leg frame has x forward (direction of travel), y up, joint angles
counter-clockwise positive (math.md §1).  MuJoCo's world has x forward, y to the
left, z up.  A leg frame's ``(x, y)`` is the world's ``(s·x, z)`` with ``s = -1``
for ``mirror_x`` legs, ``+1`` otherwise; a counter-clockwise turn in the leg
frame is then a right-handed turn about world ``-s·y``, which is each hinge's axis.
With that, hinge angle = joint angle (``theta1``, ``theta2``) exactly.

Units: the robot file is in mm; MuJoCo runs in SI (m, kg, s, N·m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import mujoco
import numpy as np

from .errors import ParameterError
from .gait import Gait, gait_track, leg_times
from .kinematics import linkage_inverse
from .robot import Leg, Robot
from .trajectory import TrajectoryParams, make

MM = 1e-3  #: metres per millimetre

#: Model choices fixed in code (not robot settings); listed beside every result.
MODEL_CHOICES: tuple[tuple[str, str], ...] = (
    ("model.body_mass", "body box mass = body.mass_kg - 4 * (thigh + shank mass): body.mass_kg is the whole robot"),
    ("model.hip_height", "hips in the body box's horizontal mid-plane"),
    ("model.actuation", "position servos act on the joint angles theta1, theta2 (linkage rigid and lossless)"),
    ("model.contacts", "only the foot spheres (and the body box) touch the floor; legs do not collide"),
    ("model.friction_cone", "elliptic friction cone, impratio 10 (stiff friction, little creep below the limit)"),
    ("model.start", "starts at the table's first row, feet on the floor; the command holds that row for the settle time"),
)

FELL_HEIGHT_FRACTION = 0.5  #: fell when the hips sink below this fraction of h1
FELL_TILT_DEG = 45.0  #: fell when |roll| or |pitch| exceeds this
CONTACT_THRESHOLD_N = 5.0  #: a foot is in contact when its normal force exceeds this


# ----------------------------------------------------------------------------- pulses
# Private stand-in for codegen.pulses (math.md §6) until the colleague's module lands.


@dataclass(frozen=True)
class _PulseTable:
    """Same fields as ``codegen.pulses.PulseTable``: ticks (rows,), positions (rows, n_axes) in pulses."""

    ticks: np.ndarray
    positions: np.ndarray
    dt_ticks: int
    servo_period: float
    motors: tuple[str, ...]
    axes: tuple[int, ...]


def _angles_to_pulses(robot: Robot, angles: np.ndarray) -> np.ndarray:
    """Crank angles (rad, (n, 8) by axis) to absolute pulses, math.md §6 (int64)."""
    out = np.empty(angles.shape, dtype=np.int64)
    for col, m in enumerate(robot.motors):
        zero = math.radians(m.zero_offset_deg)
        out[:, col] = np.rint(m.direction * (angles[:, col] - zero) * m.pulses_per_radian).astype(np.int64)
    return out


def _pulses_to_angles(robot: Robot, pulses: np.ndarray) -> np.ndarray:
    """Absolute pulses ((n, 8) by axis, may be fractional) back to crank angles, rad."""
    pulses = np.asarray(pulses, dtype=float)
    out = np.empty(pulses.shape)
    for col, m in enumerate(robot.motors):
        out[:, col] = math.radians(m.zero_offset_deg) + pulses[:, col] / (m.direction * m.pulses_per_radian)
    return out


def _build_pulse_table(robot: Robot, trajectory: Any, gait: Gait, dt: float = 0.01) -> _PulseTable:
    servo = robot.controller.servo_period_s
    dt_ticks = int(round(dt / servo))
    cycle_ticks = int(round(trajectory.params.period / servo))
    if dt_ticks < 1 or abs(dt_ticks * servo - dt) > 1e-9 or cycle_ticks % dt_ticks:
        raise ParameterError(f"dt must be a whole number of servo periods dividing the gait cycle, got {dt!r}")
    ticks = np.arange(0, cycle_ticks + 1, dt_ticks, dtype=np.int64)
    track = gait_track(robot, trajectory, gait, ticks * servo)
    positions = _angles_to_pulses(robot, track.motor_angles(robot))
    positions[-1] = positions[0]
    motors = robot.motors
    return _PulseTable(ticks, positions, dt_ticks, servo, tuple(m.name for m in motors), tuple(m.axis for m in motors))


build_pulse_table: Callable[..., Any] = _build_pulse_table
pulses_to_angles: Callable[[Robot, np.ndarray], np.ndarray] = _pulses_to_angles


# ----------------------------------------------------------------------------- commands


def joint_names(robot: Robot) -> tuple[str, ...]:
    """Actuated joints in model order: ``LF.hip, LF.knee, RF.hip, ...`` (leg order of the robot file).

    ``X.hip`` is the thigh hinge (angle ``theta1``), ``X.knee`` the knee hinge (``theta2``).
    """
    return tuple(f"{leg.name}.{j}" for leg in robot.legs for j in ("hip", "knee"))


def interpolate_table(table: Any, ticks: np.ndarray) -> np.ndarray:
    """Pulse positions at servo ``ticks`` (any count, the table repeats every cycle), shape (n, n_axes).

    Linear interpolation between rows, as ``MOVE_PTABS(dt_ticks, row)`` moves: at
    tick ``k·dt_ticks + j`` the position is ``row_k + (row_{k+1} - row_k)·j/dt_ticks``.
    Exact at rows (float64 holds the int64 pulse counts exactly).
    """
    ticks = np.asarray(ticks, dtype=np.int64)
    if ticks.size and ticks.min() < 0:
        raise ParameterError("servo ticks must be >= 0")
    cycle = int(table.ticks[-1])
    dt = int(table.dt_ticks)
    local = np.mod(ticks, cycle)
    row = local // dt
    frac = ((local - row * dt) / dt)[:, None]
    p = np.asarray(table.positions, dtype=np.float64)
    return p[row] + (p[row + 1] - p[row]) * frac


def servo_commands(robot: Robot, table: Any, ticks: np.ndarray) -> np.ndarray:
    """Joint angle commands (rad) at servo ``ticks``: shape (n, 8) in :func:`joint_names` order.

    Pulses (interpolated) -> crank angles (``pulses_to_angles``) -> joint angles
    (``linkage_inverse``), each leg in its own frame.
    """
    pulses = interpolate_table(table, ticks)
    column = {name: i for i, name in enumerate(table.motors)}
    full = np.zeros((pulses.shape[0], len(robot.motors)))
    for col, m in enumerate(robot.motors):
        if m.name not in column:
            raise ParameterError(f"pulse table has no column for {m.name} (the physics check needs all four legs)")
        full[:, col] = pulses[:, column[m.name]]
    cranks = pulses_to_angles(robot, full)
    by_name = {m.name: cranks[:, col] for col, m in enumerate(robot.motors)}
    out = np.empty((pulses.shape[0], 2 * len(robot.legs)))
    for i, leg in enumerate(robot.legs):
        t1, t2 = linkage_inverse(by_name[f"{leg.name}.hip"], by_name[f"{leg.name}.knee"], robot.linkage, robot.leg,
                                 leg=leg.name)
        out[:, 2 * i] = t1
        out[:, 2 * i + 1] = t2
    return out


# ----------------------------------------------------------------------------- model


def _side(leg: Leg) -> float:
    """+1 when the leg frame's x is world +x, -1 for mirrored legs."""
    return -1.0 if leg.mirror_x else 1.0


def hip_position_m(robot: Robot, leg: Leg) -> tuple[float, float, float]:
    """Hip joint in the body frame, m: front legs (``*F``) forward, left legs (``L*``) at +y."""
    ph = robot.physics
    x = (0.5 if leg.name.endswith("F") else -0.5) * ph.hip_spacing_mm * MM
    y = (0.5 if leg.name.startswith("L") else -0.5) * ph.hip_width_mm * MM
    return x, y, 0.0


def body_box_mass_kg(robot: Robot) -> float:
    """Mass of the body box: the robot's total mass less the eight links, kg."""
    ph = robot.physics
    m = robot.body.mass_kg - len(robot.legs) * (ph.thigh_mass_kg + ph.shank_mass_kg)
    if m <= 0:
        raise ParameterError(
            f"body.mass_kg ({robot.body.mass_kg:g} kg) must exceed the mass of the legs "
            f"(4 x (physics.thigh_mass_kg + physics.shank_mass_kg) = "
            f"{len(robot.legs) * (ph.thigh_mass_kg + ph.shank_mass_kg):g} kg)"
        )
    return m


def _f(v: float) -> str:
    return repr(float(v))


def build_mjcf(robot: Robot, friction: float | None = None) -> str:
    """MJCF text of the robot on a floor.  ``friction`` (Coulomb, foot-floor) defaults to ``physics.friction``."""
    ph = robot.physics
    mu = ph.friction if friction is None else float(friction)
    if not (math.isfinite(mu) and mu >= 0):
        raise ParameterError(f"friction must be >= 0, got {friction!r}")
    body = robot.body
    l1, l2 = robot.leg.thigh_mm * MM, robot.leg.shank_mm * MM
    r_foot = ph.foot_radius_mm * MM
    r_link = ph.link_radius_mm * MM
    fr = f"{_f(mu)} 0.005 0.0001"
    legs_xml = []
    for leg in robot.legs:
        s = _side(leg)
        hx, hy, hz = hip_position_m(robot, leg)
        axis = f"0 {_f(-s)} 0"
        n = leg.name
        legs_xml.append(f"""
      <body name="{n}.thigh" pos="{_f(hx)} {_f(hy)} {_f(hz)}">
        <joint name="{n}.hip" type="hinge" axis="{axis}" armature="{_f(ph.armature_kgm2)}"/>
        <geom name="{n}.thigh" type="capsule" fromto="0 0 0 {_f(s * l1)} 0 0" size="{_f(r_link)}"
              mass="{_f(ph.thigh_mass_kg)}" contype="0" conaffinity="0" rgba="0.3 0.5 0.8 1"/>
        <body name="{n}.shank" pos="{_f(s * l1)} 0 0">
          <joint name="{n}.knee" type="hinge" axis="{axis}" armature="{_f(ph.armature_kgm2)}"/>
          <geom name="{n}.shank" type="capsule" fromto="0 0 0 {_f(s * l2)} 0 0" size="{_f(r_link)}"
                mass="{_f(ph.shank_mass_kg)}" contype="0" conaffinity="0" rgba="0.8 0.5 0.3 1"/>
          <geom name="{n}.foot" type="sphere" pos="{_f(s * l2)} 0 0" size="{_f(r_foot)}" mass="0.0001"
                contype="2" conaffinity="1" condim="3" friction="{fr}" rgba="0.1 0.1 0.1 1"/>
          <site name="{n}.foot" pos="{_f(s * l2)} 0 0" size="{_f(r_foot * 1.5)}"/>
        </body>
      </body>""")
    actuators = "".join(
        f"""
    <position name="{n}" joint="{n}" kp="{_f(ph.kp)}" kv="{_f(ph.kv)}"
              forcelimited="true" forcerange="{_f(-ph.torque_limit_nm)} {_f(ph.torque_limit_nm)}"/>"""
        for n in joint_names(robot)
    )
    sensors = ['    <framepos name="body.pos" objtype="site" objname="body"/>',
               '    <framequat name="body.quat" objtype="site" objname="body"/>']
    for leg in robot.legs:
        n = leg.name
        sensors += [
            f'    <framepos name="{n}.foot.pos" objtype="site" objname="{n}.foot"/>',
            f'    <framelinvel name="{n}.foot.vel" objtype="site" objname="{n}.foot"/>',
            f'    <frameangvel name="{n}.foot.angvel" objtype="site" objname="{n}.foot"/>',
            f'    <touch name="{n}.foot.touch" site="{n}.foot"/>',
        ]
    sensors += [f'    <jointpos name="{n}.q" joint="{n}"/>' for n in joint_names(robot)]
    return f"""<mujoco model="{robot.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(ph.timestep_s)}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="1" condim="3"
          friction="{fr}" rgba="0.8 0.8 0.8 1"/>
    <body name="body" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="body" type="box" size="{_f(body.length_mm * MM / 2)} {_f(body.width_mm * MM / 2)} {_f(body.height_mm * MM / 2)}"
            mass="{_f(body_box_mass_kg(robot))}" contype="2" conaffinity="1" rgba="0.6 0.6 0.6 1"/>
      <site name="body" pos="0 0 0" size="0.01"/>{''.join(legs_xml)}
    </body>
  </worldbody>
  <actuator>{actuators}
  </actuator>
  <sensor>
{chr(10).join(sensors)}
  </sensor>
</mujoco>
"""


def build_model(robot: Robot, friction: float | None = None) -> mujoco.MjModel:
    """Compiled MuJoCo model of :func:`build_mjcf`."""
    return mujoco.MjModel.from_xml_string(build_mjcf(robot, friction))


def initial_qpos(robot: Robot, model: mujoco.MjModel, joints: np.ndarray, clearance_mm: float = 0.5) -> np.ndarray:
    """qpos with the body level at hip height h1 + foot radius + clearance and the joints at ``joints`` (rad, (8,))."""
    q = np.zeros(model.nq)
    q[2] = (robot.leg.h1 + robot.physics.foot_radius_mm + clearance_mm) * MM
    q[3] = 1.0
    for i, name in enumerate(joint_names(robot)):
        q[model.jnt_qposadr[model.joint(name).id]] = joints[i]
    return q
