# cpg_node settings besides the model (Table 1 is in contour_net_{2d,3d}.yaml). Defaults of
# contour_net/nodes/settings.py; msg_docs/README.md explains each.
cpg_node:
  ros__parameters:
    joint_names: [alpha, beta]                  # the two commanded joints, in order: joint 1 moves at s1 * x, joint 2 at s2 * y
    step_mode: contact                          # contact: one core step per contact message
    contact_timeout: 0.5                        # no contact message for this long [s]
    max_joint_velocity: 2.0                     # each commanded joint velocity is clamped to +-this [rad/s]
    initial_phase: 0.0                          # oscillator phase at start [rad]
    wait_for_subscribers: [antenna/joint_commands]  # the first contact message is answered only once each of these topics has a subscriber
    normal_wait: 0.05                           # normal_phase only: how long a contact event waits for its surface normal before falling back to the 180 degree forward [s]
    command_interface: joint_state              # joint_state: JointState on antenna/joint_commands; ros2_control: Float64MultiArray on command_topic
    command_topic: velocity_controller/commands # ros2_control only: the velocity controller's command topic
    head_side: none                             # none: a single antenna; left, right: that side's antenna of a head
    coordination: independent                   # independent | territory | attention | attention_beside (a head's antennae coupled over antenna/coordination)
    attention_speed: 0.25                       # how fast a searching antenna drifts towards its target [rad/s]
    shaft_guard: 2.0                            # coupled modes: within this of the other shaft an antenna slides along it
    shafts: pass_through                        # obstacles: a contact with the partner's shaft, told by the geometry, is no contact to the CPG
    search_anchor: 0.0                          # 1/s: while searching, pull the joints onto the circle the commands draw (real servos; 0: off)
    partner_timeout: 1.0                        # coupled modes: how long a step waits for the partner's state of the frame before [s]
