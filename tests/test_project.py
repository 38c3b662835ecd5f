"""ZDevelop projects: .zpj files, GBK sources, several files sharing GLOBALs, auto-run tasks,
RUN/STOP between files, and an EtherCAT start-up against the simulated bus."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from codegen.errors import InputError
from codegen.model.robot import default_robot
from hil.controller import SimulatedController, controller_for
from hil.project import decode_source, load_into, load_project
from hil.zbasic import BasicError

MAIN = """' 主程序：等待运动任务就绪
GLOBAL DIM 就绪, 计数
GLOBAL SUB 报告(x)
    ?"计数："x
ENDSUB
WAIT UNTIL 就绪 = 1
报告(计数)
STOP "运动.bas"
?"停止"
"""

MOTION = """' 运动任务（任务 1）
就绪 = 1
WHILE 1
    计数 = 计数 + 1
    WA 10
WEND
"""


def write_project(d: Path, newline: str = "\r\n", autorun1: int = 1) -> Path:
    (d / "主程序.bas").write_bytes(MAIN.replace("\n", newline).encode("gbk"))
    (d / "运动.bas").write_bytes(MOTION.replace("\n", newline).encode("gbk"))
    (d / "画面.hmi").write_bytes(b"\x00\x01binary")
    zpj = (f"[FileList]\nFile0=主程序.bas\nFileType0=1\nAutoRun0=0\nFile1=运动.bas\nFileType1=1\nAutoRun1={autorun1}\n"
           "File2=画面.hmi\nFileType2=3\nAutoRun2=-1\n")
    p = d / "机器人.zpj"
    p.write_bytes(zpj.replace("\n", newline).encode("gbk"))
    return p


def test_two_file_gbk_project_shares_globals_and_starts_its_autorun_tasks(tmp_path):
    proj = load_project([write_project(tmp_path)])
    assert [f.name for f in proj.files] == ["主程序.bas", "运动.bas"]
    assert [f.encoding for f in proj.files] == ["gb18030", "gb18030"]
    assert proj.autorun == (("主程序.bas", 0), ("运动.bas", 1))
    c = SimulatedController()
    notes = load_into(c, proj)
    assert notes == ["skipped 画面.hmi: FileType2=3 is not Basic (1)"]
    c.run(1)
    # task 1 sets 就绪 at boundary 0; task 0 sees it at boundary 1 (it ran first at 0), when 计数 is 1
    assert c.console == ["计数：1", "停止"]
    assert not c.running  # STOP "运动.bas" ended task 1


def test_lf_project_and_crlf_project_read_the_same(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    pa, pb = load_project([write_project(a, "\r\n")]), load_project([write_project(b, "\n")])
    assert pa.autorun == pb.autorun
    ca, cb = SimulatedController(), SimulatedController()
    load_into(ca, pa)
    load_into(cb, pb)
    ca.run(1)
    cb.run(1)
    assert ca.console == cb.console


def test_run_starts_another_file_in_a_given_task_and_stop_ends_it(tmp_path):
    (tmp_path / "main.bas").write_text('GLOBAL n\nRUN "worker.bas", 3\nDELAY 50\nSTOP "WORKER.BAS"\nx = n\nDELAY 50\n?x, n\n')
    (tmp_path / "worker.bas").write_text("WHILE 1\n  n = n + 1\n  WA 10\nWEND\n")
    proj = load_project([tmp_path / "main.bas", tmp_path / "worker.bas"])
    assert proj.autorun == (("main.bas", 0),)
    c = SimulatedController()
    load_into(c, proj)
    c.run(1)
    x, n = c.console[0].split("\t")
    assert x == n == "5"  # ran from tick 1 every 10 ticks until stopped at tick 50; no increments after


def test_run_of_a_file_not_in_the_program_is_refused_with_its_location(tmp_path):
    (tmp_path / "main.bas").write_text('x = 1\n  RUN "homing.bas"\n')
    c = SimulatedController()
    with pytest.raises(BasicError) as ei:
        load_into(c, load_project([tmp_path / "main.bas"]))
    e = ei.value
    assert (e.filename, e.line, e.col) == ("main.bas", 2, 7) and "homing.bas" in e.message


def test_file_level_names_stay_in_their_file_and_errors_name_the_file(tmp_path):
    (tmp_path / "a.bas").write_text("DIM k\nk = 1\nRUN \"b.bas\", 1\nDELAY 5\n?k\n")
    (tmp_path / "b.bas").write_text("DIM k\nk = 2\nz = 0\nq = k / z\n")
    c = SimulatedController()
    load_into(c, load_project([tmp_path / "a.bas", tmp_path / "b.bas"]))
    with pytest.raises(BasicError) as ei:
        c.run(1)
    assert (ei.value.filename, ei.value.line) == ("b.bas", 4) and "division by zero" in ei.value.message


def test_error_message_keeps_the_original_gbk_text(tmp_path):
    (tmp_path / "坏.bas").write_bytes("' 注释\n未知命令 5\n".encode("gbk"))
    c = SimulatedController()
    with pytest.raises(BasicError) as ei:
        load_into(c, load_project([tmp_path / "坏.bas"]))
    assert str(ei.value).startswith("坏.bas:2:1: unknown command 未知命令:")


def test_encodings_are_decided_per_file():
    assert decode_source("x = 1 ' 注释\n".encode("utf-8")) == ("x = 1 ' 注释\n", "utf-8")
    assert decode_source(b"\xef\xbb\xbf" + "x = 1 ' 注释\n".encode("utf-8")) == ("x = 1 ' 注释\n", "utf-8-sig")
    assert decode_source("x = 1 ' 注释\n".encode("gbk")) == ("x = 1 ' 注释\n", "gb18030")


def test_bytes_that_are_neither_utf8_nor_gbk_are_refused_in_one_line():
    with pytest.raises(InputError) as ei:
        decode_source(b"x = 1 ' \x81\x20\n", "junk.bas")
    msg = str(ei.value)
    assert "junk.bas" in msg and "neither UTF-8" in msg and "\n" not in msg


def test_a_fifo_is_refused_as_a_program(tmp_path):
    fifo = tmp_path / "p.bas"
    os.mkfifo(fifo)
    with pytest.raises(InputError) as ei:
        load_project([fifo])
    assert "FIFO" in str(ei.value)


def test_project_without_filelist_is_refused(tmp_path):
    p = tmp_path / "x.zpj"
    p.write_text("[Other]\nA=1\n")
    with pytest.raises(InputError) as ei:
        load_project([p])
    assert "[FileList]" in str(ei.value)


def test_two_files_autorunning_as_the_same_task_are_refused(tmp_path):
    with pytest.raises(InputError) as ei:
        load_project([write_project(tmp_path, autorun1=0)])
    assert "task 0" in str(ei.value)


def test_an_autorun_task_the_controller_does_not_have_is_a_located_error(tmp_path):
    c = SimulatedController()
    load_into(c, load_project([write_project(tmp_path, autorun1=c.max_tasks)]))
    with pytest.raises(BasicError) as ei:
        c.run(1)
    assert ei.value.filename == "运动.bas" and f"task number {c.max_tasks} out of range" in ei.value.message


# --- EtherCAT start-up against the simulated bus ---------------------------------------------

STARTUP = """' EtherCAT 总线初始化（两台驱动器，轴 6、7）
GLOBAL CONST BUS_NODES = 2
GLOBAL DIM bus_ok
bus_ok = 0
SLOT_SCAN(0)
IF RETURN THEN
    ?"nodes: "NODE_COUNT(0)
    IF NODE_COUNT(0) <> BUS_NODES THEN
        ?"zmc-gait: refused: EtherCAT found "NODE_COUNT(0)" nodes, robot file needs "BUS_NODES
        END
    ENDIF
    FOR i = 0 TO NODE_COUNT(0) - 1
        IF NODE_AXIS_COUNT(0, i) <> 1 THEN END
        SDO_WRITE(0, i, $6060, 0, 5, 8)
        AXIS_ADDRESS(6 + i) = (-1 << 16) + i + 1
        ATYPE(6 + i) = 65
        DRIVE_PROFILE(6 + i) = 0
    NEXT
    SLOT_START(0)
    IF RETURN THEN
        DRIVE_CLEAR(0) AXIS(6)
        WDOG = 1
        DATUM(21, 35) AXIS(7)
        bus_ok = 1
    ELSE
        ?"zmc-gait: refused: EtherCAT start failed"
        END
    ENDIF
ELSE
    ?"zmc-gait: refused: EtherCAT scan found no node"
    END
ENDIF
BASE(6, 7)
MOVE_PT(100, 50, -50)
WAIT IDLE
?"moved "DPOS(6)" "DPOS(7)
"""


def test_ethercat_startup_finds_the_robot_drives_and_moves():
    c = controller_for(default_robot())
    c.load(STARTUP, "bus.bas")
    c.run(2)
    assert c.console == ["nodes: 2", "moved 50 -50"]


def test_ethercat_startup_with_a_missing_drive_refuses_without_motion():
    c = controller_for(default_robot(), missing_drives=(1,))
    c.load(STARTUP, "bus.bas")
    tr = c.run(2)
    assert c.console == ["nodes: 1", "zmc-gait: refused: EtherCAT found 1 nodes, robot file needs 2"]
    assert (tr.dpos == 0).all()


def test_a_move_on_an_unstarted_bus_axis_is_a_located_runtime_error():
    c = controller_for(default_robot())
    c.load("SLOT_SCAN(0)\nAXIS_ADDRESS(6) = 1\nATYPE(6) = 65\nWDOG = 1\nMOVE(5) AXIS(6)\n", "bus.bas")
    with pytest.raises(BasicError) as ei:
        c.run(1)
    e = ei.value
    assert (e.filename, e.line) == ("bus.bas", 5) and "EtherCAT axis 6" in e.message and "SLOT_START" in e.message


def test_a_move_before_wdog_is_refused():
    c = controller_for(default_robot())
    c.load("SLOT_SCAN(0)\nAXIS_ADDRESS(7) = 2\nATYPE(7) = 65\nSLOT_START(0)\n?RETURN\nMOVE(5) AXIS(7)\n", "bus.bas")
    with pytest.raises(BasicError) as ei:
        c.run(1)
    assert c.console == ["-1"] and ei.value.line == 6 and "WDOG" in ei.value.message


def test_slot_start_fails_when_an_axis_maps_beyond_the_drives_found():
    c = controller_for(default_robot(), missing_drives=(0,))
    c.load("SLOT_SCAN(0)\n?RETURN, NODE_COUNT(0)\nAXIS_ADDRESS(7) = (-1 << 16) + 2\nATYPE(7) = 65\n"
           "SLOT_START(0)\n?RETURN\n", "bus.bas")
    c.run(1)
    assert c.console == ["-1\t1", "0"]


def test_missing_drive_that_is_not_on_the_bus_is_a_value_error():
    with pytest.raises(ValueError, match="nodes 0..1"):
        controller_for(default_robot(), missing_drives=(2,))


def test_hil_sim_runs_a_project_with_a_missing_drive(tmp_path):
    from hil.sim import simulate_program

    (tmp_path / "bus.bas").write_bytes(STARTUP.encode("gbk"))
    (tmp_path / "p.zpj").write_bytes("[FileList]\r\nFile0=bus.bas\r\nFileType0=1\r\nAutoRun0=0\r\n".encode("gbk"))
    ok = simulate_program(tmp_path / "p.zpj", seconds=2)
    assert ok.console == ["nodes: 2", "moved 50 -50"]
    refused = simulate_program(tmp_path / "p.zpj", seconds=2, missing_drives=(0,))
    assert refused.console[-1] == "zmc-gait: refused: EtherCAT found 1 nodes, robot file needs 2"
    assert any("I is not declared" in n for n in refused.notes)  # FOR i: an undeclared name, reported


def test_the_generated_trot_refuses_when_a_drive_is_missing(tmp_path):
    from codegen.program import render
    from codegen.motion.gait import get_gait
    from codegen.motion.trajectory import TrajectoryParams

    robot = default_robot()
    prog = render.generate(robot, "quintic", TrajectoryParams(h1=robot.leg.h1), get_gait("trot"), template="trot",
                           cycles=1)
    src = prog.files(tmp_path / "trot.bas")[tmp_path / "trot.bas"]
    c = controller_for(robot, missing_drives=(1,))
    c.load(src, "trot.bas")
    tr = c.run(2)
    refused = [ln for ln in c.console if ln.startswith("zmc-gait: refused:")]
    assert len(refused) == 1 and "1" in refused[0] and "2" in refused[0]
    assert not any(ln.startswith("zmc-gait banner") for ln in c.console)  # refused before its banner
    assert (tr.dpos == tr.dpos[0]).all()  # no motion at all


def test_a_project_whose_only_file_has_autorun_minus_one_starts_nothing(tmp_path):
    """AutoRun1=-1 on the only Basic file: the warning says nothing starts, and nothing does."""
    (tmp_path / "only.bas").write_text('?"ran"\nMOVE(10) AXIS(0)\n')
    (tmp_path / "p.zpj").write_text("[FileList]\nFile0=only.bas\nFileType0=1\nAutoRun0=-1\n")
    proj = load_project([tmp_path / "p.zpj"])
    assert proj.autorun == ()
    assert any("nothing starts at power-up" in w for w in proj.warnings)
    c = SimulatedController()
    load_into(c, proj)
    c.run(0.5)
    assert c.console == [] and not c.running and c.dpos(0) == 0.0


@pytest.mark.parametrize("entry", ["../outside.bas", "..\\\\outside.bas", "sub/../../outside.bas", "/etc/outside.bas",
                                   "C:\\\\zmotion\\\\outside.bas", "\\\\\\\\server\\\\share\\\\outside.bas"])
def test_a_project_entry_outside_the_project_folder_is_refused(tmp_path, entry):
    """Issue 18 item 6: a .zpj entry may not point outside the project's folder."""
    d = tmp_path / "proj"
    d.mkdir()
    (tmp_path / "outside.bas").write_text("?1\n")
    (d / "p.zpj").write_text(f"[FileList]\nFile0={entry}\nFileType0=1\nAutoRun0=0\n")
    with pytest.raises(InputError) as ei:
        load_project([d / "p.zpj"])
    assert "File0=" in str(ei.value) and "outside the project's folder" in str(ei.value)


def test_a_link_inside_the_folder_that_leads_out_is_refused(tmp_path):
    d = tmp_path / "proj"
    d.mkdir()
    (tmp_path / "outside.bas").write_text("?1\n")
    os.symlink(tmp_path / "outside.bas", d / "inner.bas")
    (d / "p.zpj").write_text("[FileList]\nFile0=inner.bas\nFileType0=1\nAutoRun0=0\n")
    with pytest.raises(InputError) as ei:
        load_project([d / "p.zpj"])
    assert "outside the project's folder" in str(ei.value)


def test_a_project_file_in_a_subfolder_is_read(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "m.bas").write_text('?"sub"\n')
    (tmp_path / "p.zpj").write_text("[FileList]\nFile0=lib\\m.bas\nFileType0=1\nAutoRun0=0\n")
    assert [f.name for f in load_project([tmp_path / "p.zpj"]).files] == ["lib\\m.bas"]
