# A head of two antennae in simulation (beyond the paper; issue 25): sim_node with `head: pair`,
# a cpg_node per antenna in its namespace (/left, /right), and one classifier_node fusing both.
#   contour-net up config/system_pair_3d.yaml          (Ctrl-C stops it)
#   contour-net demo --pair                            (this system on a random object)
# Each antenna's topics are the single antenna's under its namespace: /left/antenna/contact, ...
# (msg_docs/README.md, "A head of two antennae"). Node keys as in system_3d.yaml; a node in a
# namespace is named ns/name in `after` and in overrides.
system:
  name: contour_net_pair_3d
  log_dir: out/logs
  # a simulated system needs no one else's domain: a domain of its own unless ROS_DOMAIN_ID is set
  # (its first line says which, to join it), so it starts at once, with no look for another system
  domain_id: own
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
  - name: recorder               # every topic of both antennae into one bag
    module: contour_net.bag
    arguments: [record, --all]
  - name: classifier_node
    module: contour_net.nodes.classifier_node
    params_files: [classifier_node.yaml]
    parameters:
      head: pair                    # left/antenna/... and right/antenna/..., fused (fusion_weight)
      confidence_threshold: 0.99    # as the single antenna's system: decide from the 10th contact of both on
      event_source: cpg_node        # events from the cpg_node in each antenna's namespace only
    after: [recorder]
    required: true
  - name: cpg_node
    namespace: /left
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_3d.yaml, cpg_node.yaml]
    parameters:
      joint_names: [left_alpha, left_beta]
      head_side: left                  # which antenna of the head (coordination: independent; a coupled mode needs it)
      initial_phase: -3.141592653589793    # the head's scenes are placed for phase -pi (sim_bridge.simulated_head)
      wait_for_subscribers: [antenna/joint_commands@sim_node, antenna/oscillator_event@classifier_node,
                             antenna/joint_commands@recorder, antenna/oscillator_event@recorder]
    after: [classifier_node]
    respawn: true
    respawn_delay: 1.0
    max_respawns: 3
  - name: cpg_node
    namespace: /right
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_3d.yaml, cpg_node.yaml]
    parameters:
      joint_names: [right_alpha, right_beta]
      head_side: right                 # which antenna of the head (coordination: independent; a coupled mode needs it)
      initial_phase: -3.141592653589793
      wait_for_subscribers: [antenna/joint_commands@sim_node, antenna/oscillator_event@classifier_node,
                             antenna/joint_commands@recorder, antenna/oscillator_event@recorder]
    after: [classifier_node]
    respawn: true
    respawn_delay: 1.0
    max_respawns: 3
  - name: sim_node
    module: sim_bridge.sim_node
    params_files: [sim_node_3d.yaml]
    parameters:
      head: pair                    # both antennae in one scene, one lock-step over both
      # step 0 once both CPGs, the classifier and the recorder listen on both antennae's topics (the
      # recorder on every one, so the bag holds the run from step 0, as config/system_3d.yaml's)
      wait_for_subscribers: [left/antenna/contact@cpg_node, left/antenna/joint_states@cpg_node,
                             right/antenna/contact@cpg_node, right/antenna/joint_states@cpg_node,
                             left/antenna/contact_point@classifier_node, left/antenna/contact_distance@classifier_node,
                             right/antenna/contact_point@classifier_node, right/antenna/contact_distance@classifier_node,
                             left/antenna/contact@recorder, right/antenna/contact@recorder,
                             left/antenna/contact_point@recorder, right/antenna/contact_point@recorder,
                             left/antenna/joint_states@recorder, right/antenna/joint_states@recorder,
                             left/antenna/contact_distance@recorder, right/antenna/contact_distance@recorder,
                             left/antenna/contact_normal@recorder, right/antenna/contact_normal@recorder]
      commander: cpg_node           # each antenna's commands from the cpg_node in its namespace only
    after: [left/cpg_node, right/cpg_node]
    required: true
