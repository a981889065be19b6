# dynamixel_node: the antenna's two Dynamixel X-series servos (protocol 2.0, velocity mode).
# Defaults of contour_net/nodes/settings.py; msg_docs/README.md ("Real antenna") explains each.
dynamixel_node:
  ros__parameters:
    port: /dev/ttyUSB0                          # the serial port of the servo bus (U2D2 or similar)
    port_wait: 0.0                              # wait up to this long for the port to appear (an adapter being enumerated, an emulator's link); 0: it must be there [s]
    baud_rate: 1000000                          # the servos' Baud Rate setting (1000000: code 3)
    ids: [1, 2]                                 # the servo ids of the two joints, in joint_names order
    joint_names: [alpha, beta]                  # the two joints, Table 1 order
    rate: 50.0                                  # control periods per second: one sync read, one joint state [Hz]
    zero_offsets: [2048, 2048]                  # Present Position of each servo at joint angle 0 [4096 per turn]
    directions: [1, 1]                          # +1 or -1 per servo: the sign from servo ticks to joint angle
    joint_lower: [-1.0, -1.0]                   # lower joint limits [rad]: not driven further down there (torque off)
    joint_upper: [1.0, 1.0]                     # upper joint limits [rad]: not driven further up there (torque off)
    max_joint_velocity: 0.5                     # each commanded joint velocity is clamped to +-this [rad/s]
    command_timeout: 0.2                        # no command for this long: zero velocity, torque off until commands resume [s]
    command_interface: joint_state              # joint_state: JointState on antenna/joint_commands; ros2_control: Float64MultiArray on command_topic
    command_topic: velocity_controller/commands # ros2_control only: the velocity command topic
    write_at: on_arrival                        # on_arrival: each command to the bus as it comes; after_read: the newest right after the next read (a goal as old at every read)
    bus_watchdog: 0.1                           # each servo stops by itself after this long without a packet (driver killed or stalled); 0: off, else >= two periods [s]
    error_timeout: 0.5                          # a servo may go unheard this long before it counts as lost (torque off, exit 1) [s]
    reboot_on_hardware_error: false             # reboot a servo that latched a hardware error instead of stopping
    max_reboots: 3                              # at most this many reboots in reboot_window
    reboot_window: 300.0                        # [s]
