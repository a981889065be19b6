# A real antenna: cpg_node and classifier_node, no sim_node. Start the hardware driver first
# (it publishes the topics of msg_docs/README.md, "Replacing sim_node"), then:
#   contour-net up config/system_real_antenna.yaml
# Both nodes are required: if either exits, everything stops, and cpg_node's watchdog has
# already commanded zero velocity when contact messages stop.
system:
  name: contour_net_real_antenna
  log_dir: out/logs
nodes:
  - name: classifier_node
    module: contour_net.nodes.classifier_node
    params_files: [real_antenna.yaml]
    required: true
  - name: cpg_node
    module: contour_net.nodes.cpg_node
    params_files: [contour_net_3d.yaml, real_antenna.yaml]
    after: [classifier_node]
    required: true
