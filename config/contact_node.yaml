# contact_node: contact from the antenna's own motor currents (a servo driver's antenna/joint_states,
# effort = current). Defaults of contour_net/nodes/settings.py; msg_docs/README.md explains each.
contact_node:
  ros__parameters:
    joint_names: [alpha, beta]                  # the two joints, in Table 1 order, as named in antenna/joint_states
    signal: current                             # current: the servos' motor current (effort); accelerometer: a tip Imu's vibration
    imu_topic: antenna/tip_imu                  # accelerometer only: the tip sensor's sensor_msgs/Imu topic
    imu_rate: 1000.0                            # accelerometer only: its sample rate [Hz]
    calibration_samples: 2000                   # accelerometer only: the first this many samples are quiet (no contact)
    band_low: 20.0                              # accelerometer only: the vibration band's lower edge [Hz]
    band_high: 80.0                             # accelerometer only: the vibration band's upper edge (< imu_rate / 2) [Hz]
    vibration_on: 8.0                           # accelerometer only: contact above this many times the quiet band energy
    vibration_off: 3.0                          # accelerometer only: contact ends below this many times it
    calibration_periods: 250                    # the first 250 joint states in motion (5 s at 50 Hz) are free motion: fit the current model
    on_sigma: 5.0                               # contact when a joint's current departs from its model by this many noise std
    off_sigma: 2.5                              # contact ends below this many std (hysteresis; < on_sigma)
    min_on: 2                                   # periods in a row above on_sigma to enter contact
    min_off: 3                                  # periods in a row below off_sigma to leave contact
    velocity_deadband: 0.03                     # at or below this joint speed the friction's sign is unknown (Dynamixel X: 0.024 rad/s steps) [rad/s]
    antenna_length: 38.0                        # base to tip, in the model's length units (the simulator's: 38); the tip's distance without contact_calibration
    contact_calibration: ''                     # a flexible shaft's calibration file (contour-net calibrate-contact): each touch's distance from current against angle; empty: the tip
    publish_normal: true                        # antenna/contact_normal from the contact history, for the surface-normal phase
    head_side: none                             # none: the point in the antenna's own frame; left, right: a head's antenna, the head frame
