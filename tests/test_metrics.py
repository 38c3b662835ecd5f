"""Metrics of the foot trajectories (codegen.analysis.metrics) and the `compare` command."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from cli import main
from codegen.analysis import metrics as M
from codegen.errors import ParameterError
from codegen.motion.trajectory import TrajectoryParams, make

PAPER = TrajectoryParams()
JSON_KEYS = [
    "trajectory", "x_min", "x_max", "lift", "backswing", "retraction", "peak_speed_x", "peak_speed_y",
    "peak_accel_x", "peak_accel_y", "peak_jerk_x", "peak_jerk_y", "liftoff_accel_x", "liftoff_accel_y",
    "touchdown_accel_x", "touchdown_accel_y", "seam_accel_jump", "envelope_area", "body_speed_no_slip",
    "body_speed_paper",
]

# rest-to-rest quintic s(10u^3 - 15u^4 + 6u^5) over D: closed-form peaks
REST_SPEED = 15.0 / 8.0  # · s / D
REST_ACCEL = 10.0 * math.sqrt(3.0) / 3.0  # · s / D^2
REST_JERK = 60.0  # · s / D^3


@pytest.fixture(scope="module")
def paper_metrics() -> dict[str, M.Metrics]:
    return {m.trajectory: m for m in M.compare_all(PAPER)}


def green_area(kind: str, params: TrajectoryParams, nodes: int = 40) -> float:
    """Area inside the foot path by Green's theorem, |∮ (y + h1) dx| = |∫ (y + h1)·vx dt| over the swing.

    The stance lies on the ground (y + h1 = 0) and adds nothing.  Gauss-Legendre on each
    quarter of the swing (the pieces of every kind) with analytic vx: exact for the
    polynomial kinds, spectrally accurate for the cycloid.
    """
    tr = make(kind, params)
    g, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    edges = np.linspace(0.0, params.t_swing, 5)
    for a, b in zip(edges[:-1], edges[1:]):
        t = 0.5 * (b - a) * g + 0.5 * (a + b)
        s = tr.sample(t)
        total += 0.5 * (b - a) * float(np.sum(w * (s.y + params.h1) * s.vx))
    return abs(total)


# ----------------------------------------------------------------------------- paper figures


def test_quintic_x_range_is_minus_15_to_65(paper_metrics):
    m = paper_metrics["quintic"]
    assert (m.x_min, m.x_max) == (pytest.approx(-15.0, abs=1e-9), pytest.approx(65.0, abs=1e-9))


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_lift_is_the_lift_parameter(paper_metrics, kind):
    assert paper_metrics[kind].lift == pytest.approx(20.0, abs=1e-9)


def test_quintic_backswing_and_retraction_are_15(paper_metrics):
    m = paper_metrics["quintic"]
    assert (m.backswing, m.retraction) == (pytest.approx(15.0, abs=1e-9), pytest.approx(15.0, abs=1e-9))


@pytest.mark.parametrize("kind", ["cycloid", "cubic"])
def test_baselines_have_no_backswing_or_retraction(paper_metrics, kind):
    m = paper_metrics[kind]
    assert m.backswing == pytest.approx(0.0, abs=1e-9) and m.retraction == pytest.approx(0.0, abs=1e-9)


def test_quintic_peak_speed_x_is_600(paper_metrics):
    assert paper_metrics["quintic"].peak_speed_x == pytest.approx(600.0, rel=1e-12)


def test_quintic_peak_accel_x_matches_rest_to_rest_closed_form(paper_metrics):
    # the forward swing: 80 mm in Tsw/2 = 0.25 s, rest to rest
    expected = REST_ACCEL * 80.0 / 0.25**2
    assert paper_metrics["quintic"].peak_accel_x == pytest.approx(7390.08, abs=0.01)  # the paper's figure
    assert paper_metrics["quintic"].peak_accel_x == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("kind", ["quintic", "cycloid"])
@pytest.mark.parametrize("field", ["liftoff_accel_x", "liftoff_accel_y", "touchdown_accel_x", "touchdown_accel_y"])
def test_smooth_kinds_have_zero_liftoff_and_touchdown_accel(paper_metrics, kind, field):
    assert getattr(paper_metrics[kind], field) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(
    "field, expected",
    [
        ("liftoff_accel_x", 24 * 50.0),
        ("liftoff_accel_y", 96 * 20.0),
        ("touchdown_accel_x", 24 * 50.0),
        ("touchdown_accel_y", 96 * 20.0),
    ],
)
def test_cubic_impact_is_24S_and_96H_over_T_squared(paper_metrics, field, expected):
    assert getattr(paper_metrics["cubic"], field) == pytest.approx(expected, rel=1e-9)


def test_cubic_seam_jump_is_its_vertical_impact(paper_metrics):
    # x acceleration is continuous across the cubic's seams; y jumps from 1920 to 0
    assert paper_metrics["cubic"].seam_accel_jump == pytest.approx(1920.0, rel=1e-9)


@pytest.mark.parametrize("kind", ["quintic", "cycloid"])
def test_smooth_kinds_have_no_seam_jump(paper_metrics, kind):
    assert paper_metrics[kind].seam_accel_jump == pytest.approx(0.0, abs=1e-6)


def test_envelope_order_is_quintic_cycloid_cubic(paper_metrics):
    a = [paper_metrics[k].envelope_area for k in ("quintic", "cycloid", "cubic")]
    assert a[0] > a[1] > a[2]


@pytest.mark.parametrize("kind, paper_value", [("quintic", 1429.0), ("cycloid", 770.0), ("cubic", 650.0)])
def test_envelope_reproduces_the_paper_within_1_mm2(paper_metrics, kind, paper_value):
    assert paper_metrics[kind].envelope_area == pytest.approx(paper_value, abs=1.0)


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_envelope_agrees_with_greens_theorem(paper_metrics, kind):
    assert paper_metrics[kind].envelope_area == pytest.approx(green_area(kind, PAPER), abs=1e-3)


def test_cubic_envelope_is_exactly_650(paper_metrics):
    # ∫ (y + h1) dx of the cubic, integrated by hand: 13/20 · S·H = 650 mm²
    assert green_area("cubic", PAPER) == pytest.approx(0.65 * 50 * 20, rel=1e-12)
    assert paper_metrics["cubic"].envelope_area == pytest.approx(650.0, abs=1e-4)


def test_body_speed_no_slip_is_100_and_paper_is_50(paper_metrics):
    m = paper_metrics["quintic"]
    assert (m.body_speed_no_slip, m.body_speed_paper) == (pytest.approx(100.0), pytest.approx(50.0))


# ----------------------------------------------------------------------------- closed forms


def test_cycloid_peaks_match_closed_forms(paper_metrics):
    m, S, H = paper_metrics["cycloid"], 50.0, 20.0
    got = (m.peak_speed_x, m.peak_accel_x, m.peak_jerk_x, m.peak_accel_y)
    want = (4 * S, 8 * math.pi * S, 32 * math.pi**2 * S, 32 * math.pi * H)
    assert got == pytest.approx(want, rel=1e-9)


def test_cubic_peaks_match_closed_forms(paper_metrics):
    m, S, H = paper_metrics["cubic"], 50.0, 20.0
    got = (m.peak_speed_x, m.peak_speed_y, m.peak_accel_x, m.peak_accel_y, m.peak_jerk_x, m.peak_jerk_y)
    want = (3 * S, 6 * H, 24 * S, 96 * H, 96 * S, 768 * H)
    assert got == pytest.approx(want, rel=1e-9)


def test_quintic_peaks_are_exact_even_on_a_coarse_grid():
    # the root refinement, not the grid, finds the interior extremes
    m = M.trajectory_metrics(make("quintic", PAPER), n=101)
    assert (m.peak_speed_x, m.peak_accel_x) == pytest.approx((600.0, REST_ACCEL * 80 / 0.0625), rel=1e-12)


def test_cubic_impact_scales_with_the_swing_for_other_duty_factors():
    p = PAPER.with_(duty=0.6)
    m = M.trajectory_metrics(make("cubic", p))
    # r = t/(2 Tsw) in the swing, so a = 96 H · (1/(2 Tsw))²
    assert m.liftoff_accel_y == pytest.approx(96 * 20.0 / (2 * p.t_swing) ** 2, rel=1e-9)


quintic_params = st.builds(
    TrajectoryParams,
    step=st.floats(5.0, 80.0),
    lift=st.floats(1.0, 40.0),
    period=st.floats(0.3, 3.0),
    duty=st.floats(0.2, 0.8),
    backswing=st.floats(0.0, 25.0),
    retraction=st.floats(0.0, 25.0),
    b1=st.just(0.0),
)


@settings(max_examples=40, deadline=None)
@given(quintic_params)
def test_quintic_x_extremes_are_its_knots(p):
    m = M.trajectory_metrics(make("quintic", p), n=500)
    got = (m.x_min, m.x_max, m.backswing, m.retraction)
    want = (-p.backswing, p.step + p.retraction, p.backswing, p.retraction)
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


def _x_segments(p: TrajectoryParams) -> list[tuple[float, float]]:
    """(distance, duration) of the quintic's four rest-to-rest x segments."""
    tsw = p.t_swing
    return [(p.backswing, tsw / 4), (p.step + p.backswing + p.retraction, tsw / 2),
            (p.retraction, tsw / 4), (p.step, p.t_stance)]


@settings(max_examples=40, deadline=None)
@given(quintic_params)
def test_quintic_x_peaks_match_rest_to_rest_closed_forms(p):
    m = M.trajectory_metrics(make("quintic", p), n=500)
    seg = _x_segments(p)
    want = (max(REST_SPEED * s / d for s, d in seg), max(REST_ACCEL * s / d**2 for s, d in seg),
            max(REST_JERK * s / d**3 for s, d in seg))
    assert (m.peak_speed_x, m.peak_accel_x, m.peak_jerk_x) == pytest.approx(want, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(quintic_params)
def test_quintic_y_peaks_match_rest_to_rest_closed_forms_when_b1_is_zero(p):
    m = M.trajectory_metrics(make("quintic", p), n=500)
    d = p.t_swing / 2
    want = (REST_SPEED * p.lift / d, REST_ACCEL * p.lift / d**2, REST_JERK * p.lift / d**3)
    assert (m.peak_speed_y, m.peak_accel_y, m.peak_jerk_y) == pytest.approx(want, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(quintic_params, st.sampled_from(["quintic", "cycloid", "cubic"]))
def test_envelope_shoelace_agrees_with_greens_theorem(p, kind):
    m = M.trajectory_metrics(make(kind, p))
    assert m.envelope_area == pytest.approx(green_area(kind, p), rel=1e-5)


# ----------------------------------------------------------------------------- API and formats


def test_one_sided_limits_see_both_sides_of_the_cubic_touchdown():
    tr = make("cubic", PAPER)
    t = np.array([PAPER.t_swing])
    assert (M.one_sided(tr, t, -1).ay[0], M.one_sided(tr, t, +1).ay[0]) == (
        pytest.approx(1920.0, rel=1e-9), pytest.approx(0.0, abs=1e-9))


def test_one_sided_refuses_a_side_other_than_plus_or_minus_one():
    with pytest.raises(ParameterError, match="side"):
        M.one_sided(make("cubic", PAPER), np.array([0.0]), 0)


def test_trajectory_metrics_refuses_too_few_samples():
    with pytest.raises(ParameterError, match="n must be"):
        M.trajectory_metrics(make("quintic", PAPER), n=10)


def test_metrics_fields_are_the_json_keys_in_order():
    assert list(M.KEYS) == JSON_KEYS


def test_metrics_are_frozen(paper_metrics):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_metrics["quintic"].lift = 0.0  # type: ignore[misc]


def test_compare_all_lists_the_three_kinds_in_order():
    assert [m.trajectory for m in M.compare_all(PAPER, n=200)] == ["quintic", "cycloid", "cubic"]


def test_table_has_one_row_per_metric_with_its_unit(paper_metrics):
    lines = M.format_table(list(paper_metrics.values())).splitlines()
    assert lines[0].split() == ["metric", "unit", "quintic", "cycloid", "cubic"]
    rows = lines[2:]
    assert len(rows) == len(M.UNITS)
    assert [r.split()[-4] for r in rows] == list(M.UNITS.values())


def test_table_columns_are_right_aligned(paper_metrics):
    lines = M.format_table(list(paper_metrics.values())).splitlines()
    assert len({len(line) for line in lines}) == 1


def test_table_numbers_are_the_metrics_to_two_decimals(paper_metrics):
    ms = list(paper_metrics.values())
    rows = M.format_table(ms).splitlines()[2:]
    area = next(r for r in rows if r.startswith("envelope area")).split()[-3:]
    assert [float(v) for v in area] == [round(m.envelope_area, 2) for m in ms]


def test_table_never_shows_negative_zero():
    assert "-0.00" not in M.format_table(M.compare_all(PAPER))


def test_csv_round_trips_every_value_exactly(paper_metrics):
    ms = list(paper_metrics.values())
    rows = list(csv.DictReader(io.StringIO(M.to_csv(ms))))
    assert [list(r) for r in rows] == [JSON_KEYS] * 3
    assert [float(r["peak_accel_x"]) for r in rows] == [m.peak_accel_x for m in ms]


def test_json_is_a_list_of_objects_with_exactly_the_keys_in_order(paper_metrics):
    data = json.loads(M.to_json(list(paper_metrics.values())))
    assert [list(d) for d in data] == [JSON_KEYS] * 3


# ----------------------------------------------------------------------------- CLI


def run(*args: str):
    return CliRunner().invoke(main, list(args))


def test_cli_compare_json_has_exactly_the_contract_keys():
    res = run("compare", "--format", "json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert [d["trajectory"] for d in data] == ["quintic", "cycloid", "cubic"]
    assert all(list(d) == JSON_KEYS for d in data)


def test_cli_compare_csv_header_is_the_keys():
    res = run("compare", "--format", "csv")
    assert res.output.splitlines()[0] == ",".join(JSON_KEYS)


def test_cli_compare_table_is_the_default():
    res = run("compare")
    assert res.output == M.format_table(M.compare_all(PAPER))


def test_cli_compare_passes_the_trajectory_options():
    res = run("compare", "--format", "json", "--step", "40", "--backswing", "10")
    q = json.loads(res.output)[0]
    assert (q["x_min"], q["x_max"]) == (pytest.approx(-10.0), pytest.approx(55.0))


def test_cli_compare_writes_output_and_plot_files(tmp_path):
    out, png = tmp_path / "m.json", tmp_path / "paths.png"
    res = run("compare", "--format", "json", "-o", str(out), "--plot", str(png))
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())[0]["trajectory"] == "quintic"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_compare_bad_plot_suffix_exits_2_and_writes_nothing(tmp_path):
    out, bad = tmp_path / "m.json", tmp_path / "paths.jpg"
    res = run("compare", "-o", str(out), "--plot", str(bad))
    assert res.exit_code == 2
    assert ".png or .svg" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_compare_bad_duty_exits_2_with_one_line():
    from tests.cli_entry import run_entry  # the real entry point: a usage error is one line there

    res = run_entry("compare", "--duty", "1.5")
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "duty" in res.stderr and res.stdout == ""
