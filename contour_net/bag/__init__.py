"""MCAP bags in the rosbag2 layout: record, play, info, recover (``contour-net bag``).

format, writer, reader, recovery and msgdefs are ROS-free (the mcap library and the .msg files of the ament index);
record and play are the rclpy parts.
"""


def COMPONENT(arguments, **node_options):
    """The recorder (``record ARGS``) as a node of a composed process (contour_net.system.container);
    rclpy is imported only here, so the package stays importable without it."""
    from contour_net.bag.record import recorder_component
    return recorder_component(arguments, **node_options)


# its callbacks want the message info (sequence numbers: what was lost) and take waiting messages
# themselves, which the EventsExecutor does not allow: it spins on an executor of its own
COMPONENT.own_executor = True
