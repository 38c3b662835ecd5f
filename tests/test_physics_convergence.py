"""The physics check can be trusted: its time step and contact are converged, and its new figures mean what
they say (issues 12, 19).  Walks are 2 s of the default (valid) trot; the reference at a quarter of the default
step (15.6 us) is the costly part, about 5 s of one core."""

from __future__ import annotations

import functools
from dataclasses import replace

import pytest

from codegen.analysis import physics as phys
from codegen.motion.gait import default_duty, get_gait
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams

ROBOT = default_robot()
TROT = get_gait("trot")
PARAMS = TrajectoryParams(h1=ROBOT.leg.h1, duty=default_duty(ROBOT, TROT))  # the default, valid free-body trot
KINDS = ("quintic", "cycloid", "cubic")
WALK_S = 2.0


@functools.lru_cache(maxsize=None)
def _walks(timestep_s: float, drive: str = "prototype") -> tuple[phys.PhysicsResult, ...]:
    opts = phys.PhysicsOptions(drive=drive, timestep_s=timestep_s)
    return tuple(phys.run_physics_many(ROBOT, list(KINDS), PARAMS, TROT, WALK_S, options=opts))


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_a_quarter_time_step_changes_displacement_by_less_than_5_percent(i):
    h = phys.CONVERGED_TIMESTEP_S
    assert _rel(_walks(h)[i].displacement_mm, _walks(h / 4)[i].displacement_mm) < 0.05


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_a_quarter_time_step_changes_total_slip_by_less_than_5_percent(i):
    h = phys.CONVERGED_TIMESTEP_S
    assert _rel(_walks(h)[i].total_slip_mm_per_step, _walks(h / 4)[i].total_slip_mm_per_step) < 0.05


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_a_quarter_time_step_keeps_the_gait_verdict(i):
    h = phys.CONVERGED_TIMESTEP_S
    assert _walks(h)[i].valid == _walks(h / 4)[i].valid


def test_the_default_options_use_the_converged_time_step():
    assert default_robot().physics.timestep_s == phys.CONVERGED_TIMESTEP_S
    assert phys.PhysicsOptions().robot(default_robot()).physics.timestep_s == phys.CONVERGED_TIMESTEP_S
    assert all(r.timestep_s == phys.CONVERGED_TIMESTEP_S for r in _walks(phys.CONVERGED_TIMESTEP_S))


@pytest.mark.parametrize("i", range(len(KINDS)), ids=KINDS)
def test_feet_sink_far_less_than_the_lift(i):
    # the old soft contact sank 2.6-3.2 mm walking (15 % of the 20 mm lift); now well under 1 mm
    assert _walks(phys.CONVERGED_TIMESTEP_S)[i].sink_mm < 0.05 * PARAMS.lift


def test_rolling_no_slip_line_equals_the_plain_one_for_a_point_foot():
    point = replace(ROBOT, physics=replace(ROBOT.physics, foot_radius_mm=1e-6))
    plan = phys.plan_walk(point, "quintic", PARAMS, TROT, WALK_S)
    assert phys.rolling_sweep_mm(point, plan) == pytest.approx(PARAMS.step, rel=1e-3)


def test_rolling_foot_adds_its_radius_times_the_shank_turn_per_stance():
    plan = phys.plan_walk(ROBOT, "quintic", PARAMS, TROT, WALK_S)
    thin = replace(ROBOT, physics=replace(ROBOT.physics, foot_radius_mm=1e-6))
    extra = phys.rolling_sweep_mm(ROBOT, plan) - phys.rolling_sweep_mm(thin, plan)
    # the shank turns the same way in every stance: a positive, radius-proportional extra advance
    double = replace(ROBOT, physics=replace(ROBOT.physics, foot_radius_mm=2 * ROBOT.physics.foot_radius_mm))
    assert extra > 0
    assert phys.rolling_sweep_mm(double, plan) - phys.rolling_sweep_mm(thin, plan) == pytest.approx(2 * extra)


def test_support_pattern_is_a_distribution_over_0_to_4_feet():
    for r in _walks(phys.CONVERGED_TIMESTEP_S):
        assert len(r.support_pattern) == 5 and sum(r.support_pattern) == pytest.approx(1.0)


def test_every_leg_has_its_own_clearance_load_and_slip_per_phase():
    for r in _walks(phys.CONVERGED_TIMESTEP_S):
        assert [leg.leg for leg in r.legs] == ["LF", "RF", "LH", "RH"]
        for leg in r.legs:
            assert leg.swings >= 1 and 0 < leg.apex_clearance_mm <= leg.apex_clearance_median_mm < 2 * PARAMS.lift
            assert 0 <= leg.mid_swing_load <= leg.mid_swing_peak_load and 0 <= leg.swing_contact_fraction <= 1
            assert leg.slip_per_step_mm == pytest.approx(leg.swing_slip_mm + leg.stance_slip_mm)
        assert r.worst_apex_clearance_mm == min(leg.apex_clearance_mm for leg in r.legs)
        assert r.mean_net_slip_mm_per_step <= r.mean_slip_mm_per_step


def test_the_default_robots_trot_walks_as_planned_on_a_free_body():
    for r in _walks(phys.CONVERGED_TIMESTEP_S):
        assert r.body == "free" and r.valid, r.invalid_reasons


def test_ideal_drive_tracks_the_joint_commands_tighter_than_the_prototype():
    ideal = _walks(phys.CONVERGED_TIMESTEP_S, "ideal")
    proto = _walks(phys.CONVERGED_TIMESTEP_S)
    assert all(a.max_tracking_error_deg < b.max_tracking_error_deg for a, b in zip(ideal, proto))
    assert ideal[0].drive == "ideal" and dict(ideal[0].assumptions)["physics.kp"] == phys.DRIVES["ideal"].kp


def test_energy_is_the_integral_of_drive_power_and_cost_of_transport_its_ratio_to_m_g_d():
    for r in _walks(phys.CONVERGED_TIMESTEP_S):
        d_m = r.displacement_mm * phys.MM
        assert r.energy_per_m_j == pytest.approx(r.energy_j / d_m)
        assert r.cost_of_transport == pytest.approx(r.energy_j / (ROBOT.body.mass_kg * phys.GRAVITY * d_m))


def test_declared_perturbations_cover_friction_gains_inertia_com_time_step_and_contact():
    names = " ".join(p.name for p in phys.PERTURBATIONS)
    for word in ("friction", "gains", "mass", "com", "time step", "contact"):
        assert word in names


def test_a_verdict_is_a_range_that_contains_its_nominal_run():
    perts = (phys.Perturbation("nominal"), phys.Perturbation("friction 0.6", friction=0.6),
             phys.Perturbation("gains x2", gain_scale=2.0))
    runs = phys.run_perturbed(ROBOT, ["cubic"], PARAMS, TROT, 1.0, perturbations=perts)
    assert list(runs) == [p.name for p in perts]
    assert runs["gains x2"][0].drive == "prototype gains x2" and runs["friction 0.6"][0].friction == 0.6
    (nominal, lo, med, hi), = phys.spread(runs, "mean_slip_mm_per_step")
    assert lo <= nominal <= hi and lo <= med <= hi and lo < hi
    assert "nominal [" not in phys.format_spread(runs) and "[" in phys.format_spread(runs)
