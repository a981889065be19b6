# A real antenna on two Dynamixel X-series servos: dynamixel_node, contact from the motor
# currents (contact_node), the CPG and the classifier. Set port, ids, zero_offsets, directions
# and joint limits in dynamixel_node.yaml (README, "Real antenna"); start with the antenna
# pointing away from any object (contact_node learns the free-motion current in the first 5 s):
#   contour-net up config/system_dynamixel.yaml      (Ctrl-C stops it; torque goes off)
# The same system on an emulated bus, without hardware: system_dynamixel_emulated.yaml.
system:
  name: contour_net_dynamixel
  log_dir: out/logs
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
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
      contact_calibration: contact_calibration.yaml   # what `contour-net calibrate-contact` wrote for this antenna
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
    environment:                                # Fast DDS's shared-memory transport froze this process for ~330 ms
      FASTDDS_BUILTIN_TRANSPORTS: UDPv4         # in 5 of 6 start-ups (motors ran on, torque went off): UDP on loopback
    required: true                              # torque stays off until the CPG's first command
