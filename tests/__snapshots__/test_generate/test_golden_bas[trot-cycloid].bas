'==============================================================================
' zmc-gait 0.1.0: whole-robot gait program for a Zmotion ZMC432
' generated file - change the inputs and run zmc-gait generate again
' template: trot.bas.j2
' trajectory: cycloid (composite cycloid)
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
' gait: trot (phase offsets LF 0.0, RF 0.5, LH 0.5, RH 0.0; duty 0.5)
' stance placement: stroke centre -40.0 mm from the centre of mass (gait.stance_centre_mm; body.com_x_mm = 0.0), foot path shifted -65.0 mm: stance from x = -15.0 to -65.0 mm from the hip
' robot: paper-quadruped
' axes (BASE order):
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
'   zmc-gait banner v1 sha256=810ddee1c5d6021180c8610edfad5df49676569d1826083acf27fe4bfec9fa73 rows=101 axes=8 table_start=0 start_reg=9000
'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED), prints "zmc-gait: released" and only then moves
' pulse table: 101 rows x 8 axes in TABLE(0..807), one cycle plus the closing row
'   10 servo ticks (0.01 s) per row, servo period 0.001 s
'   sha256 810ddee1c5d6021180c8610edfad5df49676569d1826083acf27fe4bfec9fa73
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

' ---- EtherCAT start-up: scan, check the node count, map the drives to axes 6, 7, start the bus
SLOT_SCAN(0)
IF RETURN = 0 THEN
    PRINT "zmc-gait: refused: EtherCAT scan failed (SLOT_SCAN(0)), robot file needs 2 nodes"
    END
ENDIF
IF NODE_COUNT(0) <> 2 THEN
    PRINT "zmc-gait: refused: EtherCAT found "; NODE_COUNT(0); " nodes, robot file needs 2"
    END
ENDIF
AXIS_ADDRESS(6) = (-1 << 16) + 1
ATYPE(6) = 65
AXIS_ADDRESS(7) = (-1 << 16) + 2
ATYPE(7) = 65
SLOT_START(0)
IF RETURN = 0 THEN
    PRINT "zmc-gait: refused: EtherCAT start failed (SLOT_START(0))"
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
    END
ENDIF
DATUM(0)
AXIS_ENABLE(6) = 1
AXIS_ENABLE(7) = 1
WDOG = 1
RUNTASK 1, estop_watch

' ---- pulse table: row r, axis column c at TABLE(0 + r * 8 + c)
TABLE(0,-6423,-3700,1481,738,1375,637,-4825,-1952,-6422,-3699,1482,738,1375,637,-4826,-1953,-6414,-3690,1484,739,1377,638,-4834,-1963,-6392,-3667,1489,742,1381,640,-4856,-1987,-6351,-3624,1498,747)
TABLE(36,1390,643,-4897,-2033,-6286,-3554,1514,755,1403,649,-4961,-2105,-6193,-3455,1537,767,1423,658,-5050,-2205,-6069,-3324,1569,783,1451,671,-5163,-2334,-5913,-3161,1611,805,1486,686,-5299,-2490)
TABLE(72,-5725,-2966,1664,833,1531,706,-5452,-2668,-5506,-2742,1728,866,1585,730,-5616,-2862,-5260,-2493,1804,906,1649,758,-5785,-3066,-4989,-2226,1893,953,1723,791,-5952,-3271,-4700,-1946,1995,1007)
TABLE(108,1808,827,-6110,-3470,-4396,-1660,2110,1069,1901,868,-6252,-3656,-4083,-1376,2238,1137,2004,912,-6373,-3824,-3768,-1099,2378,1213,2116,960,-6469,-3969,-3454,-836,2530,1295,2236,1011,-6538)
TABLE(143,-4087,-3147,-590,2692,1385,2362,1064,-6577,-4179,-2850,-364,2865,1480,2494,1119,-6585,-4242,-2566,-159,3046,1582,2630,1175,-6564,-4278,-2295,25,3235,1689,2770,1232,-6516,-4290,-2036,190)
TABLE(178,3429,1800,2911,1289,-6443,-4280,-1789,339,3628,1915,3053,1345,-6349,-4252,-1551,476,3829,2033,3195,1400,-6240,-4211,-1317,606,4031,2152,3334,1454,-6120,-4163,-1086,732,4231,2273,3471,1506)
TABLE(214,-5996,-4111,-864,849,4429,2393,3603,1555,-5864,-4052,-660,950,4623,2512,3731,1602,-5719,-3981,-480,1029,4810,2629,3852,1645,-5557,-3894,-332,1082,4990,2743,3967,1685,-5374,-3788,-220,1103)
TABLE(250,5162,2853,4075,1723,-5169,-3659,-147,1092,5324,2957,4176,1756,-4940,-3506,-115,1048,5476,3056,4269,1787,-4687,-3329,-123,971,5616,3149,4354,1814,-4413,-3128,-169,863,5744,3234,4431,1838)
TABLE(286,-4119,-2907,-249,730,5860,3313,4500,1859,-3811,-2668,-356,575,5965,3383,4561,1878,-3496,-2418,-485,405,6056,3446,4615,1894,-3179,-2161,-628,228,6136,3501,4661,1907,-2870,-1907,-776,52,6205)
TABLE(323,3548,4700,1918,-2576,-1662,-922,-117,6262,3587,4733,1927,-2305,-1435,-1058,-272,6308,3620,4760,1935,-2065,-1231,-1179,-407,6345,3646,4781,1940,-1860,-1055,-1280,-519,6374,3666,4797,1945)
TABLE(358,-1693,-912,-1360,-606,6394,3680,4808,1948,-1566,-802,-1417,-668,6408,3690,4816,1950,-1475,-724,-1453,-708,6417,3696,4821,1951,-1418,-674,-1473,-729,6421,3699,4824,1952,-1388,-648,-1480,-737)
TABLE(394,6423,3700,4825,1952,-1377,-638,-1481,-738,6423,3700,4825,1952,-1375,-637,-1482,-738,6422,3699,4826,1953,-1375,-637,-1484,-739,6414,3690,4834,1963,-1377,-638,-1489,-742,6392,3667,4856,1987)
TABLE(430,-1381,-640,-1498,-747,6351,3624,4897,2033,-1390,-643,-1514,-755,6286,3554,4961,2105,-1403,-649,-1537,-767,6193,3455,5050,2205,-1423,-658,-1569,-783,6069,3324,5163,2334,-1451,-671,-1611,-805)
TABLE(466,5913,3161,5299,2490,-1486,-686,-1664,-833,5725,2966,5452,2668,-1531,-706,-1728,-866,5506,2742,5616,2862,-1585,-730,-1804,-906,5260,2493,5785,3066,-1649,-758,-1893,-953,4989,2226,5952,3271)
TABLE(502,-1723,-791,-1995,-1007,4700,1946,6110,3470,-1808,-827,-2110,-1069,4396,1660,6252,3656,-1901,-868,-2238,-1137,4083,1376,6373,3824,-2004,-912,-2378,-1213,3768,1099,6469,3969,-2116,-960,-2530)
TABLE(537,-1295,3454,836,6538,4087,-2236,-1011,-2692,-1385,3147,590,6577,4179,-2362,-1064,-2865,-1480,2850,364,6585,4242,-2494,-1119,-3046,-1582,2566,159,6564,4278,-2630,-1175,-3235,-1689,2295,-25)
TABLE(572,6516,4290,-2770,-1232,-3429,-1800,2036,-190,6443,4280,-2911,-1289,-3628,-1915,1789,-339,6349,4252,-3053,-1345,-3829,-2033,1551,-476,6240,4211,-3195,-1400,-4031,-2152,1317,-606,6120,4163)
TABLE(606,-3334,-1454,-4231,-2273,1086,-732,5996,4111,-3471,-1506,-4429,-2393,864,-849,5864,4052,-3603,-1555,-4623,-2512,660,-950,5719,3981,-3731,-1602,-4810,-2629,480,-1029,5557,3894,-3852,-1645)
TABLE(640,-4990,-2743,332,-1082,5374,3788,-3967,-1685,-5162,-2853,220,-1103,5169,3659,-4075,-1723,-5324,-2957,147,-1092,4940,3506,-4176,-1756,-5476,-3056,115,-1048,4687,3329,-4269,-1787,-5616,-3149)
TABLE(674,123,-971,4413,3128,-4354,-1814,-5744,-3234,169,-863,4119,2907,-4431,-1838,-5860,-3313,249,-730,3811,2668,-4500,-1859,-5965,-3383,356,-575,3496,2418,-4561,-1878,-6056,-3446,485,-405,3179)
TABLE(709,2161,-4615,-1894,-6136,-3501,628,-228,2870,1907,-4661,-1907,-6205,-3548,776,-52,2576,1662,-4700,-1918,-6262,-3587,922,117,2305,1435,-4733,-1927,-6308,-3620,1058,272,2065,1231,-4760,-1935)
TABLE(744,-6345,-3646,1179,407,1860,1055,-4781,-1940,-6374,-3666,1280,519,1693,912,-4797,-1945,-6394,-3680,1360,606,1566,802,-4808,-1948,-6408,-3690,1417,668,1475,724,-4816,-1950,-6417,-3696,1453,708)
TABLE(780,1418,674,-4821,-1951,-6421,-3699,1473,729,1388,648,-4824,-1952,-6423,-3700,1480,737,1377,638,-4825,-1952,-6423,-3700,1481,738,1375,637,-4825,-1952)

' ---- set-up done, nothing has moved yet: banner (the table's sha256), then wait for the host's release
PRINT "zmc-gait banner v1 sha256=810ddee1c5d6021180c8610edfad5df49676569d1826083acf27fe4bfec9fa73 rows=101 axes=8 table_start=0 start_reg=9000"
WAIT UNTIL MODBUS_REG(9000) = 1
PRINT "zmc-gait: released"

' ---- move to the rest pose, then to the first row of the table
MOVEABS(0,0,0,0,0,0,0,0)
WAIT IDLE
MOVEABS(-6423,-3700,1481,738,1375,637,-4825,-1952)
WAIT IDLE

' ---- the gait: rows 1..100, 10 servo ticks each
OP(0, ON)
MERGE = ON
zc_cycle = 0
WHILE zc_cycle < 10
    zc_row = 1
    WHILE zc_row <= 100
        zc_i = 0 + zc_row * 8
        MOVE_PTABS(10, TABLE(zc_i), TABLE(zc_i + 1), TABLE(zc_i + 2), TABLE(zc_i + 3), TABLE(zc_i + 4), TABLE(zc_i + 5), TABLE(zc_i + 6), TABLE(zc_i + 7))
        zc_row = zc_row + 1
    WEND
    zc_cycle = zc_cycle + 1
WEND
WAIT IDLE
MERGE = OFF
OP(0, OFF)

' ---- back to the rest pose
MOVEABS(0,0,0,0,0,0,0,0)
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
