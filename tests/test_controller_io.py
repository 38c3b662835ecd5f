"""Expansion I/O and the SCOPE capture file through ``hil sim`` (manual p.150-152 for the I/O numbers:
expansion modules' I/O come after the built-in ones)."""

from __future__ import annotations

import csv
import re

from codegen.model.robot import default_robot
from codegen.model.robotfile import render_toml
from hil.controller import controller_for
from tests.cli_entry import run_entry

EXPANSION = 'IF IN(40) = ON THEN PRINT "in40"\nOP(20, ON)\n? OP(20)\n'


def _program(tmp_path, text: str):
    p = tmp_path / "io.bas"
    p.write_text(text)
    return p


def test_the_controller_has_the_robot_files_io_counts():
    """controller.inputs / controller.outputs of the robot file are the simulated controller's I/O."""
    r = default_robot()
    r = type(r)(**{**r.__dict__, "controller": type(r.controller)(**{**r.controller.__dict__, "inputs": 48,
                                                                        "outputs": 32})})
    c = controller_for(r)
    assert (c.n_inputs, c.n_outputs) == (48, 32)


def test_io_overrides_the_robot_file():
    """controller_for(io=...) wins over the robot's counts (hil sim --io)."""
    c = controller_for(default_robot(), io=(64, 8))
    assert (c.n_inputs, c.n_outputs, len(c.inputs), len(c.outputs)) == (64, 8, 64, 8)


def test_expansion_input_past_24_is_refused_with_the_way_to_declare_it(tmp_path):
    """Without a larger map, IN(40) is outside the built-in 24 inputs; the message says how to add them."""
    r = run_entry("hil", "sim", _program(tmp_path, EXPANSION))
    assert r.returncode == 2 and "IN(40) out of range 0..23" in r.stderr and "--io" in r.stderr
    assert "Traceback" not in r.stderr


def test_hil_sim_io_declares_expansion_inputs_and_outputs(tmp_path):
    """--io 48 32: inputs 33-47 (a real project's ZIO module) and outputs past 12 exist."""
    inputs = tmp_path / "in.txt"
    inputs.write_text("0 40 1\n")
    r = run_entry("hil", "sim", _program(tmp_path, EXPANSION), "--io", "48", "32", "--inputs", inputs,
                  "--console", "-")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["in40", "1"]


def test_robot_file_declares_expansion_io(tmp_path):
    """The robot file's [controller] inputs/outputs give the same map as --io."""
    text = re.sub(r"^inputs +=.*$", "inputs = 48", render_toml(default_robot()), count=1, flags=re.M)
    text = re.sub(r"^outputs +=.*$", "outputs = 32", text, count=1, flags=re.M)
    robot = tmp_path / "robot.toml"
    robot.write_text(text)
    r = run_entry("hil", "sim", _program(tmp_path, 'OP(20, ON)\n? OP(20)\n'), "--robot", robot, "--console", "-")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["1"]


def test_io_of_zero_is_a_usage_error(tmp_path):
    """--io counts are 1..4095 (the robot file's bounds)."""
    r = run_entry("hil", "sim", _program(tmp_path, "? 1\n"), "--io", "0", "12")
    assert r.returncode == 2 and "--io" in r.stderr and "Traceback" not in r.stderr


def test_hil_sim_scope_writes_the_capture(tmp_path):
    """--scope FILE.csv: one row per sample of the TRIGGER capture, values as the TABLE holds them."""
    prog = _program(tmp_path, "BASE(0)\nSPEED = 100\nACCEL = 0\nDECEL = 0\nSCOPE(ON, 50, 1000, 1019, DPOS(0))\n"
                              "TRIGGER\nMOVE(50)\nWAIT IDLE\nDELAY 2000\n? TABLE(1000), TABLE(1019)\n")
    out = tmp_path / "cap.csv"
    r = run_entry("hil", "sim", prog, "--scope", out, "--console", "-")
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(out.open()))
    assert [int(row["tick"]) for row in rows] == list(range(0, 1000, 50))
    assert [float(row["DPOS(0)"]) for row in rows] == [min(k * 5.0, 50.0) for k in range(20)]
    assert r.stdout.splitlines() == ["0\t50"] and f"wrote {out}" in r.stderr
