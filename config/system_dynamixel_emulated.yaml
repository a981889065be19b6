# Hardware in the loop without hardware: the real driver (dynamixel_node, dynamixel-sdk) on an
# emulated Dynamixel bus (a pseudo-terminal) whose servos move the PyBullet 3D antenna, contact
# sensed from the motor currents (contact_node), the CPG and the classifier, all at real time:
#   contour-net up config/system_dynamixel_emulated.yaml      (Ctrl-C stops it)
# The same system on a real port: system_dynamixel.yaml.
system:
  name: contour_net_dynamixel_emulated
  log_dir: out/logs
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
  - name: dynamixel_emulator
    module: sim_bridge.emulator_node
    params_files: [dynamixel_emulator.yaml]
    parameters:
      shaft: flexible                           # a rod that bends where it is held, as a real feeler (rigid: the motors stall)
    required: true
  - name: classifier_node
    module: contour_net.nodes.classifier_node
    params_files: [real_antenna.yaml]
    parameters:
      model: sensed                             # trained on scans as the servos sense them (flexible shaft, distances from current)
    required: true
  - name: contact_node
    module: contour_net.nodes.contact_node
    process: antenna                            # the control loop (contact_node and cpg_node) in one process: one start-up,
                                                # the motors move in half the time; the classifier apart, as its updates would
                                                # hold up the loop's answers (docs/BENCHMARKS.md, "... in one process")
    params_files: [contact_node.yaml]
    parameters:
      calibration_periods: 150                  # 3 s of the ~4 s of free motion the emulator starts with
      contact_calibration: contact_calibration_emulated.yaml   # calibrate-contact on the emulated rod (bench/calibrate_emulated.py)
    required: true
  - name: cpg_node
    module: contour_net.nodes.cpg_node
    process: antenna
    params_files: [contour_net_3d.yaml, real_antenna.yaml]
    parameters:
      # the driver itself, not any subscriber: a recorder matched first let the CPG step for a second
      # before the motors heard it, and the trace began elsewhere
      wait_for_subscribers: [antenna/joint_commands@dynamixel_node, antenna/oscillator_event@classifier_node]
    # no after: it steps on contact_node's messages, so it cannot move before contact_node hears the
    # joints (which calibrates on its first periods of motion); started at once, it is up sooner
    required: true
  - name: dynamixel_node
    module: contour_net.nodes.dynamixel_node
    params_files: [dynamixel_node.yaml]
    parameters:
      port: out/dynamixel_bus                   # the emulator's link (relative to where contour-net up runs)
      port_wait: 20.0                           # started beside the emulator: waits for its link (no after:)
      zero_offsets: [2048, 1024]                # as the emulator mounts its servos
      directions: [1, -1]
    environment:                                # Fast DDS's shared-memory transport froze this process for ~330 ms
      FASTDDS_BUILTIN_TRANSPORTS: UDPv4         # in 5 of 6 start-ups (motors ran on, torque went off): UDP on loopback
    required: true
