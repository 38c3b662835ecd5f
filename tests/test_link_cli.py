"""CLI: zmc-gait upload / sim serve / hil serial, exit codes and one-line errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import serial

from hil.link.faults import FaultConfig
from hil.link.server import LinkServer, PtyServer

from link_support import entry_run, make_sim, small_program, write_generated


def run(*args: str):
    """The real entry point (``cli.entry``), in-process (issue 11: not a stand-in group)."""
    return entry_run(*args)


def one_line_error(result) -> str:
    err = result.stderr.strip()
    assert err.count("\n") == 0 and err.startswith("zmc-gait: error: "), err
    assert "Traceback" not in result.output
    return err


@pytest.fixture
def prog(tmp_path):
    p = tmp_path / "small.bas"
    p.write_text(small_program(10), newline="")
    return p


def test_upload_ok_and_run(prog):
    url, ep = make_sim(speed=20.0)
    r = run("upload", str(prog), "--port", url, "--run", "--timeout", "0.2")
    assert r.exit_code == 0, r.output
    assert "committed " + ep.server.committed_sha[:16] in r.stdout and "running" in r.stdout
    r = run("upload", str(prog), "--port", url, "--quiet")
    assert r.exit_code == 0 and r.stdout == ""


def test_bad_inputs_exit_2_and_change_nothing(tmp_path, prog):
    url, ep = make_sim()
    run("upload", str(prog), "--port", url, "--quiet")
    before = ep.server.committed_sha
    bad = tmp_path / "bad.bas"
    bad.write_text("WHILE 1\r\nMOVE(1)\r\n")
    r = run("upload", str(bad), "--port", url)
    assert r.exit_code == 2 and "nothing sent" in one_line_error(r)
    r = run("upload", str(prog), "--port", "/dev/nonexistent-port")
    assert r.exit_code == 2 and "no such device" in one_line_error(r)
    r = run("upload", str(tmp_path / "missing.bas"), "--port", url)
    assert r.exit_code == 2
    assert ep.server.committed_sha == before


def test_busy_port_and_wrong_baud_on_a_pty(prog):
    server = LinkServer()
    with PtyServer(server, baud=115200).start() as pty:
        holder = serial.serial_for_url(pty.device, exclusive=True)
        try:
            r = run("upload", str(prog), "--port", pty.device)
            assert r.exit_code == 2 and "busy" in one_line_error(r)
        finally:
            holder.close()
        r = run("upload", str(prog), "--port", pty.device, "--baud", "9600", "--timeout", "0.1",
                "--retries", "1")
        assert r.exit_code == 2 and "no reply" in one_line_error(r)
        assert server.committed is None


def test_cut_cable_exits_nonzero_then_resumes(tmp_path):
    bas = write_generated(tmp_path)
    url, ep = make_sim(faults=FaultConfig(cut_after=3000))
    ep.server.load_program(small_program(2, tag=5))
    old = ep.server.committed_sha
    r = run("upload", str(bas), "--port", url, "--timeout", "0.15")
    assert r.exit_code == 2
    assert "previous program" in one_line_error(r) and ep.server.committed_sha == old
    r = run("upload", str(bas), "--port", url, "--timeout", "0.15")
    assert r.exit_code == 0 and "resumed at byte" in r.stdout
    assert ep.server.committed == bas.read_bytes()


def test_modbus_upload_cli_and_corruption_exit_1(tmp_path):
    bas = write_generated(tmp_path, "player", "player")
    url, ep = make_sim(speed=20.0)
    ep.server.load_program(bas.read_bytes(), autorun=True)
    r = run("upload", "--modbus", "--port", url, "--baud", "115200", "--pulses",
            str(tmp_path / "player.pulses.csv"))
    assert r.exit_code == 0 and "read back equal" in r.stdout, r.output
    url2, ep2 = make_sim(faults=FaultConfig(regflip=5))
    ep2.server.load_program(bas.read_bytes(), autorun=True)
    r = run("upload", str(bas), "--modbus", "--port", url2, "--baud", "115200")
    assert r.exit_code == 1 and "read-back mismatch" in one_line_error(r)


def test_hil_serial_over_a_real_pty_validates_a_generated_trot(tmp_path):
    bas = write_generated(tmp_path, cycles=2)
    server = LinkServer(speed=40.0)
    with PtyServer(server, baud=115200).start() as pty:
        report = tmp_path / "report.json"
        r = run("hil", "serial", str(bas), "--port", pty.device, "--seconds", "5", "--report", str(report),
                "--quiet")
        assert r.exit_code == 0, r.output
    rep = json.loads(report.read_text())
    assert rep["passed"] is True
    names = [c["name"] for c in rep["checks"]]
    assert names[0] == "samples_match_replay" and "segment_ends" in names and "closure" in names
    assert rep["samples"]["count"] > 20 and "tick" in rep["timing"]["alignment"]


def test_hil_serial_detects_a_tampered_table(tmp_path):
    bas = write_generated(tmp_path, cycles=1)
    csv = tmp_path / "trot.pulses.csv"
    lines = csv.read_text().splitlines()
    cells = lines[5].split(",")
    cells[3] = str(int(cells[3]) + 1)
    lines[5] = ",".join(cells)
    csv.write_text("\n".join(lines) + "\n")
    url, ep = make_sim(speed=40.0)
    r = run("hil", "serial", str(bas), "--port", url, "--seconds", "4", "--quiet")
    assert r.exit_code == 1 and "check(s) failed" in one_line_error(r)


def test_sim_serve_pty_subprocess(prog):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    code = "import faulthandler,signal; faulthandler.register(signal.SIGUSR1, all_threads=True); import cli; cli.main(['sim', 'serve', '--pty', '--baud', '115200'])"
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    try:
        device = p.stdout.readline().strip()
        assert device.startswith("/dev/")
        r = run("upload", str(prog), "--port", device, "--run", "--timeout", "0.3")
        assert r.exit_code == 0, r.output
        r = run("upload", str(prog), "--port", device, "--quiet")
        assert r.exit_code == 0
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=30)  # generous: a busy 2-core CI machine; it normally exits in ~0.1 s
        except subprocess.TimeoutExpired:  # hung: dump every thread's stack into the message
            p.send_signal(signal.SIGUSR1)
            time.sleep(1)
            p.kill()
            p.wait()
    assert p.returncode == 0, p.stderr.read()


def test_sim_serve_usage_errors():
    r = run("sim", "serve")
    assert r.exit_code == 2
    r = run("sim", "serve", "--tcp", "0", "--faults", "nonsense=1")
    assert r.exit_code == 2 and "unknown fault" in one_line_error(r)


def _write_program(tmp_path, robot=None, cycles=2, name="trot"):
    """Generate a trot program (optionally for another robot) into tmp_path; returns the .bas."""
    from codegen.motion.gait import get_gait
    from codegen.program.render import generate
    from codegen.model.robot import default_robot
    from codegen.motion.trajectory import TrajectoryParams

    robot = robot or default_robot()
    g = generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"), template="trot",
                 cycles=cycles)
    bas = tmp_path / f"{name}.bas"
    bas.write_bytes(g.bas.encode())
    (tmp_path / f"{name}.pulses.csv").write_text(g.table.to_csv())
    (tmp_path / f"{name}.manifest.json").write_text(json.dumps(g.manifest))
    return bas


def test_hil_serial_default_seconds_follow_the_manifest(tmp_path):
    """12 cycles + approach take 12.9 s: the default time limit is derived from the manifest as in
    `hil sim` (it used to be a fixed 10 s, so the generated program failed by default)."""
    bas = _write_program(tmp_path, cycles=12)
    url, ep = make_sim(speed=50.0)
    report = tmp_path / "r.json"
    r = run("hil", "serial", str(bas), "--port", url, "--quiet", "--report", str(report))
    assert r.exit_code == 0, r.output
    checks = {c["name"]: c for c in json.loads(report.read_text())["checks"]}
    assert checks["completed"]["passed"] and "ended" in checks["completed"]["detail"]
    assert "12 cycle(s)" in checks["segment_ends"]["detail"]


def test_hil_serial_too_short_is_reported_as_not_completed(tmp_path):
    """A sampling window shorter than the program: `completed` fails and says why (it used to
    claim the program had ended, at the window's last tick)."""
    bas = _write_program(tmp_path, cycles=2)
    url, ep = make_sim(speed=50.0)
    report = tmp_path / "r.json"
    r = run("hil", "serial", str(bas), "--port", url, "--seconds", "1.5", "--quiet", "--report", str(report))
    assert r.exit_code == 1
    checks = {c["name"]: c for c in json.loads(report.read_text())["checks"]}
    assert checks["samples_match_replay"]["passed"]
    assert not checks["completed"]["passed"] and "time limit" in checks["completed"]["detail"]


def test_hil_serial_takes_the_robot_from_the_manifest(tmp_path):
    """A program generated for another robot (gear 5) validates against that robot, as in `hil sim`,
    not against the built-in one."""
    from codegen.model.robot import default_robot
    from codegen.model.robotfile import robot_from_manifest

    d = default_robot().to_dict()
    for leg in d["legs"].values():
        leg["hip"]["gear"] = leg["knee"]["gear"] = 5.0
    robot = robot_from_manifest(d)
    bas = _write_program(tmp_path, robot=robot, cycles=1)
    url, ep = make_sim(speed=50.0)
    report = tmp_path / "r.json"
    r = run("hil", "serial", str(bas), "--port", url, "--quiet", "--report", str(report))
    assert r.exit_code == 0, r.output
    checks = {c["name"]: c for c in json.loads(report.read_text())["checks"]}
    assert checks["foot_path"]["passed"] and checks["segment_ends"]["passed"]


def test_nonsense_timeouts_baud_and_seconds_are_usage_errors(prog):
    """`--timeout -1` used to retry 17 times '(-1 s each)', `--baud 0` silently meant 115200."""
    url, ep = make_sim()
    for args in (("upload", str(prog), "--port", url, "--timeout", "-1"),
                 ("upload", str(prog), "--port", url, "--baud", "0"),
                 ("hil", "serial", str(prog), "--port", url, "--seconds", "0")):
        r = entry_run(*args)
        assert r.exit_code == 2, (args, r.output)
    assert ep.server.committed is None


def test_sim_serve_refuses_a_malformed_robot_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\nmotion_buffer = 0\n")
    r = run("sim", "serve", "--robot", str(bad), "--tcp", "0")
    assert r.exit_code == 2 and "controller.motion_buffer must be > 0" in one_line_error(r)


def test_controller_for_a_robot_follows_its_servo_period_buffer_and_axis_map():
    from codegen.model.robot import robot_from_dict
    from hil.controller import controller_for

    r = robot_from_dict({"controller": {"servo_period_s": 0.002, "motion_buffer": 16},
                         "legs": {"RH": {"knee": {"axis": 11}}}})
    c = controller_for(r)
    assert (c.servo_period, c.buffer_capacity, c.axes) == (0.002, 16, 12)
