"""Writing a bag: MCAP files in the rosbag2 layout, split by size or duration, chunks flushed
at least every ``flush_interval`` so that a recorder that dies loses at most that."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from contour_net.bag.format import SERIALIZATION, BagError, TopicInfo, bag_information, write_metadata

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
