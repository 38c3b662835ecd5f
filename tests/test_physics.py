"""The MuJoCo physics check: model geometry, the commands it is driven with, and physical sanity.

Walks are short (2 simulated seconds) so the whole file runs in a few seconds.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codegen.analysis import physics as phys
from codegen.errors import ParameterError
from codegen.motion.gait import get_gait
from codegen.motion.kinematics import fk, linkage_inverse
from codegen.program.pulses import pulses_to_angles
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams

ROBOT = default_robot()
PARAMS = TrajectoryParams(h1=ROBOT.leg.h1)
TROT = get_gait("trot")
KINDS = ("quintic", "cycloid", "cubic")
SHORT_S = 2.0


@functools.lru_cache(maxsize=None)
def _model() -> mujoco.MjModel:
    return phys.build_model(ROBOT)


@functools.lru_cache(maxsize=None)
def _walks(friction: float) -> tuple[phys.PhysicsResult, ...]:
    return tuple(phys.run_physics_many(ROBOT, list(KINDS), PARAMS, TROT, SHORT_S, friction))


@functools.lru_cache(maxsize=None)
def _plan(kind: str) -> phys.WalkPlan:
    return phys.plan_walk(ROBOT, kind, PARAMS, TROT, SHORT_S)


def _decode_rows(pulses: np.ndarray) -> np.ndarray:
    """The test's own decoding of pulse rows (n, 8 by axis) into joint angles (n, 8 in joint_names order)."""
    cranks = pulses_to_angles(ROBOT, pulses)
    col = {m.name: i for i, m in enumerate(ROBOT.motors)}
    out = []
    for leg in ROBOT.legs:
        t1, t2 = linkage_inverse(cranks[:, col[f"{leg.name}.hip"]], cranks[:, col[f"{leg.name}.knee"]],
                                 ROBOT.linkage, ROBOT.leg)
        out += [t1, t2]
    return np.column_stack(out)


# ----------------------------------------------------------------------------- model geometry


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-math.pi, math.pi), min_size=8, max_size=8))
def test_mjcf_foot_relative_to_hip_equals_kinematics_fk_for_every_leg(angles):
    model = _model()
    data = mujoco.MjData(model)
    data.qpos[:] = phys.initial_qpos(ROBOT, model, np.array(angles))
    mujoco.mj_kinematics(model, data)
    for i, leg in enumerate(ROBOT.legs):
        x, y = fk(angles[2 * i], angles[2 * i + 1], ROBOT.leg)
        s = -1.0 if leg.mirror_x else 1.0
        rel = (data.site(f"{leg.name}.foot").xpos - data.body(f"{leg.name}.thigh").xpos) / phys.MM
        np.testing.assert_allclose(rel, [s * x, 0.0, y], atol=1e-9)


def test_hips_sit_at_the_physics_spacing_and_width():
    data = mujoco.MjData(_model())
    data.qpos[:] = phys.initial_qpos(ROBOT, _model(), np.zeros(8))
    mujoco.mj_kinematics(_model(), data)
    body = data.body("body").xpos
    ph = ROBOT.physics
    got = {leg.name: (data.body(f"{leg.name}.thigh").xpos - body) / phys.MM for leg in ROBOT.legs}
    np.testing.assert_allclose(got["LF"], [ph.hip_spacing_mm / 2, ph.hip_width_mm / 2, 0], atol=1e-9)
    np.testing.assert_allclose(got["RH"], [-ph.hip_spacing_mm / 2, -ph.hip_width_mm / 2, 0], atol=1e-9)


def test_model_mass_is_the_robots_total_mass():
    assert float(_model().body_subtreemass[1]) == pytest.approx(ROBOT.body.mass_kg, abs=1e-3)


def test_friction_sets_the_floor_and_foot_coefficients():
    m = phys.build_model(ROBOT, friction=0.3)
    assert m.geom("floor").friction[0] == pytest.approx(0.3)
    assert m.geom("LF.foot").friction[0] == pytest.approx(0.3)


def test_legs_heavier_than_the_robot_are_refused():
    light = replace(ROBOT, body=replace(ROBOT.body, mass_kg=5.0))
    with pytest.raises(ParameterError, match="body.mass_kg"):
        phys.build_mjcf(light)


def test_timestep_that_does_not_divide_the_servo_period_is_refused():
    odd = replace(ROBOT, physics=replace(ROBOT.physics, timestep_s=0.0007))
    with pytest.raises(ParameterError, match="timestep_s"):
        phys.run_physics(odd, "quintic", PARAMS, TROT, 0.1, options=phys.PhysicsOptions(timestep_s=None))


def test_each_servo_command_is_held_for_every_physics_step_of_its_tick():
    model = _model()
    rest = np.radians([ROBOT.leg.rest_theta1_deg, ROBOT.leg.rest_theta2_deg] * 4)
    lay = phys.sensor_layout(ROBOT, model)
    controls = np.tile(rest, (3, 1))
    controls[1, 0] += 0.05  # LF.hip command moves for one tick only
    one = phys.simulate(model, phys.initial_qpos(ROBOT, model, rest), controls, steps_per_tick=2)
    held = phys.simulate(model, phys.initial_qpos(ROBOT, model, rest), np.repeat(controls, 2, axis=0))
    assert one.shape[0] == 6 and np.array_equal(one[:, lay.joint_q[0]], held[:, lay.joint_q[0]])


def test_walk_longer_than_the_limit_is_refused():
    with pytest.raises(ParameterError, match="seconds must be > 0 and <= 120"):
        phys.plan_walk(ROBOT, "quintic", PARAMS, TROT, phys.MAX_SECONDS + 1)


def test_negative_friction_is_refused():
    with pytest.raises(ParameterError, match="friction must be >= 0"):
        phys.run_physics(ROBOT, "quintic", PARAMS, TROT, 0.1, friction=-0.1)


# ----------------------------------------------------------------------------- commands


@pytest.mark.parametrize("kind", KINDS)
def test_commands_equal_the_decoded_pulse_table_exactly_at_table_rows(kind):
    plan = _plan(kind)
    table = plan.table
    walk = plan.commands[plan.settle_ticks:]
    rows = table.ticks[:-1]
    assert np.array_equal(walk[rows], _decode_rows(table.positions[:-1].astype(float)))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, int(SHORT_S / ROBOT.controller.servo_period_s) - 1))
def test_commands_between_rows_are_the_linear_interpolation_of_the_pulses(tick):
    plan = _plan("quintic")
    table = plan.table
    local = tick % table.cycle_ticks
    k, j = divmod(local, table.dt_ticks)
    f = j / table.dt_ticks
    p = table.positions[k] * (1.0 - f) + table.positions[k + 1] * f
    want = _decode_rows(p[None, :].astype(float))[0]
    np.testing.assert_allclose(plan.commands[plan.settle_ticks + tick], want, rtol=0, atol=1e-12)


def test_settle_time_holds_the_first_table_row():
    plan = _plan("cycloid")
    first = _decode_rows(plan.table.positions[:1].astype(float))[0]
    assert np.array_equal(plan.commands[:plan.settle_ticks], np.tile(first, (plan.settle_ticks, 1)))


def test_commands_repeat_every_cycle():
    plan = _plan("cubic")
    cycle = plan.table.cycle_ticks
    walk = plan.commands[plan.settle_ticks:]
    assert np.array_equal(walk[:cycle], walk[cycle:2 * cycle])


def test_command_velocity_is_the_interpolated_rate_over_each_servo_tick():
    plan = _plan("quintic")
    s, sp = plan.settle_ticks, ROBOT.controller.servo_period_s
    np.testing.assert_allclose(plan.velocities[s:-1], np.diff(plan.commands[s:], axis=0) / sp, rtol=0, atol=1e-9)
    assert not plan.velocities[:s].any()


def test_actuator_control_feeds_the_speed_forward_through_kv_over_kp():
    q, v = np.array([[0.1, -0.2]]), np.array([[2.0, -1.0]])
    ph = ROBOT.physics
    np.testing.assert_allclose(phys.actuator_controls(ROBOT, q, v), q + ph.kv / ph.kp * v)


# ----------------------------------------------------------------------------- physical sanity


def test_robot_commanded_to_rest_stands_without_drifting():
    model = _model()
    lay = phys.sensor_layout(ROBOT, model)
    rest = np.radians([ROBOT.leg.rest_theta1_deg, ROBOT.leg.rest_theta2_deg] * 4)
    controls = np.tile(rest, (1500, 1))
    sd = phys.simulate(model, phys.initial_qpos(ROBOT, model, rest), controls)
    pos = sd[:, lay.body_pos:lay.body_pos + 3] / phys.MM
    settled = pos[300:]
    assert np.abs(pos[-1, :2] - pos[0, :2]).max() < 2.0  # mm of x/y drift in 1.5 s
    assert np.ptp(settled[:, 2]) < 0.5  # mm of height change once settled
    assert abs(settled[-1, 2] - (ROBOT.leg.h1 + ROBOT.physics.foot_radius_mm)) < 5.0


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_high_friction_walk_moves_forward_within_band_of_no_slip(i):
    r = _walks(1.0)[i]
    # band: 60 %..130 % of S/(duty*T)*t.  Placed under the centre of mass (issue 19) the trot no longer
    # tips onto its swing feet; a swing foot still grazes the floor at lift-off, and the quintic's backswing
    # then pushes the body ahead of the no-slip line (about +20 % over 2 s).
    assert 0.6 * r.predicted_no_slip_mm < r.displacement_mm < 1.3 * r.predicted_no_slip_mm


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_high_friction_walk_stays_upright(i):
    r = _walks(1.0)[i]
    assert not r.fell and r.roll_range_deg < 15 and r.pitch_range_deg < 15 and r.body_height_range_mm < 20


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_slip_grows_when_friction_drops_from_1_to_0_2(i):
    assert _walks(0.2)[i].mean_slip_mm_per_step > 1.3 * _walks(1.0)[i].mean_slip_mm_per_step


def test_every_complete_stance_of_every_foot_is_one_step():
    r = _walks(1.0)[0]
    # trot, T = 1 s, 2 s walk: each leg has two stances wholly inside the walk
    want = [(leg, start) for leg in ("LF", "RH") for start in (0.5, 1.5)]
    want += [(leg, start) for leg in ("RF", "LH") for start in (0.0, 1.0)]
    assert sorted((s.leg, s.start_s) for s in r.steps) == sorted(want)


def test_a_falling_robot_is_reported_as_fallen():
    weak = replace(ROBOT, physics=replace(ROBOT.physics, kp=50.0, kv=1.0, torque_limit_nm=5.0))
    assert phys.run_physics(weak, "quintic", PARAMS, TROT, 1.0).fell


def test_predictions_are_no_slip_and_paper_speed_times_time():
    r = _walks(1.0)[0]
    assert (r.predicted_no_slip_mm, r.paper_mm) == pytest.approx((50 / (0.5 * 1.0) * SHORT_S, 50 * SHORT_S))


# ----------------------------------------------------------------------------- output


def test_result_json_has_the_contract_fields():
    d = json.loads(phys.results_json(list(_walks(1.0))))[0]
    assert {"trajectory", "seconds", "displacement_mm", "predicted_no_slip_mm", "paper_mm", "mean_slip_mm_per_step",
            "body_height_range_mm", "pitch_range_deg", "roll_range_deg", "fell"} <= set(d)
    assert d["trajectory"] == "quintic" and isinstance(d["fell"], bool)


def test_assumptions_list_every_physics_setting_with_the_friction_in_force():
    got = dict(phys.assumptions(ROBOT, friction=0.25))
    assert got["physics.friction"] == 0.25
    assert {f"physics.{k}" for k in vars(ROBOT.physics)} <= set(got)


def test_table_shows_each_trajectory_and_the_assumptions_beneath():
    text = phys.format_table(list(_walks(1.0)), PARAMS)
    head = text.splitlines()[1].split()
    assert head == list(KINDS)
    assert text.index("displacement, mm") < text.index("assumptions in force") < text.index("physics.kp")
