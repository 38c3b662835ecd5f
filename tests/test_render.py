"""Rendered ZMC432 Basic programs (codegen.program.render + templates/*.bas.j2)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from codegen import __version__
from codegen.errors import ParameterError, ViolationError
from codegen.motion.gait import gait_track, get_gait, PlacedTrajectory
from codegen.program.modbus_map import DEFAULT_MAP, ModbusMap
from codegen.program.render import basic_number, comment_safe, decode_table_lines, generate, table_lines
from codegen.model.robot import load_robot, robot_from_dict
from codegen.motion.trajectory import TrajectoryParams, make

TROT = get_gait("trot")


def gen(robot, kind="quintic", **kw):
    return generate(robot, kind, TrajectoryParams(h1=robot.leg.h1), TROT, **kw)


@pytest.fixture(scope="module")
def trot(robot):
    return gen(robot)


@pytest.fixture(scope="module")
def player(robot):
    return gen(robot, template="player")


@pytest.fixture(scope="module")
def single(robot):
    return gen(robot, template="single-leg")


def lines(prog):
    return prog.bas.split("\r\n")


def code_lines(prog):
    return [s.strip() for s in lines(prog) if s.strip() and not s.lstrip().startswith("'")]


# ----------------------------------------------------------------------------- text form


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_program_is_ascii_with_crlf_line_ends_only(robot, template):
    bas = gen(robot, template=template).bas
    assert bas.isascii()
    assert "\n" not in bas.replace("\r\n", "") and "\r" not in bas.replace("\r\n", "")
    assert bas.endswith("\r\n")


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_program_compiles_with_the_zbasic_front_end(robot, template):
    from hil.zbasic import compile_source

    bas = gen(robot, template=template).bas
    prog = compile_source(bas, f"{template}.bas")
    n_lines = bas.count("\r\n")
    lines = [i.line for unit in (prog.main, *prog.subs.values()) for i in unit.code if i.op != "end"]
    # the program became code, located on the program's own lines
    assert len(lines) > 10 and all(1 <= n <= n_lines for n in lines)


def test_table_lines_respect_the_configured_length():
    robot = robot_from_dict({"controller": {"table_line_chars": 80}})
    prog = gen(robot)
    tl = [s for s in lines(prog) if s.startswith("TABLE(")]
    assert tl and max(map(len, tl)) <= 80
    assert max(map(len, tl)) > 70  # packed, not one value a line


def test_table_lines_at_default_length_are_at_most_200(trot):
    assert max(len(s) for s in lines(trot) if s.startswith("TABLE(")) <= 200


@given(st.lists(st.integers(-(2**24) + 1, 2**24 - 1), min_size=1, max_size=300), st.integers(0, 5000),
       st.integers(30, 250))
def test_table_lines_decode_back_to_the_values(values, start, width):
    out = table_lines(np.array(values), start, width)
    assert all(len(s) <= width for s in out)
    decoded = decode_table_lines("\r\n".join(out))
    assert decoded == {start + i: float(v) for i, v in enumerate(values)}


def test_table_line_too_short_for_one_value_is_refused():
    with pytest.raises(ParameterError, match="table_line_chars=12 is too short"):
        table_lines(np.array([1234567]), 100, 12)


def test_basic_numbers_are_bare_integers_when_whole():
    assert [basic_number(20000.0), basic_number(7), basic_number(0.25)] == ["20000", "7", "0.25"]


def test_comment_safe_escapes_non_ascii_and_controls():
    assert comment_safe("r\u00f6bot\nx") == "r\\xf6bot\\x0ax"


# ----------------------------------------------------------------------------- the table inside


@pytest.mark.parametrize("kind", ["quintic", "cycloid", "cubic"])
def test_table_statements_hold_exactly_the_pulse_table(robot, kind):
    prog = gen(robot, kind)
    decoded = decode_table_lines(prog.bas)
    start = robot.controller.table_start
    flat = prog.table.positions.ravel()
    assert sorted(decoded) == list(range(start, start + flat.size))
    assert np.array_equal(np.array([decoded[start + i] for i in range(flat.size)]), flat.astype(float))


def test_table_start_setting_moves_every_index():
    robot = robot_from_dict({"controller": {"table_start": 1000}})
    prog = gen(robot)
    decoded = decode_table_lines(prog.bas)
    assert min(decoded) == 1000
    assert "zc_i = 1000 + zc_row * 8" in prog.bas


def test_loop_plays_rows_one_to_last_with_dt_ticks(trot):
    code = code_lines(trot)
    assert "WHILE zc_row <= 100" in code and "zc_row = 1" in code
    (move,) = [s for s in code if s.startswith("MOVE_PTABS(")]
    assert move == "MOVE_PTABS(10, " + ", ".join(["TABLE(zc_i)"] + [f"TABLE(zc_i + {c})" for c in range(1, 8)]) + ")"


def test_dt_sets_the_move_ticks(robot):
    prog = gen(robot, dt=0.02)
    assert "MOVE_PTABS(20, TABLE(zc_i)" in prog.bas and "WHILE zc_row <= 50" in prog.bas


# ----------------------------------------------------------------------------- program structure


def test_trot_program_order_of_sections(trot):
    code = code_lines(trot)

    def at(prefix):
        return next(i for i, s in enumerate(code) if s.startswith(prefix))

    assert at("MODBUS_REG(9000) = 0") < at("SLOT_SCAN(0)") < at("SLOT_START(0)") < at("BASE(")
    assert at("BASE(") < at("ATYPE =") < at("UNITS") < at("SPEED") < at("IF IN(0) = ON") < at("DATUM(0)")
    assert at("DATUM(0)") < at("WDOG = 1") < at("RUNTASK 1, estop_watch") < at("TABLE(") < at("PRINT \"zmc-gait banner")
    assert at("PRINT \"zmc-gait banner") < at("WAIT UNTIL MODBUS_REG(9000) = 1") < at("MOVEABS(") < at("OP(0, ON)")
    assert at("OP(0, ON)") < at("MERGE = ON") < at("MOVE_PTABS(") < at("OP(0, OFF)") < at("SUB estop_watch()")


def test_axis_setup_uses_pulses_and_the_approach_settings(trot):
    code = code_lines(trot)
    assert "BASE(0,1,2,3,4,5,6,7)" in code
    assert "ATYPE = 1,1,1,1,1,1,65,65" in code and "UNITS = 1,1,1,1,1,1,1,1" in code
    assert "SPEED = " + ",".join(["20000"] * 8) in code and "DECEL = " + ",".join(["200000"] * 8) in code


def test_guarded_start_refuses_when_estop_is_on(trot):
    code = code_lines(trot)
    i = code.index("IF IN(0) = ON THEN")
    assert code[i + 2] == "END" and code[i + 3] == "ENDIF"


def test_moves_to_rest_then_to_the_first_row(trot):
    code = code_lines(trot)
    moves = [i for i, s in enumerate(code) if s.startswith("MOVEABS(")]
    assert code[moves[0]] == "MOVEABS(0,0,0,0,0,0,0,0)" and code[moves[0] + 1] == "WAIT IDLE"
    assert code[moves[1]] == "MOVEABS(" + ",".join(map(str, trot.table.positions[0])) + ")"
    assert code[moves[-1]] == "MOVEABS(0,0,0,0,0,0,0,0)" and code[moves[-1] + 1] == "WAIT IDLE"


def test_cycles_bound_the_loop(robot):
    assert "WHILE zc_cycle < 3" in gen(robot, cycles=3).bas


def test_zero_cycles_loops_until_the_stop_input(robot):
    robot2 = robot_from_dict({"controller": {"stop_input": 7}})
    bas = gen(robot2, cycles=0).bas
    assert "WHILE IN(7) = OFF" in bas and "WHILE zc_cycle <" not in bas


def test_estop_task_waits_then_rapidstops(trot):
    code = code_lines(trot)
    i = code.index("SUB estop_watch()")
    assert code[i + 1] == "WAIT UNTIL IN(0) = ON" and "RAPIDSTOP(2)" in code[i:]
    assert code[-1] == "END SUB"


def test_io_numbers_come_from_the_robot_file(robot):
    r = robot_from_dict({"controller": {"estop_input": 5, "running_output": 9}})
    code = code_lines(gen(r))
    assert "IF IN(5) = ON THEN" in code and "WAIT UNTIL IN(5) = ON" in code
    assert "OP(9, ON)" in code and "OP(9, OFF)" in code


def test_each_axis_gets_its_motors_atype(robot):
    r = robot_from_dict({"motors": {"atype": 7}, "legs": {"RH": {"hip": {"atype": 65, "bus_node": 0},
                                                                  "knee": {"atype": 66, "bus_node": 1}}}})
    assert "ATYPE = 7,7,7,7,7,7,65,66" in code_lines(gen(r))


# ----------------------------------------------------------------------------- header


def header(prog):
    out = []
    for s in lines(prog):
        if not s.startswith("'"):
            break
        out.append(s)
    return "\n".join(out)


def test_header_names_tool_template_trajectory_and_gait(trot):
    h = header(trot)
    assert f"zmc-gait {__version__}" in h and "template: trot.bas.j2" in h
    assert "trajectory: quintic (bionic quintic)" in h and "gait: trot" in h and "robot: paper-quadruped" in h


def test_header_lists_every_trajectory_parameter(trot):
    h = header(trot)
    for name in ("step", "lift", "period", "duty", "backswing", "retraction", "a1", "a2", "b1", "h1"):
        assert re.search(rf"^'   {name} = ", h, re.M), name


def test_header_lists_every_assumed_setting_with_its_value(robot, trot):
    h = header(trot)
    for key, _ in robot.assumed_settings():
        assert f"'   {key} = " in h
    assert "'   motors.max_accel = 4000000.0" in h


def test_header_carries_the_table_sha256(trot):
    assert f"sha256 {trot.table.sha256}" in header(trot)


def test_header_has_no_violation_note_by_default(trot):
    assert "allow-violations" not in trot.bas


def test_violation_refuses_to_render():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 20000.0}})
    with pytest.raises(ViolationError, match=r"^pulse_rate: axis \d \(\w\w\.\w+\) at t="):
        gen(robot)


def test_allowed_violations_are_listed_in_the_header():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 20000.0}})
    prog = gen(robot, allow_violations=True)
    h = header(prog)
    assert "' WARNING: written with --allow-violations" in h
    assert all(comment_safe(v.message) in h for v in prog.violations) and prog.violations


def test_non_strict_returns_the_violations_without_raising():
    robot = robot_from_dict({"motors": {"max_pulse_hz": 20000.0}})
    prog = gen(robot, strict=False)
    assert prog.violations
    with pytest.raises(ViolationError):
        prog.check_allowed()


def test_same_inputs_give_the_same_bytes(robot):
    assert gen(robot, "cycloid").bas == gen(robot, "cycloid").bas


# ----------------------------------------------------------------------------- non-default robot file

REMAPPED = """
name = "remapped-dog"
[legs.LF.hip]
axis = 12
atype = 65
bus_node = 4
direction = -1
[legs.LF.knee]
axis = 3
[legs.RF.hip]
axis = 10
atype = 65
bus_node = 2
direction = 1
[legs.RF.knee]
axis = 11
atype = 65
bus_node = 3
[legs.LH.hip]
axis = 0
[legs.LH.knee]
axis = 1
direction = -1
[legs.RH.hip]
axis = 8
[legs.RH.knee]
axis = 9
"""


@pytest.fixture(scope="module")
def remapped(tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "remapped.toml"
    path.write_text(REMAPPED)
    return load_robot(path)


def test_remapped_robot_base_lists_its_axes_in_column_order(remapped):
    prog = gen(remapped)
    assert "BASE(0,1,3,8,9,10,11,12)" in code_lines(prog)
    assert prog.table.axes == (0, 1, 3, 8, 9, 10, 11, 12)
    assert prog.table.motors == ("LH.hip", "LH.knee", "LF.knee", "RH.hip", "RH.knee", "RF.hip", "RF.knee", "LF.hip")


def test_remapped_robot_columns_carry_each_motor_sign(remapped):
    """Each TABLE column equals direction · crank angle · pulses/rad of the motor on that axis."""
    prog = gen(remapped)
    traj = make("quintic", TrajectoryParams(h1=remapped.leg.h1))
    track = gait_track(remapped, traj, TROT, prog.table.times)
    decoded = decode_table_lines(prog.bas)
    values = np.array([decoded[i] for i in range(prog.table.positions.size)]).reshape(prog.table.positions.shape)
    by_name = {m.name: m for m in remapped.motors}
    for col, name in enumerate(prog.table.motors):
        leg, joint = name.split(".")
        m = by_name[name]
        crank = track.legs[leg].motor_hip if joint == "hip" else track.legs[leg].motor_knee
        assert np.array_equal(values[:, col], np.rint(m.direction * crank * m.pulses_per_radian))
    signs = {name: by_name[name].direction for name in prog.table.motors}
    assert signs["LF.hip"] == -1 and signs["RF.hip"] == 1 and signs["LH.knee"] == -1


def test_remapped_robot_header_maps_axes_to_motors(remapped):
    h = header(gen(remapped))
    assert "'   axis 12 = LF.hip (direction -1)" in h and "'   axis 10 = RF.hip (direction 1)" in h
    assert "robot: remapped-dog" in h


def test_remapped_robot_player_reads_registers_in_its_column_order(remapped):
    prog = gen(remapped, template="player")
    assert "BASE(0,1,3,8,9,10,11,12)" in prog.bas
    assert "MOVEABS(" + ", ".join(f"MODBUS_LONG({16 + 2 * c})" for c in range(8)) + ")" in prog.bas


# ----------------------------------------------------------------------------- single-leg


def test_single_leg_drives_only_the_chosen_legs_two_axes(robot):
    prog = gen(robot, template="single-leg", leg="RF")
    rf = robot.leg_by_name("RF")
    assert prog.table.axes == (rf.hip.axis, rf.knee.axis)
    assert f"BASE({rf.hip.axis},{rf.knee.axis})" in prog.bas
    assert "MOVE_PTABS(10, TABLE(zc_i), TABLE(zc_i + 1))" in prog.bas


def test_single_leg_starts_at_lift_off_from_rest(single):
    """The experiment starts from the pinned rest pose: row 0 is the lift-off, pulse 0 on both axes."""
    assert single.table.positions[0].tolist() == [0, 0]


def test_single_leg_default_is_lh_and_follows_its_cycle(robot, single):
    # the single-leg experiment plays the paper's path unplaced (shift 0), the trot's LH cycle otherwise
    traj = PlacedTrajectory(make("quintic", TrajectoryParams(h1=robot.leg.h1)), 0.0)
    lh = gait_track(robot, traj, get_gait("trot"), single.table.times + 0.5).legs["LH"]  # LH runs at offset 0.5
    m = robot.leg_by_name("LH").hip
    assert np.array_equal(single.table.positions[:, 0], np.rint(m.direction * lh.motor_hip * m.pulses_per_radian))
    assert "leg: LH" in header(single)


def test_single_leg_csv_has_only_its_two_columns(single):
    assert single.csv.split("\n")[0] == "tick,axis4,axis5"


# ----------------------------------------------------------------------------- player


def test_player_map_defaults_are_the_documented_layout():
    m = ModbusMap()
    assert (m.flag_reg, m.status_reg, m.rows_reg, m.ticks_reg, m.cycles_reg, m.axes_reg, m.table_reg) == \
        (0, 1, 2, 3, 4, 5, 16)
    assert m.address(3, 2, 8) == 16 + 2 * (3 * 8 + 2)


@given(st.integers(1, 20).flatmap(lambda rows: st.lists(st.integers(-(2**31), 2**31 - 1),
                                                         min_size=8 * rows, max_size=8 * rows)))
def test_modbus_table_encoding_round_trips_low_word_first(values):
    p = np.array(values, dtype=np.int64).reshape(-1, 8)
    regs = DEFAULT_MAP.encode_table(p)
    assert regs[0] == values[0] & 0xFFFF and regs[1] == (values[0] & 0xFFFFFFFF) >> 16
    assert np.array_equal(DEFAULT_MAP.decode_table(regs, 8), p)


def test_player_waits_for_the_flag_and_clears_it(player):
    code = code_lines(player)
    i = code.index("WAIT UNTIL MODBUS_REG(0) = 1")
    assert code[i + 1] == "MODBUS_REG(0) = 0"
    assert code[i + 2:i + 6] == ["zc_rows = MODBUS_REG(2)", "zc_ticks = MODBUS_REG(3)",
                                 "zc_cycles = MODBUS_REG(4)", "zc_axes = MODBUS_REG(5)"]


def test_player_plays_int32_registers_row_by_row(player):
    code = code_lines(player)
    assert "zc_i = 16 + zc_row * 16" in code and "WHILE zc_row < zc_rows" in code
    (move,) = [s for s in code if s.startswith("MOVE_PTABS(")]
    assert move == "MOVE_PTABS(zc_ticks, " + ", ".join(
        ["MODBUS_LONG(zc_i)"] + [f"MODBUS_LONG(zc_i + {2 * c})" for c in range(1, 8)]) + ")"


def test_player_reports_running_then_done(player):
    code = code_lines(player)
    move = next(i for i, s in enumerate(code) if s.startswith("MOVE_PTABS("))
    assert code.index("MODBUS_REG(1) = 1") < move < code.index("MODBUS_REG(1) = 2")


def test_player_refuses_a_header_with_the_wrong_axis_count(player):
    code = code_lines(player)
    i = code.index("IF zc_axes <> 8 THEN")
    assert code[i + 1] == "MODBUS_REG(1) = 3"


def test_player_register_map_follows_a_custom_map(robot):
    m = ModbusMap(flag_reg=100, status_reg=101, rows_reg=102, ticks_reg=103, cycles_reg=104, axes_reg=105,
                  table_reg=200)
    prog = gen(robot, template="player", modbus=m)
    assert "WAIT UNTIL MODBUS_REG(100) = 1" in prog.bas and "zc_i = 200 + zc_row * 16" in prog.bas
    assert prog.manifest["modbus_map"]["table_reg"] == 200


def test_unknown_template_is_refused(robot):
    with pytest.raises(ParameterError, match="template must be one of trot, single-leg, player"):
        gen(robot, template="walk")


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_header_states_the_assumed_input_polarity_the_code_uses(robot, template):
    """The active level of the e-stop and stop inputs is an assumption (NO contacts): say it, and use it."""
    from codegen.program.render import ESTOP_ACTIVE, STOP_ACTIVE

    r = robot_from_dict({"controller": {"estop_input": 6, "stop_input": 4}})
    prog = gen(r, template=template, cycles=0)
    assert f"'   e-stop input 6 is active when {ESTOP_ACTIVE}, stop input 4 when {STOP_ACTIVE}" in header(prog)
    code = code_lines(prog)
    assert f"IF IN(6) = {ESTOP_ACTIVE} THEN" in code and f"WAIT UNTIL IN(6) = {ESTOP_ACTIVE}" in code
    assert prog.manifest["assumed_program"]["estop_active"] == ESTOP_ACTIVE


# ----------------------------------------------------------------------------- wiring and controller model


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_header_lists_every_axis_wiring_and_says_it_is_assumed(robot, template):
    prog = gen(robot, template=template, leg="RH")
    h = header(prog)
    by_axis = {m.axis: m for m in robot.motors}
    for axis in prog.table.axes:
        m = by_axis[axis]
        how = (f"EtherCAT ATYPE {m.atype} on node {m.bus_node}, AXIS_ADDRESS = (-1 << 16) + {m.bus_node + 1}"
               if m.on_bus else f"local pulse ATYPE {m.atype}")
        assert f"'   axis {axis} = {m.name} (direction {m.direction}), {how}" in h.split("\n")
    assert "(ASSUMED: the paper does not say how its motors are driven; motors.axis, motors.atype, motors.bus_node)" in h


def test_header_states_the_controller_model_with_assumed_limits_marked(trot):
    h = header(trot).split("\n")
    assert "' controller: ZMC432-V2: local pulse axes 0..5, axes 0..31, IN 0..23, OP 0..11" in h
    assert ("'   TABLE 0..319999 (ASSUMED), VR 0..1023 (ASSUMED), MODBUS_REG 0..9999 (ASSUMED), "
            "tasks 0..21 (ASSUMED)") in h


def test_a_measured_wiring_is_not_called_assumed():
    from codegen.model.robot import DEFAULT_ASSUMED

    keep = [k for k in DEFAULT_ASSUMED if k not in ("motors.axis", "motors.atype", "motors.bus_node")]
    h = header(gen(robot_from_dict({"assumed": keep})))
    assert "' wiring: 6 local pulse axes, 2 EtherCAT drives" in h.split("\n")


# ----------------------------------------------------------------------------- start banner and release (contract C1)

MOTION = ("MOVE", "MOVEABS", "MOVE_PT", "MOVE_PTABS", "DATUM(3", "DATUM(4", "DATUM(21")


def first_motion(code):
    return next(i for i, s in enumerate(code) if s.startswith(MOTION) and not s.startswith("MOVE_DELAY"))


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_start_flag_is_cleared_before_anything_else(robot, template):
    code = code_lines(gen(robot, template=template))
    assert code[0].startswith("DIM ") and code[1] == f"MODBUS_REG({robot.controller.start_flag_reg}) = 0"


@pytest.mark.parametrize("template", ["trot", "single-leg"])
def test_banner_line_carries_the_table_sha_rows_axes_start_and_flag(robot, template):
    prog = gen(robot, template=template)
    banners = [s for s in code_lines(prog) if s.startswith('PRINT "zmc-gait banner')]
    t, c = prog.table, robot.controller
    assert banners == [f'PRINT "zmc-gait banner v1 sha256={t.sha256} rows={t.rows} axes={len(t.axes)} '
                       f'table_start={c.table_start} start_reg={c.start_flag_reg}"']
    assert t.sha256 == prog.manifest["sha256"]["pulses_csv"]
    assert banners[0] == f'PRINT "{prog.manifest["start"]["banner"]}"'


def test_player_banner_describes_its_register_table_without_a_sha(robot, player):
    (b,) = [s for s in code_lines(player) if s.startswith('PRINT "zmc-gait banner')]
    assert b == f'PRINT "zmc-gait banner v1 sha256=none rows={player.table.rows} axes=8 table_start=16 start_reg=9000"'


@pytest.mark.parametrize("template", ["trot", "single-leg", "player"])
def test_nothing_moves_before_the_banner_and_the_release(robot, template):
    code = code_lines(gen(robot, template=template, leg="RH"))
    banner = next(i for i, s in enumerate(code) if s.startswith('PRINT "zmc-gait banner'))
    assert code[banner + 1] == "WAIT UNTIL MODBUS_REG(9000) = 1"
    assert code[banner + 2] == 'PRINT "zmc-gait: released"'
    assert banner < first_motion(code)
    assert not any(s.startswith(("OP(", "MERGE = ON")) for s in code[:banner])


def test_a_custom_start_flag_register_is_used_everywhere():
    r = robot_from_dict({"controller": {"start_flag_reg": 4321}})
    prog = gen(r)
    code = code_lines(prog)
    assert "MODBUS_REG(4321) = 0" in code and "WAIT UNTIL MODBUS_REG(4321) = 1" in code
    assert "start_reg=4321" in prog.manifest["start"]["banner"] and prog.manifest["start"]["flag_reg"] == 4321
    assert "MODBUS_REG(9000)" not in prog.bas


def test_header_states_the_banner_and_the_start_flag(trot):
    h = header(trot).split("\n")
    assert f"'   {trot.manifest['start']['banner']}" in h
    assert any(s.startswith("'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED)") for s in h)


# ----------------------------------------------------------------------------- EtherCAT start-up


def bus_block(code):
    i = code.index("SLOT_SCAN(0)")
    j = code.index("SLOT_START(0)")
    return i, j


def test_bus_program_scans_checks_the_node_count_maps_and_starts_before_set_up(trot):
    code = code_lines(trot)
    i, j = bus_block(code)
    assert code[i + 1:i + 5] == ["IF RETURN = 0 THEN",
                                 'PRINT "zmc-gait: refused: EtherCAT scan failed (SLOT_SCAN(0)), robot file needs 2 nodes"',
                                 "END", "ENDIF"]
    assert code[i + 5:i + 9] == ["IF NODE_COUNT(0) <> 2 THEN",
                                 'PRINT "zmc-gait: refused: EtherCAT found "; NODE_COUNT(0); " nodes, robot file needs 2"',
                                 "END", "ENDIF"]
    assert code[i + 9:j] == ["AXIS_ADDRESS(6) = (-1 << 16) + 1", "ATYPE(6) = 65",
                             "AXIS_ADDRESS(7) = (-1 << 16) + 2", "ATYPE(7) = 65"]
    assert code[j + 1:j + 5] == ["IF RETURN = 0 THEN", 'PRINT "zmc-gait: refused: EtherCAT start failed (SLOT_START(0))"',
                                 "END", "ENDIF"]
    assert j < code.index("BASE(0,1,2,3,4,5,6,7)") < first_motion(code)


def test_bus_axes_are_enabled_after_datum_and_before_the_banner(trot):
    code = code_lines(trot)
    d = code.index("DATUM(0)")
    assert code[d + 1:d + 4] == ["AXIS_ENABLE(6) = 1", "AXIS_ENABLE(7) = 1", "WDOG = 1"]


def test_single_leg_on_local_axes_does_not_start_the_bus(single):
    assert "SLOT_SCAN" not in single.bas and "WDOG" not in single.bas and "AXIS_ADDRESS" not in single.bas


def test_single_leg_on_bus_axes_maps_only_its_drives_but_checks_the_whole_bus(robot):
    code = code_lines(gen(robot, template="single-leg", leg="RH"))
    i, j = bus_block(code)
    assert "IF NODE_COUNT(0) <> 2 THEN" in code[i:j]
    assert [s for s in code[i:j] if s.startswith("AXIS_ADDRESS(")] == [
        "AXIS_ADDRESS(6) = (-1 << 16) + 1", "AXIS_ADDRESS(7) = (-1 << 16) + 2"]


def test_player_bus_refusal_reports_refused_in_its_status_register(player):
    code = code_lines(player)
    i, j = bus_block(code)
    refusals = [k for k in range(i, j + 6) if code[k].startswith('PRINT "zmc-gait: refused:')]
    assert len(refusals) == 3 and all(code[k + 1] == "MODBUS_REG(1) = 3" and code[k + 2] == "END" for k in refusals)


def test_bus_addresses_and_node_count_follow_the_robot_file():
    r = robot_from_dict({"controller": {"bus_nodes": 3},
                         "legs": {"RH": {"hip": {"bus_node": 2}, "knee": {"bus_node": 0}}}})
    code = code_lines(gen(r))
    assert "IF NODE_COUNT(0) <> 3 THEN" in code
    assert "AXIS_ADDRESS(6) = (-1 << 16) + 3" in code and "AXIS_ADDRESS(7) = (-1 << 16) + 1" in code


def test_all_local_robot_has_no_bus_start_up():
    r = robot_from_dict({"legs": {"RH": {"hip": {"axis": 8, "atype": 0, "bus_node": -1},
                                         "knee": {"axis": 9, "atype": 0, "bus_node": -1}}}})
    prog = gen(r)
    assert "SLOT_SCAN" not in prog.bas and "ATYPE = 1,1,1,1,1,1,0,0" in code_lines(prog)
