system:
  name: contour_net_3d
  log_dir: out/logs
  domain_id: own
  ready_timeout: 30.0
  sigint_timeout: 5.0
  sigterm_timeout: 5.0
nodes:
- name: classifier_node
  module: contour_net.nodes.classifier_node
  params_files:
  - classifier_node.yaml
  parameters:
    confidence_threshold: 0.99
    event_source: cpg_node
  required: true
- name: cpg_node
  module: contour_net.nodes.cpg_node
  params_files:
  - contour_net_3d.yaml
  - cpg_node.yaml
  parameters:
    wait_for_subscribers:
    - antenna/joint_commands@sim_node
    - antenna/oscillator_event@classifier_node
  after:
  - classifier_node
  respawn: true
  respawn_delay: 1.0
  max_respawns: 3
- name: sim_node
  module: sim_bridge.sim_node
  params_files:
  - sim_node_3d.yaml
  parameters:
    wait_for_subscribers:
    - antenna/contact@cpg_node
    - antenna/joint_states@cpg_node
    - antenna/contact_point@classifier_node
    - antenna/contact_distance@classifier_node
    commander: cpg_node
  after:
  - cpg_node
  required: true
