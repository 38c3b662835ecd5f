"""The controller model: `?*max` parsing, the robot file's model, and whether a program fits."""

from __future__ import annotations

import pytest

from codegen.model.controller_model import AxisUse, ControllerModel, ProgramRequirements
from codegen.model.robot import robot_from_dict

ZMC432 = ControllerModel()


def req(*axes, **kw):
    return ProgramRequirements(axes=tuple(AxisUse(*a) for a in axes), **kw)


# ----------------------------------------------------------------------------- ?*max


def test_max_text_in_the_simulators_format_fills_every_limit():
    text = ("max_axis: 32\nmax_motor: 6\nmax_movebuff: 128\nmax_table: 320000\nmax_vr: 1024\n"
            "max_modbusreg: 10000\nmax_task: 22\nmax_in: 24\nmax_out: 12\n")
    m = ControllerModel.from_max_text(text)
    assert (m.max_axes, m.motion_buffer, m.table_size, m.vr_size, m.modbus_regs,
            m.max_tasks, m.inputs, m.outputs) == (32, 128, 320000, 1024, 10000, 22, 24, 12)
    assert m.model is None and m.bus_nodes is None and m.extra == (("max_motor", "6"),)


def test_max_motor_is_not_taken_for_the_local_pulse_axes():
    """Its meaning is not documented: reading 32 bus-capable motors as pulse outputs would accept ATYPE 1 on axis 6."""
    m = ControllerModel.from_max_text("max_axis: 32\nmax_motor: 32\n")
    assert m.local_pulse_axes is None
    assert ControllerModel.from_robot(robot_from_dict({})).fits(req((6, 1, -1, "RH.hip")))


def test_max_text_accepts_equals_spaces_crlf_and_several_pairs_a_line():
    m = ControllerModel.from_max_text("MAX_AXIS=16 max_movebuff=4\r\nmax_table 1000\r\n\r\n")
    assert (m.max_axes, m.motion_buffer, m.table_size) == (16, 4, 1000)


def test_max_text_keeps_unknown_names_and_leaves_missing_limits_unknown():
    m = ControllerModel.from_max_text("max_axis: 16\nmax_local of one sub: 128\nmax_slotecat: 1\n")
    assert m.max_axes == 16 and m.table_size is None and m.inputs is None
    assert m.extra == (("max_local of one sub", "128"), ("max_slotecat", "1"))


@pytest.mark.parametrize("value", ["abc", "-3", "1.5", "nan", "1e400"])
def test_max_text_value_that_is_not_a_count_is_unknown(value):
    assert ControllerModel.from_max_text(f"max_table: {value}\n").table_size is None


def test_max_text_garbage_gives_an_all_unknown_model_that_checks_nothing():
    m = ControllerModel.from_max_text("\x00\x01 nothing useful here !!\n")
    assert m.max_axes is None and m.local_pulse_axes is None
    assert m.fits(req((40, 1, -1, "LF.hip"), table_start=10**12, table_entries=10)) == []


# ----------------------------------------------------------------------------- fits


def test_a_pulse_atype_beyond_the_local_pulse_axes_does_not_fit():
    (p,) = ZMC432.fits(req((6, 1, -1, "RH.hip")))
    assert p.startswith("axis 6 (RH.hip) has pulse ATYPE 1, but ZMC432-V2 has local pulse outputs on axes 0..5 only")


@pytest.mark.parametrize("atype", [0, 65])
def test_virtual_and_bus_axes_may_use_any_axis_below_max_axes(atype):
    node = 0 if atype == 65 else -1
    assert ControllerModel(bus_nodes=1).fits(req((31, atype, node, "RH.hip"))) == []


def test_an_axis_beyond_max_axes_does_not_fit():
    (p,) = ZMC432.fits(req((32, 65, 0, "RH.hip")))
    assert "axis 32 (RH.hip) is beyond ZMC432-V2's axes 0..31 (controller.max_axes = 32)" == p


def test_duplicate_axes_do_not_fit():
    (p,) = ZMC432.fits(req((2, 1, -1, "RF.hip"), (2, 1, -1, "RF.knee")))
    assert p == "axis 2 is used by RF.hip and RF.knee (each motor needs its own axis)"


def test_a_table_beyond_table_size_does_not_fit_and_the_last_entry_may_fill_it():
    assert ZMC432.fits(req(table_start=319_000, table_entries=1000)) == []
    (p,) = ZMC432.fits(req(table_start=319_001, table_entries=1000))
    assert p.startswith("TABLE(319001..320000) does not fit ZMC432-V2's TABLE of 320000 entries")


def test_inputs_outputs_registers_and_tasks_are_checked_against_the_model():
    r = req(inputs=(("controller.estop_input", 24),), outputs=(("controller.running_output", 12),),
            modbus_ranges=(("controller.start_flag_reg", 10000, 10000),), tasks=(0, 22))
    ps = ZMC432.fits(r)
    assert ps == [
        "controller.estop_input = 24 is beyond ZMC432-V2's inputs IN(0..23)",
        "controller.running_output = 12 is beyond ZMC432-V2's outputs OP(0..11)",
        "controller.start_flag_reg: MODBUS_REG(10000) is beyond ZMC432-V2's registers MODBUS_REG(0..9999) "
        "(controller.modbus_regs = 10000)",
        "the program uses task 22, ZMC432-V2 has tasks 0..21",
    ]


def test_overlapping_register_ranges_do_not_fit():
    (p,) = ZMC432.fits(req(modbus_ranges=(("controller.start_flag_reg", 100, 100), ("the table", 16, 1631))))
    assert p == "controller.start_flag_reg (MODBUS_REG(100..100)) overlaps the table (MODBUS_REG(16..1631))"


def test_a_bus_node_the_bus_does_not_have_does_not_fit():
    ps = ControllerModel(bus_nodes=1).fits(req((6, 65, 1, "RH.knee"), bus_nodes=2))
    assert ps == ["axis 6 (RH.knee) is on EtherCAT node 1, but the bus has 1 node(s) (0..0)",
                  "the program needs 2 EtherCAT node(s), the controller has 1"]


# ----------------------------------------------------------------------------- from the robot file


def test_the_robot_files_model_is_a_stock_zmc432_with_its_bus_nodes(robot):
    m = ControllerModel.from_robot(robot)
    assert (m.model, m.local_pulse_axes, m.max_axes, m.inputs, m.outputs) == ("ZMC432-V2", 6, 32, 24, 12)
    assert m.bus_nodes == 2 and m.table_size == robot.controller.table_size


def test_bus_nodes_are_derived_from_the_motors_unless_the_file_says():
    r = robot_from_dict({"legs": {"LH": {"knee": {"axis": 9, "atype": 65, "bus_node": 4}}}})
    assert ControllerModel.from_robot(r).bus_nodes == 5
    r = robot_from_dict({"controller": {"bus_nodes": 3}})
    assert ControllerModel.from_robot(r).bus_nodes == 3


def test_requirements_round_trip_through_a_plain_dict():
    r = req((6, 65, 0, "RH.hip"), (0, 1, -1, "LF.hip"), table_start=5, table_entries=808,
            inputs=(("controller.estop_input", 0),), outputs=(("controller.running_output", 0),),
            modbus_ranges=(("controller.start_flag_reg", 9000, 9000),), tasks=(0, 1), bus_nodes=2)
    import json

    assert ProgramRequirements.from_dict(json.loads(json.dumps(r.to_dict()))) == r


def test_requirements_from_a_malformed_dict_raise_a_value_error():
    with pytest.raises((ValueError, KeyError, TypeError)):
        ProgramRequirements.from_dict({"axes": [{"axis": "6", "atype": 1, "bus_node": -1, "motor": "x"}]})
