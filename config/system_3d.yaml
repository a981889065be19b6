# The simulated 3D system of the paper (sections 2.4, 3.3): sim_node, cpg_node, classifier_node.
#   contour-net up config/system_3d.yaml          (Ctrl-C stops it)
# Paths of params files are relative to this file. Node keys: name, executable | module,
# namespace, params_files, parameters, remappings, environment, respawn, respawn_delay,
# max_respawns, required, after, ready_timeout (docs/SUPERVISOR.md).
system:
  name: contour_net_3d
  log_dir: out/logs
  # a simulated system needs no one else's domain: a domain of its own unless ROS_DOMAIN_ID is set
  # (its first line says which, to join it), so it starts at once, with no look for another system
  domain_id: own
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
  - name: recorder               # every topic into ./rosbag2_<date-time>/ (make demo: out/bags/)
    module: contour_net.bag
    arguments: [record, --all]
  - name: classifier_node
    module: contour_net.nodes.classifier_node
    params_files: [classifier_node.yaml]
    parameters:
      # beyond the paper: decide once the calibrated confidence is 0.99, from the 10th contact on
      # (held-out scans: 98.5 % right at 12.6 contacts on average; docs/REPRODUCTION.md)
      confidence_threshold: 0.99
      event_source: cpg_node        # events from this node only: a stray CPG on the domain is not heard
    after: [recorder]
    required: true
  - name: cpg_node
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_3d.yaml, cpg_node.yaml]
    parameters:
      # hold the first step until the simulator and the classifier listen (topic@node waits for that
      # node, not for any subscriber: the recorder subscribes everything first), so the classifier
      # sees every contact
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
      # step 0 once the CPG (contact and the frame's stamp), the classifier (readings) and the
      # recorder (the bag holds the run from step 0, every topic) listen
      wait_for_subscribers: [antenna/contact@cpg_node, antenna/joint_states@cpg_node, antenna/contact_point@classifier_node,
                             antenna/contact_distance@classifier_node, antenna/joint_states@recorder,
                             antenna/contact@recorder, antenna/contact_point@recorder,
                             antenna/contact_distance@recorder, antenna/contact_normal@recorder]
      commander: cpg_node           # lock-step takes commands from this node only
    after: [cpg_node]
    required: true
