"""Recovering a bag: every complete message of a truncated bag or file copied into a new one."""
from __future__ import annotations

from pathlib import Path

from contour_net.bag.format import TopicInfo
from contour_net.bag.reader import read_bag
from contour_net.bag.writer import BagWriter

def recover(source, target) -> dict:
    """Copy every complete message of a (truncated) bag or file into a new bag folder."""
    reports, definitions = [], {}
    with BagWriter(target, definitions=lambda type_name: definitions[type_name]) as writer:
        for message in read_bag(source, tolerant=True, reports=reports):
            if message.topic not in writer.topics:
                definitions.setdefault(message.type, message.definition.decode())
                writer.add_topic(TopicInfo(message.topic, message.type, message.qos))
            writer.write(message.topic, message.data, message.log_time, message.publish_time)
    return {'messages': sum(r.messages for r in reports), 'chunks': sum(r.chunks for r in reports),
            'truncated': [str(r.path) for r in reports if r.truncated],
            'problems': [r.problem for r in reports if r.truncated], 'output': str(Path(target))}
