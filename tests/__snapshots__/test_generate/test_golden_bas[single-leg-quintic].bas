'==============================================================================
' zmc-gait 0.1.0: single-leg tracking experiment (paper section 5) for a Zmotion ZMC432
' generated file - change the inputs and run zmc-gait generate again
' template: single-leg.bas.j2
' trajectory: quintic (bionic quintic)
'   step = 50.0 mm
'   lift = 20.0 mm
'   period = 1.0 s
'   duty = 0.5
'   backswing = 15.0 mm
'   retraction = 15.0 mm
'   a1 = 0.0 mm/s^2
'   a2 = 0.0 mm/s^2
'   b1 = -20.0 mm/s^2
'   h1 = 346.4101615137755 mm
' gait: single-leg (leg LH at phase 0, duty 0.5)
' stance placement: none (the single-leg experiment plays the paper's path from the rest foot)
' leg: LH, its two motors only; the other legs stay where they are
' robot: paper-quadruped
' axes (BASE order):
'   axis 4 = LH.hip (direction 1), local pulse ATYPE 1
'   axis 5 = LH.knee (direction 1), local pulse ATYPE 1
' controller: ZMC432-V2: local pulse axes 0..5, axes 0..31, IN 0..23, OP 0..11
'   TABLE 0..319999 (ASSUMED), VR 0..1023 (ASSUMED), MODBUS_REG 0..9999 (ASSUMED), tasks 0..21 (ASSUMED)
' wiring: 2 local pulse axes, 0 EtherCAT drives (ASSUMED: the paper does not say how its motors are driven; motors.axis, motors.atype, motors.bus_node)
' start: after set-up the program prints
'   zmc-gait banner v1 sha256=a6075ca02fd31a884172dd6cfd503e69b69c7ea27ecaa3bc17dd7eaeaa7a10cd rows=101 axes=2 table_start=0 start_reg=9000
'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED), prints "zmc-gait: released" and only then moves
' pulse table: 101 rows x 2 axes in TABLE(0..201), one cycle plus the closing row
'   10 servo ticks (0.01 s) per row, servo period 0.001 s
'   sha256 a6075ca02fd31a884172dd6cfd503e69b69c7ea27ecaa3bc17dd7eaeaa7a10cd
' cycles: 10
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

DIM zc_cycle, zc_row, zc_i

' ---- start flag MODBUS_REG(9000) = 0 first: the host sets it to 1 only after verifying this program
MODBUS_REG(9000) = 0

' ---- axis set-up: positions in pulses (UNITS = 1)
BASE(4,5)
ATYPE = 1,1
UNITS = 1,1
SPEED = 20000,20000
ACCEL = 200000,200000
DECEL = 200000,200000
MERGE = OFF

' ---- guarded start (check that the leg sits in its pinned rest pose first): refuse while the emergency stop is on
IF IN(0) = ON THEN
    PRINT "zmc-gait: emergency stop input 0 is on, not starting"
    END
ENDIF
DATUM(0)
RUNTASK 1, estop_watch

' ---- pulse table: row r, axis column c at TABLE(0 + r * 2 + c)
TABLE(0,0,0,8,5,61,36,181,108,377,228,642,394,960,597,1310,828,1667,1073,2010,1322,2324,1565,2599,1796,2840,2012,3062,2219,3264,2413,3421,2580,3515,2710,3532,2795,3462,2829,3297,2807,3033,2727,2671)
TABLE(43,2588,2214,2392,1671,2142,1059,1846,401,1516,-277,1164,-958,797,-1625,418,-2262,36,-2853,-340,-3384,-703,-3848,-1042,-4242,-1353,-4568,-1633,-4832,-1881,-5047,-2102,-5228,-2305,-5395,-2500)
TABLE(78,-5539,-2678,-5635,-2820,-5670,-2914,-5645,-2962,-5570,-2968,-5461,-2944,-5338,-2902,-5219,-2853,-5121,-2810,-5057,-2780,-5027,-2766,-5022,-2763,-5021,-2763,-5019,-2761,-5012,-2757,-5000)
TABLE(109,-2749,-4980,-2737,-4952,-2719,-4915,-2695,-4867,-2665,-4808,-2628,-4738,-2584,-4657,-2534,-4564,-2476,-4459,-2412,-4343,-2341,-4216,-2264,-4078,-2181,-3930,-2093,-3773,-2000,-3608,-1903)
TABLE(140,-3435,-1803,-3256,-1701,-3072,-1596,-2884,-1491,-2693,-1385,-2501,-1280,-2309,-1175,-2119,-1073,-1931,-973,-1748,-877,-1570,-784,-1398,-695,-1234,-611,-1078,-532,-932,-458,-795,-389,-670)
TABLE(173,-327,-555,-270,-451,-219,-360,-174,-279,-135,-210,-101,-153,-74,-106,-51,-69,-33,-41,-20,-22,-10,-9,-5,-3,-1,0,0,0,0)

' ---- set-up done, nothing has moved yet: banner (the table's sha256), then wait for the host's release
PRINT "zmc-gait banner v1 sha256=a6075ca02fd31a884172dd6cfd503e69b69c7ea27ecaa3bc17dd7eaeaa7a10cd rows=101 axes=2 table_start=0 start_reg=9000"
WAIT UNTIL MODBUS_REG(9000) = 1
PRINT "zmc-gait: released"

' ---- move to the rest pose, then to the first row of the table
MOVEABS(0,0)
WAIT IDLE
MOVEABS(0,0)
WAIT IDLE

' ---- the leg's cycle: rows 1..100, 10 servo ticks each
OP(0, ON)
MERGE = ON
zc_cycle = 0
WHILE zc_cycle < 10
    zc_row = 1
    WHILE zc_row <= 100
        zc_i = 0 + zc_row * 2
        MOVE_PTABS(10, TABLE(zc_i), TABLE(zc_i + 1))
        zc_row = zc_row + 1
    WEND
    zc_cycle = zc_cycle + 1
WEND
WAIT IDLE
MERGE = OFF
OP(0, OFF)

' ---- back to the rest pose
MOVEABS(0,0)
WAIT IDLE
STOPTASK 1
END

' ---- task 1: emergency stop
SUB estop_watch()
    WAIT UNTIL IN(0) = ON
    STOPTASK 0
    RAPIDSTOP(2)
    OP(0, OFF)
END SUB
