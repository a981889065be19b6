"""Reading a bag: its messages in file order (keeping every complete chunk of a truncated
file), and, for a player, its topics and its messages in log-time order across files."""
from __future__ import annotations

import struct
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from contour_net.bag.format import SERIALIZATION, BagError, BagMessage, TopicInfo, bag_files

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
