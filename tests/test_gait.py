"""Gaits: phase offsets, duty, the eight motor angles."""

from __future__ import annotations

import numpy as np
import pytest

from codegen.errors import ParameterError
from codegen.motion.gait import GAITS, gait_track, get_gait, leg_times
from codegen.motion.trajectory import TrajectoryParams, make


def test_trot_pairs_the_diagonals():
    g = get_gait("trot")
    assert g.offset("LF") == g.offset("RH") == 0.0
    assert g.offset("RF") == g.offset("LH") == 0.5
    assert g.duty == 0.5


def test_leg_local_time_is_shifted_by_its_offset():
    assert np.allclose(leg_times(np.array([0.0, 0.25, 0.6]), 0.5, 1.0), [0.5, 0.75, 0.1])


def test_diagonal_feet_move_together_and_pairs_half_a_cycle_apart(robot, paper_params):
    t = np.linspace(0, 2, 401)
    track = gait_track(robot, make("quintic", paper_params), get_gait("trot"), t)
    assert np.array_equal(track.feet["LF"].x, track.feet["RH"].x)
    lh = gait_track(robot, make("quintic", paper_params), get_gait("trot"), t + 0.5).feet["LH"].x
    assert np.allclose(lh, track.feet["LF"].x, atol=1e-9)


def test_one_diagonal_pair_is_always_in_stance_in_a_trot(robot, paper_params):
    t = np.linspace(0, 1, 1000, endpoint=False)
    track = gait_track(robot, make("cycloid", paper_params), get_gait("trot"), t)
    on_ground = sum((np.abs(track.feet[k].y + paper_params.h1) < 1e-9).astype(int) for k in track.feet)
    assert on_ground.min() >= 2


def test_walk_keeps_three_feet_down(robot):
    p = TrajectoryParams(duty=0.75)
    t = np.linspace(0, 1, 1000, endpoint=False)
    track = gait_track(robot, make("quintic", p), get_gait("walk"), t)
    on_ground = sum((np.abs(track.feet[k].y + p.h1) < 1e-9).astype(int) for k in track.feet)
    assert on_ground.min() >= 3


def test_motor_angles_are_ordered_by_axis(robot, paper_params):
    t = np.linspace(0, 1, 11)
    track = gait_track(robot, make("quintic", paper_params), get_gait("trot"), t)
    m = track.motor_angles(robot)
    assert m.shape == (11, 8)
    assert np.array_equal(m[:, 5], track.legs["LH"].motor_knee)


@pytest.mark.parametrize("name", sorted(GAITS))
def test_every_gait_solves_for_all_eight_motors(robot, name):
    g = get_gait(name)
    p = TrajectoryParams(duty=g.duty)
    track = gait_track(robot, make("quintic", p), g, np.linspace(0, 1, 101))
    assert np.isfinite(track.motor_angles(robot)).all()


def test_unknown_gait_lists_the_known_ones():
    with pytest.raises(ParameterError, match="trot, pace, bound, walk"):
        get_gait("gallop")
