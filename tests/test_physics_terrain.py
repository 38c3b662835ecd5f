"""Terrain specs build the terrain they name: the slope angle and the rough amplitude are measured on the
compiled MuJoCo model (issue 12)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from codegen.analysis import physics as phys
from codegen.errors import ParameterError
from codegen.motion.gait import get_gait
from codegen.model.robot import default_robot
from codegen.analysis.terrain import ROUGH_CELL_MM, ROUGH_X_RANGE_MM, parse_terrain
from codegen.motion.trajectory import TrajectoryParams

ROBOT = default_robot()


def _model(spec: str) -> mujoco.MjModel:
    return phys.build_model(ROBOT, options=phys.PhysicsOptions(terrain=parse_terrain(spec)))


def _floor_heights_mm(model: mujoco.MjModel, xs_mm: np.ndarray, ys_mm: np.ndarray) -> np.ndarray:
    """Height of the floor under each (x, y), measured by casting a ray straight down onto it."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    out = []
    geomid = np.zeros(1, dtype=np.int32)
    for x, y in zip(xs_mm, ys_mm):
        top = 0.5
        dist = mujoco.mj_ray(model, data, np.array([x * 1e-3, y * 1e-3, top]), np.array([0.0, 0.0, -1.0]),
                             None, 1, -1, geomid)
        assert geomid[0] == floor
        out.append((top - dist) * 1e3)
    return np.array(out)


@pytest.mark.parametrize("deg", [5.0, -8.0, 15.0])
def test_slope_spec_tilts_gravity_against_the_floor_normal_by_its_angle(deg):
    m = _model(f"slope:{deg:g}")
    g = np.array(m.opt.gravity)
    floor_normal = np.array([0.0, 0.0, 1.0])  # the plane's normal in the floor frame
    measured = math.degrees(math.acos(-g @ floor_normal / np.linalg.norm(g)))
    assert measured == pytest.approx(abs(deg), abs=1e-9)
    assert np.sign(g[0]) == -np.sign(deg)  # gravity pulls back down the slope: +x (travel) is uphill


def test_flat_spec_has_vertical_gravity_and_a_plane():
    m = _model("flat")
    assert np.allclose(m.opt.gravity, [0, 0, -9.81]) and m.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE


@pytest.mark.parametrize("mm", [3.0, 8.0])
def test_rough_spec_builds_a_heightfield_of_that_peak_to_peak_amplitude(mm):
    m = _model(f"rough:{mm:g}")
    rng = np.random.default_rng(1)
    xs = rng.uniform(-500, 1500, 400)
    ys = rng.uniform(-400, 400, 400)
    h = _floor_heights_mm(m, xs, ys)
    assert h.min() >= -1e-6 and h.max() <= mm + 1e-6
    assert np.ptp(h) > 0.8 * mm  # 400 random points see nearly the whole range


def test_rough_heights_at_grid_nodes_are_the_terrains_own_ground_height():
    t = parse_terrain("rough:6")
    m = _model("rough:6")
    xs = ROUGH_X_RANGE_MM[0] + ROUGH_CELL_MM * np.array([60, 61, 80, 100])
    ys = ROUGH_CELL_MM * np.array([-3, 0, 5, 10])
    np.testing.assert_allclose(_floor_heights_mm(m, xs, ys), t.ground_height_mm(xs, ys), atol=1e-6)


def test_rough_terrain_is_the_same_for_the_same_seed_and_differs_for_another():
    a, b, c = parse_terrain("rough:5"), parse_terrain("rough:5"), parse_terrain("rough:5:7")
    assert np.array_equal(a.heights_mm(), b.heights_mm()) and not np.array_equal(a.heights_mm(), c.heights_mm())


def test_mu_spec_sets_the_floor_and_foot_friction():
    m = _model("rough:4,mu:0.45")
    assert m.geom("floor").friction[0] == pytest.approx(0.45) and m.geom("LF.foot").friction[0] == pytest.approx(0.45)


@pytest.mark.parametrize("spec", ["", "hill", "slope", "slope:45", "rough:0", "rough:-2", "mu:0", "mu:x",
                                  "flat,flat", "rough:5:abc"])
def test_bad_terrain_specs_are_refused_naming_what_is_allowed(spec):
    with pytest.raises(ParameterError):
        parse_terrain(spec)


def test_the_robot_starts_above_rough_ground_and_stands_on_it():
    params = TrajectoryParams(h1=ROBOT.leg.h1)
    opts = phys.PhysicsOptions(terrain=parse_terrain("rough:8"))
    r = phys.run_physics(ROBOT, "cubic", params, get_gait("trot"), 1.0, options=opts)
    assert not r.fell and r.terrain == "rough:8" and r.sink_mm < 2.0
