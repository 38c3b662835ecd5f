"""The main job (`zmc-gait run`) end to end on the built-in robot."""

from __future__ import annotations

import json

from codegen.model.robot import default_robot
from hil.job import run_job


def test_main_job_passes_every_stage_on_the_default_robot(tmp_path):
    result = run_job(default_robot(), tmp_path, cycles=2, physics_seconds=1.0)
    assert [s.name for s in result.stages] == ["compare", "plot", "generate", "hil sim", "physics"]
    assert result.passed, result.summary()
    report = json.loads((tmp_path / "trot.report.json").read_text())
    assert report["passed"] is True and {c["name"] for c in report["checks"]} >= {"segment_ends", "closure", "foot_path"}
    for s in result.stages:
        for f in s.files:
            assert f.exists() and f.stat().st_size > 0


def test_run_command_exits_2_on_bad_input_and_writes_nothing(cli_run, tmp_path):
    out = tmp_path / "out"
    r = cli_run("run", out, "--step", "400")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) >= 1
    assert "Traceback" not in r.stderr and r.stderr.strip().splitlines()[-1].startswith("zmc-gait: error:")
    assert not out.exists() or not any(out.iterdir())
