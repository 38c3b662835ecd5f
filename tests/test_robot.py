"""The robot file: defaults, round trip, validation messages."""

from __future__ import annotations

import tomllib

import pytest

from codegen.errors import RobotFileError
from codegen.model.robot import load_robot, lookup, robot_from_dict
from codegen.model.robotfile import render_toml


def test_default_robot_is_the_papers(robot):
    assert (robot.body.length_mm, robot.body.width_mm, robot.body.height_mm, robot.body.mass_kg) == (790, 440, 418, 37.5)
    assert robot.leg.thigh_mm == robot.leg.shank_mm == 200
    assert (robot.linkage.a_mm, robot.linkage.b_mm, robot.linkage.a1_mm, robot.linkage.b1_mm) == (111.5, 165, 65, 130)


def test_assumed_values_are_listed(robot):
    assert "linkage.c_mm" in robot.assumed and "motors.pulses_per_rev" in robot.assumed
    assert dict(robot.assumed_settings())["linkage.c_mm"] == 65.0
    assert dict(robot.assumed_settings())["motors.gear"] == 10.0


def test_written_robot_file_loads_back_equal(tmp_path, robot):
    path = tmp_path / "robot.toml"
    path.write_text(render_toml(robot))
    assert load_robot(path) == robot


def test_written_robot_file_marks_assumed_lines(robot):
    text = render_toml(robot)
    line = next(ln for ln in text.splitlines() if ln.startswith("c_mm"))
    assert "ASSUMED" in line
    line = next(ln for ln in text.splitlines() if ln.startswith("a_mm"))
    assert "ASSUMED" not in line


def test_right_side_motors_face_the_other_way_by_default(robot):
    assert lookup(robot, "legs.RF.hip.direction") == -1 and lookup(robot, "legs.LF.hip.direction") == 1
    assert robot.leg_by_name("LF").mirror_x and not robot.leg_by_name("LH").mirror_x


def test_a_file_overrides_one_motor(robot):
    r = robot_from_dict({"legs": {"LH": {"knee": {"axis": 9, "direction": -1}}}})
    m = r.leg_by_name("LH").knee
    assert (m.axis, m.direction) == (9, -1)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"linkage": {"c_mm": -1}}, "linkage.c_mm must be > 0, got -1"),
        ({"linkage": {"d_mm": 1}}, "unknown key linkage.d_mm"),
        ({"body": {"mass_kg": "heavy"}}, "body.mass_kg must be a number"),
        ({"legs": {"XX": {}}}, "unknown leg legs.XX"),
        ({"legs": {"RF": {"hip": {"direction": 2}}}}, "legs.RF.hip.direction must be 1 or -1, got 2"),
        ({"legs": {"RF": {"hip": {"axis": 0}}}}, "axis 0 is used by more than one motor"),
        ({"motors": {"gear": 0}}, "motors.gear must be > 0"),
        ({"assumed": ["linkage.zz"]}, "not a robot setting"),
        ({"wheels": 4}, "unknown key wheels"),
    ],
)
def test_malformed_robot_names_the_key_and_value(data, message):
    with pytest.raises(RobotFileError, match=message.replace(".", r"\.")):
        robot_from_dict(data)


def test_bad_toml_is_a_robot_file_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[body\nmass_kg = 1")
    with pytest.raises(RobotFileError, match="bad.toml"):
        load_robot(p)


def test_default_file_parses_as_toml(robot):
    assert tomllib.loads(render_toml(robot))["name"] == "paper-quadruped"


def test_stop_input_must_differ_from_the_estop_input():
    """With one input for both, pressing 'stop' on an endless gait would RAPIDSTOP every axis instead."""
    with pytest.raises(RobotFileError, match=r"controller\.stop_input \(3\) must differ from controller\.estop_input \(3\)"):
        robot_from_dict({"controller": {"estop_input": 3, "stop_input": 3}})


# ----------------------------------------------------------------------------- wiring (axis, atype, bus_node)


def test_default_wiring_fits_a_stock_zmc432_six_local_pulse_axes_and_two_ethercat_drives(robot):
    local = [m for m in robot.motors if m.atype in (1, 4, 7)]
    assert all(m.axis < robot.controller.local_pulse_axes for m in local) and len(local) == 6
    bus = [(m.name, m.axis, m.atype, m.bus_node) for m in robot.motors if m.on_bus]
    assert bus == [("RH.hip", 6, 65, 0), ("RH.knee", 7, 65, 1)]
    assert robot.bus_nodes == 2 and all(m.bus_node == -1 for m in local)


def test_default_wiring_and_controller_limits_are_marked_assumed(robot):
    for key in ("motors.axis", "motors.atype", "motors.bus_node", "controller.table_size",
                "controller.modbus_regs", "controller.start_flag_reg"):
        assert key in robot.assumed, key
    assert robot.controller.start_flag_reg == 9000


def test_robot_file_shows_each_motors_wiring_marked_assumed(robot):
    text = render_toml(robot)
    rh = text[text.index("[legs.RH.hip]"):]
    atype = next(ln for ln in rh.splitlines() if ln.startswith("atype"))
    node = next(ln for ln in rh.splitlines() if ln.startswith("bus_node"))
    assert atype.split("#")[0].split("=")[1].strip() == "65" and "(ASSUMED)" in atype
    assert node.split("#")[0].split("=")[1].strip() == "0" and "(ASSUMED)" in node
    assert "#   axis 6   RH.hip   EtherCAT ATYPE 65, node 0" in text.splitlines()


def test_a_rewired_robot_file_loads_back_equal(tmp_path):
    r = robot_from_dict({
        "legs": {"LF": {"hip": {"axis": 20, "atype": 65, "bus_node": 2}, "knee": {"atype": 4}},
                 "RH": {"hip": {"atype": 0, "bus_node": -1}}},
        "controller": {"bus_nodes": 4, "start_flag_reg": 1234, "table_size": 5000},
    })
    path = tmp_path / "rewired.toml"
    path.write_text(render_toml(r))
    back = load_robot(path)
    assert back == r
    assert (back.leg_by_name("LF").hip.bus_node, back.leg_by_name("RH").hip.atype, back.bus_nodes) == (2, 0, 4)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"legs": {"LF": {"hip": {"atype": 3}}}}, "legs.LF.hip.atype must be one of 0, 1, 4, 7, 65, 66, 67"),
        ({"legs": {"LF": {"hip": {"atype": 65}}}}, "legs.LF.hip.bus_node must be >= 0 for EtherCAT atype 65"),
        ({"legs": {"RH": {"hip": {"atype": 1}}}}, "legs.RH.hip.bus_node must be -1 for atype 1"),
        ({"legs": {"RH": {"knee": {"bus_node": 0}}}}, "legs.RH.knee.bus_node 0 is already RH.hip's"),
        ({"controller": {"bus_nodes": 1}}, "controller.bus_nodes = 1 is fewer than the motors need"),
        ({"controller": {"atype": 1}}, "controller.atype is no longer used: each motor has its own atype"),
        ({"motors": {"bus_node": 1}}, "unknown key motors.bus_node"),
    ],
)
def test_malformed_wiring_names_the_key_and_what_is_allowed(data, message):
    with pytest.raises(RobotFileError, match="^" + message.replace(".", r"\.").replace("(", r"\(")):
        robot_from_dict(data)


# ----------------------------------------------------------------------------- issue 19: balance and drive


def test_centre_of_mass_inertia_placement_and_motor_limits_are_assumed_settings_that_round_trip():
    from codegen.model.robot import default_robot

    r = default_robot()
    for key in ("body.com_x_mm", "body.com_z_mm", "body.ixx_kgm2", "body.iyy_kgm2", "body.izz_kgm2",
                "motors.pullout_torque_nm", "motors.corner_rpm", "motors.max_rpm"):
        assert key in r.assumed
    text = render_toml(r)
    assert "[gait]" in text and "stance_centre_mm" in text and "trot_duty" in text
    back = robot_from_dict(tomllib.loads(text.replace("com_x_mm             = 0.0", "com_x_mm             = 12.5")))
    assert back.body.com_x_mm == 12.5 and back.gait == r.gait


def test_default_body_inertia_is_the_uniform_box_of_the_body_mass():
    from codegen.model.robot import default_robot

    r = default_robot()
    m = r.body.mass_kg - 4 * (r.physics.thigh_mass_kg + r.physics.shank_mass_kg)
    length, width, height = r.body.length_mm / 1e3, r.body.width_mm / 1e3, r.body.height_mm / 1e3
    assert r.body.ixx_kgm2 == pytest.approx(m / 12 * (width ** 2 + height ** 2))
    assert r.body.iyy_kgm2 == pytest.approx(m / 12 * (length ** 2 + height ** 2))
    assert r.body.izz_kgm2 == pytest.approx(m / 12 * (length ** 2 + width ** 2))


@pytest.mark.parametrize(
    "data, message",
    [
        ({"physics": {"com_offset_mm": 5.0}}, "physics.com_offset_mm is now body.com_x_mm"),
        ({"motors": {"corner_rpm": 2000.0}}, "legs.LF.hip: corner_rpm (2000) must be < max_rpm (1500)"),
        ({"gait": {"trot_duty": 1.0}}, "gait.trot_duty must be"),
        ({"body": {"ixx_kgm2": 0.0}}, "body.ixx_kgm2 must be > 0"),
        ({"body": {"izz_kgm2": 5.0}}, "body.izz_kgm2 (5 kg m^2) must not exceed the sum of the other two"),
        ({"gait": {"stride": 1.0}}, "unknown key gait.stride"),
    ],
)
def test_bad_balance_and_drive_settings_name_the_key(data, message):
    import re

    with pytest.raises(RobotFileError, match="^" + re.escape(message)):
        robot_from_dict(data)
