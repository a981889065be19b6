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
import struct
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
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


# -- writing --------------------------------------------------------------------------------------

@dataclass
class _FileStats:
    path: str
    start: int | None = None
    end: int | None = None
    count: int = 0
    per_topic: dict = field(default_factory=dict)


class BagWriter:
    """Write messages into a new rosbag2-layout MCAP bag folder."""

    def __init__(self, directory, compression: str = 'zstd', max_bag_size: int = 0, max_bag_duration: float = 0.0,
                 flush_interval: float = 1.0, chunk_size: int = 1 << 20, definitions=None):
        from mcap.writer import CompressionType

        self.directory = Path(directory)
        if self.directory.exists():
            raise BagError(f'{self.directory}: already exists; a bag is written into a new folder')
        if compression not in ('zstd', 'lz4', 'none'):
            raise BagError(f'compression must be zstd, lz4 or none, got {compression!r}')
        if flush_interval <= 0 or max_bag_size < 0 or max_bag_duration < 0:
            raise BagError('flush_interval must be > 0, max_bag_size and max_bag_duration >= 0')
        try:
            self.directory.mkdir(parents=True)
        except OSError as exc:
            raise BagError(f'{self.directory}: cannot create: {exc.strerror or exc}') from None
        self.compression = compression
        self._compression = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                             'none': CompressionType.NONE}[compression]
        self.max_bag_size, self.max_bag_duration = int(max_bag_size), float(max_bag_duration)
        self.flush_interval, self.chunk_size = float(flush_interval), int(chunk_size)
        self.definitions = definitions                # callable type -> ros2msg text
        self.topics: dict[str, TopicInfo] = {}
        self.files: list[_FileStats] = []
        self.recording_counts = None      # callable -> {topic: counts}: a recorder's, for metadata.yaml
        self._writer = None
        self._closed = False

    # files
    def _open_file(self) -> None:
        from mcap.writer import Writer

        name = f'{self.directory.name}_{len(self.files)}.mcap'
        self._stream = open(self.directory / name, 'wb')
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=self._compression)
        self._writer.start(profile='ros2', library='contour_net')
        self._schemas, self._channels = {}, {}
        self.files.append(_FileStats(name))
        self._last_flush = time.monotonic()
        for topic in self.topics.values():
            self._register(topic)

    def _register(self, topic: TopicInfo) -> None:
        if topic.type not in self._schemas:
            text = self.definitions(topic.type) if self.definitions else ''
            self._schemas[topic.type] = self._writer.register_schema(topic.type, 'ros2msg', text.encode())
        self._channels[topic.name] = self._writer.register_channel(
            topic.name, SERIALIZATION, self._schemas[topic.type],
            {'offered_qos_profiles': topic.offered_qos_profiles})

    def add_topic(self, topic: TopicInfo) -> None:
        if topic.name in self.topics:
            return
        self.topics[topic.name] = topic
        if self._writer is not None:
            self._register(topic)

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        if self._closed:
            raise BagError(f'{self.directory}: writer is closed')
        if topic not in self.topics:
            raise BagError(f'topic {topic} was not added')
        if self._writer is None:
            self._open_file()
        elif self._should_split(log_time):
            self._close_file()
            self._open_file()
        stats = self.files[-1]
        self._writer.add_message(self._channels[topic], log_time=log_time, data=data,
                                 publish_time=log_time if publish_time is None else publish_time,
                                 sequence=stats.count)
        stats.start = log_time if stats.start is None else min(stats.start, log_time)
        stats.end = log_time if stats.end is None else max(stats.end, log_time)
        stats.count += 1
        stats.per_topic[topic] = stats.per_topic.get(topic, 0) + 1
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Close the open chunk if it is older than flush_interval (also call it when idle)."""
        if self._writer is not None and time.monotonic() - self._last_flush >= self.flush_interval:
            self._writer.flush()
            self._last_flush = time.monotonic()

    def _should_split(self, log_time: int) -> bool:
        stats = self.files[-1]
        if self.max_bag_size and self._stream.tell() >= self.max_bag_size:
            return True
        return bool(self.max_bag_duration and stats.start is not None
                    and log_time - stats.start >= self.max_bag_duration * 1e9)

    def _close_file(self) -> None:
        self._writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            {'rosbag2_bagfile_information': self._information([self.files[-1]])}, sort_keys=False)})
        self._writer.finish()
        self._stream.close()
        self._writer = None

    def close(self) -> Path:
        """Finish the open file and write metadata.yaml; returns the bag folder."""
        if self._closed:
            return self.directory
        if self._writer is not None:
            self._close_file()
        counts = self.recording_counts() if self.recording_counts else None
        write_metadata(self.directory, self._information(self.files), counts)
        self._closed = True
        return self.directory

    def _information(self, files) -> dict:
        return bag_information(self.topics, files, self.compression)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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


# -- reading --------------------------------------------------------------------------------------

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


@dataclass
class ReadReport:
    """What reading found: complete chunks kept and whether (and where) the file ended early."""

    path: Path
    messages: int = 0
    chunks: int = 0
    truncated: bool = False
    problem: str = ''


def read_file(path, topics=None, report: ReadReport | None = None, tolerant: bool = False):
    """Messages of one MCAP file in file order, as BagMessage.

    A damaged file raises BagError naming it, unless ``tolerant``: then reading stops at the
    last complete, CRC-checked chunk and ``report`` says what happened.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    path = Path(path)
    report = report or ReadReport(path)
    schemas, channels = {}, {}
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot open: {exc.strerror or exc}') from None
    with stream:
        reader = StreamReader(stream, emit_chunks=True, validate_crcs=False)

        def handle(record):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    raise BagError(f'{path}: message on unknown channel {record.channel_id}')
                if topics is not None and channel.topic not in topics:
                    return None
                schema = schemas.get(channel.schema_id)
                if channel.message_encoding != SERIALIZATION:
                    raise BagError(f'{path}: topic {channel.topic} has message encoding '
                                   f'{channel.message_encoding!r}, not cdr')
                return BagMessage(channel.topic, schema.name if schema else '', record.data, record.log_time,
                                  record.publish_time, channel.metadata.get('offered_qos_profiles', ''),
                                  schema.data if schema else b'')
            return None

        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)     # all or nothing per chunk
                    report.chunks += 1
                    for sub in inner:
                        message = handle(sub)
                        if message is not None:
                            report.messages += 1
                            yield message
                elif isinstance(record, Footer):
                    break
                else:
                    message = handle(record)
                    if message is not None:
                        report.messages += 1
                        yield message
        except (McapError, struct.error, EOFError, ValueError, OSError) as exc:
            if isinstance(exc, BagError):
                raise
            problem = f'{type(exc).__name__}: {exc}' if str(exc) else type(exc).__name__
            if not tolerant:
                raise BagError(f'{path}: damaged or truncated MCAP ({problem}) after {report.chunks} complete '
                               f'chunks; `contour-net bag recover` keeps what is complete') from None
            report.truncated, report.problem = True, problem


def read_bag(path, topics=None, tolerant: bool = False, reports=None):
    """Messages of every file of a bag, file after file."""
    for file in bag_files(path):
        report = ReadReport(file)
        if reports is not None:
            reports.append(report)
        yield from read_file(file, topics, report, tolerant)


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


# -- playing --------------------------------------------------------------------------------------

@dataclass
class BagContents:
    """What a player needs before the first message: the topics with types and QoS, and the start."""

    topics: dict                         # name -> TopicInfo, topics with at least one message
    start: int                           # log time of the first message of those topics (ns)


def _summarised_reader(path: Path, stream):
    """mcap's seeking reader and the file's summary; a file without one was never finished."""
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader
    reader = SeekingReader(stream, validate_crcs=True)       # a damaged chunk is an error, not garbage
    try:
        summary = reader.get_summary()
    except (McapError, struct.error, EOFError, ValueError, OSError) as exc:
        summary, problem = None, f'{type(exc).__name__}: {exc}'
    else:
        problem = 'no summary section'
    if summary is None:
        raise BagError(f'{path}: not a finished MCAP file ({problem}); '
                       f'`contour-net bag recover` makes a complete copy')
    return reader, summary


@contextmanager
def _damage_named(path: Path):
    """Any failure while reading messages (CRC, decompression, structure) names the file."""
    try:
        yield
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'{path}: damaged MCAP ({type(exc).__name__}: {exc})') from None


def _message_counts(path: Path, reader, summary) -> dict:
    """Messages per channel id: from the statistics, or (a writer that kept none) by reading the file once."""
    if summary.statistics is not None:
        return dict(summary.statistics.channel_message_counts)
    counts = {}
    with _damage_named(path):
        for _, channel, _ in reader.iter_messages(log_time_order=False):
            counts[channel.id] = counts.get(channel.id, 0) + 1
    return counts


def bag_contents(path, topics=None) -> BagContents:
    """The bag's topics from each file's summary, and the log time of its first (selected) message."""
    found = {}
    for file in bag_files(path):
        with open(file, 'rb') as stream:
            reader, summary = _summarised_reader(file, stream)
            counts = _message_counts(file, reader, summary)
        for channel_id, channel in summary.channels.items():
            if not counts.get(channel_id) or (topics is not None and channel.topic not in topics):
                continue
            schema = summary.schemas.get(channel.schema_id)
            found.setdefault(channel.topic, TopicInfo(channel.topic, schema.name if schema else '',
                                                      channel.metadata.get('offered_qos_profiles', '')))
    first = next(iter_log_time_order(path, topics), None) if found else None     # one chunk per file
    if first is None:
        raise BagError(f'{path}: no messages to play' + (f' on {", ".join(sorted(topics))}' if topics else ''))
    return BagContents(found, first.log_time)


def _file_in_log_time_order(path: Path, topics, starting_at: int):
    with open(path, 'rb') as stream:
        reader, _ = _summarised_reader(path, stream)      # unchunked files: mcap reads them linearly
        with _damage_named(path):
            for schema, channel, record in reader.iter_messages(topics=topics, starting_at=starting_at,
                                                                log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else '', record.data, record.log_time,
                                 record.publish_time, channel.metadata.get('offered_qos_profiles', ''))


def iter_log_time_order(path, topics=None, starting_at: int = 0):
    """A bag's messages in log-time order across all its files, read a chunk at a time.

    Memory stays at a few chunks per file however long the bag is (mcap's index-driven reader,
    merged over the files), so an hours-long run plays as well as a short one.
    """
    import heapq
    topics = sorted(topics) if topics is not None else None
    streams = [_file_in_log_time_order(file, topics, starting_at) for file in bag_files(path)]
    yield from heapq.merge(*streams, key=lambda message: message.log_time)
