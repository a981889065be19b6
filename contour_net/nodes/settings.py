"""Settings of the ROS nodes (besides the model's parameters), ROS-free so tools and tests read them.

Each node declares these with ``ParameterDescriptor`` ranges (contour_net.nodes.node_shell) and
refuses a bad value with ``ParamSpec.check``'s reason; config/*.yaml repeat the defaults.
"""
from __future__ import annotations

import math

import dataclasses

from contour_net.model.pair import PAIR_SPECS, SHAFT_RULES, SIDES
from contour_net.model.params import ParamSpec
from contour_net.model.shapes import WORLD_SHAPES
from contour_net.recognition.fusion import PAIR_FUSION_WEIGHT
from contour_net.recognition.scans import SCAN_CONTACTS

# How cpg_node hands its joint velocities on: its own JointState topic, or a ros2_control
# velocity controller's Float64MultiArray (msg_docs/README.md, "ros2_control").
COMMAND_INTERFACES = ('joint_state', 'ros2_control')

# Which antenna of a head a node serves (contour_net.model.pair): one spec for every node that asks.
HEAD_SIDE = ParamSpec('head_side', str, default='none', choices=('none', *SIDES),
                      description='none: a single antenna; left, right: that side\'s antenna of a head (contour_net.model.pair): '
                                  'contact_node gives its points in the head frame, cpg_node couples with the other side')

CPG_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('joint_names', list, 2, 2, runtime=True, default=['alpha', 'beta'],
              description='the two commanded joints, in order: joint 1 moves at s1 * x, joint 2 at s2 * y'),
    ParamSpec('step_mode', str, default='contact', choices=('contact', 'timer'),
              description='contact: one core step per contact message (lock-step with the antenna); '
                          'timer: one step per dt on the node clock with the latest contact'),
    ParamSpec('contact_timeout', float, 0.0, 60.0, unit='s', runtime=True, default=0.5,
              description='no contact message for this long (steady clock) -> zero velocity and a warning'),
    ParamSpec('max_joint_velocity', float, 0.0, 100.0, unit='rad/s', runtime=True, default=2.0,
              description='each commanded joint velocity is clamped to +-this (above the model\'s own '
                          'maximum with Table 1, so it only acts on faults)'),
    ParamSpec('initial_phase', float, -math.pi, math.pi, low_inclusive=True, unit='rad', default=0.0,
              description='oscillator phase at start; 0 heads along +joint 1'),
    ParamSpec('wait_for_subscribers', list, 1, 8, default=['antenna/joint_commands'],
              description='the first contact message is answered only once each of these topics has a '
                          'subscriber (add antenna/oscillator_event when a classifier must see every contact)'),
    ParamSpec('normal_wait', float, 0.0, 10.0, unit='s', runtime=True, default=0.05,
              description='normal_phase only: how long a contact event waits for its surface normal '
                          'before falling back to the 180 degree forward'),
    ParamSpec('command_interface', str, default='joint_state', choices=COMMAND_INTERFACES,
              description='joint_state: sensor_msgs/JointState velocities on antenna/joint_commands; '
                          'ros2_control: std_msgs/Float64MultiArray of the velocities in joint_names order '
                          'on command_topic (a JointGroupVelocityController); fixed at start'),
    ParamSpec('command_topic', str, default='velocity_controller/commands',
              description='ros2_control only: the velocity controller\'s command topic; fixed at start'),
    HEAD_SIDE,
    # the coupled modes of a head (contour_net.model.pair): a cpg_node is independent unless told
    dataclasses.replace(PAIR_SPECS['coordination'], default='independent'),
    PAIR_SPECS['attention_speed'],
    PAIR_SPECS['shaft_guard'],
    PAIR_SPECS['shafts'],
    ParamSpec('search_anchor', float, 0.0, 20.0, low_inclusive=True, unit='1/s', default=0.0,
              description='while searching, add this times the gap between where the commands sent since the '
                          'search began lead and the joints (contour_net.model.actuation.SearchAnchor): servos that '
                          'keep a goal through a stall, round or lag do not move the searching circle for good; '
                          'a simulator moves the joints by the commands exactly, so nothing changes there; '
                          '0: off; fixed at start'),
    ParamSpec('partner_timeout', float, 0.0, 60.0, unit='s', runtime=True, default=1.0,
              description='coupled modes: how long a step waits for the partner\'s state of the frame before; '
                          'past it the antenna steps uncoupled, with a warning, until the partner is heard again'),
)

# What a simulated head's shafts do to each other (sim_node's world, the emulator's): one spec for both.
HEAD_SHAFTS = ParamSpec('shafts', str, default='pass_through', choices=SHAFT_RULES,
                        description='head: pair: pass_through, the shafts pass through each other (counted, for '
                                    'studies); obstacles, they stop each other as a real head\'s do, both antennae '
                                    'feel a contact and no reading is published for it (rigid shafts only)')

SIM_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('dims', int, 2, 3, low_inclusive=True, default=3, description='2: planar probe, 3: antenna'),
    ParamSpec('head', str, default='single', choices=('single', 'pair'),
              description='single: one antenna on antenna/...; pair (3D): a head of two antennae against one '
                          'object, on left/antenna/... and right/antenna/..., joints named left_<name>, '
                          'right_<name>, one lock-step over both'),
    HEAD_SHAFTS,
    ParamSpec('shape', str, default='random',
              choices=('random', *WORLD_SHAPES[2], *WORLD_SHAPES[3]),
              description='object; random: one of the recognition shapes of dims'),
    ParamSpec('seed', int, -1, 2 ** 31 - 1, low_inclusive=True, default=-1,
              description='scene randomisation (paper sections 3.1 / 3.3); -1: a fresh random seed'),
    ParamSpec('dt', float, 0.0, 1.0, unit='s', default=0.02, description='control period = sim step'),
    ParamSpec('mode', str, default='lockstep', choices=('lockstep', 'realtime'),
              description='lockstep: step k+1 waits for the command of step k; realtime: one step per '
                          'dt of wall time with the latest command'),
    ParamSpec('joint_names', list, 2, 2, default=['alpha', 'beta'], description='the two joints'),
    ParamSpec('command_timeout', float, 0.0, 60.0, unit='s', runtime=True, default=0.5,
              description='realtime: a command older than this is replaced by zero velocity'),
    # up to 32: a head's ten topics (five an antenna), each for its CPG, the classifier and the recorder
    ParamSpec('wait_for_subscribers', list, 1, 32, default=['antenna/contact'],
              description='topics that must have a subscriber before step 0 is published'),
    ParamSpec('max_steps', int, 0, 1e12, low_inclusive=True, runtime=True, default=0,
              description='stop stepping after this many steps; 0: no limit'),
    ParamSpec('lockstep_timeout', float, 0.0, 3600.0, unit='s', runtime=True, default=2.0,
              description='lockstep: warn when no command has come for this long; re-send the frame if a '
                          'new contact subscriber (a respawned cpg_node) appeared meanwhile'),
    ParamSpec('frame_id', str, default='antenna_base', description='frame of the object marker'),
    ParamSpec('commander', str, default='',
              description='the node whose joint commands are taken (cpg_node); empty: the first that answers; '
                          'a command from another node, or a second instance beside the one taken, is dropped'),
)

CLASSIFIER_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('model', str, default='default',
              description='path of a model .npz (contour-net train), or a packaged model: default (true contact '
                          'distances), tip_distance (for contact sensed without its place on the antenna), '
                          'search_recovery (for cpg_node with search_recovery)'),
    ParamSpec('dims', int, 2, 3, low_inclusive=True, default=3, description='2D or 3D contact samples'),
    ParamSpec('dt', float, 0.0, 1.0, unit='s', default=0.02,
              description='control period: readings further apart than 1.5 dt start a new contact'),
    ParamSpec('contacts', int, 1, 1000, low_inclusive=True, default=SCAN_CONTACTS,
              description='contacts per recognition (the paper: 35)'),
    ParamSpec('confidence_threshold', float, 0.0, 1.0, runtime=True, default=1.0,
              description='decide before `contacts` once the label\'s probability reaches this; 1: never early'),
    ParamSpec('min_contacts', int, 1, 1000, low_inclusive=True, runtime=True, default=10,
              description='fewest contacts for an early decision'),
    ParamSpec('reject_unknown', bool, runtime=True, default=False,
              description='publish `unknown` for a scan unlike every object the model was trained on (a model '
                          'with a detector, contour-net train --novelty; whole scans only: confidence_threshold 1)'),
    ParamSpec('object_size', float, 0.0, 1.0e6, low_inclusive=True, default=0.0,
              description='2D only: the object size, the paper\'s third 2D component (unused in 3D)'),
    ParamSpec('event_source', str, default='',
              description='the node whose oscillator events are taken (cpg_node); empty: the first that sends one; '
                          'events from another node, or a second instance beside the one taken, are dropped; with '
                          'head pair, the node of that name in each antenna\'s namespace'),
    ParamSpec('head', str, default='single', choices=('single', 'pair'),
              description='single: one antenna\'s antenna/... topics; pair: a head\'s two antennae (left/antenna/..., '
                          'right/antenna/..., points in the head frame), recognised together by late fusion'),
    ParamSpec('fusion_weight', float, 0.0, 2.0, runtime=True, default=PAIR_FUSION_WEIGHT,
              description='head pair: each antenna\'s calibrated posterior is raised to this before they multiply '
                          '(two antennae on one object are not independent witnesses; the pair study fits it)'),
    ParamSpec('teach_scans', int, 1, 1000, low_inclusive=True, runtime=True, default=10,
              description='after a name on antenna/teach, this many whole scans (each `contacts` long, one after '
                          'the other) are learnt as that object'),
    ParamSpec('save_path', str, runtime=True, default='',
              description='where the save_model service writes the model it has learnt (an .npz, written '
                          'atomically); empty: save_model refuses, saying so'),
    ParamSpec('save_on_exit', bool, runtime=True, default=False,
              description='write the model to save_path when the node stops, if it has learnt since the last save'),
)

CONTACT_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('joint_names', list, 2, 2, default=['alpha', 'beta'],
              description='the two joints, in Table 1 order, as named in antenna/joint_states'),
    ParamSpec('signal', str, default='current', choices=('current', 'accelerometer'),
              description='current: the servos\' motor current (effort); accelerometer: a tip Imu\'s vibration'),
    ParamSpec('calibration_periods', int, 10, 100000, low_inclusive=True, default=250,
              description='the first this many joint states in motion are free motion: they fit the free-motion '
                          'current model and report no contact (start the antenna away from objects)'),
    ParamSpec('on_sigma', float, 0.0, 1000.0, default=5.0,
              description='contact when a joint\'s current departs from its free-motion model by this many '
                          'noise standard deviations'),
    ParamSpec('off_sigma', float, 0.0, 1000.0, default=2.5,
              description='contact ends below this many standard deviations (hysteresis; < on_sigma)'),
    ParamSpec('min_on', int, 1, 1000, low_inclusive=True, default=2,
              description='periods in a row above on_sigma to enter contact'),
    ParamSpec('min_off', int, 1, 1000, low_inclusive=True, default=3,
              description='periods in a row below off_sigma to leave contact'),
    ParamSpec('imu_topic', str, default='antenna/tip_imu',
              description='accelerometer only: the tip sensor\'s sensor_msgs/Imu topic'),
    ParamSpec('imu_rate', float, 10.0, 100000.0, unit='Hz', default=1000.0,
              description='accelerometer only: its sample rate (the band-pass filter is designed for it)'),
    ParamSpec('calibration_samples', int, 10, 10 ** 7, low_inclusive=True, default=2000,
              description='accelerometer only: the first this many samples are quiet (no contact)'),
    ParamSpec('band_low', float, 0.0, 50000.0, unit='Hz', default=20.0,
              description='accelerometer only: the vibration band\'s lower edge'),
    ParamSpec('band_high', float, 0.0, 50000.0, unit='Hz', default=80.0,
              description='accelerometer only: the vibration band\'s upper edge (< imu_rate / 2)'),
    ParamSpec('vibration_on', float, 0.0, 1e6, default=8.0,
              description='accelerometer only: contact when the band energy exceeds this many times the quiet level'),
    ParamSpec('vibration_off', float, 0.0, 1e6, default=3.0,
              description='accelerometer only: contact ends below this many times it (< vibration_on)'),
    ParamSpec('velocity_deadband', float, 0.0, 10.0, low_inclusive=True, unit='rad/s', default=0.03,
              description='at or below this joint speed the direction of motion, and so the friction, is '
                          'unknown (a Dynamixel X reports velocity in 0.024 rad/s steps)'),
    ParamSpec('antenna_length', float, 0.0, 1.0e6, default=38.0,
              description='from the base to the tip, in the length units the classifier\'s model was trained '
                          'in (the simulator\'s antenna: 38); without contact_calibration the contact point and '
                          'distance reported are the tip\'s'),
    ParamSpec('contact_calibration', str, default='',
              description='a flexible shaft\'s calibration (contour-net calibrate-contact writes it): each touch\'s '
                          'distance along the shaft from current against angle, published once its loaded samples '
                          'are in, stamped at the touch; empty: every contact at the tip, each period'),
    ParamSpec('publish_normal', bool, default=True,
              description='publish antenna/contact_normal estimated from the contact history (the chord from the '
                          'previous contact), for cpg_node\'s surface-normal phase'),
    HEAD_SIDE,
)

DYNAMIXEL_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('port', str, default='/dev/ttyUSB0', description='the serial port of the servo bus (U2D2 or similar)'),
    ParamSpec('port_wait', float, 0.0, 60.0, low_inclusive=True, unit='s', default=0.0,
              description='wait up to this long for the port to appear before refusing it (a USB adapter being '
                          'enumerated; an emulator started beside the driver); 0: it must be there at start'),
    ParamSpec('baud_rate', int, 9600, 4_500_000, low_inclusive=True, default=1_000_000, unit='baud',
              description='the servos\' Baud Rate setting (1000000: code 3)'),
    ParamSpec('ids', list, 2, 4, element=int, default=[1, 2],
              description='the servo ids of the joints, in joint_names order: two for an antenna, four for a head '
                          'of two (one bus)'),
    ParamSpec('joint_names', list, 2, 4, default=['alpha', 'beta'],
              description='the joints, Table 1 order (a head: left_alpha, left_beta, right_alpha, right_beta); a '
                          'command naming some of them moves those'),
    ParamSpec('rate', float, 1.0, 500.0, low_inclusive=True, unit='Hz', default=50.0,
              description='control periods per second: one sync read, one joint state'),
    ParamSpec('zero_offsets', list, 2, 4, element=int, default=[2048, 2048],
              description='Present Position of each servo at joint angle 0 [position units, 4096 per turn]'),
    ParamSpec('directions', list, 2, 4, element=int, default=[1, 1],
              description='+1 or -1 per servo: the sign from servo ticks to joint angle'),
    ParamSpec('joint_lower', list, 2, 4, element=float, default=[-1.0, -1.0], unit='rad',
              description='lower joint limits: a joint there is not driven further down (torque off)'),
    ParamSpec('joint_upper', list, 2, 4, element=float, default=[1.0, 1.0], unit='rad',
              description='upper joint limits: a joint there is not driven further up (torque off)'),
    ParamSpec('max_joint_velocity', float, 0.0, 10.0, unit='rad/s', default=0.5,
              description='each commanded joint velocity is clamped to +-this'),
    ParamSpec('command_timeout', float, 0.0, 10.0, unit='s', default=0.2,
              description='no command for a joint for this long: its zero velocity and torque off until commands '
                          'resume (each antenna\'s CPG commands its own joints: a watchdog per antenna)'),
    ParamSpec('command_interface', str, default='joint_state', choices=COMMAND_INTERFACES,
              description='joint_state: JointState on antenna/joint_commands; ros2_control: '
                          'Float64MultiArray on command_topic, in joint_names order'),
    ParamSpec('command_topic', str, default='velocity_controller/commands',
              description='ros2_control only: the velocity command topic'),
    ParamSpec('write_at', str, default='on_arrival', choices=('on_arrival', 'after_read'),
              description='on_arrival: each command goes to the bus as it comes; after_read: the newest right after '
                          'the next period\'s read, a period later, but a goal is then as old at every read whatever '
                          'the messages\' latency (a speed change shows in a motor\'s current for a few ms; '
                          'docs/BENCHMARKS.md)'),
    # 127 units of 20 ms at most (contour_net.hardware.dynamixel.WATCHDOG_MAX_S: the emulator
    # node reads these settings and must not load the driver's code)
    ParamSpec('bus_watchdog', float, 0.0, 2.54, low_inclusive=True, unit='s', default=0.1,
              description='each servo\'s own Bus Watchdog (address 98, rounded up to 20 ms): a servo that hears '
                          'nothing from the driver this long stops by itself (a driver killed, hung or stalled); '
                          'after a stall the driver clears and re-arms it and says so; 0: off'),
    ParamSpec('error_timeout', float, 0.0, 60.0, unit='s', default=0.5,
              description='a servo may go unheard this long (missed sync reads on a noisy bus) before it counts as '
                          'lost: torque off, exit 1 naming it (ROBOTIS\'s ros2_control driver: 500 ms)'),
    ParamSpec('reboot_on_hardware_error', bool, default=False,
              description='a servo that latches a hardware error (overload ...) is rebooted, at most max_reboots '
                          'times in reboot_window, instead of ending the driver; torque comes back with a fresh command'),
    ParamSpec('max_reboots', int, 1, 100, low_inclusive=True, default=3,
              description='reboot_on_hardware_error: at most this many reboots (all servos) in reboot_window'),
    ParamSpec('reboot_window', float, 1.0, 86400.0, low_inclusive=True, unit='s', default=300.0,
              description='reboot_on_hardware_error: the window max_reboots counts in'),
)

EMULATOR_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('shape', str, default='random', choices=('random', *WORLD_SHAPES[3]),
              description='object; random: one of the 3D recognition shapes'),
    ParamSpec('seed', int, -1, 2 ** 31 - 1, low_inclusive=True, default=-1,
              description='scene randomisation; -1: a fresh random seed'),
    ParamSpec('free_start', float, 0.0, 60.0, low_inclusive=True, unit='s', default=4.0,
              description='about this long of free motion before the first contact (a current sensor '
                          'learns the free-motion current meanwhile); 0: start beside the object'),
    ParamSpec('link', str, default='out/dynamixel_bus',
              description='path of a symlink to the pseudo-terminal: the port dynamixel_node opens'),
    ParamSpec('head', str, default='single', choices=('single', 'pair'),
              description='single: one antenna, two servos; pair: a head of two antennae, four servos on the bus '
                          '(left alpha, left beta, right alpha, right beta)'),
    HEAD_SHAFTS,
    ParamSpec('ids', list, 2, 4, element=int, default=[1, 2],
              description='the servos\' ids, alpha then beta (a head: the left antenna\'s, then the right\'s)'),
    ParamSpec('zero_offsets', list, 2, 4, element=int, default=[2048, 1024],
              description='Present Position at joint angle 0, per servo (how the horns are mounted)'),
    ParamSpec('directions', list, 2, 4, element=int, default=[1, -1],
              description='+1 or -1 per servo: the sign from servo ticks to joint angle'),
    ParamSpec('model', str, default='XM430-W350', choices=('XM430-W350', 'XH430-W350', 'XL430-W250'),
              description='the servos\' model: its model number, and address 126 as Present Current in its unit '
                          '(XM430 2.69 mA, XH430 1.34 mA) or Present Load (XL430)'),
    ParamSpec('write_log', str, default='', description='a file to log every write on the bus to (JSON lines); empty: none'),
    ParamSpec('silent_servo', int, 0, 252, low_inclusive=True, default=0,
              description='fault: this servo stops answering silent_after s after torque on; 0: none'),
    ParamSpec('silent_after', float, 0.0, 3600.0, low_inclusive=True, unit='s', default=0.0,
              description='when silent_servo goes silent'),
    ParamSpec('silent_for', float, 0.0, 3600.0, low_inclusive=True, unit='s', default=0.0,
              description='how long silent_servo stays silent (a burst of lost statuses); 0: for good'),
    ParamSpec('overload_servo', int, 0, 252, low_inclusive=True, default=0,
              description='fault: this servo latches an overload error overload_after s after torque on; 0: none'),
    ParamSpec('overload_after', float, 0.0, 3600.0, low_inclusive=True, unit='s', default=0.0,
              description='when overload_servo fails'),
    ParamSpec('frame_id', str, default='antenna_base', description='frame of the object marker'),
    # the rod's and the motor's defaults are sim_bridge.bending_rod's and ServoPhysics' (test_config checks)
    ParamSpec('shaft', str, default='rigid', choices=('rigid', 'flexible'),
              description='rigid: a move into the object is not taken, the motors stall; flexible: a rod held where '
                          'it touches bends as the motors turn on, the current carrying its torque '
                          '(sim_bridge.bending_rod; not yet the default: contact_node does not estimate its distance '
                          'yet, docs/MODEL.md)'),
    ParamSpec('bending_stiffness', float, 0.0, 1.0e4, unit='N m^2', default=34.8,
              description='flexible: the rod\'s EI (a carbon-fibre tube of 10 mm outside, 8 mm inside: 34.8)'),
    ParamSpec('shaft_length_m', float, 0.0, 100.0, unit='m', default=0.38,
              description='flexible: the rod\'s length, the model\'s 38 units'),
    ParamSpec('calibration_post', float, 0.0, 1.0e6, low_inclusive=True, default=0.0,
              description='a calibration post instead of an object: a shaft turning alpha up from the start touches '
                          'it this far along (contour-net calibrate-contact --distance); 0: the object of shape and seed'),
    ParamSpec('torque_constant', float, 0.0, 100.0, unit='N m/A', default=1.78,
              description='the motors\' torque per ampere at the output (XM430-W350: 4.1 N m / 2.3 A)'),
)

MARKER_NODE_SETTINGS: tuple[ParamSpec, ...] = (
    ParamSpec('joint_names', list, 2, 2, default=['alpha', 'beta'], description='the two joints, Table 1 order'),
    ParamSpec('rate', float, 0.0, 50.0, unit='Hz', default=5.0, description='MarkerArrays per second'),
    ParamSpec('max_contacts', int, 1, 100000, low_inclusive=True, default=500,
              description='the newest this many contact points are drawn'),
    ParamSpec('antenna_length', float, 0.0, 1.0e6, default=38.0,
              description='base to tip, in the contact points\' units (the simulator\'s antenna: 38)'),
    ParamSpec('frame_id', str, default='antenna_base', description='frame of the markers'),
    ParamSpec('head', str, default='single', choices=('single', 'pair'),
              description='single: one antenna from antenna/...; pair: a head\'s two antennae from left/antenna/... '
                          'and right/antenna/... (joints left_<name>, right_<name>), each from its mount, one colour each'),
)


def defaults(specs) -> dict:
    return {spec.name: spec.default for spec in specs}
