# Hardware in the loop for a head of two antennae (beyond the paper; issue 25): the real driver
# (dynamixel_node, dynamixel-sdk) on an emulated bus of four Dynamixel servos (a pseudo-terminal)
# moving a head of two PyBullet antennae, contact sensed from each antenna's motor currents (a
# contact_node per antenna), a cpg_node per antenna and one classifier fusing both, at real time:
#   contour-net up config/system_pair_dynamixel_emulated.yaml      (Ctrl-C stops it)
# The same system on a real port: system_pair_dynamixel.yaml.
# The driver publishes all four joints on /antenna/joint_states and takes /antenna/joint_commands
# by joint name: each antenna's nodes are remapped to those two topics and pick their own joints;
# everything else of an antenna is in its namespace (msg_docs/README.md, "A head of two antennae").
system:
  name: contour_net_pair_dynamixel_emulated
  log_dir: out/logs
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
  - name: dynamixel_emulator
    module: sim_bridge.emulator_node
    params_files: [dynamixel_emulator.yaml]
    parameters:
      head: pair                                # four servos moving a head of two antennae
      shaft: flexible                           # rods that bend where they are held, as real feelers
      ids: [1, 2, 3, 4]
      zero_offsets: [2048, 1024, 2048, 1024]
      directions: [1, -1, 1, -1]
    required: true
  - name: classifier_node
    module: contour_net.nodes.classifier_node
    params_files: [real_antenna.yaml]
    parameters:
      model: sensed                             # trained on scans as the servos sense them (flexible shaft, distances from current)
      head: pair
      confidence_threshold: 0.98                # on the fused posterior (fusion_weight 0.75), from the 10th contact of
      min_contacts: 10                          # both: two unrelated sensed scans of one object fused made 99.8 % at a
                                                # median of 10 (0.99 from the 12th: 99.6 % at 14; docs/MODEL.md); else 70 of both
    required: true
  - name: contact_node
    namespace: /left
    module: contour_net.nodes.contact_node
    process: head                               # the control loop (contact_node and cpg_node) in one process: one start-up,
                                                # the motors move in half the time; the classifier apart, as its updates would
                                                # hold up the loop's answers (docs/BENCHMARKS.md, "... in one process")
    params_files: [contact_node.yaml]
    parameters:
      joint_names: [left_alpha, left_beta]
      head_side: left                          # the contact point in the head frame
      calibration_periods: 150                  # 3 s of the ~4 s of free motion the emulator starts with
      contact_calibration: contact_calibration_emulated.yaml   # calibrate-contact on the emulated rod (bench/calibrate_emulated.py)
    remappings: {antenna/joint_states: /antenna/joint_states, diagnostics: /diagnostics}
    required: true
  - name: contact_node
    namespace: /right
    module: contour_net.nodes.contact_node
    process: head
    params_files: [contact_node.yaml]
    parameters:
      joint_names: [right_alpha, right_beta]
      head_side: right                          # the contact point in the head frame
      calibration_periods: 150                  # 3 s of the ~4 s of free motion the emulator starts with
      contact_calibration: contact_calibration_emulated.yaml   # calibrate-contact on the emulated rod (bench/calibrate_emulated.py)
    remappings: {antenna/joint_states: /antenna/joint_states, diagnostics: /diagnostics}
    required: true
  - name: cpg_node
    namespace: /left
    module: contour_net.nodes.cpg_node
    process: head
    params_files: [contour_net_3d.yaml, real_antenna.yaml]
    parameters:
      # the driver itself, not any subscriber (a recorder): the CPG steps once the motors hear it
      wait_for_subscribers: [antenna/joint_commands@dynamixel_node, antenna/oscillator_event@classifier_node]
      joint_names: [left_alpha, left_beta]
      head_side: left                  # which antenna of the head (coordination: independent; a coupled mode needs it)
      initial_phase: 0.0                        # the emulated head is placed for phase 0 with its free start
    remappings: {antenna/joint_commands: /antenna/joint_commands, antenna/joint_states: /antenna/joint_states}
    # no after: it steps on its contact_node's messages, so it cannot move before that node hears
    # the joints (which calibrates on its first periods of motion); started at once, it is up sooner
    required: true
  - name: cpg_node
    namespace: /right
    module: contour_net.nodes.cpg_node
    process: head
    params_files: [contour_net_3d.yaml, real_antenna.yaml]
    parameters:
      # the driver itself, not any subscriber (a recorder): the CPG steps once the motors hear it
      wait_for_subscribers: [antenna/joint_commands@dynamixel_node, antenna/oscillator_event@classifier_node]
      joint_names: [right_alpha, right_beta]
      head_side: right                 # which antenna of the head (coordination: independent; a coupled mode needs it)
      initial_phase: 0.0                        # the emulated head is placed for phase 0 with its free start
    remappings: {antenna/joint_commands: /antenna/joint_commands, antenna/joint_states: /antenna/joint_states}
    # no after: it steps on its contact_node's messages, so it cannot move before that node hears
    # the joints (which calibrates on its first periods of motion); started at once, it is up sooner
    required: true
  - name: dynamixel_node
    module: contour_net.nodes.dynamixel_node
    params_files: [dynamixel_node.yaml]
    parameters:
      ids: [1, 2, 3, 4]
      joint_names: [left_alpha, left_beta, right_alpha, right_beta]
      joint_lower: [-1.0, -1.0, -1.0, -1.0]
      joint_upper: [1.0, 1.0, 1.0, 1.0]
      port: out/dynamixel_bus                   # the emulator's link (relative to where contour-net up runs)
      port_wait: 20.0                           # started beside the emulator: waits for its link (no after:)
      zero_offsets: [2048, 1024, 2048, 1024]    # as the emulator mounts its servos
      directions: [1, -1, 1, -1]
    environment:                                # Fast DDS's shared-memory transport froze this process for ~330 ms
      FASTDDS_BUILTIN_TRANSPORTS: UDPv4         # in 5 of 6 start-ups (motors ran on, torque went off): UDP on loopback
    required: true
