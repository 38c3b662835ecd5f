"""Robot file text: the commented TOML that ``robot init`` writes, and ``robot show``."""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any

from codegen.errors import ParameterError, RobotFileError
from codegen.model.robot import JOINTS, Robot, default_robot, robot_from_dict
from codegen.templating import fmt_number, render

#: One-line explanations written beside each setting (units included).
COMMENTS: dict[str, str] = {
    "body.length_mm": "body length, mm (paper Table 1)",
    "body.width_mm": "body width, mm",
    "body.height_mm": "body height, mm",
    "body.mass_kg": "total mass, kg",
    "body.com_x_mm": "body box centre of mass ahead of the hips' centre, mm",
    "body.com_z_mm": "body box centre of mass above the hips' plane, mm",
    "body.ixx_kgm2": "body box inertia about its centre of mass, roll axis, kg*m^2",
    "body.iyy_kgm2": "body box inertia, pitch axis, kg*m^2",
    "body.izz_kgm2": "body box inertia, yaw axis, kg*m^2",
    "gait.stance_centre_mm": "centre of each stance stroke relative to the centre of mass, mm (+ = ahead)",
    "gait.trot_duty": "trot duty factor when --duty is not given",
    "motors.pullout_torque_nm": "motor torque limit up to corner_rpm (stepper pull-out), N*m",
    "motors.corner_rpm": "above this speed the torque limit falls as corner_rpm/speed, rpm",
    "motors.max_rpm": "highest motor speed, rpm",
    "leg.thigh_mm": "L1, hip to knee, mm",
    "leg.shank_mm": "L2, knee to foot, mm",
    "leg.rest_theta1_deg": "pinned rest pose, thigh from +x, deg (CCW positive)",
    "leg.rest_theta2_deg": "pinned rest pose, shank relative to thigh, deg",
    "linkage.a_mm": "thigh crank, mm",
    "linkage.b_mm": "thigh crank pivot distance, mm",
    "linkage.a1_mm": "knee crank, mm",
    "linkage.b1_mm": "knee crank pivot distance, mm",
    "linkage.c_mm": "DE, the shank's lever, mm (not in the paper)",
    "controller.model": "controller model (what ?*max should report on the bench)",
    "controller.local_pulse_axes": "axes 0..n-1 have local pulse outputs (ATYPE 1/4/7)",
    "controller.max_axes": "axis numbers 0..n-1 exist (EtherCAT drives, expansion modules)",
    "controller.table_size": "TABLE entries 0..n-1",
    "controller.vr_size": "VR registers 0..n-1",
    "controller.modbus_regs": "MODBUS_REG registers 0..n-1",
    "controller.max_tasks": "tasks 0..n-1",
    "controller.inputs": "inputs IN(0..n-1)",
    "controller.outputs": "outputs OP(0..n-1)",
    "controller.bus_nodes": "EtherCAT nodes the program must find; -1 = highest bus_node + 1",
    "controller.start_flag_reg": "MODBUS_REG the host sets to 1 to release a verified program",
    "controller.servo_period_s": "SERVO_PERIOD, s",
    "controller.motion_buffer": "motion buffer entries per axis group",
    "controller.estop_input": "input that stops all axes (RAPIDSTOP)",
    "controller.stop_input": "input that ends an endless gait loop (cycles = 0)",
    "controller.running_output": "output held ON while the gait runs",
    "controller.table_line_chars": "longest TABLE(...) line in generated programs, characters",
    "controller.approach_speed": "speed of the guarded move to rest, pulses/s",
    "controller.approach_accel": "accel/decel of the guarded move, pulses/s^2",
    "controller.table_start": "first TABLE index used by generated programs",
    "controller.baud": "serial baud rate",
    "physics.hip_spacing_mm": "fore-aft distance between front and hind hips, mm",
    "physics.hip_width_mm": "lateral distance between left and right hips, mm",
    "physics.thigh_mass_kg": "mass of one thigh, kg",
    "physics.shank_mass_kg": "mass of one shank, kg",
    "physics.foot_radius_mm": "radius of the foot contact sphere, mm",
    "physics.kp": "joint position gain, N*m/rad",
    "physics.kv": "joint damping, N*m*s/rad",
    "physics.torque_limit_nm": "joint torque limit, N*m",
    "physics.friction": "default floor friction coefficient",
    "physics.timestep_s": "MuJoCo time step, s",
    "physics.link_radius_mm": "radius of the thigh and shank capsules (inertia only), mm",
    "physics.armature_kgm2": "reflected rotor inertia of each joint drive, kg*m^2",
    "motors.pulses_per_rev": "pulses per motor revolution",
    "motors.gear": "motor turns per crank turn",
    "motors.max_pulse_hz": "highest pulse rate the drive accepts, pulses/s",
    "motors.max_accel": "highest pulse acceleration, pulses/s^2",
    "motors.soft_min_deg": "soft limit, crank angle, deg",
    "motors.soft_max_deg": "soft limit, crank angle, deg",
    "mirror_x": "leg frame mirrored in x (front legs built as mirror images)",
    "axis": "controller axis number",
    "atype": "ATYPE: 1/4/7 local pulse (axes < local_pulse_axes), 65 EtherCAT, 0 virtual",
    "bus_node": "EtherCAT node index in scan order (ATYPE 65/66/67); -1 = local axis",
    "direction": "1 or -1: sign from crank angle to pulses",
    "zero_offset_deg": "crank angle of pulse zero, deg",
}

_SECTION_TITLES = {
    "body": "Body (paper Table 1)",
    "leg": "Two-link leg (math.md section 3)",
    "linkage": "Slotted-crank linkage (math.md section 4)",
    "controller": "ZMC432 controller (zmc432.md)",
    "physics": "MuJoCo model (zmc-gait physics); the paper gives none of these",
    "gait": "Gait placement (balance by design, docs/physics.md)",
}


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    return fmt_number(v)


def _item(robot: Robot, key: str, value: Any, comment_key: str | None = None) -> dict[str, Any]:
    return {
        "key": key.rsplit(".", 1)[-1],
        "value": _toml_value(value),
        "comment": COMMENTS.get(comment_key or key, ""),
        "assumed": key in robot.assumed or (comment_key is not None and comment_key in robot.assumed),
    }


def _view(robot: Robot) -> dict[str, Any]:
    sections = []
    for name in ("body", "leg", "linkage", "controller", "physics", "gait"):
        obj = getattr(robot, name)
        sections.append({
            "name": name,
            "title": _SECTION_TITLES[name],
            "items": [_item(robot, f"{name}.{f.name}", getattr(obj, f.name)) for f in fields(obj)],
        })
    shared = ("pulses_per_rev", "gear", "max_pulse_hz", "max_accel", "soft_min_deg", "soft_max_deg",
              "pullout_torque_nm", "corner_rpm", "max_rpm")
    motors = robot.motors
    common = {k: getattr(motors[0], k) for k in shared if all(getattr(m, k) == getattr(motors[0], k) for m in motors)}
    motor_items = [_item(robot, f"motors.{k}", v) for k, v in common.items()]
    legs = []
    for leg in robot.legs:
        joints = []
        for joint in JOINTS:
            m = getattr(leg, joint)
            items = []
            for k in ("axis", "atype", "bus_node", "direction", "zero_offset_deg", *shared):
                if k in common:
                    continue
                full = f"legs.{leg.name}.{joint}.{k}"
                item = _item(robot, full, getattr(m, k), f"motors.{k}" if k in shared else k)
                item["assumed"] = full in robot.assumed or f"motors.{k}" in robot.assumed
                items.append(item)
            joints.append({"name": joint, "items": items})
        mirror = _item(robot, f"legs.{leg.name}.mirror_x", leg.mirror_x, "mirror_x")
        mirror["assumed"] = f"legs.{leg.name}.mirror_x" in robot.assumed
        legs.append({"name": leg.name, "mirror": mirror, "joints": joints})
    wiring = []
    for m in robot.motors:
        how = (f"EtherCAT ATYPE {m.atype}, node {m.bus_node}" if m.on_bus
               else "virtual ATYPE 0" if m.atype == 0 else f"local pulse ATYPE {m.atype}")
        wiring.append(f"axis {m.axis:<3} {m.name:<8} {how}")
    return {
        "wiring": wiring,
        "wiring_assumed": bool(robot.assumed_wiring()),
        "bus_nodes": robot.bus_nodes,
        "name": json.dumps(robot.name),
        "h1": fmt_number(robot.leg.h1),
        "assumed": [json.dumps(k) for k in robot.assumed],
        "sections": sections,
        "motor_items": motor_items,
        "legs": legs,
    }


def render_toml(robot: Robot) -> str:
    """The robot as a commented TOML robot file (loads back to an equal Robot)."""
    return render("robot.toml.j2", **_view(robot))


def describe(robot: Robot) -> str:
    """Human-readable listing for ``robot show``: the same layout as the file."""
    return render_toml(robot)


def describe_json(robot: Robot) -> str:
    """The robot as JSON (every setting, plus h1 and the assumed list)."""
    return json.dumps(robot.to_dict(), indent=2, sort_keys=True) + "\n"


def robot_for(robot: Robot | None, manifest: dict[str, Any] | None) -> Robot:
    """``robot`` if given, else the robot ``manifest`` recorded, else the built-in robot
    (:class:`ParameterError` for a broken record)."""
    if robot is not None:
        return robot
    if manifest and "robot" in manifest:
        return robot_from_manifest(manifest["robot"])
    return default_robot()


def robot_from_manifest(data: dict[str, Any]) -> Robot:
    """Rebuild the robot a manifest recorded (``Robot.to_dict()`` form) as a validated :class:`Robot`."""
    try:
        d = {"name": data["name"], "assumed": list(data.get("assumed", []))}
        for section in ("body", "leg", "linkage", "controller", "physics"):
            d[section] = {k: v for k, v in data[section].items() if k != "h1"}
        legs = {}
        for name, ld in data["legs"].items():
            legs[name] = {
                "mirror_x": ld["mirror_x"],
                "hip": {k: v for k, v in ld["hip"].items() if k not in ("leg", "joint")},
                "knee": {k: v for k, v in ld["knee"].items() if k not in ("leg", "joint")},
            }
        d["legs"] = legs
        return robot_from_dict(d)
    except (KeyError, TypeError, AttributeError) as exc:
        raise ParameterError(f"manifest: the robot record is incomplete (missing {exc})") from None
    except RobotFileError as exc:
        raise ParameterError(f"manifest: robot: {exc}") from None
