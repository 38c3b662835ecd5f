"""``hil sim``: generated programs replayed on the simulated ZMC432, tampering, the CLI contract."""

from __future__ import annotations


import json
import re
import shutil
from pathlib import Path

import pytest

from codegen.program import render
from codegen.errors import ParameterError
from codegen.fileio import atomic_write_many
from codegen.motion.gait import get_gait
from codegen.model.robot import default_robot
from codegen.motion.trajectory import TrajectoryParams
from hil.controller import Trace
from codegen.model.robotfile import robot_from_manifest
from hil.sim import companion_paths, format_report, parse_inputs_script, simulate_program

KINDS = ("quintic", "cycloid", "cubic")
TEMPLATES = ("trot", "single-leg", "player")


def _generate(out: Path, kind: str, template: str, cycles: int = 2, robot=None) -> Path:
    robot = robot or default_robot()
    prog = render.generate(robot, kind, TrajectoryParams(h1=robot.leg.h1), get_gait("trot"),
                           template=template, cycles=cycles)
    files = prog.files(out / f"{kind}-{template}.bas")
    atomic_write_many(files)
    return out / f"{kind}-{template}.bas"


@pytest.fixture(scope="module")
def programs(tmp_path_factory):
    out = tmp_path_factory.mktemp("programs")
    return {(k, t): _generate(out, k, t) for k in KINDS for t in TEMPLATES}


def _copy(program: Path, dest: Path, name: str, text: str | None = None) -> Path:
    """A copy of a program with its table and manifest under a new name (optionally new text)."""
    pulses, manifest = companion_paths(program)
    target = dest / f"{name}.bas"
    target.write_bytes(program.read_bytes() if text is None else text.encode("ascii"))
    shutil.copy(pulses, dest / f"{name}.pulses.csv")
    shutil.copy(manifest, dest / f"{name}.manifest.json")
    return target


def _lines(program: Path) -> list[str]:
    return program.read_bytes().decode("ascii").split("\r\n")


# ----------------------------------------------------------------------------- generated programs pass


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("template", TEMPLATES)
def test_every_generated_program_passes(programs, kind, template):
    res = simulate_program(programs[kind, template])
    assert res.report.passed, [c.detail for c in res.report.failures]
    names = [c.name for c in res.report.checks]
    assert "segment_ends" in names and "foot_path" in names and res.report.cycles == 2
    assert ("phase" in names) == (template != "single-leg")
    assert ("player" in names) == (template == "player")


def test_the_player_is_fed_through_the_modbus_registers(programs):
    res = simulate_program(programs["quintic", "player"])
    c = res.report.check("player")
    assert c.passed and "status MODBUS_REG(1) = 2 (done)" in c.detail
    assert res.report.check("segment_ends").passed


def test_an_endless_program_passes_until_the_time_limit(tmp_path):
    prog = _generate(tmp_path, "cycloid", "trot", cycles=0)
    res = simulate_program(prog, seconds=3.2)
    assert res.trace.timed_out and res.report.passed
    assert "endless program (cycles=0): 2 full cycle(s)" in res.report.check("completed").detail


# ----------------------------------------------------------------------------- tampering


def _table_entry(lines: list[str], index: int) -> tuple[int, int]:
    """The line of ``TABLE(start, v0, v1, ...)`` that fills TABLE(index), and the field of it (1 = v0)."""
    for k, line in enumerate(lines):
        if line.startswith("TABLE("):
            fields = line[len("TABLE("):-1].split(",")
            start = int(fields[0])
            if start <= index < start + len(fields) - 1:
                return k, index - start + 1
    raise AssertionError(f"no TABLE line fills TABLE({index})")


def test_one_changed_table_value_fails_segment_ends_precisely(programs, tmp_path):
    src = programs["quintic", "trot"]
    lines = _lines(src)
    i, j = _table_entry(lines, 42)  # TABLE(42): row 5, column 2 = RF.hip
    vals = lines[i][len("TABLE("):-1].split(",")
    old = int(vals[j])
    vals[j] = str(old + 7)
    lines[i] = "TABLE(" + ",".join(vals) + ")"
    res = simulate_program(_copy(src, tmp_path, "val", "\r\n".join(lines)))
    c = res.report.check("segment_ends")
    t0 = res.report.t0
    assert not c.passed and (c.axis, c.motor, c.tick) == (2, "RF.hip", t0 + 50)
    assert f"RF.hip (axis 2) at tick {t0 + 50} (cycle 1, row 5): expected {old} pulses, replayed {old + 7}" in c.detail


def test_a_changed_move_ptabs_tick_count_fails_with_how_late(programs, tmp_path):
    src = programs["quintic", "trot"]
    text = src.read_bytes().decode("ascii")
    assert text.count("MOVE_PTABS(10,") == 1
    res = simulate_program(_copy(src, tmp_path, "ticks", text.replace("MOVE_PTABS(10,", "MOVE_PTABS(11,")))
    c = res.report.check("segment_ends")
    t0 = res.report.t0
    assert not c.passed and c.tick == t0 + 10
    assert f"row 1 is reached at tick {t0 + 11} instead (1 tick late: segments last 10 ticks in the table)" in c.detail


def test_a_deleted_table_line_fails_at_its_first_entry(programs, tmp_path):
    src = programs["cubic", "trot"]
    lines = _lines(src)
    i = next(k for k, line in enumerate(lines) if line.startswith("TABLE(") and not line.startswith("TABLE(0,"))
    start = int(lines[i][len("TABLE("):].split(",")[0])
    row, col = divmod(start, 8)
    res = simulate_program(_copy(src, tmp_path, "del", "\r\n".join(lines[:i] + lines[i + 1:])))
    c = res.report.check("segment_ends")
    assert not c.passed and c.axis == col and f"(cycle 1, row {row})" in c.detail and c.actual == 0


def test_a_deleted_move_ptabs_line_fails_segment_ends(programs, tmp_path):
    src = programs["quintic", "single-leg"]
    lines = [line for line in _lines(src) if "MOVE_PTABS(" not in line]
    res = simulate_program(_copy(src, tmp_path, "nomove", "\r\n".join(lines)))
    assert not res.report.passed and not res.report.check("segment_ends").passed


def test_a_changed_player_tick_count_fails(programs, tmp_path):
    src = programs["cycloid", "player"]
    text = src.read_bytes().decode("ascii")
    assert "MOVE_PTABS(zc_ticks," in text
    res = simulate_program(_copy(src, tmp_path, "ptick", text.replace("MOVE_PTABS(zc_ticks,", "MOVE_PTABS(zc_ticks + 1,")))
    c = res.report.check("segment_ends")
    assert not c.passed and "1 tick late" in c.detail


def test_a_robot_with_a_low_pulse_rate_limit_fails_pulse_rate(programs, tmp_path, cli_run):
    robot_file = tmp_path / "low.toml"
    assert cli_run("robot", "init", robot_file).returncode == 0
    text = robot_file.read_text()
    lines = [("max_pulse_hz = 20000.0" if line.startswith("max_pulse_hz ") else line) for line in text.splitlines()]
    robot_file.write_text("\n".join(lines) + "\n")
    r = cli_run("hil", "sim", programs["quintic", "trot"], "--robot", robot_file)
    assert r.returncode == 1
    row = next(line for line in r.stdout.splitlines() if line.startswith("pulse_rate"))
    assert "FAIL" in row and "pulses/s > max_pulse_hz 20000" in row
    assert re.search(r": 1 of \d+ checks failed: pulse_rate$", r.stderr.strip())


# ----------------------------------------------------------------------------- the command line


def test_hil_sim_prints_an_aligned_table_and_exits_0(programs, cli_run):
    r = cli_run("hil", "sim", programs["quintic", "trot"])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["check", "result", "detail"]
    col = lines[0].index("result")
    assert all(line[col:col + 4] == "PASS" for line in lines[1:-1] if not line.startswith("note: "))
    assert re.match(r"quintic-trot\.bas: (\d+) checks, \1 passed, 0 failed", lines[-1])


def test_hil_sim_writes_report_trace_and_plot_before_failing(programs, tmp_path, cli_run):
    src = programs["quintic", "trot"]
    bad = _copy(src, tmp_path, "t", src.read_bytes().decode("ascii").replace("MOVE_PTABS(10,", "MOVE_PTABS(11,"))
    rep, npz, png = tmp_path / "r.json", tmp_path / "t.npz", tmp_path / "p.png"
    r = cli_run("hil", "sim", bad, "--report", rep, "--trace", npz, "--plot", png)
    assert r.returncode == 1
    data = json.loads(rep.read_text())
    assert data["passed"] is False
    seg = next(c for c in data["checks"] if c["name"] == "segment_ends")
    assert seg["passed"] is False and "1 tick late" in seg["detail"] and seg["axis"] == 0
    tr = Trace.load(str(npz))
    assert tr.dpos.shape[1] == 8 and tr.ticks.size == data["trace"]["ticks"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000


def test_the_plot_is_byte_identical_across_runs(programs, tmp_path, cli_run):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    for p in (a, b):
        assert cli_run("hil", "sim", programs["cubic", "single-leg"], "--plot", p).returncode == 0
    assert a.read_bytes() == b.read_bytes()


def test_console_dash_writes_print_output_exactly_and_the_table_to_stderr(tmp_path, cli_run):
    prog = tmp_path / "hello.bas"
    prog.write_text("' hand written\r\nPRINT \"first line\"\r\nx = 2\r\n?x * 21\r\nPRINT \"a\";\"b\"\r\n")
    r = cli_run("hil", "sim", prog, "--console", "-")
    assert r.returncode == 0, r.stderr
    assert r.stdout == "first line\n42\nab\n"
    assert "segment_ends  n/a     no pulse table" in r.stderr


def test_console_file_gets_one_line_per_print(tmp_path, cli_run):
    prog = tmp_path / "p.bas"
    prog.write_text("FOR i = 1 TO 3\n  PRINT i\nNEXT i\n")
    out = tmp_path / "console.txt"
    assert cli_run("hil", "sim", prog, "--console", out).returncode == 0
    assert out.read_text() == "1\n2\n3\n"


def test_a_parse_error_is_one_located_line_and_exit_2(tmp_path, cli_run):
    prog = tmp_path / "bad.bas"
    prog.write_text("PRINT 1\nWHILE 1\nPRINT 2\n")
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("zmc-gait: error: ") and f"{prog.name}:2:" in lines[0]


@pytest.mark.parametrize("what", ["program", "pulses", "inputs"])
def test_an_unreadable_file_is_exit_2(programs, tmp_path, cli_run, what):
    args = {"program": [tmp_path / "missing.bas"],
            "pulses": [programs["quintic", "trot"], "--pulses", tmp_path / "none.csv"],
            "inputs": [programs["quintic", "trot"], "--inputs", tmp_path / "none.txt"]}[what]
    r = cli_run("hil", "sim", *args)
    assert r.returncode == 2 and "cannot read" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_malformed_pulse_table_names_its_line(programs, tmp_path, cli_run):
    src = programs["quintic", "trot"]
    prog = _copy(src, tmp_path, "m")
    csv = tmp_path / "m.pulses.csv"
    rows = csv.read_text().splitlines()
    rows[4] = rows[4] + ",x"
    csv.write_text("\n".join(rows) + "\n")
    (tmp_path / "m.manifest.json").unlink()  # (with it, the table's hash no longer matches: tested below)
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "pulse table CSV line 5" in r.stderr


def test_without_a_pulse_table_only_the_table_free_checks_run(programs, tmp_path):
    prog = tmp_path / "alone.bas"
    shutil.copy(programs["quintic", "trot"], prog)
    res = simulate_program(prog, robot=default_robot())
    assert res.table is None and res.report.passed
    assert {n for n, _ in res.report.skipped} == {"segment_ends", "closure", "phase", "loop_seam", "foot_path"}
    assert "n/a" in format_report(res)


def test_a_generic_program_is_not_judged_by_the_robots_limits(tmp_path):
    """No robot file, table or manifest: nothing says which axes the robot's limits apply to."""
    prog = tmp_path / "generic.bas"
    prog.write_text("BASE(0)\nUNITS = 1\nSPEED = 1000000\nACCEL = 1e9\nDECEL = 1e9\nMOVE(900000)\nWAIT IDLE\n"
                    "PRINT DPOS(0)\n")
    res = simulate_program(prog)
    skipped = dict(res.report.skipped)
    assert {"pulse_rate", "accel", "soft_limits"} <= set(skipped) and "no robot file" in skipped["pulse_rate"]
    assert res.report.passed and res.console == ["900000"]
    judged = simulate_program(prog, robot=default_robot())  # a robot file says axis 0 is LF.hip
    assert not judged.report.check("pulse_rate").passed


def test_an_endless_supervisor_loop_at_the_time_limit_is_reported_not_failed(tmp_path, cli_run):
    prog = tmp_path / "supervisor.bas"
    prog.write_text("n = 0\nWHILE 1\n  n = n + 1\n  DELAY(100)\nWEND\n")
    r = cli_run("hil", "sim", prog, "--seconds", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    row = next(line for line in r.stdout.splitlines() if line.startswith("completed"))
    assert "PASS" in row and "still running at the time limit (2.000 s): reported, not judged" in row


def test_a_rapidstop_of_moving_axes_in_a_generic_program_is_reported_not_failed(tmp_path, cli_run):
    prog = tmp_path / "jog.bas"
    prog.write_text("BASE(0)\nATYPE = 1\nSPEED = 100\nMOVE(1000)\nDELAY 100\nRAPIDSTOP(2)\nWAIT IDLE\n")
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 0, r.stdout + r.stderr
    row = next(line for line in r.stdout.splitlines() if line.startswith("completed"))
    assert "PASS" in row and "RAPIDSTOP stopped moving axes at tick 100" in row and "reported, not judged" in row


def test_a_run_time_error_in_a_generic_program_exits_2_with_its_location(tmp_path, cli_run):
    prog = tmp_path / "div.bas"
    prog.write_text("x = 0\nDELAY(5)\ny = 1 / x\n")
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "div.bas:3:" in r.stderr and "division by zero" in r.stderr


def test_seconds_beyond_the_bound_are_a_usage_error_and_the_bound_is_in_help(tmp_path, cli_run):
    prog = tmp_path / "endless.bas"
    prog.write_text("WHILE 1\nWEND\n")
    r = cli_run("hil", "sim", prog, "--seconds", "1e300")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "3600" in " ".join(cli_run("hil", "sim", "--help").stdout.split())


def test_an_edited_program_fails_the_bundle_check_and_is_still_replayed(programs, tmp_path):
    src = programs["quintic", "trot"]
    prog = _copy(src, tmp_path, "edited", src.read_text().replace("MERGE = ON", "MERGE = ON\r\n' edited"))
    res = simulate_program(prog)
    c = res.report.check("bundle")
    assert not c.passed and "do not belong together" in c.detail
    assert res.report.check("segment_ends").passed


def test_a_table_that_is_not_the_manifests_is_refused(programs, tmp_path, cli_run):
    prog = _copy(programs["quintic", "trot"], tmp_path, "t")
    other = programs["cubic", "trot"].with_name("cubic-trot.pulses.csv")
    shutil.copy(other, tmp_path / "t.pulses.csv")
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "do not belong together" in r.stderr


def test_the_start_flag_is_released_after_the_banner_and_the_report_says_so(programs):
    res = simulate_program(programs["quintic", "trot"])
    assert res.report.check("banner").passed
    assert any(n.startswith("start flag released by hil sim: MODBUS_REG(") for n in res.notes)
    assert res.console.index(next(x for x in res.console if x.startswith("zmc-gait banner v1"))) < \
        res.console.index("zmc-gait: released")


def test_an_emergency_stop_script_stops_every_axis_within_one_tick(programs, tmp_path, cli_run):
    script = tmp_path / "estop.txt"
    script.write_text("# press the emergency stop\n1.2  0  on   # after the gait started\n")
    r = cli_run("hil", "sim", programs["quintic", "trot"], "--inputs", script, "--report", tmp_path / "r.json")
    assert r.returncode == 0, r.stdout + r.stderr
    checks = {c["name"]: c for c in json.loads((tmp_path / "r.json").read_text())["checks"]}
    assert checks["estop"]["passed"] and "on at tick 1200: RAPIDSTOP at tick 1200" in checks["estop"]["detail"]
    assert "RAPIDSTOP at tick 1200" in checks["completed"]["detail"]


def test_hil_group_help_names_it(cli_run):
    r = cli_run("hil", "--help")
    assert r.returncode == 0 and "Replay programs hardware-in-the-loop" in r.stdout and "sim" in r.stdout


# ----------------------------------------------------------------------------- library pieces


def test_inputs_script_accepts_comments_and_on_off():
    text = "# header\n\n0.5 0 1\n1\t2\tON  # trailing comment\n2.25 1 off\n"
    assert parse_inputs_script(text) == [(0.5, 0, 1), (1.0, 2, 1), (2.25, 1, 0)]


@pytest.mark.parametrize("line, needle", [
    ("0.5 0", "expected 'time_s input state'"),
    ("x 0 1", "time 'x' is not a number"),
    ("-1 0 1", "time must be a finite number >= 0"),
    ("1 a 1", "input 'a' is not an integer"),
    ("1 0 maybe", "state must be 0, 1, on or off"),
])
def test_inputs_script_errors_name_file_and_line(line, needle):
    with pytest.raises(ParameterError, match=f"^in.txt:2: {needle}"):
        parse_inputs_script("# ok\n" + line + "\n", "in.txt")


def test_the_manifest_robot_rebuilds_the_robot(programs):
    manifest = json.loads(companion_paths(programs["quintic", "trot"])[1].read_text())
    assert robot_from_manifest(manifest["robot"]) == default_robot()


def test_the_check_table_detail_column_is_aligned(programs):
    res = simulate_program(programs["quintic", "single-leg"])
    lines = [line for line in format_report(res).splitlines()[:-1] if not line.startswith("note: ")]
    col = lines[0].index("detail")
    assert all(line[col - 2:col] == "  " and line[col] != " " for line in lines)


def test_default_generated_program_passes_with_the_default_time_limit(tmp_path, cli_run):
    """`generate` then `hil sim` with no options: the 10-cycle program needs more than 10 s."""
    bas = tmp_path / "trot.bas"
    assert cli_run("generate", "-o", bas).returncode == 0
    r = cli_run("hil", "sim", bas)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"(\d+) checks, \1 passed, 0 failed", r.stdout)


def test_a_renamed_program_with_pulses_finds_the_tables_manifest(programs, tmp_path):
    """`hil sim edited.bas --pulses trot.pulses.csv`: no manifest beside the program, so the one
    beside the table gives the cycles (time limit) and the plan (phase, foot_path), instead of
    a 10 s limit that cut a 12-cycle program short and two checks silently skipped."""
    src = _generate(tmp_path, "quintic", "trot", cycles=12)
    edited = tmp_path / "edited.bas"
    edited.write_bytes(src.read_bytes())
    pulses, manifest = companion_paths(src)
    res = simulate_program(edited, pulses)
    assert res.manifest_path == manifest and res.cycles == 12
    names = {c.name: c for c in res.report.checks}
    assert {"phase", "foot_path"} <= set(names) and res.report.passed, format_report(res)
    assert "ended" in names["completed"].detail


@pytest.mark.parametrize("mutate, msg", [
    (lambda m: m["inputs"]["gait"].__setitem__("offsets", ["a", 0, 0, 0]), "inputs.gait.offsets[0] must be a number"),
    (lambda m: m["inputs"].__setitem__("played_offsets", [0, 0.5]), "list of 4 numbers"),
    (lambda m: m["inputs"].__setitem__("cycles", 10 ** 12), "inputs.cycles must be an integer in [0, 10000]"),
])
def test_a_hostile_manifest_is_one_line_and_exit_2(programs, tmp_path, cli_run, mutate, msg):
    prog = _copy(programs["quintic", "trot"], tmp_path, "h")
    man = json.loads((tmp_path / "h.manifest.json").read_text())
    mutate(man)
    (tmp_path / "h.manifest.json").write_text(json.dumps(man))
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_manifest_nested_2000_deep_is_one_line_and_exit_2(programs, tmp_path, cli_run):
    prog = _copy(programs["quintic", "trot"], tmp_path, "d")
    (tmp_path / "d.manifest.json").write_text("[" * 2000 + "]" * 2000)
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "nested 2000 levels deep" in r.stderr and "Traceback" not in r.stderr


def test_a_table_value_beyond_int64_is_one_line_and_exit_2(programs, tmp_path, cli_run):
    prog = _copy(programs["quintic", "trot"], tmp_path, "i")
    (tmp_path / "i.manifest.json").unlink()
    csv = tmp_path / "i.pulses.csv"
    rows = csv.read_text().splitlines()
    cells = rows[3].split(",")
    cells[1] = "9" * 25
    rows[3] = ",".join(cells)
    csv.write_text("\n".join(rows) + "\n")
    r = cli_run("hil", "sim", prog)
    assert r.returncode == 2 and "beyond the int64 range" in r.stderr and "Traceback" not in r.stderr


def test_an_endless_generated_trot_for_an_hour_stores_a_few_cycles_only(tmp_path):
    prog = _generate(tmp_path, "quintic", "trot", cycles=0)
    res = simulate_program(prog, seconds=3600.0)
    assert res.report.passed and int(res.trace.ticks[-1]) == 3_600_000
    assert len(res.trace.ticks) < 10_000 and res.report.cycles >= 3590
