"""``contour-net bag info`` and ``bag recover``: what a bag holds, and saving a truncated one."""
from __future__ import annotations

import sys
from pathlib import Path

import yaml

from contour_net.bag.format import RECORDING_KEY, BagError, bag_files
from contour_net.bag.reader import ReadReport, read_file
from contour_net.bag.recovery import recover


def bag_info(path) -> dict:
    """Duration, start, end, size and per-topic type, count and rate, read from the messages
    themselves (so it works for files without a summary too)."""
    files = bag_files(path)
    topics, start, end, count = {}, None, None, 0
    for file in files:
        for message in read_file(file, report=ReadReport(file)):
            entry = topics.setdefault(message.topic, {'type': message.type, 'count': 0})
            entry['count'] += 1
            start = message.log_time if start is None else min(start, message.log_time)
            end = message.log_time if end is None else max(end, message.log_time)
            count += 1
    duration = (end - start) / 1e9 if count else 0.0
    for entry in topics.values():
        entry['rate_hz'] = entry['count'] / duration if duration > 0 else 0.0
    return {'path': str(path), 'files': [str(f) for f in files], 'size_bytes': sum(f.stat().st_size for f in files),
            'messages': count, 'start_ns': start, 'end_ns': end, 'duration_s': duration, 'topics': topics,
            'recording': recording_counts(path)}


def recording_counts(path) -> dict | None:
    """What the recorder counted per topic (received, written, lost), from metadata.yaml; None for a
    bag without them (another recorder's, or a single .mcap file)."""
    metadata = Path(path) / 'metadata.yaml'
    if not metadata.is_file():
        return None
    try:
        document = yaml.safe_load(metadata.read_text()) or {}
    except yaml.YAMLError as exc:
        raise BagError(f'{metadata}: not valid YAML: {exc}') from None
    counts = document.get(RECORDING_KEY) if isinstance(document, dict) else None
    return counts.get('topics') if isinstance(counts, dict) else None


def format_info(info: dict) -> str:
    import datetime as dt

    def when(ns):
        return dt.datetime.fromtimestamp(ns / 1e9, dt.timezone.utc).isoformat(timespec='milliseconds') if ns else '-'
    lines = [f'Files:             {", ".join(Path(f).name for f in info["files"])}',
             f'Bag size:          {info["size_bytes"] / 1024:.1f} KiB',
             'Storage id:        mcap',
             f'Duration:          {info["duration_s"]:.3f} s',
             f'Start:             {when(info["start_ns"])}',
             f'End:               {when(info["end_ns"])}',
             f'Messages:          {info["messages"]}',
             'Topic information:']
    for name, entry in sorted(info['topics'].items()):
        lines.append(f'  Topic: {name} | Type: {entry["type"]} | Count: {entry["count"]} | '
                     f'Rate: {entry["rate_hz"]:.1f} Hz | Serialization Format: cdr')
    recording = info.get('recording')
    if recording is not None:
        lines.append('Recording (what the recorder counted):')
        for name, counts in sorted(recording.items()):
            how = 'sequence gaps' if counts.get('sequence_counted') else 'middleware events'
            lines.append(f'  Topic: {name} | Received: {counts.get("received")} | Written: {counts.get("written")} | '
                         f'Lost: {counts.get("lost")} ({how})')
        lost = sum(c.get('lost', 0) for c in recording.values())
        lines.append(f'Lost:              {lost} messages{" (the bag is incomplete)" if lost else ""}')
    return '\n'.join(lines)


def main_info(args) -> int:
    try:
        info = bag_info(args.path)
    except BagError as exc:
        print(f'contour-net bag info: {exc}', file=sys.stderr)
        return 2
    print(format_info(info))
    return 0


def main_recover(args) -> int:
    try:
        result = recover(args.input, args.output)
    except BagError as exc:
        print(f'contour-net bag recover: {exc}', file=sys.stderr)
        return 2
    state = (f'truncated: {", ".join(result["truncated"])} ({"; ".join(result["problems"])})'
             if result['truncated'] else 'no damage found')
    print(f'recovered {result["messages"]} messages from {result["chunks"]} complete chunks into '
          f'{result["output"]}; {state}')
    return 0
