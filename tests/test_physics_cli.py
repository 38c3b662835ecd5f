"""`zmc-gait physics` as a user runs it (short walks; in-process except for the exit-code checks)."""

from __future__ import annotations

import json

from click.testing import CliRunner

import cli
from codegen.analysis import physics as phys


def invoke(*args):
    return CliRunner().invoke(cli.main, [str(a) for a in args])


def test_physics_json_is_a_list_with_one_object_per_trajectory():
    r = invoke("physics", "--trajectory", "all", "--seconds", "1", "--format", "json")
    assert r.exit_code == 0, r.stderr
    data = json.loads(r.stdout)
    assert [d["trajectory"] for d in data] == ["quintic", "cycloid", "cubic"]
    assert all(d["seconds"] == 1.0 and d["paper_mm"] == 50.0 for d in data)


def test_physics_friction_option_reaches_the_model():
    r = invoke("physics", "--trajectory", "cubic", "--seconds", "0.5", "--friction", "0.3", "--format", "json")
    d = json.loads(r.stdout)[0]
    assert d["friction"] == 0.3 and d["assumptions"]["physics.friction"] == 0.3


def test_physics_table_lists_the_assumptions_and_reports_progress_on_stderr():
    r = invoke("physics", "--trajectory", "quintic", "--seconds", "1")
    assert r.exit_code == 0, r.stderr
    assert "displacement, mm" in r.stdout and "physics.hip_spacing_mm = 600.0" in r.stdout
    assert "physics: quintic:" in r.stderr


def test_physics_plot_writes_a_png(tmp_path):
    out = tmp_path / "walk.png"
    r = invoke("physics", "--trajectory", "all", "--seconds", "1", "--plot", out, "--timestep", "0.00025")
    assert r.exit_code == 0, r.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_physics_plot_with_a_bad_suffix_is_one_line_and_exit_2(cli_run, tmp_path):
    r = cli_run("physics", "--seconds", "1", "--plot", tmp_path / "walk.jpg")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith("zmc-gait: error: plot file")
    assert not (tmp_path / "walk.jpg").exists()


def test_physics_rejects_a_trajectory_outside_the_choices(cli_run):
    r = cli_run("physics", "--trajectory", "bezier")
    assert r.returncode == 2 and "bezier" in r.stderr


def test_physics_drive_and_terrain_options_reach_the_model():
    r = invoke("physics", "--trajectory", "cubic", "--seconds", "1", "--drive", "ideal", "--terrain",
               "slope:5,mu:0.6", "--format", "json")
    assert r.exit_code in (0, 1), r.output  # 1: the gate may find a loaded swing foot uphill; JSON is written anyway
    d = json.loads(r.stdout)[0]
    assert (d["drive"], d["terrain"], d["friction"]) == ("ideal", "slope:5,mu:0.6", 0.6)


def test_physics_perturb_states_each_measure_as_a_range_over_the_declared_runs():
    # a coarse step: this checks the report's form, not the physics (21 walks)
    r = invoke("physics", "--trajectory", "cubic", "--seconds", "1", "--perturb", "--timestep", "0.00025")
    assert r.exit_code == 0, r.output
    n = len(phys.PERTURBATIONS)
    assert f"{n} declared perturbations" in r.stdout and "total slip per step, mm" in r.stdout
    assert " .. " in r.stdout and "friction 0.6" in r.stdout


def test_physics_rejects_an_unknown_terrain_in_one_line(cli_run):
    res = cli_run("physics", "--seconds", "0.5", "--terrain", "hill")
    assert res.returncode == 2 and "terrain" in res.stderr and "Traceback" not in res.stderr


def test_physics_timestep_option_reaches_the_model():
    r = invoke("physics", "--trajectory", "cubic", "--seconds", "1", "--timestep", "0.0002", "--format", "json")
    d = json.loads(r.stdout)[0]
    assert d["timestep_s"] == 0.0002 and d["assumptions"]["physics.timestep_s"] == 0.0002


def test_physics_timestep_below_1e_5_is_refused_in_one_line(cli_run):
    res = cli_run("physics", "--seconds", "1", "--timestep", "5e-6")
    assert res.returncode == 2 and "--timestep" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_physics_perturb_json_has_every_run_and_the_spread():
    r = invoke("physics", "--trajectory", "cubic", "--seconds", "1", "--perturb", "--format", "json",
               "--timestep", "0.00025")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert len(doc["runs"]) == len(phys.PERTURBATIONS) and doc["runs"]["friction 0.6"][0]["friction"] == 0.6
    nominal, lo, _, hi = doc["spread"]["mean_slip_mm_per_step"][0]
    assert lo <= nominal <= hi
