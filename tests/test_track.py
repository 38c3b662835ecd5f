"""`zmc-gait track`: a measured foot path held against the plan (issue 13).

There is no tracker here: the measured paths are the MuJoCo foot of a walk on the
program's own pulse table (codegen.analysis.tracksynth), put into a tracker frame with a
known rotation (possibly mirrored), translation, time offset, clock drift, noise
and dropouts.  The recovery tests compare the fit on the tracker data with the
fit on the same samples in the leg frame without noise: what differs is the
noise's doing only, so the tolerances are derived from the noise level.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

import cli
from codegen.analysis import track as tk
from codegen.analysis import tracksynth as ts
from codegen.errors import InputError, ParameterError
from codegen.fileio import atomic_write_many
from codegen.motion.gait import default_duty, get_gait
from codegen.program.render import generate
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams

CYCLES = 4
SETTLE_S = 0.5


@functools.lru_cache(maxsize=None)
def _bundle(tmpdir: str) -> str:
    robot = default_robot()
    prog = generate(robot, "quintic", TrajectoryParams(), get_gait("trot"), template="trot", cycles=CYCLES,
                    dt=0.01, leg="LH", allow_violations=False, strict=True)
    atomic_write_many(prog.files(f"{tmpdir}/trot.bas"))
    return f"{tmpdir}/trot.bas"


@pytest.fixture(scope="module")
def program(tmp_path_factory):
    return _bundle(str(tmp_path_factory.mktemp("track")))


@pytest.fixture(scope="module")
def plan(program):
    return tk.load_plan(program, "LH")


@functools.lru_cache(maxsize=None)
def _trace() -> ts.FootTrace:
    return ts.foot_trace(default_robot(), "quintic", TrajectoryParams(), get_gait("trot"), float(CYCLES), "LH",
                         settle_s=SETTLE_S)


@pytest.fixture(scope="module")
def trace(program):
    tr = _trace()
    manifest = json.loads(open(program.replace(".bas", ".manifest.json")).read())
    assert tr.table_sha256 == manifest["sha256"]["pulses_csv"], "the walk must play the program's own table"
    return tr


IDENTITY = ts.TrackerTransform(np.eye(3), np.zeros(3), 0.0, 1.0)


def measured_from(trace, transform, *, noise=0.0, dropout=0.0, rate=200.0, seed=0, units="mm"):
    t, p, missing = ts.to_tracker(trace, transform, rate_hz=rate, noise_mm=noise, dropout=dropout, seed=seed)
    return tk.read_measured(ts.tracker_csv(t, p, missing, units=units)), (t, p, missing)


def clean_twin(trace, transform, *, dropout, rate, seed):
    """The same tracker samples (same times, same dropouts) in the leg frame, without noise."""
    t, _, missing = ts.to_tracker(trace, transform, rate_hz=rate, dropout=dropout, seed=seed)
    leg = ts.TrackerTransform(np.eye(3), np.zeros(3), transform.time_offset_s, transform.clock_ratio)
    _, p, _ = ts.to_tracker(trace, leg, rate_hz=rate, seed=seed)
    keep = ~missing
    return tk.Measured(t[keep], p[keep], int(missing.sum()), ("t", "x", "y", "z"), "mm", "given")


def random_transform(seed: int, mirror: bool, shift: tuple[float, float, float], offset: float, ppm: float):
    q = Rotation.random(random_state=seed).as_matrix()
    if mirror:
        q = q @ np.diag([1.0, -1.0, 1.0])
    return ts.TrackerTransform(q, np.array(shift), offset, 1.0 / (1.0 + ppm * 1e-6))


# ----------------------------------------------------------------------------- recovery


@settings(max_examples=10, deadline=None, derandomize=True, database=None, phases=(Phase.explicit, Phase.generate), suppress_health_check=[HealthCheck.too_slow,
                                                                                   HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**31 - 1),
    mirror=st.booleans(),
    shift=st.tuples(*[st.floats(-3000, 3000)] * 3),
    offset=st.floats(0.2, 6.0),
    noise=st.sampled_from([0.0, 0.05, 0.2, 0.5]),
    dropout=st.floats(0.0, 0.08),
    ppm=st.floats(-500, 500),
)
def test_alignment_recovers_rotation_translation_offset_and_rate_within_the_noise(
        plan, trace, seed, mirror, shift, offset, noise, dropout, ppm):
    X = random_transform(seed, mirror, shift, offset, ppm)
    meas, _ = measured_from(trace, X, noise=noise, dropout=dropout, seed=seed)
    ref_meas = clean_twin(trace, X, dropout=dropout, rate=200.0, seed=seed)
    got = tk.align(plan, meas, clock="fit")
    ref = tk.align(plan, ref_meas, clock="fit")
    assert got.converged and ref.converged

    # tolerances from the noise (sigma per axis): n points, the path's RMS extents about its centroid (the
    # smallest in-plane one is the shortest lever against a tilt), its RMS speed v, the fitted duration D
    n = got.points_fitted
    tau = ref.plan_time(ref_meas.t)
    q = plan.position(tau[(tau >= 0) & (tau <= plan.gait_end)])
    extents = np.sqrt(np.linalg.eigvalsh(np.cov(q[:, :2].T)))
    rho_min, rho = float(extents.min()), float(np.sqrt(np.sum(extents ** 2)))
    v = float(np.sqrt(np.mean(np.sum(np.gradient(q, 1 / 200.0, axis=0) ** 2, axis=1))))
    duration = float(np.ptp(meas.t))
    k = 6.0  # standard errors allowed
    sd_rot = noise / (rho_min * math.sqrt(n))  # rad
    sd_pos = noise / math.sqrt(n)  # mm, the centroid
    sd_time = noise / (v * math.sqrt(n))  # s, the offset at the recording's middle
    sd_rate = sd_time * math.sqrt(12.0) / duration  # the slope of a linear clock over the recording
    floor = 1e-5  # the solvers' own tolerance (noise-free runs agree to ~1e-7 in rad and s) ...
    floor_mm = 1e-3  # ... and to ~1e-4 mm at a lever of thousands of mm from the tracker

    # expected tracker -> plan map: the reference fit after undoing the known transform
    want_r = ref.rotation @ X.rotation.T
    want_c = ref.translation - want_r @ X.translation
    # the plan is planar (z = 0): the plan's in-plane rows are determined, the lateral row up to its sign
    assert np.abs(got.rotation[:2] - want_r[:2]).max() <= k * sd_rot + floor
    assert min(np.abs(got.rotation[2] - s * want_r[2]).max() for s in (1, -1)) <= k * sd_rot + floor
    centre = X.rotation @ np.array([25.0, -336.0, 0.0]) + X.translation  # a point on the path, tracker frame
    diff = got.apply(centre[None])[0] - (want_r @ centre + want_c)
    assert np.abs(diff[:2]).max() <= k * (sd_pos + rho * sd_rot) + floor_mm
    # the clock: rate, the time at the middle of the recording, and the offset (plan time 0) beyond it
    # 0.3 ppm: with the physics' converged 62.5 us step (issue 19) noise-free fits agree to ~1.7e-7
    assert abs(got.clock_ratio - ref.clock_ratio) <= k * sd_rate + 3e-7
    t_mid = float(np.mean(meas.t))
    assert abs(got.plan_time(np.array([t_mid]))[0] - ref.plan_time(np.array([t_mid]))[0]) <= k * sd_time + floor
    lever = abs(t_mid - ref.time_offset_s)
    assert abs(got.time_offset_s - ref.time_offset_s) <= k * (sd_time + lever * sd_rate) + floor
    # the reference itself: the robot lags its plan (a servo), by less than 0.1 s
    assert 0.0 <= ref.time_offset_s - X.time_offset_s <= 0.1
    assert got.residual_rms_mm == pytest.approx(ref.residual_rms_mm, abs=3 * noise + 1e-5)


def test_a_mirrored_tracker_frame_fits_as_well_as_a_rotated_one(plan, trace):
    r = random_transform(7, False, (100.0, 200.0, 300.0), 1.0, 0.0)
    m = random_transform(7, True, (100.0, 200.0, 300.0), 1.0, 0.0)
    a = tk.track(plan, measured_from(trace, r)[0])
    b = tk.track(plan, measured_from(trace, m)[0])
    assert np.linalg.det(b.alignment.rotation) * np.linalg.det(m.rotation) > 0 or b.alignment.mirrored is None
    assert a.alignment.mirrored is None and b.alignment.mirrored is None  # planar path: undetermined
    # equal up to the CSV's 0.1 um digits
    assert b.overall.rms_d == pytest.approx(a.overall.rms_d, abs=1e-4)
    assert b.overall.max_d == pytest.approx(a.overall.max_d, abs=1e-3)


def _plan_exact(plan, ratio: float, offset: float, noise: float, seed: int = 3) -> tk.Measured:
    """A recording of the plan itself (no physics): only the clock and the noise differ."""
    rng = np.random.default_rng(seed)
    t = offset - 0.3 + np.arange(int((CYCLES + 0.6) / ratio * 200)) / 200.0
    p = plan.position((t - offset) * ratio) + rng.normal(0, noise, (t.size, 3))
    return tk.Measured(t, p, 0, ("t", "x", "y", "z"), "mm", "given")


def test_clock_drift_is_fitted_when_measurable_and_recovered(plan):
    ratio = 1.0 / (1.0 + 800e-6)
    al = tk.align(plan, _plan_exact(plan, ratio, 1.7, 0.1))
    assert al.clock_ratio_fitted
    assert abs(al.clock_ratio - ratio) <= 6 * al.clock_ratio_sigma
    assert al.time_offset_s == pytest.approx(1.7, abs=6 * al.time_offset_sigma_s + 1e-6)


def test_clock_ratio_stays_one_when_it_does_not_differ_measurably(plan):
    al = tk.align(plan, _plan_exact(plan, 1.0, 0.9, 0.3))
    assert not al.clock_ratio_fitted and al.clock_ratio == 1.0
    assert al.time_offset_s == pytest.approx(0.9, abs=6 * al.time_offset_sigma_s + 1e-6)
    assert al.residual_rms_mm == pytest.approx(0.3 * math.sqrt(3), rel=0.1)  # the noise, nothing else


# ----------------------------------------------------------------------------- the deviation


def test_reports_the_deviation_the_physics_produced(plan, trace):
    res = tk.track(plan, measured_from(trace, IDENTITY)[0])
    assert res.trusted, res.refusal
    # the fit's residual is at most the raw deviation of the walk against its plan at zero lag, and at most
    # the best pure time shift (an independent 1-D search): the fit minimises over a superset of both
    w = (trace.t >= 0) & (trace.t <= plan.gait_end)
    raw = trace.points[w] - plan.position(trace.t[w])
    raw_rms = float(np.sqrt(np.mean(np.sum(raw ** 2, axis=1))))
    shift = minimize_scalar(lambda lag: np.mean(np.sum((trace.points[w] - plan.position(trace.t[w] - lag)) ** 2,
                                                       axis=1)), bounds=(-0.2, 0.2), method="bounded")
    assert res.overall.rms_d <= math.sqrt(shift.fun) + 1e-3 <= raw_rms + 1e-3
    # the report is the aligned measurement minus the plan at the aligned times, over the whole cycles only
    whole = np.zeros(res.tau.shape, dtype=bool)
    for c in res.cycles:
        whole |= (res.tau >= c.start_s) & (res.tau < c.start_s + plan.period)
    dev = (res.aligned - res.planned_points)[whole]
    assert res.overall.max_d == pytest.approx(float(np.linalg.norm(dev, axis=1).max()), abs=1e-9)
    assert res.overall.max_x == pytest.approx(float(np.abs(dev[:, 0]).max()), abs=1e-9)
    assert res.overall.rms_d == pytest.approx(float(np.sqrt(np.mean(np.sum(dev ** 2, axis=1)))), abs=1e-9)
    assert len(res.cycles) == CYCLES - 1  # LH lifts off at T/2: the last cycle runs past the gait
    assert max(c.stats.max_d for c in res.cycles) <= res.overall.max_d + 1e-12
    assert all(c.liftoff_mm is not None and c.touchdown_mm is not None for c in res.cycles)


def test_the_report_does_not_depend_on_where_the_tracker_stood(plan, trace):
    a = tk.track(plan, measured_from(trace, IDENTITY)[0])
    b = tk.track(plan, measured_from(trace, random_transform(11, True, (-800.0, 1500.0, 40.0), 3.25, 0.0))[0])
    assert b.overall.rms_d == pytest.approx(a.overall.rms_d, abs=1e-3)
    assert b.overall.max_d == pytest.approx(a.overall.max_d, abs=1e-2)
    assert b.alignment.time_offset_s - 3.25 == pytest.approx(a.alignment.time_offset_s, abs=1e-4)


def test_planned_step_lift_backswing_and_retraction_are_the_trajectorys(plan):
    f = tk._planned_features(plan)
    p = plan.params
    assert f.step_mm == pytest.approx(p.step, abs=0.05)
    assert f.lift_mm == pytest.approx(p.lift, abs=0.05)
    assert f.backswing_mm == pytest.approx(p.backswing, abs=0.05)
    assert f.retraction_mm == pytest.approx(p.retraction, abs=0.05)


def test_a_recording_of_the_plan_itself_measures_the_planned_step_and_lift(plan):
    res = tk.track(plan, _plan_exact(plan, 1.0, 0.5, 0.0))
    assert res.overall.max_d < 1e-3
    for c in res.cycles:
        assert c.step_mm == pytest.approx(res.planned.step_mm, abs=0.05)
        assert c.lift_mm == pytest.approx(res.planned.lift_mm, abs=0.05)
        assert c.backswing_mm == pytest.approx(res.planned.backswing_mm, abs=0.05)
        assert c.liftoff_mm < 1e-3 and c.touchdown_mm < 1e-3


def test_the_example_in_docs_recovers_its_known_tracker_placement(tmp_path):
    """docs/track-example.csv (docs/track_example.py) against the default trot program it was made from."""
    from pathlib import Path

    docs = Path(__file__).resolve().parent.parent / "docs"
    truth = json.loads((docs / "track-example.truth.json").read_text())
    robot, gait = default_robot(), get_gait("trot")  # the program `zmc-gait generate --trajectory quintic` writes
    prog = generate(robot, "quintic", TrajectoryParams(duty=default_duty(robot, gait)), gait, template="trot",
                    cycles=truth["cycles"], dt=0.01, leg="LH", allow_violations=False, strict=True)
    assert prog.table.sha256 == truth["table_sha256"]
    atomic_write_many(prog.files(tmp_path / "trot.bas"))
    res = tk.track_files(tmp_path / "trot.bas", docs / "track-example.csv")
    assert res.trusted, res.refusal
    assert res.measured.points_skipped == truth["rows_missing"]
    assert 0.0 <= res.alignment.time_offset_s - truth["time_offset_s"] <= 0.1  # the servo lag, absorbed
    assert not res.alignment.time_offset_ambiguous  # the recording shows the robot standing before the gait
    assert abs(res.alignment.clock_ratio - 1.0) <= 6 * res.alignment.clock_ratio_sigma
    # the in-plane part of the tracker's placement: the fit maps a tracker point of the plan back to it
    r_true = np.array(truth["rotation_leg_to_tracker"])
    on_path = np.array([[0.0, -346.4, 0.0], [65.0, -346.4, 0.0], [25.0, -326.4, 0.0]])
    back = res.alignment.apply(on_path @ r_true.T + np.array(truth["translation_mm"]))
    # the fit absorbs the mean of the walk's deviation into its translation (and a little into its rotation):
    # at most the RMS deviation, about 1.8 mm here
    assert np.abs(back[:, :2] - on_path[:, :2]).max() <= res.overall.rms_d
    assert len(res.cycles) == truth["cycles"] - 1


def test_a_recording_from_mid_gait_is_reported_with_its_offset_known_modulo_the_cycle(plan, trace):
    X = random_transform(4, False, (10.0, 20.0, 30.0), 2.0, 0.0)
    t, p, missing = ts.to_tracker(trace, X, rate_hz=200.0, noise_mm=0.05, start_s=1.2, end_s=3.3, seed=4)
    res = tk.track(plan, tk.read_measured(ts.tracker_csv(t, p, missing)))
    assert res.trusted, res.refusal
    al = res.alignment
    assert al.time_offset_ambiguous
    # the phase is right: the offset is the truth plus the servo lag, plus a whole number of cycles
    # (wrapped into [-T/2, T/2): a lag a few microseconds below zero is no lag, not almost a whole cycle)
    lag = (al.time_offset_s - X.time_offset_s + plan.period / 2) % plan.period - plan.period / 2
    assert -1e-3 <= lag <= 0.1
    assert len(res.cycles) >= 1


def test_an_endless_program_is_tracked_from_its_start(tmp_path, trace):
    prog = generate(default_robot(), "quintic", TrajectoryParams(), get_gait("trot"), template="trot", cycles=0,
                    dt=0.01, leg="LH", allow_violations=False, strict=True)
    atomic_write_many(prog.files(tmp_path / "loop.bas"))
    endless = tk.load_plan(tmp_path / "loop.bas", "LH")
    assert endless.cycles == 0 and endless.gait_end == math.inf
    res = tk.track(endless, measured_from(trace, IDENTITY)[0])
    assert res.trusted, res.refusal
    assert not res.alignment.time_offset_ambiguous and 0.0 <= res.alignment.time_offset_s <= 0.1
    assert len(res.cycles) == CYCLES - 1  # the recording ends with the walk


# ----------------------------------------------------------------------------- refusals


def test_refuses_a_file_in_metres_read_as_millimetres_and_says_which_unit(plan, trace):
    t, p, missing = ts.to_tracker(trace, IDENTITY, rate_hz=200.0)
    text = ts.tracker_csv(t, p, missing, units="m").replace(" [m]", "")  # no unit in the header
    res = tk.track(plan, tk.read_measured(text))
    assert not res.trusted and "--units m" in res.refusal
    d = res.to_dict()
    assert d["max_deviation_mm"] is None and d["rms_deviation_mm"] is None and d["cycles"] == 0


def test_refuses_a_path_of_another_shape(plan):
    rng = np.random.default_rng(5)
    t = np.arange(0, 5, 0.005)
    p = np.cumsum(rng.normal(0, 1.0, (t.size, 3)), axis=0)  # a random walk of the right size
    p = (p - p.mean(axis=0)) / p.std() * 25.0
    res = tk.track(plan, tk.Measured(t, p, 0, ("t", "x", "y", "z"), "mm", "given"))
    assert not res.trusted and res.refusal
    assert res.to_dict()["max_deviation_mm"] is None


# ----------------------------------------------------------------------------- the file


def test_header_units_columns_and_missing_rows_are_read():
    text = "# tracker export\nIndex;Time (ms);Foot X [m];Foot Y [m];Foot Z [m]\n" + "".join(
        f"{i};{i * 10};{0.001 * i};{-0.3};{'' if i % 7 == 3 else 0.0}\n" for i in range(40))
    m = tk.read_measured(text)
    assert m.units == "m" and m.units_source == "header"
    assert m.points_skipped == 6 and m.t.size == 34
    assert m.t[1] == pytest.approx(0.01) and m.points[1, 0] == pytest.approx(1.0) and m.points[0, 1] == -300.0


def test_columns_and_rate_can_be_given():
    text = "a,b,c,d\n" + "".join(f"{i},{i},{2 * i},{3 * i}\n" for i in range(30))
    m = tk.read_measured(text, columns=("a", "b", "c", "d"), units="m")
    assert m.points[2].tolist() == [2000.0, 4000.0, 6000.0]
    r = tk.read_measured(text, columns=("2", "3", "4"), rate_hz=50.0)
    assert r.t[3] == pytest.approx(0.06) and r.points[3].tolist() == [3.0, 6.0, 9.0]


@pytest.mark.parametrize("text, words", [
    ("a,b,c\n1,2,3\n", "no time column"),
    ("t,x,y,z\n0,1,2,3\n0.1,1,2,3\n0.1,1,2,3\n", "time not increasing"),
    ("t,x,y,z\n0,1,2,3\n-1,1,2,3\n", "time not increasing"),
    ("t,x [in],y [in],z [in]\n0,1,2,3\n", "unknown unit 'in'"),
    ("t [min],x,y,z\n0,1,2,3\n", "unknown time unit"),
    ("t,x,y,z\n0,1,two,3\n", "line 2"),
    ("", "empty"),
])
def test_bad_files_get_one_line(text, words):
    with pytest.raises(ParameterError, match=words) as e:
        tk.read_measured(text)
    assert "\n" not in str(e.value)


def test_ambiguous_or_unknown_columns_ask_for_columns():
    with pytest.raises(ParameterError, match="2 columns look like x.*--columns"):
        tk.read_measured("t,x,marker x,y,z\n0,1,1,2,3\n")
    with pytest.raises(ParameterError, match="'q', which is not in the header"):
        tk.read_measured("t,x,y,z\n0,1,2,3\n", columns=("t", "q", "y", "z"))


def test_an_unknown_units_option_is_refused():
    with pytest.raises(ParameterError, match="unknown unit 'ft'.*mm, m"):
        tk.read_measured("t,x,y,z\n0,1,2,3\n", units="ft")


def test_fewer_points_than_a_cycle_is_bad_input(plan):
    t = np.arange(0, 0.6, 0.01)
    with pytest.raises(ParameterError, match="fewer points than a cycle"):
        tk.track(plan, tk.Measured(t, np.zeros((t.size, 3)), 0, ("t", "x", "y", "z"), "mm", "given"))


def test_input_size_is_bounded(monkeypatch, tmp_path):
    f = tmp_path / "big.csv"
    f.write_text("t,x,y,z\n" + "0,0,0,0\n" * 100)
    monkeypatch.setattr(tk, "MAX_BYTES", 200)
    with pytest.raises(InputError, match="more than the limit of 200"):
        tk.load_measured(f)


def test_a_special_measured_file_is_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)  # no writer: a blocking open would hang
    with pytest.raises(InputError, match="it is a FIFO, not a regular file"):
        tk.load_measured(fifo)
    with pytest.raises(InputError, match="it is a character device, not a regular file"):
        tk.load_measured("/dev/zero")


# ----------------------------------------------------------------------------- the command


def invoke(*args):
    return CliRunner().invoke(cli.main, [str(a) for a in args])


def test_track_command_writes_report_and_plot(program, trace, tmp_path):
    X = random_transform(2, False, (500.0, -200.0, 1000.0), 1.5, 100.0)
    t, p, missing = ts.to_tracker(trace, X, rate_hz=200.0, noise_mm=0.1, dropout=0.03, seed=2)
    csv = tmp_path / "m.csv"
    csv.write_text(ts.tracker_csv(t, p, missing))
    rep, png = tmp_path / "r.json", tmp_path / "p.png"
    r = invoke("track", program, csv, "--leg", "LH", "--report", rep, "--plot", png)
    assert r.exit_code == 0, r.output
    d = json.loads(rep.read_text())
    for key in ("max_deviation_mm", "rms_deviation_mm", "time_offset_s", "cycles", "points_used",
                "points_skipped", "alignment_residual_mm"):
        assert key in d
    assert d["points_skipped"] == int(missing.sum()) and d["cycles"] == CYCLES - 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "paper" in r.output and "< 5 mm" in r.output


def test_track_command_bad_file_exits_2_with_one_line(program, tmp_path, cli_run):
    csv = tmp_path / "m.csv"
    csv.write_text("a,b,c\n1,2,3\n")
    r = cli_run("track", program, csv)
    assert r.returncode == 2 and "no time column" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_track_command_refusal_exits_1_and_says_why(program, trace, tmp_path):
    t, p, missing = ts.to_tracker(trace, IDENTITY, rate_hz=200.0)
    csv = tmp_path / "m.csv"
    csv.write_text(ts.tracker_csv(t, p, missing, units="m").replace(" [m]", ""))
    rep = tmp_path / "r.json"
    r = invoke("track", program, csv, "--report", rep)
    assert r.exit_code == 1 and "--units m" in r.output
    assert json.loads(rep.read_text())["max_deviation_mm"] is None


@pytest.mark.parametrize("body, fragment", [
    ("t,x,y,z\n0,0,0,0\n1e298,1,1,1\n", "out of range (allowed: |value| <= 1e+07 s)"),
    ("t,x,y,z\n0,1e150,0,0\n0.01,1,1,1\n", "out of range (allowed: |value| <= 1e+09 mm)"),
    ("t,x,y,z\n0,0,0,0\n90000,1,1,1\n", "the recording lasts 90000 s (allowed: at most 86400 s)"),
])
def test_a_measured_value_beyond_its_bound_is_one_line(body, fragment):
    with pytest.raises(ParameterError, match=re.escape(fragment)):
        tk.read_measured(body, source="m.csv")


# ----------------------------------------------------------------------------- issue 18: whole cycles, the right leg


def test_overall_figures_come_from_whole_cycles_only(plan, trace):
    """A deviation planted in the partial cycle before the first whole one is in no figure."""
    t, p, missing = ts.to_tracker(trace, IDENTITY, rate_hz=200.0)
    first = plan.leg_cycle_starts(until=plan.gait_end)[0]
    edge = (t > first - 0.15) & (t < first - 0.05)  # inside the gait, just before LH's first lift-off
    assert edge.sum() >= 15
    p = p.copy()
    p[edge, 1] += 15.0
    res = tk.track(plan, tk.read_measured(ts.tracker_csv(t, p, missing)))
    assert res.trusted, res.refusal
    assert res.overall.max_d == pytest.approx(max(c.stats.max_d for c in res.cycles), abs=1e-12)
    assert res.overall.max_d < 8.0  # the 15 mm at the edge is not reported as the overall maximum
    assert np.linalg.norm(res.aligned - res.planned_points, axis=1).max() > 12.0  # ... though it is in the samples


@functools.lru_cache(maxsize=None)
def _trace_of(leg: str) -> ts.FootTrace:
    return ts.foot_trace(default_robot(), "quintic", TrajectoryParams(), get_gait("trot"), float(CYCLES), leg,
                         settle_s=SETTLE_S)


def test_a_recording_of_another_leg_is_refused_naming_the_leg_it_fits(program, trace):
    """LH's recording held against LF's plan: half a cycle out of phase, so inside the gait window it fits
    within the physics' few mm; the holds before and after the gait show it is a leg in step with LH."""
    lf, others = tk.load_plans(program, "LF")
    assert {o.leg for o in others} == {"LH", "RF", "RH"}
    m = measured_from(trace, IDENTITY)[0]  # the LH recording
    assert tk.track(lf, m).trusted  # without the other legs' plans the wrong leg passed (the issue's false result)
    res = tk.track(lf, m, others=others)
    assert not res.trusted and "fits leg LH or RF better than leg LF" in res.refusal and "--leg LH" in res.refusal
    assert res.to_dict()["max_deviation_mm"] is None


def test_the_right_leg_is_not_refused_for_a_leg_in_step_with_it(program, trace):
    lh, others = tk.load_plans(program, "LH")
    res = tk.track(lh, measured_from(trace, IDENTITY)[0], others=others)
    assert res.trusted, res.refusal  # RF moves in step with LH: it fits no better, so no refusal


def test_track_command_refuses_another_legs_recording_with_exit_1(program, tmp_path):
    rf = _trace_of("RF")
    t, p, missing = ts.to_tracker(rf, IDENTITY, rate_hz=200.0)
    f = tmp_path / "rf.csv"
    f.write_text(ts.tracker_csv(t, p, missing))
    r = CliRunner().invoke(cli.main, ["track", program, str(f), "--leg", "RH"])
    assert r.exit_code == 1 and "fits leg LH or RF better than leg RH" in r.output


def test_rate_with_a_time_column_ignores_the_time_column():
    text = "t,x,y,z\n" + "".join(f"{9 * i},{i},{2 * i},{3 * i}\n" for i in range(30))
    m = tk.read_measured(text, rate_hz=100.0)
    assert m.t[3] == pytest.approx(0.03) and m.points[3].tolist() == [3.0, 6.0, 9.0]
    assert m.columns == ("x", "y", "z")


def test_a_size_refusal_does_not_blame_units_the_header_named(plan, trace):
    t, p, missing = ts.to_tracker(trace, IDENTITY, rate_hz=200.0)
    text = ts.tracker_csv(t, p * 0.5, missing)  # half size, in a file whose header says mm
    res = tk.track(plan, tk.read_measured(text))
    assert not res.trusted and "times the size" in res.refusal
    assert "--units" not in res.refusal and "wrong units" not in res.refusal
    assert "the unit mm is from the header" in res.refusal


def test_a_clock_refusal_names_rate_only_when_it_was_given():
    al = tk.Alignment(np.eye(3), np.zeros(3), None, 0.0, 0.0, False, 1.05, 0.0, True, 1.0, 0.0, 0.0, 100, True, "")
    no_rate = tk.Measured(np.arange(3.0), np.zeros((3, 3)), 0, ("t", "x", "y", "z"), "mm", "default")
    assert "--rate" not in tk._rate_refusal(al, no_rate)
    assert "wrong --rate 50 Hz" in tk._rate_refusal(al, tk.Measured(np.arange(3.0), np.zeros((3, 3)), 0,
                                                                    ("x", "y", "z"), "mm", "default", 50.0))
