# dynamixel_emulator (sim_bridge.emulator_node): two emulated X-series servos on a pseudo-terminal,
# moving the PyBullet 3D antenna. Test equipment for dynamixel_node. Defaults of
# contour_net/nodes/settings.py; msg_docs/README.md ("Hardware in the loop") explains each.
dynamixel_emulator:
  ros__parameters:
    head: single                                # single: an antenna, two servos; pair: a head of two, four servos
    shafts: pass_through                        # head pair: obstacles, rigid shafts stop each other (both motors stall)
    shape: random                               # object; random: one of the 3D recognition shapes
    seed: -1                                    # scene randomisation; -1: a fresh random seed
    free_start: 4.0                             # about this long of free motion before the first contact [s]
    link: out/dynamixel_bus                     # symlink to the pseudo-terminal: the port dynamixel_node opens
    ids: [1, 2]                                 # the two servos' ids, alpha then beta
    zero_offsets: [2048, 1024]                  # Present Position at joint angle 0, per servo (how the horns are mounted)
    directions: [1, -1]                         # +1 or -1 per servo: the sign from servo ticks to joint angle
    model: XM430-W350                           # the servos' model: address 126 as Present Current in its unit (XM430 2.69 mA, XH430 1.34 mA) or Present Load (XL430)
    write_log: ''                               # a file to log every write on the bus to (JSON lines); empty: none
    silent_servo: 0                             # fault: this servo stops answering silent_after s after torque on; 0: none
    silent_after: 0.0                           # when silent_servo goes silent [s]
    silent_for: 0.0                             # how long silent_servo stays silent (a burst of lost statuses); 0: for good [s]
    overload_servo: 0                           # fault: this servo latches an overload error overload_after s after torque on; 0: none
    overload_after: 0.0                         # when overload_servo fails [s]
    frame_id: antenna_base                      # frame of the object marker
    shaft: rigid                             # rigid: the motors stall at the object; flexible: a rod held where it touches bends as the motors turn on
    bending_stiffness: 34.8                     # flexible: the rod's EI [N m^2] (a carbon-fibre tube, 10 mm outside, 8 mm inside)
    shaft_length_m: 0.38                        # flexible: the rod's length [m], the model's 38 units
    calibration_post: 0.0                       # a calibration post this far along the shaft instead of an object (contour-net calibrate-contact); 0: none
    torque_constant: 1.78                       # the motors' torque per ampere at the output [N m/A] (XM430-W350)
