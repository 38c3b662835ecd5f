"""The paper's figure families (codegen.analysis.plots) and the `plot` command."""

from __future__ import annotations

import functools
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from click.testing import CliRunner

import cli
from codegen.analysis import plots
from codegen.errors import ParameterError, UnreachableError
from codegen.motion.kinematics import solve_leg
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams, make

PAPER = TrajectoryParams()
ROBOT = default_robot()
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@functools.lru_cache(maxsize=None)
def rendered(name: str, fmt: str) -> tuple[bytes, bytes]:
    """Two independent renders of one figure (cached across tests)."""
    return (plots.render_figure(name, PAPER, ROBOT, fmt), plots.render_figure(name, PAPER, ROBOT, fmt))


@functools.lru_cache(maxsize=None)
def built(name: str):
    return plots.figure(name, PAPER, ROBOT)


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == PNG_SIGNATURE
    return struct.unpack(">II", data[16:24])


# ----------------------------------------------------------------------------- rendering


@pytest.mark.parametrize("name", plots.FIGURES)
def test_png_is_a_960_by_600_image(name):
    assert png_size(rendered(name, "png")[0]) == (960, 600)


@pytest.mark.parametrize("name", plots.FIGURES)
def test_png_is_not_trivial(name):
    assert len(rendered(name, "png")[0]) > 30_000


@pytest.mark.parametrize("name", plots.FIGURES)
def test_svg_is_well_formed_and_not_trivial(name):
    data = rendered(name, "svg")[0]
    root = ET.fromstring(data)
    assert root.tag.endswith("svg") and len(data) > 30_000


@pytest.mark.parametrize("fmt", ["png", "svg"])
@pytest.mark.parametrize("name", plots.FIGURES)
def test_two_renders_are_byte_identical(name, fmt):
    a, b = rendered(name, fmt)
    assert a == b


def test_svg_carries_no_date_or_creator():
    data = rendered("paths", "svg")[0]
    assert b"<dc:date>" not in data and b"Matplotlib v" not in data


def test_png_carries_no_software_stamp():
    assert b"Software" not in rendered("paths", "png")[0]


def test_two_processes_write_byte_identical_svg(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"p{i}.svg"
        subprocess.run([sys.executable, "-m", "cli", "plot", "--figure", "acceleration", "-o", str(out)],
                       check=True, capture_output=True)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


# ----------------------------------------------------------------------------- content


@pytest.mark.parametrize("name", plots.FIGURES)
def test_every_axes_has_labels_with_units(name):
    fig = built(name)
    for ax in fig.axes:
        assert "(" in ax.get_ylabel() and ")" in ax.get_ylabel()
    assert "(" in fig.axes[-1].get_xlabel()


@pytest.mark.parametrize("name", plots.FIGURES)
def test_every_figure_has_a_legend_and_a_title(name):
    fig = built(name)
    assert fig.legends or any(ax.get_legend() for ax in fig.axes)
    assert (fig.get_suptitle() or fig.axes[0].get_title()).strip()


@pytest.mark.parametrize("name", ["paths", "displacement", "velocity", "acceleration", "joints", "joint-velocity"])
def test_comparison_figures_show_the_three_trajectories(name):
    fig = built(name)
    labels = {t.get_text() for leg in [*fig.legends, *(ax.get_legend() for ax in fig.axes)] if leg
              for t in leg.get_texts()}
    assert {"bionic quintic", "composite cycloid", "cubic polynomial"} <= labels


def test_motors_figure_labels_all_eight_motors():
    labels = [t.get_text().split()[0] for t in built("motors").legends[0].get_texts()]
    assert sorted(labels) == sorted(m.name for m in ROBOT.motors)


def test_motors_figure_spans_two_cycles():
    assert built("motors").axes[-1].get_xlim() == (0.0, 2.0 * PAPER.period)


def test_paths_figure_has_equal_aspect():
    assert built("paths").axes[0].get_aspect() == 1.0


def test_paths_figure_draws_the_envelopes_from_the_ground():
    lines = [ln for ln in built("paths").axes[0].get_lines() if ln.get_label() == "bionic quintic"]
    x, h = lines[0].get_data()
    assert (x.min(), x.max(), h.min(), h.max()) == pytest.approx((-15.0, 65.0, 0.0, 20.0), abs=1e-6)


def test_acceleration_figure_shows_the_cubic_jump_at_touchdown():
    cubic = [ln for ln in built("acceleration").axes[1].get_lines() if ln.get_label() == "cubic polynomial"]
    t, ay = cubic[0].get_data()
    at_touchdown = ay[np.isclose(t, PAPER.t_swing, rtol=0, atol=1e-12)]
    assert sorted(at_touchdown) == pytest.approx([0.0, 1920.0], abs=1e-6)


def test_cycle_samples_take_both_sides_of_touchdown():
    s = plots.cycle_samples(make("cubic", PAPER))
    assert np.count_nonzero(s.t == PAPER.t_swing) == 2


def test_joint_rates_match_central_differences_of_ik():
    # independent: differentiate IK numerically on a fine grid
    tr = make("quintic", PAPER)
    t = np.linspace(0.01, 0.99, 200)
    h = 1e-6
    for name in ("LH", "LF"):  # LF is mirrored in x
        leg = ROBOT.leg_by_name(name)
        _, _, w1, w2 = plots.joint_rates(ROBOT, leg, tr.sample(t))
        up, dn = tr.sample(t + h), tr.sample(t - h)
        a, b = solve_leg(ROBOT, leg, up.x, up.y), solve_leg(ROBOT, leg, dn.x, dn.y)
        assert w1 == pytest.approx((a.theta1 - b.theta1) / (2 * h), abs=1e-5)
        assert w2 == pytest.approx((a.theta2 - b.theta2) / (2 * h), abs=1e-5)


def test_joints_figure_starts_at_the_rest_pose():
    hip = [ln for ln in built("joints").axes[0].get_lines() if ln.get_label() == "bionic quintic"][0]
    knee = [ln for ln in built("joints").axes[1].get_lines() if ln.get_label() == "bionic quintic"][0]
    assert (hip.get_ydata()[0], knee.get_ydata()[0]) == pytest.approx((-120.0, 60.0), abs=1e-6)


# ----------------------------------------------------------------------------- errors and files


def test_unknown_figure_is_a_parameter_error():
    with pytest.raises(ParameterError, match="figure must be one of paths"):
        plots.figure("fig12", PAPER, ROBOT)


def test_unknown_trajectory_kind_is_a_parameter_error():
    with pytest.raises(ParameterError, match="trajectory must be one of"):
        plots.figure("motors", PAPER, ROBOT, kind="ellipse")


@pytest.mark.parametrize("suffix", [".jpg", ".pdf", ""])
def test_bad_suffix_names_the_allowed_ones_and_writes_nothing(tmp_path, suffix):
    path = tmp_path / f"fig{suffix}"
    with pytest.raises(ParameterError, match=r"\.png or \.svg"):
        plots.save_figure("paths", PAPER, ROBOT, path)
    assert list(tmp_path.iterdir()) == []


def test_suffix_is_case_insensitive():
    assert plots.format_for("FIG.SVG") == "svg"


def test_save_figure_writes_what_render_figure_returns(tmp_path):
    path = tmp_path / "paths.svg"
    plots.save_figure("paths", PAPER, ROBOT, path)
    assert path.read_bytes() == rendered("paths", "svg")[0]
    assert [p.name for p in tmp_path.iterdir()] == ["paths.svg"]


def test_failed_render_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "paths.png"
    path.write_bytes(b"old")

    def boom(*a, **k):
        raise RuntimeError("render failed")

    monkeypatch.setattr(plots, "figure_bytes", boom)
    with pytest.raises(RuntimeError):
        plots.save_figure("paths", PAPER, ROBOT, path)
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["paths.png"]


def test_unreachable_parameters_raise_before_writing(tmp_path):
    path = tmp_path / "j.png"
    with pytest.raises(UnreachableError, match="leg LH"):
        plots.save_figure("joints", PAPER.with_(step=500.0, lift=300.0), ROBOT, path)
    assert not path.exists()


# ----------------------------------------------------------------------------- CLI


def test_cli_figure_choices_are_the_library_figures():
    assert cli.FIGURE_NAMES == plots.FIGURES


def test_cli_plot_writes_a_png(tmp_path):
    out = tmp_path / "motors.png"
    res = CliRunner().invoke(cli.main, ["plot", "--figure", "motors", "--gait", "walk", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert png_size(out.read_bytes()) == (960, 600)


def test_cli_plot_output_equals_the_library_render(tmp_path):
    out = tmp_path / "v.svg"
    CliRunner().invoke(cli.main, ["plot", "--figure", "velocity", "-o", str(out)])
    assert out.read_bytes() == plots.render_figure("velocity", PAPER, ROBOT, "svg")


def test_cli_plot_bad_suffix_exits_2_with_one_line_and_no_file(tmp_path):
    out = tmp_path / "v.gif"
    res = CliRunner().invoke(cli.main, ["plot", "--figure", "velocity", "-o", str(out)])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1 and ".png or .svg" in res.stderr
    assert not out.exists()


def test_cli_plot_requires_a_figure(tmp_path):
    res = CliRunner().invoke(cli.main, ["plot", "-o", str(tmp_path / "x.png")])
    assert res.exit_code == 2 and "--figure" in res.output
