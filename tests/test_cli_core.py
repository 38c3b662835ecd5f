"""The sample / angles / robot commands as a user runs them."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from codegen.trajectory import TrajectoryParams, make


def test_sample_csv_header_and_rows_follow_the_contract(cli_run):
    r = cli_run("sample", "--trajectory", "quintic", "--dt", "0.01")
    assert r.returncode == 0, r.stderr
    rows = list(csv.reader(io.StringIO(r.stdout)))
    assert rows[0] == ["t", "x", "y", "vx", "vy", "ax", "ay"]
    assert len(rows) == 1 + 100
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == pytest.approx(0.99)


def test_sample_values_are_repr_exact(cli_run):
    r = cli_run("sample", "--trajectory", "cubic", "--dt", "0.1")
    rows = list(csv.reader(io.StringIO(r.stdout)))[1:]
    s = make("cubic", TrajectoryParams()).sample(np.arange(10) * 0.1)
    assert [float(row[1]) for row in rows] == s.x.tolist()


def test_sample_json_has_the_csv_columns(cli_run):
    r = cli_run("sample", "--trajectory", "cycloid", "--dt", "0.25", "--format", "json")
    data = json.loads(r.stdout)
    assert list(data) == ["t", "x", "y", "vx", "vy", "ax", "ay"] and len(data["t"]) == 4


def test_angles_has_one_row_per_leg_per_sample(cli_run):
    r = cli_run("angles", "--dt", "0.5", "--cycles", "1")
    rows = list(csv.reader(io.StringIO(r.stdout)))
    assert rows[0] == ["t", "leg", "theta1", "theta2", "motor_hip", "motor_knee"]
    assert [row[1] for row in rows[1:]] == ["LF", "RF", "LH", "RH"] * 2
    assert float(rows[1][2]) == pytest.approx(-120.0) and float(rows[1][3]) == pytest.approx(60.0)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["sample", "--step", "0"], "step must be > 0"),
        (["sample", "--period", "-1"], "period must be > 0"),
        (["sample", "--duty", "1"], "duty must be inside (0, 1)"),
        (["sample", "--lift", "nan"], "not a finite number"),
        (["angles", "--step", "300"], "leg "),
    ],
)
def test_bad_input_is_one_line_and_exit_2(cli_run, tmp_path, args, needle):
    out = tmp_path / "out.csv"
    r = cli_run(*args, "-o", out)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_malformed_robot_file_is_one_line_and_exit_2(cli_run, tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text("[linkage]\nc_mm = -3\n")
    r = cli_run("angles", "--robot", bad)
    assert r.returncode == 2 and "linkage.c_mm must be > 0, got -3" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_robot_init_writes_a_file_that_robot_show_reads(cli_run, tmp_path):
    p = tmp_path / "my.toml"
    assert cli_run("robot", "init", p).returncode == 0
    r = cli_run("robot", "show", "--robot", p)
    assert r.returncode == 0 and "c_mm" in r.stdout and "ASSUMED" in r.stdout
    again = cli_run("robot", "init", p)
    assert again.returncode == 2 and "exists" in again.stderr


def test_robot_show_json_lists_assumed(cli_run):
    data = json.loads(cli_run("robot", "show", "--format", "json").stdout)
    assert "linkage.c_mm" in data["assumed"] and data["leg"]["h1"] == pytest.approx(346.41016151377545)


def test_same_inputs_give_identical_bytes(cli_run):
    a = cli_run("angles", "--dt", "0.05").stdout
    b = cli_run("angles", "--dt", "0.05").stdout
    assert a == b and len(a) > 1000


def one_line_error(r):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zmc-gait: error: ") and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_tiny_dt_is_refused_by_name_not_a_traceback(cli_run, tmp_path):
    out = tmp_path / "s.csv"
    line = one_line_error(cli_run("sample", "--dt", "1e-300", "-o", out))
    assert "dt=1e-300 s gives" in line and "at most 1000000" in line
    assert list(tmp_path.iterdir()) == []


def test_output_onto_a_directory_names_it_and_leaves_no_temporary(cli_run, tmp_path):
    line = one_line_error(cli_run("angles", "--dt", "0.1", "-o", tmp_path))
    assert line == f"zmc-gait: error: cannot write {tmp_path}: it is a directory (give a file name)"
    assert list(tmp_path.iterdir()) == [] and list(tmp_path.parent.glob(f".{tmp_path.name}.*")) == []


def test_output_below_a_regular_file_names_the_output_not_a_temporary(cli_run, tmp_path):
    (tmp_path / "f").write_text("x")
    target = tmp_path / "f" / "a.csv"
    line = one_line_error(cli_run("sample", "--dt", "0.1", "-o", target))
    assert line.startswith(f"zmc-gait: error: cannot write {target}: ") and ".tmp" not in line


def test_output_into_a_missing_directory_creates_it(cli_run, tmp_path):
    target = tmp_path / "new" / "deeper" / "s.csv"
    r = cli_run("sample", "--dt", "0.25", "-o", target)
    assert r.returncode == 0, r.stderr
    assert target.read_text().startswith("t,x,y,vx,vy,ax,ay\n")


def test_robot_file_with_one_input_for_stop_and_estop_is_refused(cli_run, tmp_path):
    p = tmp_path / "r.toml"
    p.write_text("[controller]\nestop_input = 2\nstop_input = 2\n")
    line = one_line_error(cli_run("generate", "--dry-run", "--robot", p))
    assert "controller.stop_input (2) must differ from controller.estop_input (2)" in line


def test_help_texts_give_units_and_defaults(cli_run):
    for cmd in ("sample", "angles", "generate"):
        text = " ".join(cli_run(cmd, "--help").stdout.split())
        assert "Step length S, mm. [default: 50.0]" in text and "Gait cycle T, s. [default: 1.0]" in text
        assert "Sample period" in text and "[default: 0.0" in text
