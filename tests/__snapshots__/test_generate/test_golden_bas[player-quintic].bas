'==============================================================================
' zmc-gait 0.1.0: resident Modbus pulse-table player for a Zmotion ZMC432
' generated file - change the inputs and run zmc-gait generate again
' template: player.bas.j2
' load once with ZDevelop; a host then writes a pulse table into the Modbus
' registers and starts it (register map below, codegen.program.modbus_map.ModbusMap)
' table generated alongside for the host to send:
'   trajectory: quintic (bionic quintic)
'     step = 50.0 mm
'     lift = 20.0 mm
'     period = 1.0 s
'     duty = 0.5
'     backswing = 15.0 mm
'     retraction = 15.0 mm
'     a1 = 0.0 mm/s^2
'     a2 = 0.0 mm/s^2
'     b1 = -20.0 mm/s^2
'     h1 = 346.4101615137755 mm
'   gait: trot (phase offsets LF 0.0, RF 0.5, LH 0.5, RH 0.0; duty 0.5)
'   stance placement: stroke centre -40.0 mm from the centre of mass (gait.stance_centre_mm; body.com_x_mm = 0.0), foot path shifted -65.0 mm: stance from x = -15.0 to -65.0 mm from the hip
'   101 rows x 8 axes, 10 servo ticks (0.01 s) per row, servo period 0.001 s
'   1632 registers from MODBUS_REG(0)
'   sha256 f48e6dbfb325999403a193451fc42c504538bff3eb9e48a362590320eb92f85e
' robot: paper-quadruped
' axes (BASE order, table columns):
'   axis 0 = LF.hip (direction 1), local pulse ATYPE 1
'   axis 1 = LF.knee (direction 1), local pulse ATYPE 1
'   axis 2 = RF.hip (direction -1), local pulse ATYPE 1
'   axis 3 = RF.knee (direction -1), local pulse ATYPE 1
'   axis 4 = LH.hip (direction 1), local pulse ATYPE 1
'   axis 5 = LH.knee (direction 1), local pulse ATYPE 1
'   axis 6 = RH.hip (direction -1), EtherCAT ATYPE 65 on node 0, AXIS_ADDRESS = (-1 << 16) + 1
'   axis 7 = RH.knee (direction -1), EtherCAT ATYPE 65 on node 1, AXIS_ADDRESS = (-1 << 16) + 2
' controller: ZMC432-V2: local pulse axes 0..5, axes 0..31, IN 0..23, OP 0..11
'   TABLE 0..319999 (ASSUMED), VR 0..1023 (ASSUMED), MODBUS_REG 0..9999 (ASSUMED), tasks 0..21 (ASSUMED)
' wiring: 6 local pulse axes, 2 EtherCAT drives (ASSUMED: the paper does not say how its motors are driven; motors.axis, motors.atype, motors.bus_node)
'   EtherCAT: SLOT_SCAN(0), NODE_COUNT(0) must be 2, AXIS_ADDRESS and ATYPE for axes 6, 7, SLOT_START(0), WDOG = 1
'   missing drives: the program prints "zmc-gait: refused: ..." and ends without moving
' start: after set-up the program prints
'   zmc-gait banner v1 sha256=none rows=101 axes=8 table_start=16 start_reg=9000
'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED), prints "zmc-gait: released" and only then moves
' Modbus register map (all assumed):
'   MODBUS_REG(0)   start flag: host writes 1, the player clears it when it takes the job
'   MODBUS_REG(1)   status: 0 idle, 1 running, 2 done, 3 refused or stopped
'   MODBUS_REG(2)   rows including the closing row
'   MODBUS_REG(3)   servo ticks per row
'   MODBUS_REG(4)   cycles (0 = until input 1 is on)
'   MODBUS_REG(5)   axes per row (must be 8)
'   MODBUS_LONG(16 + 2 * (r * 8 + c))   row r, column c: int32, low word first
' assumed settings in force:
'   linkage.c_mm = 65.0
'   legs.LF.mirror_x = true
'   legs.RF.mirror_x = true
'   legs.RF.hip.direction = -1
'   legs.RF.knee.direction = -1
'   legs.RH.hip.direction = -1
'   legs.RH.knee.direction = -1
'   motors.axis = [0, 1, 2, 3, 4, 5, 6, 7]
'   motors.atype = [1, 65]
'   motors.bus_node = [-1, 0, 1]
'   motors.pulses_per_rev = 10000
'   motors.gear = 10.0
'   motors.pullout_torque_nm = 12.0
'   motors.corner_rpm = 300.0
'   motors.max_rpm = 1500.0
'   motors.max_pulse_hz = 500000.0
'   motors.max_accel = 4000000.0
'   motors.soft_min_deg = -35.0
'   motors.soft_max_deg = 35.0
'   controller.table_size = 320000
'   controller.vr_size = 1024
'   controller.modbus_regs = 10000
'   controller.max_tasks = 22
'   controller.start_flag_reg = 9000
'   controller.servo_period_s = 0.001
'   controller.motion_buffer = 128
'   controller.estop_input = 0
'   controller.stop_input = 1
'   controller.running_output = 0
'   controller.approach_speed = 20000.0
'   controller.approach_accel = 200000.0
'   controller.baud = 38400
'   physics.hip_spacing_mm = 600.0
'   physics.hip_width_mm = 440.0
'   physics.thigh_mass_kg = 1.5
'   physics.shank_mass_kg = 0.5
'   physics.foot_radius_mm = 15.0
'   physics.kp = 3000.0
'   physics.kv = 50.0
'   physics.torque_limit_nm = 120.0
'   physics.link_radius_mm = 20.0
'   physics.armature_kgm2 = 0.01
'   body.com_x_mm = 0.0
'   body.com_z_mm = 0.0
'   body.ixx_kgm2 = 0.9054631666666667
'   body.iyy_kgm2 = 1.963775666666667
'   body.izz_kgm2 = 2.010179166666667
'   main task = 0, estop watcher task = 1
'   e-stop input 0 is active when ON, stop input 1 when ON
'==============================================================================

DIM zc_rows, zc_ticks, zc_cycles, zc_axes, zc_cycle, zc_row, zc_i, zc_done

' ---- start flag MODBUS_REG(9000) = 0 first: the host sets it to 1 only after verifying this program
MODBUS_REG(9000) = 0

' ---- EtherCAT start-up: scan, check the node count, map the drives to axes 6, 7, start the bus
SLOT_SCAN(0)
IF RETURN = 0 THEN
    PRINT "zmc-gait: refused: EtherCAT scan failed (SLOT_SCAN(0)), robot file needs 2 nodes"
    MODBUS_REG(1) = 3
    END
ENDIF
IF NODE_COUNT(0) <> 2 THEN
    PRINT "zmc-gait: refused: EtherCAT found "; NODE_COUNT(0); " nodes, robot file needs 2"
    MODBUS_REG(1) = 3
    END
ENDIF
AXIS_ADDRESS(6) = (-1 << 16) + 1
ATYPE(6) = 65
AXIS_ADDRESS(7) = (-1 << 16) + 2
ATYPE(7) = 65
SLOT_START(0)
IF RETURN = 0 THEN
    PRINT "zmc-gait: refused: EtherCAT start failed (SLOT_START(0))"
    MODBUS_REG(1) = 3
    END
ENDIF

' ---- axis set-up: positions in pulses (UNITS = 1)
BASE(0,1,2,3,4,5,6,7)
ATYPE = 1,1,1,1,1,1,65,65
UNITS = 1,1,1,1,1,1,1,1
SPEED = 20000,20000,20000,20000,20000,20000,20000,20000
ACCEL = 200000,200000,200000,200000,200000,200000,200000,200000
DECEL = 200000,200000,200000,200000,200000,200000,200000,200000
MERGE = OFF

' ---- guarded start: refuse while the emergency stop is on
IF IN(0) = ON THEN
    PRINT "zmc-gait: emergency stop input 0 is on, not starting"
    MODBUS_REG(1) = 3
    END
ENDIF
DATUM(0)
AXIS_ENABLE(6) = 1
AXIS_ENABLE(7) = 1
WDOG = 1
RUNTASK 1, estop_watch

' ---- set-up done, nothing has moved yet: banner (the table's sha256), then wait for the host's release
PRINT "zmc-gait banner v1 sha256=none rows=101 axes=8 table_start=16 start_reg=9000"
WAIT UNTIL MODBUS_REG(9000) = 1
PRINT "zmc-gait: released"

' ---- move to the rest pose and wait for jobs
MOVEABS(0,0,0,0,0,0,0,0)
WAIT IDLE
MODBUS_REG(1) = 0
WHILE 1
    WAIT UNTIL MODBUS_REG(0) = 1
    MODBUS_REG(0) = 0
    zc_rows = MODBUS_REG(2)
    zc_ticks = MODBUS_REG(3)
    zc_cycles = MODBUS_REG(4)
    zc_axes = MODBUS_REG(5)
    IF zc_axes <> 8 THEN
        MODBUS_REG(1) = 3
    ELSEIF zc_rows < 2 THEN
        MODBUS_REG(1) = 3
    ELSEIF zc_ticks < 1 THEN
        MODBUS_REG(1) = 3
    ELSE
        MODBUS_REG(1) = 1
        MOVEABS(MODBUS_LONG(16), MODBUS_LONG(18), MODBUS_LONG(20), MODBUS_LONG(22), MODBUS_LONG(24), MODBUS_LONG(26), MODBUS_LONG(28), MODBUS_LONG(30))
        WAIT IDLE
        OP(0, ON)
        MERGE = ON
        zc_cycle = 0
        zc_done = 0
        WHILE zc_done = 0
            zc_row = 1
            WHILE zc_row < zc_rows
                zc_i = 16 + zc_row * 16
                MOVE_PTABS(zc_ticks, MODBUS_LONG(zc_i), MODBUS_LONG(zc_i + 2), MODBUS_LONG(zc_i + 4), MODBUS_LONG(zc_i + 6), MODBUS_LONG(zc_i + 8), MODBUS_LONG(zc_i + 10), MODBUS_LONG(zc_i + 12), MODBUS_LONG(zc_i + 14))
                zc_row = zc_row + 1
            WEND
            zc_cycle = zc_cycle + 1
            IF zc_cycle = zc_cycles THEN
                zc_done = 1
            ENDIF
            IF zc_cycles = 0 THEN
                IF IN(1) = ON THEN
                    zc_done = 1
                ENDIF
            ENDIF
        WEND
        WAIT IDLE
        MERGE = OFF
        OP(0, OFF)
        MOVEABS(0,0,0,0,0,0,0,0)
        WAIT IDLE
        MODBUS_REG(1) = 2
    ENDIF
WEND
END

' ---- task 1: emergency stop
SUB estop_watch()
    WAIT UNTIL IN(0) = ON
    STOPTASK 0
    RAPIDSTOP(2)
    OP(0, OFF)
    MODBUS_REG(1) = 3
END SUB
