# marker_node: the live view (antenna/markers, visualization_msgs/MarkerArray) for RViz2 / Foxglove.
# Defaults of contour_net/nodes/settings.py; msg_docs/README.md explains each.
marker_node:
  ros__parameters:
    joint_names: [alpha, beta]                  # the two joints, Table 1 order
    rate: 5.0                                   # MarkerArrays per second [Hz]
    max_contacts: 500                           # the newest this many contact points are drawn
    antenna_length: 38.0                        # base to tip, in the contact points' units (the simulator's antenna: 38)
    frame_id: antenna_base                      # frame of the markers
    head: single                                # single: antenna/...; pair: a head's two antennae (left/, right/), one colour each
