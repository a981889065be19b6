# The simulated 3D system of the paper (sections 2.4, 3.3): sim_node, cpg_node, classifier_node.
#   contour-net up config/system_3d.yaml          (Ctrl-C stops it)
# Paths of params files are relative to this file. Node keys: name, executable | module,
# namespace, params_files, parameters, remappings, environment, respawn, respawn_delay,
# max_respawns, required, after, ready_timeout (docs/SUPERVISOR.md).
system:
  name: contour_net_3d
  log_dir: out/logs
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
    after: [recorder]
    required: true
  - name: cpg_node
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_3d.yaml, cpg_node.yaml]
    parameters:
      # hold the first step until the classifier listens, so it sees every contact
      wait_for_subscribers: [antenna/joint_commands, antenna/oscillator_event]
    after: [classifier_node]
    respawn: true
    respawn_delay: 1.0
    max_respawns: 3
  - name: sim_node
    module: sim_bridge.sim_node
    params_files: [sim_node_3d.yaml]
    parameters:
      # joint_states: only the recorder subscribes it, so the bag holds the run from step 0
      wait_for_subscribers: [antenna/contact, antenna/contact_point, antenna/contact_distance, antenna/joint_states]
    after: [cpg_node]
    required: true
