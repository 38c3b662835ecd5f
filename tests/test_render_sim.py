"""The generated programs run in the simulated ZMC432 (hil.controller) and play their table exactly."""

from __future__ import annotations

import numpy as np
import pytest

from codegen.gait import get_gait
from codegen.modbus_map import DEFAULT_MAP
from codegen.render import generate
from codegen.robot import default_robot
from codegen.trajectory import TrajectoryParams
from hil.controller import SimulatedController

ROBOT = default_robot()


def program(template="trot", kind="quintic", **kw):
    return generate(ROBOT, kind, TrajectoryParams(h1=ROBOT.leg.h1), get_gait("trot"), template=template, **kw)


def loaded(prog):
    c = SimulatedController(axes=8)
    c.load(prog.bas, f"{prog.template}.bas")
    return c


def table_start(pulses, table, cols):
    """First trace row at which the table's rows 0 and 1 appear dt_ticks apart."""
    for k in range(len(pulses) - table.dt_ticks):
        if np.array_equal(pulses[k, cols], table.positions[0]) and \
                np.array_equal(pulses[k + table.dt_ticks, cols], table.positions[1]):
            return k
    raise AssertionError("table not found in the trace")


def plays_exactly(pulses, table, cycles, cols=slice(None)):
    k0 = table_start(pulses, table, cols)
    n = table.rows - 1
    for i in range(cycles * n + 1):
        row = pulses[k0 + i * table.dt_ticks, cols]
        assert np.array_equal(row, table.positions[i % n]), f"segment end {i} differs"
    return k0


@pytest.mark.parametrize("kind", ["quintic", "cubic"])
def test_trot_program_replays_every_segment_end_then_returns_to_rest(kind):
    prog = program(kind=kind, cycles=3)
    tr = loaded(prog).run(30.0)
    assert tr.stop_reason == "finished"
    p = tr.pulses()
    k0 = plays_exactly(p, prog.table, 3)
    assert k0 > 0 and np.array_equal(p[-1], np.zeros(8))


def test_trot_program_holds_the_running_output_only_during_the_gait():
    prog = program(cycles=1)
    c = loaded(prog)
    c.start()
    c.advance(0.3)  # still approaching row 0
    assert c.outputs[0] == 0
    c.advance(0.6)
    assert c.outputs[0] == 1
    c.advance(10.0)
    assert c.outputs[0] == 0


def test_zero_cycles_runs_until_the_stop_input():
    prog = program(cycles=0)
    tr = loaded(prog).run(20.0, inputs=[(3.5, 1, 1)])
    assert tr.stop_reason == "finished"
    p = tr.pulses()
    plays_exactly(p, prog.table, 3)
    assert np.array_equal(p[-1], np.zeros(8))


def test_estop_input_stops_all_motion_and_the_running_output():
    prog = program(cycles=10)
    c = loaded(prog)
    c.schedule_inputs([(2.0, 0, 1)])
    c.start()
    c.advance(5.0)
    tr = c.trace
    p = tr.pulses()
    assert tr.estop_tick is not None and abs(tr.estop_tick - 2000) <= 1
    assert len(p) > 4900 and (p[tr.estop_tick + 1:] == p[tr.estop_tick + 1]).all()
    assert (np.abs(p[tr.estop_tick]) > 0).any()  # stopped mid-gait, not at rest
    assert c.outputs[0] == 0


def test_program_refuses_to_start_while_estop_is_on():
    prog = program()
    c = loaded(prog)
    c.set_input(0, 1)
    tr = c.run(5.0)
    assert any("emergency stop input 0 is on" in line for line in tr.console)
    assert (tr.pulses() == 0).all()


def test_single_leg_program_moves_only_its_two_axes():
    prog = program("single-leg", cycles=2, leg="LH")
    tr = loaded(prog).run(20.0)
    p = tr.pulses()
    plays_exactly(p, prog.table, 2, cols=[4, 5])
    others = [0, 1, 2, 3, 6, 7]
    assert (p[:, others] == 0).all() and (np.abs(p[:, [4, 5]]) > 0).any()


def start_player(prog, cycles, axes=8):
    c = loaded(prog)
    c.start()
    c.advance(0.05)
    t = prog.table
    regs = DEFAULT_MAP.encode_table(t.positions)
    m = DEFAULT_MAP
    c.modbus_regs[m.table_reg:m.table_reg + regs.size] = regs
    c.modbus_regs[m.rows_reg] = t.rows
    c.modbus_regs[m.ticks_reg] = t.dt_ticks
    c.modbus_regs[m.cycles_reg] = cycles
    c.modbus_regs[m.axes_reg] = axes
    c.modbus_regs[m.flag_reg] = m.flag_start
    return c


def test_player_plays_a_table_written_into_registers():
    prog = program("player")
    c = start_player(prog, cycles=2)
    assert c.modbus_regs[DEFAULT_MAP.status_reg] == DEFAULT_MAP.status_idle
    c.advance(0.05)
    assert c.modbus_regs[DEFAULT_MAP.flag_reg] == 0
    assert c.modbus_regs[DEFAULT_MAP.status_reg] == DEFAULT_MAP.status_running
    c.advance(6.0)
    assert c.modbus_regs[DEFAULT_MAP.status_reg] == DEFAULT_MAP.status_done
    p = c.trace.pulses()
    plays_exactly(p, prog.table, 2)
    assert np.array_equal(p[-1], np.zeros(8))


def test_player_refuses_a_header_with_the_wrong_axis_count():
    prog = program("player")
    c = start_player(prog, cycles=1, axes=6)
    c.advance(1.0)
    assert c.modbus_regs[DEFAULT_MAP.status_reg] == DEFAULT_MAP.status_refused
    assert (c.trace.pulses() == 0).all()
