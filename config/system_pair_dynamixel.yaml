# A head of two antennae on four real Dynamixel servos, one bus (beyond the paper; issue 25):
# dynamixel_node (ids 1-4: left alpha, left beta, right alpha, right beta), a contact_node and a
# cpg_node per antenna in its namespace (/left, /right), one classifier fusing both:
#   contour-net up config/system_pair_dynamixel.yaml      (Ctrl-C stops it: torque off on all four)
# Wiring and set-up: README.md ("A real antenna"); the emulated bus: system_pair_dynamixel_emulated.yaml.
# The driver publishes all four joints on /antenna/joint_states and takes /antenna/joint_commands
# by joint name: each antenna's nodes are remapped to those two topics and pick their own joints;
# everything else of an antenna is in its namespace (msg_docs/README.md, "A head of two antennae").
system:
  name: contour_net_pair_dynamixel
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
      contact_calibration: contact_calibration_left.yaml   # calibrate-contact on this antenna (--ids of its servos)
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
      contact_calibration: contact_calibration_right.yaml   # calibrate-contact on this antenna (--ids of its servos)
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
      zero_offsets: [2048, 2048, 2048, 2048]    # each horn's tick at the straight-ahead pose (README: calibrate)
      directions: [1, 1, 1, 1]
    environment:                                # Fast DDS's shared-memory transport froze this process for ~330 ms
      FASTDDS_BUILTIN_TRANSPORTS: UDPv4         # in 5 of 6 start-ups (motors ran on, torque went off): UDP on loopback
    required: true                              # torque stays off until the CPGs' first command
