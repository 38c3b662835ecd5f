"""IK, FK and the linkage (math.md §3, §4): reference values, round trips, error messages."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from codegen.errors import UnreachableError
from codegen.motion.kinematics import fk, ik, linkage_forward, linkage_inverse, motors_to_foot, solve_leg
from codegen.motion.trajectory import H1_PAPER, make


def test_rest_pose_is_minus_120_and_60_degrees_at_0_minus_h1(robot):
    t1, t2 = ik(np.array([0.0]), np.array([-H1_PAPER]), robot.leg)
    assert math.degrees(t1[0]) == pytest.approx(-120.0, abs=1e-9)
    assert math.degrees(t2[0]) == pytest.approx(60.0, abs=1e-9)
    x, y = fk(np.radians([-120.0]), np.radians([60.0]), robot.leg)
    assert x[0] == pytest.approx(0.0, abs=1e-12) and y[0] == pytest.approx(-H1_PAPER, abs=1e-12)


def test_h1_is_200_root_3(robot):
    assert robot.leg.h1 == pytest.approx(200 * math.sqrt(3), abs=1e-12)


reachable = st.tuples(st.floats(5.0, 395.0), st.floats(-math.pi * 0.95, -math.pi * 0.05))


@settings(max_examples=300, deadline=None)
@given(reachable)
def test_fk_of_ik_is_the_point_to_1e_9_mm(robot, polar):
    r, ang = polar
    x, y = r * math.cos(ang), r * math.sin(ang)
    t1, t2 = ik(np.array([x]), np.array([y]), robot.leg)
    fx, fy = fk(t1, t2, robot.leg)
    assert abs(fx[0] - x) < 1e-9 and abs(fy[0] - y) < 1e-9


@settings(max_examples=300, deadline=None)
@given(st.floats(-30.0, 30.0), st.floats(-15.0, 15.0))
def test_linkage_inverse_of_forward_is_identity(robot, d1, d2):
    t1 = np.radians([-120.0 + d1])
    t2 = np.radians([60.0 + d2])
    th, tk = linkage_forward(t1, t2, robot.linkage, robot.leg)
    b1, b2 = linkage_inverse(th, tk, robot.linkage, robot.leg)
    assert abs(b1[0] - t1[0]) < 1e-12 and abs(b2[0] - t2[0]) < 1e-12


def test_linkage_is_zero_at_rest(robot):
    th, tk = linkage_forward(np.radians([-120.0]), np.radians([60.0]), robot.linkage, robot.leg)
    assert abs(th[0]) < 1e-15 and abs(tk[0]) < 1e-15


def test_thigh_crank_matches_its_triangle(robot):
    """Second derivation: the crank tip (a cos b, a sin b) seen from the pivot at distance b."""
    beta = np.radians(np.linspace(-25, 25, 11))
    th, _ = linkage_forward(beta - 2 * math.pi / 3, np.full_like(beta, math.pi / 3), robot.linkage, robot.leg)
    a, b = robot.linkage.a_mm, robot.linkage.b_mm
    tip = np.stack([a * np.cos(beta) - b, a * np.sin(beta)])
    expected = -np.arctan2(tip[1], -tip[0])
    assert np.allclose(th, expected, atol=1e-12)


def test_paper_quintic_motor_ranges_for_the_left_hind_leg(robot, paper_params):
    t = np.linspace(0, 1, 20001)
    s = make("quintic", paper_params).sample(t)
    sol = solve_leg(robot, robot.leg_by_name("LH"), s.x, s.y, t)
    h, k = np.degrees(sol.motor_hip), np.degrees(sol.motor_knee)
    assert h.min() == pytest.approx(-20.4, abs=0.05) and h.max() == pytest.approx(12.7, abs=0.05)
    assert k.min() == pytest.approx(-10.7, abs=0.05) and k.max() == pytest.approx(10.2, abs=0.05)


@pytest.mark.parametrize("leg", ["LF", "RF", "LH", "RH"])
def test_motors_back_to_foot_retrace_the_trajectory(robot, paper_params, leg):
    t = np.linspace(0, 1, 1001)
    s = make("quintic", paper_params).sample(t)
    L = robot.leg_by_name(leg)
    sol = solve_leg(robot, L, s.x, s.y, t)
    x, y = motors_to_foot(robot, L, sol.motor_hip, sol.motor_knee)
    assert np.abs(x - s.x).max() < 1e-9 and np.abs(y - s.y).max() < 1e-9


def test_mirrored_leg_sees_x_negated(robot, paper_params):
    t = np.linspace(0, 1, 11)
    s = make("quintic", paper_params).sample(t)
    front = solve_leg(robot, robot.leg_by_name("LF"), s.x, s.y, t)
    hind = solve_leg(robot, robot.leg_by_name("LH"), -s.x, s.y, t)
    assert np.allclose(front.theta1, hind.theta1) and np.allclose(front.motor_knee, hind.motor_knee)


def test_unreachable_point_names_leg_time_and_point(robot):
    with pytest.raises(UnreachableError, match=r"\(0, -450\) mm for leg LH, t=0.25 s is out of reach"):
        solve_leg(robot, robot.leg_by_name("LH"), np.array([0.0, 0.0]), np.array([-300.0, -450.0]), np.array([0.0, 0.25]))


def test_point_beyond_the_linkage_range_is_refused(robot):
    # the thigh crank reaches |theta_h| < asin(a/b) = 42.5 deg
    with pytest.raises(UnreachableError, match=r"thigh-motor angle -50 deg for leg LH, t=1.5 s is outside the linkage's range \(\|angle\| < 42.5"):
        linkage_inverse(np.radians([-50.0]), np.array([0.0]), robot.linkage, robot.leg, leg="LH", t=np.array([1.5]))
    with pytest.raises(UnreachableError, match="shank-motor angle 31 deg"):
        linkage_inverse(np.array([0.0]), np.radians([31.0]), robot.linkage, robot.leg)


def test_ik_never_returns_nan_for_unreachable(robot):
    with pytest.raises(UnreachableError):
        ik(np.array([np.nan]), np.array([-300.0]), robot.leg)


def test_swing_past_the_crank_dead_point_is_refused(robot):
    # the thigh crank is invertible only while cos(beta) > a/b, |beta| < 47.5 deg
    with pytest.raises(UnreachableError, match=r"thigh swing 50 deg for leg LF, t=0.5 s passes the linkage's dead point \(\|swing\| < 47.49 deg\)"):
        linkage_forward(np.radians([-70.0]), np.radians([60.0]), robot.linkage, robot.leg, leg="LF", t=np.array([0.5]))


@settings(max_examples=300, deadline=None)
@given(st.floats(-80.0, 80.0), st.floats(-H1_PAPER - 20.0, -H1_PAPER + 120.0))
def test_ik_is_the_papers_minus_root_branch_written_literally(robot, x, y):
    """Independent of the implementation's atan2 form: math.md §3 as printed, with atan and asin."""
    l1, l2 = robot.leg.thigh_mm, robot.leg.shank_mm
    A, B, C = 2 * l1 * x, 2 * l1 * y, x * x + y * y + l1 * l1 - l2 * l2
    disc = A * A + B * B - C * C
    assume(disc > 1e-6 * (A * A + B * B) and abs(A + C) > 1e-6)
    t1 = 2 * math.atan((B - math.sqrt(disc)) / (A + C))
    t2 = math.asin((y - l1 * math.sin(t1)) / l2) - t1
    got1, got2 = ik(np.array([x]), np.array([y]), robot.leg)
    # same angle modulo a full turn (the implementation wraps into (-pi, pi])
    assert abs(math.remainder(got1[0] - t1, 2 * math.pi)) < 1e-9
    assert abs(math.remainder(got2[0] - t2, 2 * math.pi)) < 1e-9
