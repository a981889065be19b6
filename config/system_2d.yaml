# The simulated 2D system of the paper (section 3.1): sim_node with the planar probe and cpg_node
# with Table 1's 2D column. The shipped classifier model is 3D, so there is no classifier here;
# add one with a 2D model (contour-net train on a 2D dataset) and its object_size.
#   contour-net up config/system_2d.yaml
system:
  name: contour_net_2d
  log_dir: out/logs
  # a simulated system needs no one else's domain: a domain of its own unless ROS_DOMAIN_ID is set
  # (its first line says which, to join it), so it starts at once, with no look for another system
  domain_id: own
nodes:
  - name: cpg_node
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_2d.yaml, cpg_node.yaml]
    parameters:
      joint_names: [x, y]
    respawn: true
    respawn_delay: 1.0
    max_respawns: 3
  - name: sim_node
    module: sim_bridge.sim_node
    params_files: [sim_node_2d.yaml]
    parameters:
      wait_for_subscribers: [antenna/contact@cpg_node, antenna/joint_states@cpg_node]
      commander: cpg_node
    after: [cpg_node]
    required: true
