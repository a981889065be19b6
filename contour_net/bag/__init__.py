"""MCAP bags in the rosbag2 layout: record, play, info, recover (``contour-net bag``).

format, writer, reader, recovery and msgdefs are ROS-free (the mcap library and the .msg files of the ament index);
record and play are the rclpy parts.
"""


def COMPONENT(arguments, **node_options):
    """The recorder (``record ARGS``) as a node of a composed process (contour_net.system.container);
    rclpy is imported only here, so the package stays importable without it."""
    from contour_net.bag.record import recorder_component
    return recorder_component(arguments, **node_options)


# not on the process's executor: it takes what arrived in batches, in a thread of its own (Recorder.run_beside)
COMPONENT.runs_beside = True
