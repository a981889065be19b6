"""Bag files as other readers see them: the mcap library's reader and the mcap-ros2 decoder."""
from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

from mcap.reader import make_reader  # noqa: E402
from mcap.records import Chunk, Message  # noqa: E402
from mcap.stream_reader import StreamReader, breakup_chunk  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402

from contour_net.bag.info import bag_info  # noqa: E402
from contour_net.bag.msgdefs import UnknownMessageType, message_definition  # noqa: E402
from contour_net.bag.format import BagError, TopicInfo  # noqa: E402
from contour_net.bag.reader import read_bag  # noqa: E402
from contour_net.bag.recovery import recover  # noqa: E402
from contour_net.bag.writer import BagWriter  # noqa: E402
from contour_net.nodes.node_shell import contact_message  # noqa: E402

QOS = '- history: 1\n  depth: 50\n  reliability: 1\n  durability: 2\n'


def joint_state(i):
    msg = JointState(name=['alpha', 'beta'], position=[0.001 * i, -0.002 * i], velocity=[float(i), 0.5])
    msg.header.stamp.sec, msg.header.stamp.nanosec = i // 50, (i % 50) * 20_000_000
    return msg


def write_bag(path, count=2000, **options):
    sent = []
    with BagWriter(path, definitions=message_definition, **options) as writer:
        writer.add_topic(TopicInfo('/antenna/joint_states', 'sensor_msgs/msg/JointState', QOS))
        writer.add_topic(TopicInfo('/antenna/contact', 'std_msgs/msg/Bool', QOS))
        for i in range(count):
            t = 1_700_000_000_000_000_000 + i * 20_000_000
            for topic, msg in (('/antenna/joint_states', joint_state(i)), ('/antenna/contact', Bool(data=i % 7 == 0))):
                data = serialize_message(msg)
                writer.write(topic, data, t, t - 5000)
                sent.append((topic, data, t, t - 5000))
    return sent


def test_an_independent_reader_sees_every_message_byte_exact_with_its_times(tmp_path):
    sent = write_bag(tmp_path / 'run', chunk_size=32_000)
    mcap_file = tmp_path / 'run' / 'run_0.mcap'
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(sent)
        assert {s.name for s in summary.schemas.values()} == {'sensor_msgs/msg/JointState', 'std_msgs/msg/Bool'}
        assert all(s.encoding == 'ros2msg' for s in summary.schemas.values())
        joint_schema = next(s for s in summary.schemas.values() if s.name == 'sensor_msgs/msg/JointState')
        assert b'MSG: std_msgs/Header' in joint_schema.data and b'MSG: builtin_interfaces/Time' in joint_schema.data
        assert all(c.message_encoding == 'cdr' and c.metadata['offered_qos_profiles'] == QOS
                   for c in summary.channels.values())
        got = list(reader.iter_decoded_messages(log_time_order=False))
    assert len(got) == len(sent)
    for (topic, data, log_time, publish_time), (schema, channel, message, decoded) in zip(sent, got):
        assert (channel.topic, message.data, message.log_time, message.publish_time) == (topic, data, log_time,
                                                                                         publish_time)
    i = 1234
    decoded = got[2 * i][3]
    assert list(decoded.position) == [0.001 * i, -0.002 * i] and decoded.header.stamp.nanosec == (i % 50) * 20_000_000
    with open(mcap_file, 'rb') as stream:
        records = list(make_reader(stream).iter_metadata())
    info = yaml.safe_load(records[0].metadata['serialized_metadata'])['rosbag2_bagfile_information']
    assert records[0].name == 'rosbag2' and info['message_count'] == len(sent)
    folder = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert folder['storage_identifier'] == 'mcap' and folder['relative_file_paths'] == ['run_0.mcap']
    assert {t['topic_metadata']['name']: t['message_count'] for t in folder['topics_with_message_count']} == {
        '/antenna/joint_states': 2000, '/antenna/contact': 2000}


def test_splitting_by_size_gives_a_sequence_of_files_in_the_metadata(tmp_path):
    sent = write_bag(tmp_path / 'split', chunk_size=8_000, max_bag_size=40_000)
    folder = yaml.safe_load((tmp_path / 'split' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = folder['relative_file_paths']
    assert len(files) >= 3 and files[0] == 'split_0.mcap' and files[1] == 'split_1.mcap'
    assert sum(f['message_count'] for f in folder['files']) == len(sent)
    assert [(m.topic, m.data, m.log_time) for m in read_bag(tmp_path / 'split')] == [s[:3] for s in sent]
    info = bag_info(tmp_path / 'split')
    assert info['messages'] == len(sent) and info['topics']['/antenna/contact']['count'] == 2000
    assert info['topics']['/antenna/contact']['rate_hz'] == pytest.approx(50.0, rel=0.01)


def test_splitting_by_duration(tmp_path):
    write_bag(tmp_path / 'd', count=1000, max_bag_duration=5.0)     # 1000 x 20 ms = 20 s
    files = yaml.safe_load((tmp_path / 'd' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['files']
    assert len(files) == 4 and all(f['duration']['nanoseconds'] < 5e9 for f in files)


def complete_chunks(path):
    """(end offset, messages inside) of every chunk, from the mcap library's own record reader."""
    chunks = []
    with open(path, 'rb') as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                inside = sum(isinstance(r, Message) for r in breakup_chunk(record))
                chunks.append((stream.tell(), inside))
    return chunks


def test_a_file_cut_at_random_offsets_recovers_every_complete_chunk(tmp_path):
    sent = write_bag(tmp_path / 'full', count=1500, chunk_size=6_000)
    source = tmp_path / 'full' / 'full_0.mcap'
    data = source.read_bytes()
    chunks = complete_chunks(source)
    assert len(chunks) > 10 and sum(n for _, n in chunks) == len(sent)
    rng = np.random.default_rng(0)
    for cut in sorted(rng.integers(200, len(data) - 1, 12)):
        cut_file = tmp_path / f'cut_{cut}.mcap'
        cut_file.write_bytes(data[:cut])
        with pytest.raises(BagError, match=str(cut_file) + '.*recover'):
            list(read_bag(cut_file))
        out = tmp_path / f'recovered_{cut}'
        result = recover(cut_file, out)
        kept = [(m.topic, m.data, m.log_time) for m in read_bag(out)]
        whole = [n for end, n in chunks if end <= cut]                # chunks entirely before the cut
        assert result['chunks'] == len(whole) and result['messages'] == sum(whole)
        assert kept == [s[:3] for s in sent[:sum(whole)]]            # every one of them, byte-exact


def test_bad_paths_and_corrupt_files_give_clear_errors(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        list(read_bag(tmp_path / 'missing'))
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'this is not an mcap file at all' * 10)
    with pytest.raises(BagError, match=f'{garbage}: damaged or truncated MCAP'):
        list(read_bag(garbage))
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'exists')
    with pytest.raises(UnknownMessageType, match='no definition of nosuch_msgs/msg/Thing'):
        message_definition('nosuch_msgs/msg/Thing')
    bad_meta = tmp_path / 'badmeta'
    shutil.copytree(tmp_path / 'exists', bad_meta)
    (bad_meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: {relative_file_paths: [gone.mcap]}')
    with pytest.raises(BagError, match='lists files that do not exist'):
        list(read_bag(bad_meta))
    assert os.path.isdir(tmp_path / 'exists')


TOPICS = ['/antenna/contact', '/antenna/joint_states', '/antenna/contact_normal', '/rosout', '/parameter_events',
          '/antenna/_debug', '/_hidden/contact', '/clock']


@pytest.mark.parametrize('flags, expected', [
    (['--topics', '/antenna/contact', '/clock'], ['/antenna/contact', '/clock']),
    (['--all'], ['/antenna/contact', '/antenna/joint_states', '/antenna/contact_normal', '/clock']),
    (['--all', '--include-hidden-topics'],
     ['/antenna/contact', '/antenna/joint_states', '/antenna/contact_normal', '/antenna/_debug', '/_hidden/contact',
      '/clock']),
    (['--regex', 'contact'], ['/antenna/contact', '/antenna/contact_normal']),
    (['--regex', 'contact', '--include-hidden-topics'], ['/antenna/contact', '/antenna/contact_normal',
                                                          '/_hidden/contact']),
    (['--regex', '^/antenna/', '--exclude-regex', 'normal'], ['/antenna/contact', '/antenna/joint_states']),
    # a topic named explicitly is recorded even when hidden or excluded, as rosbag2 does
    (['--topics', '/antenna/_debug', '/rosout', '--exclude-regex', 'debug'], ['/rosout', '/antenna/_debug']),
])
def test_record_selects_topics_by_rosbag2s_rules(flags, expected):
    import argparse
    from contour_net.bag.cli import add_bag_verbs
    from contour_net.bag.record import TopicFilter
    parser = argparse.ArgumentParser()
    add_bag_verbs(parser)
    args = parser.parse_args(['record', *flags])
    select = TopicFilter(args.topics or (), args.all, args.regex, args.exclude_regex,
                          include_hidden=args.include_hidden_topics)
    assert [t for t in TOPICS if select(t)] == expected


def test_record_refuses_an_empty_selection_and_a_bad_regex():
    import re
    from contour_net.bag.record import TopicFilter
    with pytest.raises(ValueError, match='nothing to record'):
        TopicFilter()
    with pytest.raises(re.error):
        TopicFilter(regex='(')


def test_playback_order_is_log_time_across_files_and_chunks(tmp_path):
    """Messages written out of log-time order (two topics with their own delays, as a recorder
    sees them), in small chunks and split over files: the player's reader gives them back sorted
    by log time, each exactly once; topics and start time come from the summaries."""
    from contour_net.bag.reader import bag_contents, iter_log_time_order
    rng = np.random.default_rng(7)
    written = []
    with BagWriter(tmp_path / 'shuffled', definitions=message_definition, chunk_size=4096,
                   max_bag_size=60_000) as writer:
        writer.add_topic(TopicInfo('/antenna/joint_states', 'sensor_msgs/msg/JointState', QOS))
        writer.add_topic(TopicInfo('/antenna/contact', 'std_msgs/msg/Bool', QOS))
        writer.add_topic(TopicInfo('/antenna/unused', 'std_msgs/msg/Bool', QOS))
        for i in range(3000):
            topic = '/antenna/contact' if i % 3 == 0 else '/antenna/joint_states'
            data = serialize_message(Bool(data=bool(i % 2)) if i % 3 == 0 else joint_state(i))
            t = 10**18 + i * 1_000_000 + int(rng.integers(-40, 40)) * 1_000_000    # up to ±40 ms late/early
            writer.write(topic, data, t)
            written.append((t, topic, data))
    assert len(list((tmp_path / 'shuffled').glob('*.mcap'))) >= 3
    got = [(m.log_time, m.topic, m.data) for m in iter_log_time_order(tmp_path / 'shuffled')]
    assert [t for t, _, _ in got] == sorted(t for t, _, _ in written)
    assert sorted(got) == sorted(written)
    contents = bag_contents(tmp_path / 'shuffled')
    assert sorted(contents.topics) == ['/antenna/contact', '/antenna/joint_states']   # no messages: left out
    assert contents.topics['/antenna/contact'].type == 'std_msgs/msg/Bool'
    assert contents.topics['/antenna/contact'].offered_qos_profiles == QOS
    assert contents.start == min(t for t, _, _ in written)
    assert bag_contents(tmp_path / 'shuffled', {'/antenna/contact'}).start == \
        min(t for t, topic, _ in written if topic == '/antenna/contact')   # playback starts at its first
    later = contents.start + 1_000_000_000
    only_contact = [m.log_time for m in iter_log_time_order(tmp_path / 'shuffled', {'/antenna/contact'}, later)]
    assert only_contact == sorted(t for t, topic, _ in written if topic == '/antenna/contact' and t >= later)


def test_playback_reads_a_long_bag_a_chunk_at_a_time(tmp_path):
    """Peak memory while reading a 100 000-message bag for playback, against holding it in a list."""
    import tracemalloc
    from contour_net.bag.reader import iter_log_time_order
    with BagWriter(tmp_path / 'long', definitions=message_definition) as writer:
        writer.add_topic(TopicInfo('/antenna/contact', 'std_msgs/msg/Bool', QOS))
        for i in range(100_000):
            writer.write('/antenna/contact', bytes(100), i * 1_000_000)
    tracemalloc.start()
    try:
        count = sum(1 for _ in iter_log_time_order(tmp_path / 'long'))
        streaming_peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        held = list(read_bag(tmp_path / 'long'))
        list_peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == len(held) == 100_000
    assert streaming_peak < list_peak / 4, (streaming_peak, list_peak)


def test_playing_an_unfinished_file_names_it_and_recover(tmp_path):
    from contour_net.bag.reader import bag_contents
    write_bag(tmp_path / 'whole', count=500)
    source = next((tmp_path / 'whole').glob('*.mcap'))
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(source.read_bytes()[:source.stat().st_size // 2])
    with pytest.raises(BagError, match=r'cut\.mcap: not a finished MCAP file .*bag recover'):
        bag_contents(cut)


def test_an_unchunked_file_without_statistics_plays_in_log_time_order(tmp_path):
    """Other writers may keep no chunks and no statistics: the topics and the start come from
    reading the file once, and the messages still come in log-time order."""
    from mcap.writer import Writer

    from contour_net.bag.reader import bag_contents, iter_log_time_order
    times = [5, 3, 9, 1, 7]
    with open(tmp_path / 'plain.mcap', 'wb') as stream:
        writer = Writer(stream, use_chunking=False, use_statistics=False)
        writer.start('ros2', 'test')
        schema = writer.register_schema('std_msgs/msg/Bool', 'ros2msg', b'bool data\n')
        channel = writer.register_channel('/plain', 'cdr', schema)
        writer.register_channel('/silent', 'cdr', schema)
        for i, t in enumerate(times):
            writer.add_message(channel, t, serialize_message(Bool(data=bool(i % 2))), t)
        writer.finish()
    contents = bag_contents(tmp_path / 'plain.mcap')
    assert list(contents.topics) == ['/plain'] and contents.start == 1
    assert [m.log_time for m in iter_log_time_order(tmp_path / 'plain.mcap')] == sorted(times)


def test_a_damaged_chunk_in_a_finished_file_stops_playback_naming_the_file(tmp_path):
    """The summary is intact, a chunk is not: its CRC catches it (no garbage messages played)."""
    from contour_net.bag.reader import iter_log_time_order
    with BagWriter(tmp_path / 'hurt', definitions=message_definition, chunk_size=4096) as writer:
        writer.add_topic(TopicInfo('/antenna/contact', 'std_msgs/msg/Bool', QOS))
        for i in range(5000):
            writer.write('/antenna/contact', bytes(range(100)), i * 1_000_000)
    file = next((tmp_path / 'hurt').glob('*.mcap'))
    data = bytearray(file.read_bytes())
    data[len(data) // 3:len(data) // 3 + 64] = bytes(64)
    file.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r'hurt_0\.mcap: damaged MCAP'):
        sum(1 for _ in iter_log_time_order(tmp_path / 'hurt'))


def test_the_demo_reads_a_frame_sent_again_once_and_draws_up_to_the_decision(tmp_path):
    """sim_node sends an unanswered frame again after lockstep_timeout (under load): the bag then
    holds that frame's joint state and contact twice. The demo's reading counts it once, so the
    10th contact's sim time is the frame's own (the old reading shifted it by a step: 20.86 s
    printed as 20.9 instead of 20.84 in a loaded run), and stops the figure at a stamp."""
    from contour_net.system.demo import read_run, up_to
    frames = list(range(60))
    sends = frames[:1] + frames[:3] + frames[3:]                      # frame 0 twice, then frame 2 twice
    sends.insert(4, 2)
    touching = {5, 6, 20, 21, 22, 40}
    with BagWriter(tmp_path / 'resent', definitions=message_definition) as writer:
        writer.add_topic(TopicInfo('/antenna/joint_states', 'sensor_msgs/msg/JointState', QOS))
        writer.add_topic(TopicInfo('/antenna/contact', 'sensor_msgs/msg/Range', QOS))
        for n, i in enumerate(sends):
            t = 1_700_000_000_000_000_000 + n * 1_000_000
            state = joint_state(i)
            writer.write('/antenna/joint_states', serialize_message(state), t)
            writer.write('/antenna/contact', serialize_message(contact_message(i in touching, state.header.stamp)), t + 1)
    run = read_run(tmp_path / 'resent')
    assert run['stamps'] == [i * 20_000_000 for i in frames] and len(sends) == len(frames) + 2
    assert run['contact'] == [i in touching for i in frames]
    assert [j[0] for j in run['joints']] == [0.001 * i for i in frames]
    early = up_to(run, 21 * 20_000_000)
    assert early['stamps'][-1] == 21 * 20_000_000 and len(early['joints']) == 22
