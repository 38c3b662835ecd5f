"""A fair optimisation (issue 19): total sliding as the objective, the gait-validity gate as a constraint,
every family under the same bounds, a best on a bound reported.  Walks are 2 s on a coarse 0.25 ms step
(these check the optimiser's bookkeeping; the physics' own convergence is tests/test_physics_convergence.py)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from codegen.analysis import optimize as opt
from codegen.analysis import physics as phys
from codegen.motion.gait import default_duty, get_gait
from codegen.model.robot import default_robot

_BASE = default_robot()
ROBOT = replace(_BASE, physics=replace(_BASE.physics, timestep_s=0.00025))
#: the placement before issue 19 (stance 0..50 mm ahead of the hip): a hind swing foot carries weight
OLD = replace(ROBOT, gait=replace(ROBOT.gait, stance_centre_mm=25.0))
WALK_S = 2.0


def _config(**kw) -> opt.StudyConfig:
    return opt.StudyConfig(seconds=WALK_S, **kw)


def test_total_slip_is_the_default_objective_and_measures_stance_plus_swing():
    assert opt.StudyConfig().objectives == ("total_slip",)
    r = phys.run_physics(ROBOT, "cubic", _config().base_params(ROBOT), get_gait("trot"), WALK_S)
    m = opt.measures(r)
    assert m["total_slip"] == r.total_slip_mm_per_step and m["slip"] == r.mean_slip_mm_per_step
    assert m["total_slip"] > m["slip"]  # the swing's sliding counts too


def test_a_walk_that_does_not_walk_as_planned_is_infeasible_with_its_reason():
    cfg = _config(trajectory="cubic")
    res = opt.evaluate(OLD, cfg, "cubic", cfg.base_params(OLD))
    assert res["feasible"] and not res["valid"]
    assert "flat: " in res["walk_reason"] and "swing foot" in res["walk_reason"]
    assert res["measures"]["gate"] > 0


def test_a_valid_walk_meets_the_gate_constraint():
    cfg = _config(trajectory="quintic")
    res = opt.evaluate(ROBOT, cfg, "quintic", cfg.base_params(ROBOT))
    assert res["valid"] and res["walk_reason"] == "" and res["measures"]["gate"] == 0.0


def test_gate_violation_grows_with_the_mid_swing_load():
    r = phys.run_physics(OLD, "cubic", _config().base_params(OLD), get_gait("trot"), WALK_S)
    more = replace(r, worst_mid_swing_load=r.worst_mid_swing_load + 0.1)
    assert 0 < opt.gate_violation(r) < opt.gate_violation(more)


def test_a_study_never_picks_a_walk_that_does_not_walk_as_planned(tmp_path):
    cfg = _config(trajectory="cubic", sampler="random", bounds=(("duty", 0.5, 0.5), ("period", 1.0, 1.0)))
    study = opt.run_study(OLD, cfg, trials=2, storage=f"journal:{tmp_path / 's.log'}")
    infos = [opt.trial_info(t) for t in opt.completed(study)]
    assert infos and not any(i["valid"] for i in infos) and all(i["walk_reason"] for i in infos)
    assert opt.pick_best(study, cfg) is None
    assert "did not walk as planned (infeasible)" in opt.summary_lines(study, cfg)[0]


def test_every_family_is_searched_over_the_same_shared_bounds():
    shared = {"lift", "duty", "period"}
    spaces = [opt.StudyConfig(trajectory=k).search_space() for k in ("quintic", "cycloid", "cubic")]
    assert all(shared <= set(s) for s in spaces)
    assert all({n: s[n] for n in shared} == {n: spaces[0][n] for n in shared} for s in spaces)


def test_the_starting_point_uses_the_robots_trot_duty():
    assert _config().base_params(ROBOT).duty == default_duty(ROBOT, get_gait("trot")) == ROBOT.gait.trot_duty


@pytest.mark.parametrize("value, expect", [(10.0, "lift=10 (lower bound 10)"), (34.9, "lift=34.9 (upper bound 35)"),
                                           (20.0, None)])
def test_a_best_on_a_search_bound_is_named(value, expect):
    got = opt.on_bounds({"lift": value}, {"lift": (10.0, 35.0)})
    assert got == ([expect] if expect else [])
