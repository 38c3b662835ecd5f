"""`zmc-gait generate`: golden files (syrupy) and the command as a user runs it.

Goldens live under tests/__snapshots__/test_generate/ as plain files (.bas, .csv,
.json), compared byte for byte.  After an intended change of output, regenerate
them with ``pytest tests/test_generate.py --snapshot-update`` and review the diff.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from syrupy.extensions.single_file import SingleFileSnapshotExtension, WriteMode

from codegen import __version__
from codegen.motion.gait import get_gait
from codegen.program.render import generate
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams
from tests.cli_entry import run_entry


class BasSnapshot(SingleFileSnapshotExtension):
    _write_mode = WriteMode.BINARY
    file_extension = "bas"


class CsvSnapshot(SingleFileSnapshotExtension):
    _write_mode = WriteMode.BINARY
    file_extension = "csv"


class JsonSnapshot(SingleFileSnapshotExtension):
    _write_mode = WriteMode.BINARY
    file_extension = "json"


CASES = {
    "trot-quintic": dict(kind="quintic", template="trot"),
    "trot-cycloid": dict(kind="cycloid", template="trot"),
    "trot-cubic": dict(kind="cubic", template="trot"),
    "single-leg-quintic": dict(kind="quintic", template="single-leg"),
    "player-quintic": dict(kind="quintic", template="player"),
}


def library_program(kind: str, template: str):
    robot = default_robot()
    return generate(robot, kind, TrajectoryParams(h1=robot.leg.h1), get_gait("trot"), template=template)


@pytest.fixture(scope="module", params=list(CASES))
def golden_case(request):
    return request.param, library_program(**CASES[request.param])


def test_golden_bas(golden_case, snapshot):
    _, prog = golden_case
    assert prog.bas.encode("ascii") == snapshot.use_extension(BasSnapshot)


def test_golden_pulses_csv(golden_case, snapshot):
    _, prog = golden_case
    assert prog.csv.encode("ascii") == snapshot.use_extension(CsvSnapshot)


def test_golden_manifest(golden_case, snapshot):
    _, prog = golden_case
    assert prog.manifest_json.encode("ascii") == snapshot.use_extension(JsonSnapshot)


# ----------------------------------------------------------------------------- manifest content


def test_manifest_hashes_match_the_files(golden_case):
    import hashlib

    _, prog = golden_case
    m = json.loads(prog.manifest_json)
    assert m["sha256"]["bas"] == hashlib.sha256(prog.bas.encode()).hexdigest()
    assert m["sha256"]["pulses_csv"] == hashlib.sha256(prog.csv.encode()).hexdigest() == m["table"]["sha256"]


def test_manifest_records_inputs_robot_assumed_and_checks(golden_case):
    name, prog = golden_case
    m = json.loads(prog.manifest_json)
    robot = default_robot()
    assert m["tool"] == {"name": "zmc-gait", "version": __version__}
    assert m["inputs"]["trajectory"] == CASES[name]["kind"] and m["inputs"]["template"] == CASES[name]["template"]
    assert m["inputs"]["params"]["step"] == 50.0 and m["inputs"]["cycles"] == 10
    assert m["robot"] == json.loads(json.dumps(robot.to_dict()))
    assert set(m["assumed"]) == set(robot.assumed)
    assert m["checks"]["passed"] is True and set(m["checks"]["results"].values()) == {"passed"}


def test_manifest_json_is_sorted_and_stable(golden_case):
    _, prog = golden_case
    text = prog.manifest_json
    assert text == json.dumps(json.loads(text), sort_keys=True, indent=2) + "\n"


# ----------------------------------------------------------------------------- the command


def test_cli_writes_the_three_files_with_the_library_bytes(cli_run, tmp_path):
    # --duty 0.5: the library program of the goldens (the paper's duty; the CLI's trot default is the robot's 0.65)
    r = cli_run("generate", "--trajectory", "cycloid", "--duty", "0.5", "-o", tmp_path / "out" / "walk.bas")
    assert r.returncode == 0, r.stderr
    prog = library_program("cycloid", "trot")
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["walk.bas", "walk.manifest.json", "walk.pulses.csv"]
    assert (out / "walk.bas").read_bytes() == prog.bas.encode()
    assert (out / "walk.pulses.csv").read_bytes() == prog.csv.encode()
    assert (out / "walk.manifest.json").read_bytes() == prog.manifest_json.encode()


def test_cli_output_is_byte_identical_across_runs(cli_run, tmp_path):
    a = cli_run("generate", "--template", "player", "-o", tmp_path / "a" / "p.bas")
    b = cli_run("generate", "--template", "player", "-o", tmp_path / "b" / "p.bas")
    assert a.returncode == b.returncode == 0
    for name in ("p.bas", "p.pulses.csv", "p.manifest.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_cli_single_leg_writes_two_columns(cli_run, tmp_path):
    r = cli_run("generate", "--template", "single-leg", "--leg", "RH", "-o", tmp_path / "leg.bas")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "leg.pulses.csv").read_text().split("\n")[0] == "tick,axis6,axis7"


def write_robot(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


VIOLATING = {
    "pulse_rate": ("[motors]\nmax_pulse_hz = 20000.0\n", "exceeds max_pulse_hz 20000"),
    "accel": ("[motors]\nmax_accel = 100000.0\n", "exceeds max_accel 100000"),
    "soft_limit": ("[motors]\nsoft_min_deg = -5.0\nsoft_max_deg = 5.0\n", "beyond the soft limit"),
    "float_range": ("[motors]\npulses_per_rev = 100000000\nmax_pulse_hz = 1e9\nmax_accel = 1e13\n",
                    "not exact in a 32-bit float TABLE"),
}


@pytest.mark.parametrize("kind", list(VIOLATING))
def test_cli_refuses_each_violation_kind_in_one_line_and_writes_nothing(cli_run, tmp_path, kind):
    toml, text = VIOLATING[kind]
    robot = write_robot(tmp_path, toml)
    out = tmp_path / "out"
    r = cli_run("generate", "--robot", robot, "-o", out / "trot.bas")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"zmc-gait: error: {kind}: axis ")
    assert text in r.stderr and " at t=" in r.stderr
    assert not out.exists() or list(out.iterdir()) == []


def test_cli_allow_violations_writes_and_says_so(cli_run, tmp_path):
    robot = write_robot(tmp_path, VIOLATING["pulse_rate"][0])
    r = cli_run("generate", "--robot", robot, "--allow-violations", "-o", tmp_path / "t.bas")
    assert r.returncode == 0, r.stderr
    assert "' WARNING: written with --allow-violations" in (tmp_path / "t.bas").read_text()
    m = json.loads((tmp_path / "t.manifest.json").read_text())
    assert m["checks"]["passed"] is False and m["inputs"]["allow_violations"] is True


def test_cli_failure_leaves_earlier_files_untouched(cli_run, tmp_path):
    ok = cli_run("generate", "-o", tmp_path / "t.bas")
    assert ok.returncode == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    robot = write_robot(tmp_path, VIOLATING["accel"][0])
    bad = cli_run("generate", "--robot", robot, "--trajectory", "cubic", "-o", tmp_path / "t.bas")
    assert bad.returncode == 2
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name != "robot.toml"}
    assert after == before


def test_cli_dry_run_prints_the_summary_and_writes_nothing(cli_run, tmp_path):
    r = cli_run("generate", "--dry-run", "-o", tmp_path / "out" / "t.bas", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "samples: 100 per cycle" in r.stdout and "table: 101 rows x 8 axes" in r.stdout
    assert "program: " in r.stdout and "checks: passed" in r.stdout
    assert "wiring: 6 local pulse axes, 2 EtherCAT drives; fits ZMC432-V2 (robot file's model); start flag MODBUS_REG(9000)" \
        in r.stdout.splitlines()
    assert all(f"{a} " in r.stdout for a in ("LF.hip", "RH.knee"))
    assert list(tmp_path.iterdir()) == []


def test_cli_dry_run_with_a_violation_shows_it_and_exits_2(cli_run, tmp_path):
    robot = write_robot(tmp_path, VIOLATING["pulse_rate"][0])
    r = cli_run("generate", "--dry-run", "--robot", robot)
    assert r.returncode == 2
    assert "violation(s)" in r.stdout and r.stderr.startswith("zmc-gait: error: pulse_rate: ")


def test_cli_dry_run_summary_shows_peaks_against_limits(cli_run):
    r = cli_run("generate", "--dry-run", "--trajectory", "cubic", "--duty", "0.5")
    prog = library_program("cubic", "trot")
    assert r.stdout == prog.summary
    assert "/ 500000" in r.stdout and "/ 4000000" in r.stdout


def test_cli_without_output_is_a_usage_error(cli_run):
    r = cli_run("generate")
    assert r.returncode == 2 and "-o/--output is required" in r.stderr


def test_cli_bad_dt_exits_2_naming_dt_and_the_servo_period(cli_run, tmp_path):
    r = cli_run("generate", "--dt", "0.0025", "-o", tmp_path / "t.bas")
    assert r.returncode == 2
    assert r.stderr.strip() == ("zmc-gait: error: dt=0.0025 s must be a whole number of servo periods "
                                "(servo period 0.001 s)")
    assert list(tmp_path.iterdir()) == []


def test_cli_unreachable_trajectory_exits_2_and_writes_nothing(cli_run, tmp_path):
    r = cli_run("generate", "--step", "400", "-o", tmp_path / "t.bas")
    assert r.returncode == 2 and "out of reach" in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["out/", "out/.bas"])
def test_cli_output_that_names_no_file_is_refused(cli_run, tmp_path, name):
    """`-o out/` used to write out.bas beside out/; `-o out/.bas` wrote out/.bas.bas."""
    r = cli_run("generate", "-o", name, cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert f"output must name a file such as out/trot.bas, got {name!r}" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_a_failing_companion_file_leaves_the_old_program_in_place(cli_run, tmp_path):
    """All three files are staged before any is renamed: the old NAME.bas survives a failed write."""
    assert cli_run("generate", "-o", tmp_path / "t.bas").returncode == 0
    old = (tmp_path / "t.bas").read_bytes()
    (tmp_path / "t.pulses.csv").unlink()
    (tmp_path / "t.pulses.csv").mkdir()  # the companion cannot be written
    r = cli_run("generate", "--trajectory", "cubic", "-o", tmp_path / "t.bas")
    assert r.returncode == 2 and f"cannot write {tmp_path / 't.pulses.csv'}: it is a directory" in r.stderr
    assert (tmp_path / "t.bas").read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.bas", "t.manifest.json", "t.pulses.csv"]


def test_header_and_manifest_show_the_duty_in_force(tmp_path):
    """--duty overrides the gait's default; the header's gait line used to show the default (0.5) anyway."""
    robot = default_robot()
    prog = generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1, duty=0.6), get_gait("trot"))
    assert "' gait: trot (phase offsets LF 0.0, RF 0.5, LH 0.5, RH 0.0; duty 0.6)" in prog.bas.split("\r\n")
    assert "'   duty = 0.6" in prog.bas.split("\r\n")
    assert prog.manifest["inputs"]["gait"]["duty"] == 0.6 == prog.manifest["inputs"]["params"]["duty"]


# ----------------------------------------------------------------------------- programs the controller cannot run


def entry(*args):
    """Run cli.entry in-process (tests/cli_entry.py): (exit code, stdout, stderr)."""
    r = run_entry(*args)
    return r.returncode, r.stdout, r.stderr


REFUSED = {
    "pulse atype on axis 6": ("[legs.RH.hip]\natype = 1\nbus_node = -1\n",
                              "axis 6 (RH.hip) has pulse ATYPE 1, but ZMC432-V2 has local pulse outputs on axes 0..5 only"),
    "axis beyond max_axes": ("[legs.RH.knee]\naxis = 40\n", "axis 40 (RH.knee) is beyond ZMC432-V2's axes 0..31"),
    "table beyond table_size": ("[controller]\ntable_start = 319500\n",
                                "TABLE(319500..320307) does not fit ZMC432-V2's TABLE of 320000 entries"),
    "declared table smaller": ("[controller]\ntable_size = 800\n", "TABLE(0..807) does not fit ZMC432-V2's TABLE of 800"),
    "e-stop input": ("[controller]\nestop_input = 24\n", "controller.estop_input = 24 is beyond ZMC432-V2's inputs IN(0..23)"),
    "stop input": ("[controller]\nstop_input = 99\n", "controller.stop_input = 99 is beyond ZMC432-V2's inputs"),
    "running output": ("[controller]\nrunning_output = 12\n", "controller.running_output = 12 is beyond ZMC432-V2's outputs OP(0..11)"),
    "start flag register": ("[controller]\nstart_flag_reg = 10000\n",
                            "controller.start_flag_reg: MODBUS_REG(10000) is beyond ZMC432-V2's registers MODBUS_REG(0..9999)"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_generate_refuses_a_program_the_controller_cannot_run_in_one_line(tmp_path, case):
    toml, text = REFUSED[case]
    robot = write_robot(tmp_path, toml)
    out = tmp_path / "out"
    code, _, err = entry("generate", "--robot", robot, "-o", out / "trot.bas")
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("zmc-gait: error: the program does not fit the controller: ")
    assert text in err
    assert not out.exists()


@pytest.mark.parametrize("toml", [
    "[controller]\ntable_start = 1000000000000\n",
    "[controller]\nestop_input = 1000000000\n",
    "[legs.LF.hip]\naxis = 1000000000\n",
])
def test_huge_table_start_input_or_axis_exits_2_in_one_line_not_0(tmp_path, toml):
    """Issue 11 item 9: these used to write a program the controller cannot run, and exit 0."""
    robot = write_robot(tmp_path, toml)
    code, _, err = entry("generate", "--robot", robot, "-o", tmp_path / "out" / "t.bas")
    assert code == 2 and err.count("\n") == 1 and err.startswith("zmc-gait: error: ")
    assert not (tmp_path / "out").exists()


def test_player_table_overlapping_the_start_flag_is_refused(tmp_path):
    robot = write_robot(tmp_path, "[controller]\nstart_flag_reg = 100\n")
    code, _, err = entry("generate", "--template", "player", "--robot", robot,
                         "-o", tmp_path / "p.bas")
    assert code == 2 and err.count("\n") == 1
    assert "controller.start_flag_reg (MODBUS_REG(100..100)) overlaps the player's table registers" in err


def test_dry_run_refuses_a_program_that_does_not_fit_too(tmp_path):
    robot = write_robot(tmp_path, REFUSED["pulse atype on axis 6"][0])
    code, _, err = entry("generate", "--dry-run", "--robot", robot)
    assert code == 2 and "has pulse ATYPE 1" in err


def test_default_robot_generates_no_pulse_atype_on_an_axis_from_six_on():
    """Issue 9: the built-in robot's program runs on a stock ZMC432-V2 (6 local pulse axes)."""
    prog = library_program("quintic", "trot")
    (atype,) = [s for s in prog.bas.split("\r\n") if s.startswith("ATYPE = ")]
    (base,) = [s for s in prog.bas.split("\r\n") if s.startswith("BASE(")]
    axes = [int(a) for a in base[5:-1].split(",")]
    for axis, t in zip(axes, (int(v) for v in atype[len("ATYPE = "):].split(","))):
        assert t not in (1, 4, 7) or axis < 6, (axis, t)
    assert prog.manifest["requirements"]["axes"][6] == {"axis": 6, "atype": 65, "bus_node": 0, "motor": "RH.hip"}


def test_manifest_records_wiring_controller_model_and_start_flag():
    m = library_program("quintic", "trot").manifest
    assert [(w["axis"], w["motor"], w["atype"], w["bus_node"]) for w in m["wiring"]][5:] == [
        (5, "LH.knee", 1, -1), (6, "RH.hip", 65, 0), (7, "RH.knee", 65, 1)]
    assert m["wiring"][6]["axis_address"] == (-1 << 16) + 1 and m["wiring"][0]["axis_address"] is None
    assert m["controller_model"]["local_pulse_axes"] == 6 and m["controller_model"]["bus_nodes"] == 2
    assert m["start"]["flag_reg"] == 9000 and m["requirements"]["bus_nodes"] == 2
    assert m["requirements"]["table_entries"] == 101 * 8


def test_single_leg_on_local_axes_needs_no_bus():
    m = library_program("quintic", "single-leg").manifest
    assert m["requirements"]["bus_nodes"] == 0 and [w["atype"] for w in m["wiring"]] == [1, 1]
