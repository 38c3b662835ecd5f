'==============================================================================
' zmc-gait 0.1.0: whole-robot gait program for a Zmotion ZMC432
' generated file - change the inputs and run zmc-gait generate again
' template: trot.bas.j2
' trajectory: cubic (cubic polynomial)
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
'   zmc-gait banner v1 sha256=56f7bf1ed18615a6b3d7bbe84da4c94ec18b25abee11d754cfcb9f1a7493fe8e rows=101 axes=8 table_start=0 start_reg=9000
'   then waits for MODBUS_REG(9000) = 1 (controller.start_flag_reg, ASSUMED), prints "zmc-gait: released" and only then moves
' pulse table: 101 rows x 8 axes in TABLE(0..807), one cycle plus the closing row
'   10 servo ticks (0.01 s) per row, servo period 0.001 s
'   sha256 56f7bf1ed18615a6b3d7bbe84da4c94ec18b25abee11d754cfcb9f1a7493fe8e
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
TABLE(0,-6423,-3700,1481,738,1375,637,-4825,-1952,-6407,-3684,1487,741,1380,639,-4836,-1967,-6362,-3639,1505,750,1396,646,-4870,-2008,-6288,-3565,1534,765,1420,657,-4924,-2073,-6188,-3465,1573,786)
TABLE(36,1454,672,-4993,-2160,-6064,-3342,1623,812,1497,691,-5077,-2265,-5916,-3196,1683,843,1547,713,-5171,-2384,-5747,-3030,1752,879,1605,739,-5274,-2516,-5558,-2847,1830,920,1670,767,-5381,-2655)
TABLE(72,-5350,-2648,1916,965,1742,799,-5491,-2801,-5126,-2436,2010,1015,1819,833,-5602,-2949,-4888,-2213,2112,1069,1902,869,-5710,-3097,-4636,-1981,2220,1127,1990,906,-5815,-3243,-4374,-1744,2335)
TABLE(107,1189,2082,946,-5913,-3385,-4104,-1504,2456,1255,2178,987,-6004,-3519,-3827,-1264,2583,1324,2277,1028,-6086,-3646,-3547,-1026,2714,1397,2379,1071,-6157,-3763,-3265,-793,2850,1472,2483,1114)
TABLE(142,-6216,-3868,-2986,-567,2990,1550,2588,1158,-6263,-3961,-2711,-351,3133,1631,2695,1201,-6295,-4039,-2443,-148,3279,1714,2802,1245,-6312,-4103,-2185,41,3427,1799,2910,1288,-6312,-4152,-1941)
TABLE(177,213,3577,1885,3017,1331,-6294,-4183,-1713,365,3728,1973,3124,1373,-6258,-4196,-1504,497,3879,2062,3230,1414,-6200,-4190,-1317,606,4031,2152,3334,1454,-6120,-4163,-1155,690,4181,2243,3437)
TABLE(213,1493,-6017,-4114,-1018,749,4331,2333,3538,1531,-5892,-4045,-904,787,4479,2424,3636,1567,-5745,-3956,-812,804,4625,2513,3732,1602,-5579,-3849,-741,802,4768,2603,3825,1635,-5394,-3726,-691)
TABLE(249,781,4908,2691,3914,1667,-5193,-3587,-660,744,5044,2777,4001,1697,-4976,-3433,-647,691,5176,2862,4084,1725,-4746,-3267,-650,625,5304,2944,4163,1752,-4505,-3090,-669,547,5426,3024,4239,1777)
TABLE(286,-4254,-2903,-701,458,5543,3101,4310,1800,-3996,-2708,-745,360,5655,3175,4377,1821,-3733,-2508,-799,255,5760,3245,4440,1841,-3469,-2304,-861,145,5859,3312,4499,1859,-3206,-2100,-930,32,5951)
TABLE(323,3374,4553,1875,-2948,-1897,-1003,-81,6036,3432,4603,1890,-2697,-1699,-1079,-193,6114,3485,4648,1903,-2458,-1509,-1154,-301,6183,3533,4688,1915,-2233,-1330,-1227,-402,6245,3576,4723,1925)
TABLE(358,-2026,-1164,-1295,-495,6298,3612,4754,1933,-1842,-1015,-1356,-576,6342,3643,4779,1940,-1683,-887,-1408,-643,6377,3668,4798,1945,-1553,-782,-1447,-694,6402,3686,4813,1949,-1456,-703,-1472)
TABLE(393,-727,6418,3697,4822,1951,-1396,-654,-1481,-738,6423,3700,4825,1952,-1375,-637,-1487,-741,6407,3684,4836,1967,-1380,-639,-1505,-750,6362,3639,4870,2008,-1396,-646,-1534,-765,6288,3565,4924)
TABLE(429,2073,-1420,-657,-1573,-786,6188,3465,4993,2160,-1454,-672,-1623,-812,6064,3342,5077,2265,-1497,-691,-1683,-843,5916,3196,5171,2384,-1547,-713,-1752,-879,5747,3030,5274,2516,-1605,-739,-1830)
TABLE(465,-920,5558,2847,5381,2655,-1670,-767,-1916,-965,5350,2648,5491,2801,-1742,-799,-2010,-1015,5126,2436,5602,2949,-1819,-833,-2112,-1069,4888,2213,5710,3097,-1902,-869,-2220,-1127,4636,1981)
TABLE(500,5815,3243,-1990,-906,-2335,-1189,4374,1744,5913,3385,-2082,-946,-2456,-1255,4104,1504,6004,3519,-2178,-987,-2583,-1324,3827,1264,6086,3646,-2277,-1028,-2714,-1397,3547,1026,6157,3763,-2379)
TABLE(535,-1071,-2850,-1472,3265,793,6216,3868,-2483,-1114,-2990,-1550,2986,567,6263,3961,-2588,-1158,-3133,-1631,2711,351,6295,4039,-2695,-1201,-3279,-1714,2443,148,6312,4103,-2802,-1245,-3427,-1799)
TABLE(570,2185,-41,6312,4152,-2910,-1288,-3577,-1885,1941,-213,6294,4183,-3017,-1331,-3728,-1973,1713,-365,6258,4196,-3124,-1373,-3879,-2062,1504,-497,6200,4190,-3230,-1414,-4031,-2152,1317,-606,6120)
TABLE(605,4163,-3334,-1454,-4181,-2243,1155,-690,6017,4114,-3437,-1493,-4331,-2333,1018,-749,5892,4045,-3538,-1531,-4479,-2424,904,-787,5745,3956,-3636,-1567,-4625,-2513,812,-804,5579,3849,-3732)
TABLE(639,-1602,-4768,-2603,741,-802,5394,3726,-3825,-1635,-4908,-2691,691,-781,5193,3587,-3914,-1667,-5044,-2777,660,-744,4976,3433,-4001,-1697,-5176,-2862,647,-691,4746,3267,-4084,-1725,-5304,-2944)
TABLE(674,650,-625,4505,3090,-4163,-1752,-5426,-3024,669,-547,4254,2903,-4239,-1777,-5543,-3101,701,-458,3996,2708,-4310,-1800,-5655,-3175,745,-360,3733,2508,-4377,-1821,-5760,-3245,799,-255,3469)
TABLE(709,2304,-4440,-1841,-5859,-3312,861,-145,3206,2100,-4499,-1859,-5951,-3374,930,-32,2948,1897,-4553,-1875,-6036,-3432,1003,81,2697,1699,-4603,-1890,-6114,-3485,1079,193,2458,1509,-4648,-1903)
TABLE(744,-6183,-3533,1154,301,2233,1330,-4688,-1915,-6245,-3576,1227,402,2026,1164,-4723,-1925,-6298,-3612,1295,495,1842,1015,-4754,-1933,-6342,-3643,1356,576,1683,887,-4779,-1940,-6377,-3668,1408)
TABLE(779,643,1553,782,-4798,-1945,-6402,-3686,1447,694,1456,703,-4813,-1949,-6418,-3697,1472,727,1396,654,-4822,-1951,-6423,-3700,1481,738,1375,637,-4825,-1952)

' ---- set-up done, nothing has moved yet: banner (the table's sha256), then wait for the host's release
PRINT "zmc-gait banner v1 sha256=56f7bf1ed18615a6b3d7bbe84da4c94ec18b25abee11d754cfcb9f1a7493fe8e rows=101 axes=8 table_start=0 start_reg=9000"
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
