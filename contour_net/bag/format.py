"""MCAP bags in the rosbag2 layout, written and read with the ``mcap`` library (ROS-free).

A bag is a folder ``NAME/`` holding ``NAME_0.mcap``, ``NAME_1.mcap``, ... and ``metadata.yaml``,
as ``ros2 bag record -s mcap`` writes it, so ``ros2 bag``, Foxglove and the rosbags library
read it. Each file has the ``ros2`` profile, one schema per type named ``pkg/msg/Type`` with
encoding ``ros2msg`` and the full definition, one channel per topic with ``cdr`` messages and
its ``offered_qos_profiles``, a summary with statistics, and a ``rosbag2`` metadata record.

Losing nothing: the writer closes a chunk at least every ``flush_interval`` seconds (and
whenever it reaches ``chunk_size``) and hands it to the OS, so a recorder that dies loses at
most the messages of the last ``flush_interval`` (plus what its subscriptions had not yet
delivered). The reader keeps every complete chunk of a truncated file; ``recover`` writes
them into a new bag.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import yaml

ROSBAG2_VERSION = 8
SERIALIZATION = 'cdr'


class BagError(ValueError):
    """A bag that cannot be used; the message names the file and the problem."""


@dataclass
class TopicInfo:
    name: str
    type: str                            # pkg/msg/Type
    offered_qos_profiles: str = ''       # rosbag2's YAML list of QoS profiles
    serialization_format: str = SERIALIZATION


@dataclass
class BagMessage:
    topic: str
    type: str
    data: bytes                          # CDR, byte for byte as received
    log_time: int                        # ns since the epoch: when the recorder received it
    publish_time: int
    qos: str = ''
    definition: bytes = b''              # the schema's ros2msg text


def bag_information(topics: dict, files, compression: str = '') -> dict:
    """rosbag2's BagMetadata for these files (metadata.yaml and the rosbag2 record)."""
    starts = [f.start for f in files if f.start is not None]
    ends = [f.end for f in files if f.end is not None]
    start, end = (min(starts), max(ends)) if starts else (0, 0)
    counts = {}
    for f in files:
        for name, count in f.per_topic.items():
            counts[name] = counts.get(name, 0) + count
    return {
        'version': ROSBAG2_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type, 'serialization_format': t.serialization_format,
                                'offered_qos_profiles': t.offered_qos_profiles, 'type_description_hash': ''},
             'message_count': counts.get(t.name, 0)} for t in topics.values()],
        'compression_format': '' if compression in ('', 'none') else compression,
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path, 'starting_time': {'nanoseconds_since_epoch': f.start or 0},
                   'duration': {'nanoseconds': (f.end or 0) - (f.start or 0)}, 'message_count': f.count}
                  for f in files],
        'custom_data': {},
        'ros_distro': 'jazzy',
    }


RECORDING_KEY = 'contour_net_recording'     # beside rosbag2's own key, which is all its readers read


def write_metadata(directory: Path, information: dict, recording_counts: dict | None = None) -> Path:
    """metadata.yaml; with ``recording_counts`` ({topic: received, written, lost, ...}) also what
    the recorder knows it lost, under RECORDING_KEY."""
    path = Path(directory) / 'metadata.yaml'
    partial = path.with_suffix('.yaml.part')
    document = {'rosbag2_bagfile_information': information}
    if recording_counts is not None:
        document[RECORDING_KEY] = {'topics': recording_counts,
                                   'lost': sum(c.get('lost', 0) for c in recording_counts.values())}
    partial.write_text(yaml.safe_dump(document, sort_keys=False))
    os.replace(partial, path)
    return path


def bag_files(path) -> list[Path]:
    """The MCAP files of a bag: a .mcap file itself, or a folder's files in metadata.yaml order."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(f'{path}: no such bag (neither an .mcap file nor a bag folder)')
    metadata = path / 'metadata.yaml'
    if metadata.is_file():
        try:
            info = yaml.safe_load(metadata.read_text())['rosbag2_bagfile_information']
            files = [path / name for name in info['relative_file_paths']]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f'{metadata}: not a rosbag2 metadata file: {exc}') from None
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{metadata}: lists files that do not exist: {", ".join(missing)}')
        return files
    files = sorted(path.glob('*.mcap'), key=lambda p: (len(p.name), p.name))
    if not files:
        raise BagError(f'{path}: a folder without metadata.yaml or .mcap files')
    return files
