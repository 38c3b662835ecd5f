"""Trajectories against math.md §2 reference values and independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from codegen.errors import ParameterError
from codegen.motion.trajectory import (
    H1_PAPER, BionicQuintic, Knot, PiecewiseQuintic, TrajectoryParams, make, quintic_coefficients, sample_times,
)

DENSE = np.linspace(0.0, 1.0, 200001)


def test_quintic_x_spans_minus_15_to_65_mm(paper_params):
    s = make("quintic", paper_params).sample(DENSE)
    assert s.x.min() == pytest.approx(-15.0, abs=1e-9)
    assert s.x.max() == pytest.approx(65.0, abs=1e-9)


def test_quintic_lifts_20_mm(paper_params):
    s = make("quintic", paper_params).sample(DENSE)
    assert s.y.max() - (-H1_PAPER) == pytest.approx(20.0, abs=1e-9)


def test_quintic_peak_speed_is_600_mm_per_s(paper_params):
    # rest-to-rest quintic peak speed is 15 s / (8 D): 80 mm over 0.25 s
    s = make("quintic", paper_params).sample(DENSE)
    assert np.abs(s.vx).max() == pytest.approx(15 * 80.0 / (8 * 0.25), rel=1e-9)
    assert np.abs(s.vx).max() == pytest.approx(600.0, rel=1e-9)


def test_quintic_peak_acceleration_is_about_7390(paper_params):
    # rest-to-rest quintic peak accel is 10 s / (sqrt(3) D^2)
    s = make("quintic", paper_params).sample(DENSE)
    expected = 10 * 80.0 / (math.sqrt(3) * 0.25**2)
    assert np.abs(s.ax).max() == pytest.approx(expected, rel=1e-6)
    assert np.abs(s.ax).max() == pytest.approx(7390, abs=1)  # the paper's figure


@pytest.mark.parametrize("kind", ["quintic", "cycloid"])
def test_zero_velocity_and_acceleration_at_liftoff_and_touchdown(kind, paper_params):
    tr = make(kind, paper_params)
    for t in (0.0, paper_params.t_swing - 1e-12, paper_params.t_swing, paper_params.period - 1e-12):
        s = tr.sample(np.array([t]))
        for v in (s.vx, s.vy, s.ax, s.ay):
            assert abs(v[0]) < 1e-6


def test_cubic_has_impact_1200_and_1920_mm_s2_at_liftoff(paper_params):
    s = make("cubic", paper_params).sample(np.array([0.0]))
    assert s.ax[0] == pytest.approx(24 * 50 / 1.0**2)
    assert s.ay[0] == pytest.approx(96 * 20 / 1.0**2)
    assert s.ax[0] == pytest.approx(1200.0) and s.ay[0] == pytest.approx(1920.0)


def test_cubic_velocity_is_zero_at_the_knots(paper_params):
    s = make("cubic", paper_params).sample(np.array([0.0, 0.25, 0.5]))
    assert np.allclose(s.vx[[0, 2]], 0.0) and np.allclose(s.vy, 0.0)


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_cycle_is_closed_and_lands_at_step(kind, paper_params):
    tr = make(kind, paper_params)
    s = tr.sample(np.array([0.0, paper_params.t_swing, paper_params.period]))
    assert s.x[0] == pytest.approx(0.0, abs=1e-9) and s.x[2] == pytest.approx(0.0, abs=1e-9)
    assert s.x[1] == pytest.approx(50.0, abs=1e-9)
    assert np.allclose(s.y, -H1_PAPER)


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_velocity_is_the_derivative_of_position(kind, paper_params):
    """Independent check of the analytic derivatives by central differences, away from the seams."""
    tr = make(kind, paper_params)
    t = np.linspace(0.01, 0.99, 97)
    t = t[np.min(np.abs(t[:, None] - np.array([0.0, 0.125, 0.25, 0.375, 0.5, 1.0])), axis=1) > 2e-3]
    h = 1e-6
    a, b = tr.sample(t - h), tr.sample(t + h)
    s = tr.sample(t)
    for p, v in (("x", "vx"), ("y", "vy"), ("vx", "ax"), ("vy", "ay"), ("ax", "jx"), ("ay", "jy")):
        fd = (getattr(b, p) - getattr(a, p)) / (2 * h)
        assert np.allclose(fd, getattr(s, v), rtol=1e-5, atol=1e-3 * max(1.0, np.abs(getattr(s, v)).max())), (p, v)


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_other_duty_factors_rescale_swing_and_stance(kind):
    p = TrajectoryParams(duty=0.75)
    tr = make(kind, p)
    s = tr.sample(np.array([0.0, p.t_swing, p.period - 1e-12]))
    assert s.x[1] == pytest.approx(50.0, abs=1e-9) and abs(s.x[2]) < 1e-6
    swing = tr.sample(np.linspace(0, p.t_swing, 1001))
    assert swing.y.max() == pytest.approx(-H1_PAPER + 20.0, abs=1e-6)
    stance = tr.sample(np.linspace(p.t_swing, p.period, 101, endpoint=False))
    assert np.allclose(stance.y, -H1_PAPER)


def test_trajectory_repeats_with_period(any_trajectory):
    t = np.linspace(0.0, 1.0, 50, endpoint=False)
    a, b = any_trajectory.sample(t), any_trajectory.sample(t + 3.0)
    assert np.allclose(a.x, b.x, atol=1e-9) and np.allclose(a.vy, b.vy, atol=1e-6)


knot = st.tuples(
    st.floats(-100, 100), st.floats(-500, 500), st.floats(-5000, 5000)
)


@settings(max_examples=200, deadline=None)
@given(a=knot, b=knot, d=st.floats(0.01, 2.0), t0=st.floats(-1.0, 1.0))
def test_quintic_segment_meets_its_six_boundary_conditions(a, b, d, t0):
    ka, kb = Knot(t0, *a), Knot(t0 + d, *b)
    axis = PiecewiseQuintic([ka, kb])
    p, v, acc, _ = axis.evaluate(np.array([t0, t0 + d]))
    scale = 1 + abs(a[0]) + abs(b[0]) + (abs(a[1]) + abs(b[1])) * d + (abs(a[2]) + abs(b[2])) * d * d
    assert p[0] == pytest.approx(a[0], abs=1e-9 * scale) and p[1] == pytest.approx(b[0], abs=1e-9 * scale)
    assert v[0] == pytest.approx(a[1], abs=1e-8 * scale / d) and v[1] == pytest.approx(b[1], abs=1e-8 * scale / d)
    assert acc[0] == pytest.approx(a[2], abs=1e-7 * scale / d**2)
    assert acc[1] == pytest.approx(b[2], abs=1e-7 * scale / d**2)


@settings(max_examples=200, deadline=None)
@given(a=knot, b=knot, d=st.floats(0.05, 2.0))
def test_quintic_coefficients_agree_with_a_6x6_boundary_solve(a, b, d):
    """Independent derivation: solve the 6x6 system of boundary conditions with numpy."""
    M = np.array([
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, d, d**2, d**3, d**4, d**5],
        [0, 1, 2 * d, 3 * d**2, 4 * d**3, 5 * d**4],
        [0, 0, 2, 6 * d, 12 * d**2, 20 * d**3],
    ])
    rhs = np.array([a[0], a[1], a[2], b[0], b[1], b[2]])
    solved = np.linalg.solve(M, rhs)
    c = quintic_coefficients(Knot(0.0, *a), Knot(d, *b))
    assert np.allclose(c, solved, rtol=1e-7, atol=1e-7 * (1 + np.abs(solved).max()))


def test_bionic_quintic_knots_are_the_tabled_ones(paper_params):
    q = BionicQuintic(paper_params)
    assert [(k.t, k.p, k.v, k.a) for k in q.x_axis.knots] == [
        (0.0, 0.0, 0.0, 0.0), (0.125, -15.0, 0.0, 0.0), (0.375, 65.0, 0.0, 0.0), (0.5, 50.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
    ]
    assert q.y_axis.knots[1].a == -20.0 and q.y_axis.knots[1].p == pytest.approx(-(H1_PAPER - 20.0))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"step": 0.0}, "step must be > 0"),
        ({"period": -1.0}, "period must be > 0"),
        ({"duty": 1.0}, "duty must be inside (0, 1)"),
        ({"duty": 0.0}, "duty must be inside (0, 1)"),
        ({"lift": float("nan")}, "lift must be a finite number"),
        ({"lift": 400.0}, "lift must be < hip height"),
    ],
)
def test_bad_parameters_are_refused_by_name(change, message):
    with pytest.raises(ParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        TrajectoryParams(**change)


def test_unknown_kind_names_the_allowed_ones(paper_params):
    with pytest.raises(ParameterError, match="quintic, cycloid, cubic"):
        make("ellipse", paper_params)


def test_sample_times_follow_the_cli_contract():
    t = sample_times(1.0, 0.001, 2)
    assert t.size == 2000 and t[0] == 0.0 and t[-1] == pytest.approx(1.999)


@pytest.mark.parametrize("dt", [1e-300, 1e-7])
def test_sample_times_refuse_more_than_the_sample_cap(dt):
    """A tiny dt used to crash numpy (1e-300) or eat gigabytes (1e-7); now it is a named refusal."""
    from codegen.motion.trajectory import MAX_SAMPLES

    with pytest.raises(ParameterError, match=rf"dt={dt!r} s gives .* samples .* at most {MAX_SAMPLES}"):
        sample_times(1.0, dt, 1.0)


def test_sample_times_at_the_cap_are_allowed():
    from codegen.motion.trajectory import MAX_SAMPLES

    assert sample_times(1.0, 1.0 / MAX_SAMPLES, 1.0).size == MAX_SAMPLES


@pytest.mark.parametrize("name", ["backswing", "retraction"])
def test_negative_backswing_or_retraction_names_the_one_that_is_wrong(name):
    with pytest.raises(ParameterError, match=rf"^{name} must be >= 0 mm, got -1.0$"):
        TrajectoryParams(**{name: -1.0})
