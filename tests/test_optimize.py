"""`zmc-gait optimize`: the Optuna study against the physics check (issue 12).

Studies are tiny (a handful of trials, 1 s walks) so the file runs in well under a minute.
"""

from __future__ import annotations

import json
import os
import tomllib

import optuna
import pytest
from click.testing import CliRunner

import cli
from codegen.analysis import optimize as opt
from codegen.errors import InputError, OutputError, ParameterError
from codegen.motion.gait import get_gait
from codegen.model.robot import default_robot
from codegen.analysis.study_store import open_store

ROBOT = default_robot()
WALK_S = 1.0


def invoke(*args):
    return CliRunner().invoke(cli.main, [str(a) for a in args])


def _config(**kw) -> opt.StudyConfig:
    return opt.StudyConfig(seconds=WALK_S, **kw)


def test_infeasible_candidates_are_recorded_but_never_simulated(tmp_path, monkeypatch):
    simulated = []
    real = opt.simulate_candidate

    def spy(robot, config, kind, params, threads=1):
        simulated.append(params)
        return real(robot, config, kind, params, threads)

    monkeypatch.setattr(opt, "simulate_candidate", spy)
    # lifts up to 150 mm break the hip soft limits in much of the box
    cfg = _config(bounds=(("lift", 10.0, 150.0),), sampler="random", seed=3)
    study = opt.run_study(ROBOT, cfg, trials=8, storage=f"journal:{tmp_path / 's.log'}")
    infeasible = [t for t in study.trials if opt.trial_info(t).get("feasible") is False]
    feasible = [t for t in study.trials if opt.trial_info(t).get("feasible") is True]
    assert infeasible and feasible
    assert all(t.state == optuna.trial.TrialState.PRUNED and opt.trial_info(t)["reason"] for t in infeasible)
    assert len(simulated) == len(feasible)
    trot = get_gait("trot")
    assert all(opt.check_candidate(ROBOT, "quintic", p, trot).ok for p in simulated)
    assert {round(p.lift, 9) for p in simulated} == {round(opt.trial_info(t)["params"]["lift"], 9) for t in feasible}


def test_a_candidate_beyond_the_soft_limits_is_infeasible_with_the_generators_message():
    base = _config().base_params(ROBOT)
    f = opt.check_candidate(ROBOT, "quintic", base.with_(lift=100.0), get_gait("trot"))
    assert not f.ok and "soft_limit" in f.reason


def test_a_table_larger_than_the_controllers_table_is_infeasible():
    from dataclasses import replace

    small = replace(ROBOT, controller=replace(ROBOT.controller, table_size=100))
    f = opt.check_candidate(small, "quintic", _config().base_params(ROBOT), get_gait("trot"))
    assert not f.ok and "TABLE" in f.reason


def test_a_resumed_study_continues_where_it_stopped(tmp_path):
    storage = f"journal:{tmp_path / 's.log'}"
    cfg = _config(seed=1)
    first = opt.run_study(ROBOT, cfg, trials=3, storage=storage)
    before = [(t.number, t.params) for t in first.trials]
    again = opt.run_study(ROBOT, cfg, trials=5, storage=storage)
    after = [(t.number, t.params) for t in again.trials]
    assert [n for n, _ in after] == [0, 1, 2, 3, 4]
    assert after[:3] == before  # the first three are the same trials, not new ones
    done = opt.run_study(ROBOT, cfg, trials=5, storage=storage)  # nothing left to do
    assert len(done.trials) == 5


def test_a_study_with_other_settings_is_refused_not_mixed(tmp_path):
    storage = f"journal:{tmp_path / 's.log'}"
    opt.run_study(ROBOT, _config(), trials=1, storage=storage, study_name="x")
    with pytest.raises(ParameterError, match="other settings"):
        opt.run_study(ROBOT, _config(terrains=("slope:5",)), trials=2, storage=storage, study_name="x")


def test_best_toml_reproduces_its_reported_objectives_with_physics_params(tmp_path):
    best = tmp_path / "best.toml"
    r = invoke("optimize", "--trials", 3, "--seconds", WALK_S, "--objective", "slip,energy", "--terrain", "flat",
               "--storage", f"journal:{tmp_path / 's.log'}", "-o", best, "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    doc = tomllib.loads(best.read_text())
    p = invoke("physics", "--params", best, "--seconds", WALK_S, "--format", "json")
    assert p.exit_code == 0, p.output
    (d,) = json.loads(p.stdout)
    assert d["trajectory"] == doc["trajectory"]["kind"] == "quintic"
    assert d["mean_slip_mm_per_step"] == pytest.approx(doc["objectives"]["slip"], rel=1e-9)
    assert d["cost_of_transport"] == pytest.approx(doc["objectives"]["energy"], rel=1e-9)


def test_generate_reads_the_best_toml_parameters(tmp_path):
    best = tmp_path / "best.toml"
    best.write_text('[trajectory]\nkind = "cubic"\nlift = 27.0\nperiod = 1.2\n')
    r = invoke("generate", "--params", best, "--dry-run")
    assert r.exit_code == 0, r.output
    assert "cubic" in r.stdout and "27" in r.stdout


def test_command_line_options_win_over_the_params_file(tmp_path):
    best = tmp_path / "best.toml"
    best.write_text('[trajectory]\nkind = "quintic"\nlift = 27.0\n')
    kw = {"lift": 20.0, "step": 50.0}
    assert opt.apply_params_file(best, kw, explicit={"lift"}) == "quintic" and kw["lift"] == 20.0
    opt.apply_params_file(best, kw, explicit=set())
    assert kw["lift"] == 27.0


@pytest.mark.parametrize("text", ['lift = 3\n', '[trajectory]\nlift = "x"\n', '[trajectory]\nwarp = 1\n',
                                  '[trajectory]\nkind = "spline"\n'])
def test_a_bad_params_file_is_one_line_exit_2(tmp_path, text):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = invoke("physics", "--params", bad, "--seconds", 0.5)
    assert r.exit_code == 2 and "params file" in r.output and "Traceback" not in r.output


def test_a_special_bounds_or_params_file_is_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # no writer: a blocking open would hang
    with pytest.raises(InputError, match="bounds file .*it is a FIFO, not a regular file"):
        opt.load_bounds_file(fifo, "quintic")
    with pytest.raises(InputError, match="params file /dev/zero: it is a character device"):
        opt.load_params_file("/dev/zero")


def test_report_lists_every_trial_with_parameters_objectives_and_feasibility(tmp_path):
    rep = tmp_path / "r.json"
    r = invoke("optimize", "--trials", 4, "--seconds", WALK_S, "--bound", "lift=10:150", "--sampler", "random",
               "--storage", f"journal:{tmp_path / 's.log'}", "--report", rep, "--plot", tmp_path / "c.png")
    assert r.exit_code == 0, r.output
    doc = json.loads(rep.read_text())
    assert [t["number"] for t in doc["trials"]] == [0, 1, 2, 3]
    assert doc["trials"][0]["start"] and doc["trials"][0]["params"]["lift"] == 20.0
    for t in doc["trials"]:
        assert t["feasible"] in (True, False)
        assert (t["values"] is None) == (not t["feasible"])
    assert set(doc["baselines"]) == {"quintic", "cycloid", "cubic"}
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "starting point" in r.output


def test_two_local_workers_share_one_journal_study(tmp_path):
    storage = f"journal:{tmp_path / 's.log'}"
    study = opt.run_study(ROBOT, _config(), trials=4, storage=storage, workers=2)
    assert opt.finished(study) == 4


@pytest.mark.parametrize("args, words", [
    (["--objective", "speed"], "unknown objective"),
    (["--bound", "warp=1:2"], "NAME=LO:HI"),
    (["--bound", "lift=30:10"], "LO <= HI"),
    (["--terrain", "hill"], "terrain"),
    (["--storage", "nowhere"], "storage"),
])
def test_bad_optimize_input_is_one_line_exit_2(tmp_path, args, words):
    r = invoke("optimize", "--trials", 1, "--seconds", WALK_S, *args)
    assert r.exit_code == 2 and words in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("url", ["journal:/dev/zero", "sqlite:////dev/null"])
def test_a_storage_file_that_is_not_a_regular_file_is_refused(url):
    with pytest.raises(OutputError, match="only regular files"):
        open_store(url)
