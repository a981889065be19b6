"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), and the recorder's choice of QoS.

rosbag2 writes, per topic, a YAML list with one mapping per publisher: history, depth,
reliability, durability, deadline, lifespan, liveliness, liveliness_lease_duration (durations
as {sec, nsec}) and avoid_ros_namespace_conventions, the policies as their rmw numbers.
"""
from __future__ import annotations

import yaml

INFINITE = {'sec': 2147483647, 'nsec': 4294967295}
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2


def _duration(ns: int) -> dict:
    return {'sec': int(ns // 1_000_000_000), 'nsec': int(ns % 1_000_000_000)}


def profile_to_dict(qos) -> dict:
    """An rclpy QoSProfile as rosbag2's mapping."""
    return {
        'history': int(qos.history.value), 'depth': int(qos.depth),
        'reliability': int(qos.reliability.value), 'durability': int(qos.durability.value),
        'deadline': _duration(qos.deadline.nanoseconds), 'lifespan': _duration(qos.lifespan.nanoseconds),
        'liveliness': int(qos.liveliness.value),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def profiles_to_yaml(profiles) -> str:
    return yaml.safe_dump([profile_to_dict(q) for q in profiles], sort_keys=False) if profiles else ''


def parse_profiles(text: str) -> list[dict]:
    """The mappings of an offered_qos_profiles string ([] for an empty or unreadable one)."""
    try:
        data = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return [p for p in data if isinstance(p, dict)] if isinstance(data, list) else []


def _policy(value, names: dict):
    """rosbag2 wrote numbers up to Iron and names ('reliable') since; accept both."""
    if isinstance(value, str):
        return names.get(value.lower())
    return value


def recording_qos(offered: list[dict], depth: int = 100000):
    """rosbag2's adaptive choice: reliable only if every publisher is, transient-local only if every
    publisher is (else it would not match), and a deep reader cache so nothing is dropped."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliabilities = [_policy(p.get('reliability'), {'reliable': RELIABLE, 'best_effort': BEST_EFFORT}) for p in offered]
    durabilities = [_policy(p.get('durability'), {'transient_local': TRANSIENT_LOCAL, 'volatile': VOLATILE})
                    for p in offered]
    reliable = bool(offered) and all(r == RELIABLE for r in reliabilities)
    latched = bool(offered) and all(d == TRANSIENT_LOCAL for d in durabilities)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def playback_qos(offered: list[dict]):
    """The QoS the player offers: the recorded publishers' (reliable and latched if all were)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    chosen = recording_qos(offered)
    depth = max([int(p.get('depth', 10) or 10) for p in offered] + [10])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=chosen.reliability if offered else ReliabilityPolicy.RELIABLE,
                      durability=chosen.durability if offered else DurabilityPolicy.VOLATILE)
