"""Which system a node belongs to: the supervisor gives every node it starts (each process, and
each node of a composed one) the same token in CONTOUR_NET_SYSTEM, and a node's instance tag
carries it, so a node can refuse messages from anything outside its own system even when that
was on the topic first. No rclpy here: the supervisor sets the variable without loading ROS."""
from __future__ import annotations

import os
import secrets

SYSTEM_VARIABLE = 'CONTOUR_NET_SYSTEM'


def new_system_token(name: str) -> str:
    """A token for one run of the system called ``name``: a restarted run is another system."""
    return f'{name}.{secrets.token_hex(3)}'


def own_system() -> str:
    """This process's system token; '' for a node started by hand, outside a supervisor."""
    return os.environ.get(SYSTEM_VARIABLE, '')


def tag_system(tag: str) -> str:
    """The system token of an instance tag ('<node>#<pid>.<hex>@<system>'); '' for none."""
    return tag.partition('#')[2].partition('@')[2]
