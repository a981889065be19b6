# A real antenna: cpg_node and classifier_node without sim_node (system_real_antenna.yaml).
# The hardware driver publishes what sim_node would (msg_docs/README.md, "Replacing sim_node"):
# antenna/contact every control period, antenna/contact_point and antenna/contact_distance on
# contact periods, antenna/contact_normal for the surface-normal phase, stamped with the time
# the period was sensed, and applies antenna/joint_commands (velocity) at once.
# Use it after contour_net_3d.yaml (Table 1), which it does not repeat:
#   --ros-args --params-file contour_net_3d.yaml --params-file real_antenna.yaml
cpg_node:
  ros__parameters:
    joint_names: [alpha, beta]      # the driver's joint names, in the order of Table 1's s1, s2
    step_mode: contact              # one step per contact message: the driver's period is the control period
    contact_timeout: 0.2            # 10 periods at 50 Hz without a contact message: stop the antenna
    max_joint_velocity: 0.5         # the joints' safe speed [rad/s]; Table 1 (3D) commands at most 0.25
    initial_phase: 0.0
    wait_for_subscribers: [antenna/joint_commands, antenna/oscillator_event@classifier_node]
    normal_wait: 0.01               # half a period at 50 Hz
    command_interface: joint_state  # ros2_control: Float64MultiArray to a JointGroupVelocityController (msg_docs)
    command_topic: velocity_controller/commands
    head_side: none                             # one antenna; a head's: left or right (then coordination may couple them)
    coordination: independent                   # a head's coupled modes over antenna/coordination (msg_docs/README.md)
    attention_speed: 0.25
    shaft_guard: 2.0
    shafts: pass_through                        # a head's: obstacles (the partner's shaft is told from the object)
    search_anchor: 1.0                          # servos that keep a goal through a stall do not move the searching circle for good [1/s]
    partner_timeout: 1.0                        # coupled: a step waits this long at most for the partner's state [s]
classifier_node:
  ros__parameters:
    model: sensed                   # scans as the servos sense them: a flexible shaft, distances from current (docs/MODEL.md)
    dims: 3
    dt: 0.02                        # the driver's control period [s]
    contacts: 70                    # unsure after the paper's 35: trace on, to 70 at most (sensed scans: 97.3 % whole at 35, 98.4 % at 70)
    confidence_threshold: 0.99      # decide early once the calibrated confidence is 0.99 (sensed: fitted on held-out sensed scans)
    min_contacts: 8                 # from the 8th contact on (on the 450 calibration scans traced to 70, the rule right most often at a median of <= 12 contacts; docs/MODEL.md)
    reject_unknown: false           # true: `unknown` for objects unlike the trained ones (whole scans only)
    object_size: 0.0
    event_source: cpg_node          # oscillator events from this node only
    head: single                    # one antenna's topics (pair: a head's two, on left/ and right/)
    fusion_weight: 0.75             # head pair only
    teach_scans: 10                 # a name on antenna/teach: this many whole scans learnt as that object
    save_path: taught_model.npz     # ~/save_model writes the learnt model here (relative: the node's working directory)
    save_on_exit: true              # keep what the robot learnt when it stops
