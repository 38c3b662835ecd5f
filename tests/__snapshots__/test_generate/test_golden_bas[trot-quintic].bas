'==============================================================================
' zmc-gait 0.1.0: whole-robot gait program for a Zmotion ZMC432
' generated file - change the inputs and run zmc-gait generate again
' template: trot.bas.j2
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
'   zmc-gait banner v1 sha256=f48e6dbfb325999403a193451fc42c504538bff3eb9e48a362590320eb92f85e rows=101 axes=8 table_start=0 start_reg=9000
'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED), prints "zmc-gait: released" and only then moves
' pulse table: 101 rows x 8 axes in TABLE(0..807), one cycle plus the closing row
'   10 servo ticks (0.01 s) per row, servo period 0.001 s
'   sha256 f48e6dbfb325999403a193451fc42c504538bff3eb9e48a362590320eb92f85e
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
TABLE(0,-6423,-3700,1481,738,1375,637,-4825,-1952,-6428,-3703,1482,738,1375,637,-4830,-1955,-6456,-3719,1484,739,1378,638,-4863,-1973,-6516,-3751,1491,743,1384,641,-4939,-2017,-6607,-3799,1504,750)
TABLE(36,1395,646,-5065,-2091,-6719,-3854,1525,760,1412,654,-5235,-2197,-6835,-3904,1554,775,1437,665,-5442,-2332,-6938,-3938,1593,796,1471,679,-5672,-2493,-7011,-3942,1642,821,1513,698,-5912,-2675)
TABLE(72,-7040,-3907,1703,853,1564,721,-6151,-2873,-7016,-3827,1775,891,1625,748,-6379,-3080,-6938,-3700,1859,935,1695,778,-6592,-3292,-6816,-3536,1955,986,1774,813,-6788,-3502,-6674,-3355,2063,1043)
TABLE(108,1863,851,-6972,-3707,-6520,-3165,2182,1107,1959,893,-7142,-3902,-6334,-2955,2312,1177,2064,938,-7286,-4080,-6102,-2715,2452,1253,2175,985,-7396,-4236,-5813,-2440,2603,1335,2292,1035,-7464)
TABLE(143,-4366,-5457,-2129,2762,1423,2415,1086,-7484,-4465,-5032,-1783,2929,1516,2542,1139,-7454,-4530,-4537,-1408,3103,1614,2672,1192,-7369,-4558,-3977,-1012,3282,1715,2804,1246,-7228,-4549,-3361)
TABLE(177,-603,3466,1821,2937,1299,-7029,-4503,-2702,-192,3653,1929,3071,1352,-6775,-4420,-2015,213,3841,2040,3203,1404,-6469,-4304,-1317,606,4031,2152,3334,1454,-6120,-4163,-627,979,4219,2265,3462)
TABLE(213,1503,-5741,-4003,28,1319,4405,2378,3587,1549,-5334,-3824,620,1610,4587,2490,3707,1593,-4905,-3625,1128,1844,4765,2601,3823,1635,-4464,-3409,1539,2016,4937,2709,3933,1674,-4022,-3180,1845)
TABLE(249,2123,5102,2814,4038,1710,-3591,-2942,2045,2166,5259,2915,4136,1743,-3185,-2701,2141,2148,5408,3012,4227,1773,-2812,-2464,2139,2072,5547,3104,4312,1801,-2478,-2232,2053,1947,5676,3189,4390)
TABLE(285,1826,-2185,-2009,1896,1780,5795,3269,4461,1848,-1927,-1795,1692,1585,5904,3342,4525,1867,-1693,-1586,1466,1376,6001,3408,4582,1884,-1468,-1376,1220,1156,6087,3467,4633,1899,-1262,-1176,936)
TABLE(321,919,6162,3519,4676,1911,-1105,-1000,611,667,6227,3563,4713,1922,-1010,-858,253,406,6281,3601,4744,1930,-979,-754,-120,146,6325,3631,4769,1937,-1002,-685,-485,-99,6359,3655,4788,1942,-1064)
TABLE(359,-645,-816,-316,6385,3673,4803,1946,-1145,-627,-1092,-493,6403,3686,4813,1949,-1229,-623,-1294,-621,6414,3694,4820,1951,-1300,-627,-1419,-699,6420,3698,4823,1952,-1349,-633,-1473,-733,6423)
TABLE(395,3700,4824,1952,-1371,-636,-1481,-738,6423,3700,4825,1952,-1375,-637,-1482,-738,6428,3703,4830,1955,-1375,-637,-1484,-739,6456,3719,4863,1973,-1378,-638,-1491,-743,6516,3751,4939,2017,-1384)
TABLE(431,-641,-1504,-750,6607,3799,5065,2091,-1395,-646,-1525,-760,6719,3854,5235,2197,-1412,-654,-1554,-775,6835,3904,5442,2332,-1437,-665,-1593,-796,6938,3938,5672,2493,-1471,-679,-1642,-821,7011)
TABLE(467,3942,5912,2675,-1513,-698,-1703,-853,7040,3907,6151,2873,-1564,-721,-1775,-891,7016,3827,6379,3080,-1625,-748,-1859,-935,6938,3700,6592,3292,-1695,-778,-1955,-986,6816,3536,6788,3502,-1774)
TABLE(503,-813,-2063,-1043,6674,3355,6972,3707,-1863,-851,-2182,-1107,6520,3165,7142,3902,-1959,-893,-2312,-1177,6334,2955,7286,4080,-2064,-938,-2452,-1253,6102,2715,7396,4236,-2175,-985,-2603,-1335)
TABLE(538,5813,2440,7464,4366,-2292,-1035,-2762,-1423,5457,2129,7484,4465,-2415,-1086,-2929,-1516,5032,1783,7454,4530,-2542,-1139,-3103,-1614,4537,1408,7369,4558,-2672,-1192,-3282,-1715,3977,1012)
TABLE(572,7228,4549,-2804,-1246,-3466,-1821,3361,603,7029,4503,-2937,-1299,-3653,-1929,2702,192,6775,4420,-3071,-1352,-3841,-2040,2015,-213,6469,4304,-3203,-1404,-4031,-2152,1317,-606,6120,4163,-3334)
TABLE(607,-1454,-4219,-2265,627,-979,5741,4003,-3462,-1503,-4405,-2378,-28,-1319,5334,3824,-3587,-1549,-4587,-2490,-620,-1610,4905,3625,-3707,-1593,-4765,-2601,-1128,-1844,4464,3409,-3823,-1635,-4937)
TABLE(641,-2709,-1539,-2016,4022,3180,-3933,-1674,-5102,-2814,-1845,-2123,3591,2942,-4038,-1710,-5259,-2915,-2045,-2166,3185,2701,-4136,-1743,-5408,-3012,-2141,-2148,2812,2464,-4227,-1773,-5547,-3104)
TABLE(674,-2139,-2072,2478,2232,-4312,-1801,-5676,-3189,-2053,-1947,2185,2009,-4390,-1826,-5795,-3269,-1896,-1780,1927,1795,-4461,-1848,-5904,-3342,-1692,-1585,1693,1586,-4525,-1867,-6001,-3408,-1466)
TABLE(707,-1376,1468,1376,-4582,-1884,-6087,-3467,-1220,-1156,1262,1176,-4633,-1899,-6162,-3519,-936,-919,1105,1000,-4676,-1911,-6227,-3563,-611,-667,1010,858,-4713,-1922,-6281,-3601,-253,-406,979)
TABLE(741,754,-4744,-1930,-6325,-3631,120,-146,1002,685,-4769,-1937,-6359,-3655,485,99,1064,645,-4788,-1942,-6385,-3673,816,316,1145,627,-4803,-1946,-6403,-3686,1092,493,1229,623,-4813,-1949,-6414)
TABLE(777,-3694,1294,621,1300,627,-4820,-1951,-6420,-3698,1419,699,1349,633,-4823,-1952,-6423,-3700,1473,733,1371,636,-4824,-1952,-6423,-3700,1481,738,1375,637,-4825,-1952)

' ---- set-up done, nothing has moved yet: banner (the table's sha256), then wait for the host's release
PRINT "zmc-gait banner v1 sha256=f48e6dbfb325999403a193451fc42c504538bff3eb9e48a362590320eb92f85e rows=101 axes=8 table_start=0 start_reg=9000"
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
