"""Leg kinematics (math.md §3) and the slotted-crank linkage (math.md §4).

All functions are vectorised over numpy arrays.  Angles are radians, lengths mm.
Joint angles ``theta1`` (thigh from +x) and ``theta2`` (shank relative to the
thigh) are counter-clockwise positive in the leg's own frame; ``mirror_x``
legs see the foot target with x negated.  The motor angles ``theta_h`` and
``theta_k`` are crank angles in the leg's own frame, before the motor's
direction sign.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from codegen.errors import UnreachableError
from codegen.model.robot import Leg, LegGeometry, Linkage, Robot

TWO_PI_3 = 2.0 * math.pi / 3.0
PI_3 = math.pi / 3.0


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _where(leg: str | None, t: np.ndarray | None, i: int) -> str:
    parts = []
    if leg:
        parts.append(f"leg {leg}")
    if t is not None:
        parts.append(f"t={float(np.asarray(t).ravel()[i]):.6g} s")
    return ", ".join(parts)


def ik(
    x: np.ndarray, y: np.ndarray, geom: LegGeometry, *, leg: str | None = None, t: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Two-link inverse kinematics on the paper's knee branch (math.md §3).

    Returns ``(theta1, theta2)`` in radians.  Raises :class:`UnreachableError`
    naming the leg, the time and the point when a target is out of reach.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    l1, l2 = geom.thigh_mm, geom.shank_mm
    A = 2 * l1 * x
    B = 2 * l1 * y
    C = x * x + y * y + l1 * l1 - l2 * l2
    disc = A * A + B * B - C * C
    bad = ~(disc >= 0) | ~np.isfinite(disc)
    if bad.any():
        i = _first_bad(bad.ravel())
        px, py = float(x.ravel()[i]), float(y.ravel()[i])
        reach = f"{abs(l1 - l2):g}..{l1 + l2:g} mm"
        where = _where(leg, t, i)
        raise UnreachableError(
            f"foot target ({px:.6g}, {py:.6g}) mm{' for ' + where if where else ''} is out of reach: "
            f"its distance from the hip is {math.hypot(px, py):.6g} mm, the leg reaches {reach}"
        )
    # theta1 = 2 atan((B - sqrt(disc)) / (A + C)), written with atan2 so A + C = 0 is no pole
    theta1 = 2.0 * np.arctan2(B - np.sqrt(disc), A + C)
    theta1 = np.where(theta1 > math.pi, theta1 - 2 * math.pi, theta1)
    theta1 = np.where(theta1 <= -math.pi, theta1 + 2 * math.pi, theta1)
    shank = np.arctan2(y - l1 * np.sin(theta1), x - l1 * np.cos(theta1))
    theta2 = shank - theta1
    theta2 = np.mod(theta2 + math.pi, 2 * math.pi) - math.pi
    return theta1, theta2


def fk(theta1: np.ndarray, theta2: np.ndarray, geom: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics: foot ``(x, y)`` in mm from joint angles in radians."""
    l1, l2 = geom.thigh_mm, geom.shank_mm
    s = theta1 + theta2
    return l1 * np.cos(theta1) + l2 * np.cos(s), l1 * np.sin(theta1) + l2 * np.sin(s)


def _check_branch(
    angle: np.ndarray, ratio: float, what: str, leg: str | None, t: np.ndarray | None
) -> None:
    """A crank map ``atan2(r sin q, 1 - r cos q)`` is monotonic (invertible on the rest branch)
    only while ``cos q > r``; beyond that the linkage passes its dead point."""
    if ratio >= 1.0:
        return
    bad = ~(np.cos(angle) > ratio)
    if bad.any():
        i = _first_bad(bad.ravel())
        where = _where(leg, t, i)
        raise UnreachableError(
            f"{what} swing {math.degrees(float(np.asarray(angle).ravel()[i])):.6g} deg"
            f"{' for ' + where if where else ''} passes the linkage's dead point "
            f"(|swing| < {math.degrees(math.acos(ratio)):.4g} deg)"
        )


def linkage_forward(
    theta1: np.ndarray,
    theta2: np.ndarray,
    link: Linkage,
    geom: LegGeometry,
    *,
    leg: str | None = None,
    t: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles to crank (motor) angles ``(theta_h, theta_k)``, radians (math.md §4).

    Raises :class:`UnreachableError` where a swing passes a crank's dead point,
    beyond which the map cannot be inverted on the rest branch.
    """
    a, b, a1, b1, c, l1 = link.a_mm, link.b_mm, link.a1_mm, link.b1_mm, link.c_mm, geom.thigh_mm
    beta = theta1 - math.radians(geom.rest_theta1_deg)
    gamma = theta2 - math.radians(geom.rest_theta2_deg)
    _check_branch(beta, a / b, "thigh", leg, t)
    _check_branch(gamma, c / l1, "shank", leg, t)
    theta_h = -np.arctan2(a * np.sin(beta), b - a * np.cos(beta))
    phi = np.arctan2(c * np.sin(gamma), l1 - c * np.cos(gamma))
    omega = -beta + phi
    _check_branch(omega, a1 / b1, "knee rocker", leg, t)
    theta_k = np.arctan2(a1 * np.sin(omega), b1 - a1 * np.cos(omega))
    return theta_h, theta_k


def _crank_slope(q: np.ndarray, r: float) -> np.ndarray:
    """d/dq of ``atan2(r sin q, 1 - r cos q)``: ``r (cos q - r) / (1 - 2 r cos q + r²)``."""
    c = np.cos(q)
    return r * (c - r) / (1.0 - 2.0 * r * c + r * r)


def crank_jacobian(theta1: np.ndarray, theta2: np.ndarray, link: Linkage,
                   geom: LegGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Partial derivatives of :func:`linkage_forward`: ``(dθh/dθ1, dθh/dθ2, dθk/dθ1, dθk/dθ2)`` (rad/rad).

    ``θh`` depends on ``θ1`` only (so ``dθh/dθ2 = 0``); ``θk`` on both through the rocker
    angle ``ω = -β + φ(γ)``.  Crank speeds are ``J·q̇`` and crank torques ``J⁻ᵀ·τ`` (virtual work).
    """
    a, b, a1, b1, c, l1 = link.a_mm, link.b_mm, link.a1_mm, link.b1_mm, link.c_mm, geom.thigh_mm
    beta = np.asarray(theta1, dtype=float) - math.radians(geom.rest_theta1_deg)
    gamma = np.asarray(theta2, dtype=float) - math.radians(geom.rest_theta2_deg)
    dh1 = -_crank_slope(beta, a / b)
    dphi = _crank_slope(gamma, c / l1)
    omega = -beta + np.arctan2(c * np.sin(gamma), l1 - c * np.cos(gamma))
    dk = _crank_slope(omega, a1 / b1)
    return dh1, np.zeros_like(dh1), -dk, dk * dphi


def _crank_inverse(
    theta: np.ndarray, ratio: float, what: str, leg: str | None, t: np.ndarray | None, shown_sign: float = 1.0
) -> np.ndarray:
    """Solve ``theta = atan2(r sin q, 1 - r cos q)`` for q on the branch through 0 (``ratio`` = 1/r)."""
    s = ratio * np.sin(theta)
    bad = ~(np.abs(s) <= 1.0)
    if bad.any():
        i = _first_bad(bad.ravel())
        where = _where(leg, t, i)
        limit = math.degrees(math.asin(min(1.0, 1.0 / ratio)))
        raise UnreachableError(
            f"{what} angle {shown_sign * math.degrees(float(np.asarray(theta).ravel()[i])):.6g} deg"
            f"{' for ' + where if where else ''} is outside the linkage's range (|angle| < {limit:.4g} deg)"
        )
    return np.arcsin(s) - theta


def linkage_inverse(
    theta_h: np.ndarray,
    theta_k: np.ndarray,
    link: Linkage,
    geom: LegGeometry,
    *,
    leg: str | None = None,
    t: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Crank angles back to joint angles ``(theta1, theta2)``, radians: the inverse of :func:`linkage_forward`."""
    theta_h = np.asarray(theta_h, dtype=float)
    theta_k = np.asarray(theta_k, dtype=float)
    beta = _crank_inverse(-theta_h, link.b_mm / link.a_mm, "thigh-motor", leg, t, shown_sign=-1.0)
    omega = _crank_inverse(theta_k, link.b1_mm / link.a1_mm, "shank-motor", leg, t)
    phi = omega + beta
    gamma = _crank_inverse(phi, geom.thigh_mm / link.c_mm, "shank lever", leg, t)
    return beta + math.radians(geom.rest_theta1_deg), gamma + math.radians(geom.rest_theta2_deg)


@dataclass(frozen=True)
class LegSolution:
    """Joint and motor angles of one leg over a set of samples, radians."""

    leg: str
    theta1: np.ndarray
    theta2: np.ndarray
    motor_hip: np.ndarray
    motor_knee: np.ndarray


def foot_to_leg_frame(leg: Leg, x: np.ndarray, geom: LegGeometry) -> np.ndarray:
    """Trajectory x (mm from the rest foot, along the direction of travel) to the leg's own frame.

    Mirrored legs see the trajectory with x negated about the rest foot.
    """
    x = np.asarray(x, dtype=float)
    return geom.rest_x + (-x if leg.mirror_x else x)


def leg_frame_to_foot(leg: Leg, xl: np.ndarray, geom: LegGeometry) -> np.ndarray:
    """Inverse of :func:`foot_to_leg_frame`."""
    d = np.asarray(xl, dtype=float) - geom.rest_x
    return -d if leg.mirror_x else d


def solve_leg(
    robot: Robot, leg: Leg, x: np.ndarray, y: np.ndarray, t: np.ndarray | None = None
) -> LegSolution:
    """IK and linkage for one leg; ``x`` is along the direction of travel, in the hip frame (mm).

    The trajectory's x = 0 is the rest pose's foot x (``leg.rest_x``, 0 for the paper's leg).
    """
    geom = robot.leg
    xl = foot_to_leg_frame(leg, x, geom)
    theta1, theta2 = ik(xl, y, geom, leg=leg.name, t=t)
    th, tk = linkage_forward(theta1, theta2, robot.linkage, geom, leg=leg.name, t=t)
    return LegSolution(leg.name, theta1, theta2, th, tk)


def motors_to_foot(
    robot: Robot, leg: Leg, theta_h: np.ndarray, theta_k: np.ndarray, t: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Crank angles (own frame, radians) back to the foot in the trajectory's frame (mm): linkage inverse then FK."""
    geom = robot.leg
    theta1, theta2 = linkage_inverse(theta_h, theta_k, robot.linkage, geom, leg=leg.name, t=t)
    xl, y = fk(theta1, theta2, geom)
    return leg_frame_to_foot(leg, xl, geom), y
