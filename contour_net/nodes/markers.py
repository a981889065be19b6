"""visualization_msgs markers of a run: the antenna, its contacts, the object (RViz2, Foxglove).

Message builders only; marker_node decides what to draw and when, sim_node draws its object.
Every marker is in the antenna base frame (``frame_id``; a head's: the head frame), in the units of
the contact points.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

ANTENNA_COLOUR = ColorRGBA(r=0.1, g=0.6, b=0.1, a=1.0)
CONTACT_COLOUR = ColorRGBA(r=0.9, g=0.1, b=0.1, a=1.0)
OBJECT_COLOUR = ColorRGBA(r=0.6, g=0.6, b=0.65, a=0.6)
# A head's antennae, one colour each (as in the pair figures: left blue, right orange), and their contacts
SIDE_COLOURS = {'left': (ColorRGBA(r=0.12, g=0.47, b=0.71, a=1.0), ColorRGBA(r=0.85, g=0.1, b=0.1, a=1.0)),
                'right': (ColorRGBA(r=1.0, g=0.5, b=0.05, a=1.0), ColorRGBA(r=0.5, g=0.1, b=0.6, a=1.0))}


def _points(xyz) -> list:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in np.asarray(xyz, float).reshape(-1, 3)]


def _marker(ns: str, kind: int, frame_id: str, stamp, colour: ColorRGBA) -> Marker:
    marker = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, color=colour)
    marker.header.frame_id, marker.header.stamp = frame_id, stamp
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = 1.0
    return marker


def antenna_marker(base, tip, width: float, frame_id: str, stamp, side: str = '') -> Marker:
    """The antenna as a line from its base to its tip (a head's ``side``: its namespace and colour)."""
    colour = SIDE_COLOURS[side][0] if side else ANTENNA_COLOUR
    marker = _marker(f'{side}/antenna' if side else 'antenna', Marker.LINE_STRIP, frame_id, stamp, colour)
    marker.scale.x = float(width)
    marker.points = _points([base, tip])
    return marker


def contacts_marker(points, size: float, frame_id: str, stamp, side: str = '') -> Marker:
    """The contact points so far, as spheres (a head's ``side``: its namespace and colour)."""
    colour = SIDE_COLOURS[side][1] if side else CONTACT_COLOUR
    marker = _marker(f'{side}/contacts' if side else 'contacts', Marker.SPHERE_LIST, frame_id, stamp, colour)
    marker.scale.x = marker.scale.y = marker.scale.z = float(size)
    marker.points = _points(points) if len(points) else []
    return marker


def outline_marker(points, width: float, frame_id: str, stamp) -> Marker:
    """A closed planar contour (2D objects) as a line through its vertices and back."""
    points = np.asarray(points, float).reshape(-1, 2)
    marker = _marker('object', Marker.LINE_STRIP, frame_id, stamp, OBJECT_COLOUR)
    marker.scale.x = float(width)
    marker.points = _points(np.c_[np.r_[points, points[:1]], np.zeros(len(points) + 1)])
    return marker


def mesh_marker(vertices, triangles, frame_id: str, stamp) -> Marker:
    """A triangle mesh (the object), three points per triangle."""
    marker = _marker('object', Marker.TRIANGLE_LIST, frame_id, stamp, OBJECT_COLOUR)
    marker.points = _points(np.asarray(vertices, float)[np.asarray(triangles).reshape(-1)])
    return marker
