"""Pulse tables (codegen.program.pulses): rounding, closure, CSV, rates and every violation kind."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from codegen.motion import kinematics
from codegen.errors import ParameterError, ViolationError
from codegen.motion.gait import gait_track, get_gait
from codegen.program.pulses import (
    FLOAT_EXACT_LIMIT, PulseTable, angles_to_pulses, axis_peaks, build_pulse_table, check_table,
    positions_at, pulses_to_angles, raise_on_violations, rest_pulses, segment_accels, segment_rates,
    soft_limits_pulses,
)
from codegen.model.robot import default_robot, robot_from_dict
from codegen.motion.trajectory import TrajectoryParams, make

TROT = get_gait("trot")
KINDS = ("quintic", "cycloid", "cubic")


def table_for(robot, kind="quintic", dt=0.01, **params):
    return build_pulse_table(robot, make(kind, TrajectoryParams(h1=robot.leg.h1, **params)), TROT, dt)


@pytest.fixture(scope="module")
def quintic_table(robot):
    return table_for(robot)


# ----------------------------------------------------------------------------- angles <-> pulses


def test_angles_to_pulses_follows_the_formula_per_motor():
    robot = robot_from_dict({"legs": {"LF": {"hip": {"zero_offset_deg": 3.0, "direction": -1}}},
                             "motors": {"pulses_per_rev": 4000, "gear": 7.5}})
    angles = np.full((1, 8), 0.1)
    p = angles_to_pulses(robot, angles)[0]
    for col, m in enumerate(robot.motors):
        expected = round(m.direction * (0.1 - math.radians(m.zero_offset_deg)) * 4000 * 7.5 / (2 * math.pi))
        assert p[col] == expected


def test_angles_to_pulses_returns_int64():
    assert angles_to_pulses(default_robot(), np.zeros((3, 8))).dtype == np.int64


@given(hnp.arrays(np.float64, (5, 8), elements=st.floats(-1.0, 1.0)))
def test_pulses_to_angles_inverts_within_half_a_pulse(angles):
    robot = default_robot()
    back = pulses_to_angles(robot, angles_to_pulses(robot, angles))
    half = np.array([0.5 / m.pulses_per_radian for m in robot.motors])
    assert (np.abs(back - angles) <= half * (1 + 1e-9)).all()


@given(hnp.arrays(np.int64, (4, 8), elements=st.integers(-(2**23), 2**23)))
def test_pulses_survive_angles_and_back_exactly(p):
    robot = robot_from_dict({"legs": {"RH": {"knee": {"zero_offset_deg": -12.5}}}})
    assert np.array_equal(angles_to_pulses(robot, pulses_to_angles(robot, p)), p)


def test_angles_need_one_column_per_motor():
    with pytest.raises(ParameterError, match="8 columns"):
        angles_to_pulses(default_robot(), np.zeros((2, 7)))


def test_rest_pose_is_pulse_zero_without_zero_offsets(robot):
    assert rest_pulses(robot).tolist() == [0] * 8


def test_rest_pose_follows_the_zero_offset():
    robot = robot_from_dict({"legs": {"LH": {"hip": {"zero_offset_deg": 1.0}}}})
    col = [m.name for m in robot.motors].index("LH.hip")
    assert rest_pulses(robot)[col] == round(-math.radians(1.0) * robot.motors[col].pulses_per_radian)


# ----------------------------------------------------------------------------- building


def test_table_rows_are_one_cycle_plus_the_closing_row(quintic_table):
    assert quintic_table.rows == 101
    assert quintic_table.ticks.tolist() == list(range(0, 1001, 10))
    assert quintic_table.dt_ticks == 10


def test_table_columns_are_ordered_by_axis_number():
    robot = robot_from_dict({"legs": {"LF": {"hip": {"axis": 7}}, "RH": {"knee": {"axis": 0}}}})
    t = table_for(robot)
    assert list(t.axes) == sorted(t.axes)
    assert t.motors[0] == "RH.knee" and t.motors[-1] == "LF.hip"


def test_table_matches_the_gait_motor_angles_rounded(robot, quintic_table):
    track = gait_track(robot, make("quintic", TrajectoryParams(h1=robot.leg.h1)), TROT, quintic_table.times)
    expected = np.rint(track.motor_angles(robot) * np.array([m.direction * m.pulses_per_radian for m in robot.motors]))
    assert np.array_equal(quintic_table.positions, expected.astype(np.int64))


@pytest.mark.parametrize("dt", [0.0015, 0.0105, 1e-4])
def test_dt_that_is_not_whole_servo_periods_is_refused(robot, dt):
    with pytest.raises(ParameterError, match=r"dt=.*whole number of servo periods \(servo period 0\.001 s\)"):
        table_for(robot, dt=dt)


def test_dt_that_does_not_divide_the_period_is_refused(robot):
    with pytest.raises(ParameterError, match="period=1.0 s must be a whole number of samples"):
        table_for(robot, dt=0.003)


def test_dt_follows_the_robot_servo_period():
    robot = robot_from_dict({"controller": {"servo_period_s": 0.002}})
    t = table_for(robot, dt=0.01)
    assert t.dt_ticks == 5 and t.cycle_ticks == 500


@pytest.mark.parametrize("kind", KINDS)
def test_closure_is_exact_over_1000_cycles(robot, kind):
    """Absolute rounding of periodic angles: every cycle of 1000 lands on the same integers."""
    traj = make(kind, TrajectoryParams(h1=robot.leg.h1))
    table = build_pulse_table(robot, traj, TROT, 0.01)
    n = table.rows - 1
    t = np.arange(1000 * n + 1) * 0.01  # plain float times, no phase reduction on our side
    played = positions_at(robot, traj, TROT, t)
    assert np.array_equal(played[:-1], np.tile(table.positions[:-1], (1000, 1)))
    assert np.array_equal(played[-1], table.positions[0])


@pytest.mark.parametrize("kind", KINDS)
def test_closing_row_equals_the_first(robot, kind):
    t = table_for(robot, kind)
    assert np.array_equal(t.positions[-1], t.positions[0])


# ----------------------------------------------------------------------------- quantisation bound


@pytest.mark.parametrize("kind", KINDS)
def test_pulses_retrace_the_foot_path_within_the_quantisation_bound(robot, kind):
    """pulses -> crank angles -> linkage inverse -> FK lies within the bound derived from half a pulse.

    Each crank angle is within δ = 0.5 / pulses_per_radian of its exact value, so the
    foot is within |∂x/∂θh|·δ + |∂x/∂θk|·δ in x (likewise y), the Jacobian of
    linkage inverse + FK taken at the sample (second-order terms ~L·δ² ≈ 2e-7 mm are
    covered by the 1 % and 1e-9 mm slack).  For the paper's gaits the bound is at
    most 0.032 mm in x and 0.016 mm in y.
    """
    traj = make(kind, TrajectoryParams(h1=robot.leg.h1))
    table = build_pulse_table(robot, traj, TROT, 0.001)
    angles = pulses_to_angles(robot, table.positions)
    track = gait_track(robot, traj, TROT, table.times)
    names = [m.name for m in robot.motors]
    h = 1e-6
    for leg in robot.legs:
        ch, ck = names.index(f"{leg.name}.hip"), names.index(f"{leg.name}.knee")
        th, tk = angles[:, ch], angles[:, ck]
        delta_h = 0.5 / robot.motors[ch].pulses_per_radian
        delta_k = 0.5 / robot.motors[ck].pulses_per_radian
        x, y = kinematics.motors_to_foot(robot, leg, th, tk)
        jac = []
        for dh, dk in ((h, 0.0), (0.0, h)):
            xp, yp = kinematics.motors_to_foot(robot, leg, th + dh, tk + dk)
            xm, ym = kinematics.motors_to_foot(robot, leg, th - dh, tk - dk)
            jac.append(((xp - xm) / (2 * h), (yp - ym) / (2 * h)))
        bound_x = np.abs(jac[0][0]) * delta_h + np.abs(jac[1][0]) * delta_k
        bound_y = np.abs(jac[0][1]) * delta_h + np.abs(jac[1][1]) * delta_k
        foot = track.feet[leg.name]
        assert (np.abs(x - foot.x) <= bound_x * 1.01 + 1e-9).all()
        assert (np.abs(y - foot.y) <= bound_y * 1.01 + 1e-9).all()
        assert bound_x.max() < 0.04 and bound_y.max() < 0.02


# ----------------------------------------------------------------------------- CSV


def test_csv_header_names_axis_numbers():
    robot = robot_from_dict({"legs": {"LF": {"hip": {"axis": 12}}}})
    header = table_for(robot).to_csv().split("\n")[0]
    assert header == "tick,axis1,axis2,axis3,axis4,axis5,axis6,axis7,axis12"


def test_csv_round_trips(quintic_table):
    back = PulseTable.from_csv(quintic_table.to_csv())
    assert np.array_equal(back.positions, quintic_table.positions)
    assert np.array_equal(back.ticks, quintic_table.ticks)
    assert back.axes == quintic_table.axes and back.dt_ticks == quintic_table.dt_ticks


def test_csv_accepts_crlf(quintic_table):
    back = PulseTable.from_csv(quintic_table.to_csv().replace("\n", "\r\n"))
    assert back.sha256 == quintic_table.sha256


def test_sha256_is_of_the_csv_bytes(quintic_table):
    import hashlib

    assert quintic_table.sha256 == hashlib.sha256(quintic_table.to_csv().encode()).hexdigest()


@pytest.mark.parametrize(
    "text, line",
    [
        ("tick,axis0\n0,1\n10,x\n", 3),
        ("tick,axis0\n0,1\n10\n", 3),
        ("time,axis0\n0,1\n10,1\n", 1),
        ("tick,motor\n0,1\n10,1\n", 1),
        ("tick,axis0\n0,1\n10,1\n15,1\n", 4),
        ("tick,axis0\n5,1\n15,1\n", 2),
        ("", 1),
    ],
)
def test_malformed_csv_is_refused_with_its_line_number(text, line):
    with pytest.raises(ParameterError, match=f"line {line}:"):
        PulseTable.from_csv(text)


@settings(max_examples=30)
@given(hnp.arrays(np.int64, st.tuples(st.integers(2, 6), st.integers(1, 4)), elements=st.integers(-(2**31), 2**31)),
       st.integers(1, 20))
def test_any_table_round_trips_through_csv(positions, dt_ticks):
    n, k = positions.shape
    t = PulseTable(np.arange(n, dtype=np.int64) * dt_ticks, positions, dt_ticks, 0.001,
                   tuple(f"m{i}" for i in range(k)), tuple(range(k)))
    back = PulseTable.from_csv(t.to_csv())
    assert np.array_equal(back.positions, positions) and back.dt_ticks == dt_ticks


def test_select_keeps_the_named_axes_in_order(quintic_table):
    sub = quintic_table.select((5, 4))
    assert sub.axes == (5, 4) and sub.motors == ("LH.knee", "LH.hip")
    assert np.array_equal(sub.positions[:, 0], quintic_table.positions[:, 5])


# ----------------------------------------------------------------------------- rates and accelerations


def test_segment_rates_are_pulse_differences_over_dt(quintic_table):
    r = segment_rates(quintic_table)
    assert r.shape == (100, 8)
    assert r[3, 4] == (quintic_table.positions[4, 4] - quintic_table.positions[3, 4]) / 0.01


def test_segment_accels_include_the_wraparound_seam(quintic_table):
    r = segment_rates(quintic_table)
    a = segment_accels(quintic_table)
    assert a.shape == r.shape
    assert np.allclose(a[-1], (r[0] - r[-1]) / 0.01)
    assert np.allclose(a[10], (r[11] - r[10]) / 0.01)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_default_limits_pass_every_trajectory_with_margin(robot, kind, dt):
    """The assumed max_accel (4e6 pulses/s²) leaves room even for 1 ms rounding jitter (2/dt² = 2e6)."""
    t = table_for(robot, kind, dt=dt)
    assert check_table(robot, t, cycles=10) == []
    for p in axis_peaks(robot, t):
        assert p.peak_rate < 0.5 * p.max_pulse_hz
        assert p.peak_accel <= (0.3 if dt == 0.01 else 0.75) * p.max_accel


# ----------------------------------------------------------------------------- violations


def only(violations, kind):
    found = [v for v in violations if v.kind == kind]
    assert found, f"no {kind} violation in {violations}"
    return found


def test_closure_violation_names_axis_motor_time_and_values(robot, quintic_table):
    pos = quintic_table.positions.copy()
    pos[-1, 4] += 3
    bad = dataclasses.replace(quintic_table, positions=pos)
    (v,) = only(check_table(robot, bad), "closure")
    assert (v.axis, v.motor, v.time_s, v.value, v.limit) == (4, "LH.hip", 1.0, pos[-1, 4], pos[0, 4])
    assert v.message.startswith("closure: axis 4 (LH.hip) at t=1 s:")


def test_unclosed_table_replayed_is_checked_across_the_seam(robot, quintic_table):
    """Played twice, the move from an unclosed last row to row 1 is a segment too (it starts at t = T)."""
    pos = quintic_table.positions.copy()
    s1, s0 = pos[1, 0] - pos[0, 0], pos[0, 0] - pos[-2, 0]
    pos[-1, 0] -= 20000 * (1 if s1 + s0 >= 0 else -1)  # makes the seam the steepest segment
    bad = dataclasses.replace(quintic_table, positions=pos)
    (once,) = [v for v in check_table(robot, bad, cycles=1) if v.kind == "pulse_rate"]
    (twice,) = [v for v in check_table(robot, bad, cycles=2) if v.kind == "pulse_rate"]
    assert once.time_s == pytest.approx(0.99)
    assert twice.time_s == 1.0 and twice.value == (pos[1, 0] - pos[-1, 0]) / 0.01


def test_pulse_rate_violation_against_max_pulse_hz():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 20000.0}})
    (v, *_) = only(check_table(robot, table_for(robot)), "pulse_rate")
    assert v.limit == 20000.0 and abs(v.value) > 20000.0
    assert "exceeds max_pulse_hz 20000" in v.message and f"axis {v.axis} ({v.motor})" in v.message


def test_accel_violation_against_max_accel():
    robot = robot_from_dict({"motors": {"max_accel": 100000.0}})
    vs = only(check_table(robot, table_for(robot)), "accel")
    assert {v.limit for v in vs} == {100000.0}
    assert "pulses/s^2 exceeds max_accel 100000" in vs[0].message


def test_soft_limit_violation_against_crank_limits():
    robot = robot_from_dict({"motors": {"soft_min_deg": -5.0, "soft_max_deg": 5.0}})
    vs = only(check_table(robot, table_for(robot)), "soft_limit")
    for v in vs:
        assert abs(v.limit) == pytest.approx(math.radians(5.0) * robot.motors[0].pulses_per_radian)
        assert abs(v.value) > abs(v.limit)
    assert "crank -5..5 deg" in vs[0].message


def test_soft_limits_follow_direction_and_zero_offset():
    robot = robot_from_dict({"legs": {"RF": {"hip": {"zero_offset_deg": 10.0}}},
                             "motors": {"soft_min_deg": -20.0, "soft_max_deg": 30.0}})
    m = next(m for m in robot.motors if m.name == "RF.hip")  # direction -1
    lo, hi = soft_limits_pulses(m)
    k = m.pulses_per_radian
    assert lo == pytest.approx(-math.radians(20.0) * k) and hi == pytest.approx(math.radians(30.0) * k)


def test_float_range_violation_at_two_to_the_24():
    robot = robot_from_dict({"motors": {"pulses_per_rev": 100_000_000, "max_pulse_hz": 1e9, "max_accel": 1e13}})
    vs = only(check_table(robot, table_for(robot)), "float_range")
    assert all(abs(v.value) >= FLOAT_EXACT_LIMIT and v.limit == FLOAT_EXACT_LIMIT for v in vs)
    assert "is not exact in a 32-bit float TABLE (|p| must be < 16777216)" in vs[0].message


def test_one_violation_per_kind_and_axis_at_its_worst_sample():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 1000.0}})
    t = table_for(robot)
    vs = check_table(robot, t)
    assert len(vs) == 8 and len({v.axis for v in vs}) == 8
    rates = segment_rates(t)
    for v in vs:
        col = t.axes.index(v.axis)
        assert abs(v.value) == np.abs(rates[:, col]).max()


def test_raise_on_violations_gives_the_first_message_in_one_line():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 1000.0}})
    vs = check_table(robot, table_for(robot))
    with pytest.raises(ViolationError) as exc:
        raise_on_violations(vs)
    text = str(exc.value)
    assert text.startswith(vs[0].message) and "and 7 more" in text and "\n" not in text


def test_no_violation_raises_nothing(robot):
    vs = check_table(robot, table_for(robot))
    assert vs == []  # the default robot's paper gait is within every limit ...
    assert raise_on_violations(vs) is None  # ... and no violation is no error


def test_rounding_ties_go_to_even_exactly_like_pythons_round(robot):
    """math.md says round(); numpy's rint is the same rule (half to even), bit for bit, on exact ties too."""
    k = robot.motors[0].pulses_per_radian

    def exact_angle(v):  # an angle whose scaled value is exactly v (a true tie), found within a few ulps
        a = v / k
        for _ in range(8):
            if a * k == v:
                return a
            a = np.nextafter(a, np.inf if a * k < v else -np.inf)
        raise AssertionError(v)

    raw = [-2.5, -1.5, 1.5, 2.5, 100.5, -99.5, 3.5, -4.5]  # exact ties reachable with this scale
    angles = np.array([[exact_angle(v)] * 8 for v in raw])
    p = angles_to_pulses(robot, angles)
    expected = [[round(m.direction * v) for m in robot.motors] for v in raw]
    assert p.tolist() == expected
    assert p[:, 0].tolist() == [-2, -2, 2, 2, 100, -100, 4, -4]


@given(hnp.arrays(np.float64, (6, 8), elements=st.floats(-0.7, 0.7)))
def test_direction_minus_one_gives_exactly_the_negated_pulses(angles):
    """Half-to-even is odd-symmetric, so mirrored motors are exact negatives (round-half-up would not be)."""
    plus = robot_from_dict({"legs": {n: {"hip": {"direction": 1}, "knee": {"direction": 1}}
                                     for n in ("LF", "RF", "LH", "RH")}})
    minus = robot_from_dict({"legs": {n: {"hip": {"direction": -1}, "knee": {"direction": -1}}
                                      for n in ("LF", "RF", "LH", "RH")}})
    assert np.array_equal(angles_to_pulses(minus, angles), -angles_to_pulses(plus, angles))


def test_start_and_stop_from_standstill_are_accelerations_too(robot):
    """The programs WAIT IDLE on row 0 and after the last row: the first segment starts from rest.

    A trot with duty 0.4 starts RF and LH mid-swing; at 2 ms rows that is a 1.1e7 pulses/s²
    step, far over max_accel, while every row boundary inside the cycle stays below 1e6.
    """
    t = table_for(robot, duty=0.4, dt=0.002)
    assert np.abs(segment_accels(t)).max() <= robot.motors[0].max_accel  # what the old check saw
    rates = segment_rates(t)
    vs = only(check_table(robot, t, cycles=10), "accel")
    start = next(v for v in vs if "starting the gait from standstill" in v.message)
    col = t.axes.index(start.axis)
    assert start.time_s == 0.0 and start.value == rates[0, col] / 0.002
    stop = [v for v in vs if "stopping the gait" in v.message]
    assert stop and all(v.value == -rates[-1, t.axes.index(v.axis)] / 0.002 for v in stop)
    peaks = {p.axis: p for p in axis_peaks(robot, t)}
    assert peaks[start.axis].peak_accel == abs(start.value)


def test_played_accels_add_the_start_and_the_stop_to_the_row_boundaries(quintic_table):
    from codegen.program.pulses import played_accels

    acc, at = played_accels(quintic_table)
    r = segment_rates(quintic_table)
    assert acc.shape == (quintic_table.rows + 1, 8) and at.shape == (quintic_table.rows + 1,)
    assert np.array_equal(acc[0], r[0] / 0.01) and np.array_equal(acc[-1], -r[-1] / 0.01)
    assert np.array_equal(acc[1:-1], segment_accels(quintic_table))
    assert at[0] == 0.0 and at[-1] == at[-2] == 1.0


def test_trot_columns_are_the_left_legs_half_a_cycle_later_with_the_sign_flipped(quintic_table):
    """Independent of the solver: RF is LF shifted by T/2 (trot offsets) with direction -1, RH likewise LH."""
    p = quintic_table.positions[:-1]  # one cycle, 100 rows
    col = {m: i for i, m in enumerate(quintic_table.motors)}
    half = p.shape[0] // 2
    for left, right in (("LF", "RF"), ("LH", "RH")):
        for joint in ("hip", "knee"):
            lcol, rcol = p[:, col[f"{left}.{joint}"]], p[:, col[f"{right}.{joint}"]]
            assert np.array_equal(rcol, -np.roll(lcol, -half)), (left, right, joint)


def test_a_table_too_long_to_hold_is_refused_before_it_is_built(robot):
    """--period 1e7 used to be killed by the OOM killer; now it is a named refusal."""
    from codegen.program.pulses import MAX_ROWS, cycle_rows

    with pytest.raises(ParameterError, match=rf"period=10000000.0 s at dt=0.01 s needs 1000000000 table rows; "
                                             rf"at most {MAX_ROWS} are allowed"):
        cycle_rows(1e7, 10, 0.001)
    assert cycle_rows(1000.0, 1, 0.001) == MAX_ROWS
