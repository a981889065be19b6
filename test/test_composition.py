"""Composition gives the same run: the demo's system composed in one process (the demo's default)
and as a process a node (``--processes``) records, for one seed, bags equal frame by frame up to
the decision (joint states, contact flags, contact points and distances), and the classifier says
the same label, confidence and contact. Here for a head of two; for one antenna test_determinism
compares its composed run alone with its run as processes beside a stray CPG, with the same rules
(the one-antenna case was a parameter here; merged there, it saves a pair of demo runs).

The bags are read with the mcap library's own reader, not contour_net.bag; a frame is keyed by
its header stamp (a frame sim_node sent again is the same frame) and compared by value without its
sender's tag (the CDR bytes are not comparable: the padding after a string holds whatever was in
memory, and within one process a message lacks the wire's trailing padding).
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
from geometry_msgs.msg import PointStamped  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState, Range  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEED = 11
# every reading is stamped with its frame and tagged with its sender (msg_docs/README.md, "Who sent it")
STAMPED = {'joint_states': JointState, 'contact': Range, 'contact_point': PointStamped, 'contact_distance': Range}


def demo(out: Path, *flags) -> dict:
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--seed', str(SEED), '--out-dir', str(out),
                           *flags], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return {'stdout': proc.stdout, 'bag': Path(re.search(r'^bag:\s+(\S+)', proc.stdout, re.M).group(1))}


def frames(bag: Path, prefix: str) -> dict:
    """reading -> {stamp: the message, without its sender's tag} of the system's sim_node (the tag
    names its process, so it differs between runs; and the CDR's alignment padding is not defined)."""
    out = {name: {} for name in STAMPED}
    topics = {f'/{prefix}antenna/{name}': name for name in STAMPED}
    for file in sorted(bag.glob('*.mcap')):
        with open(file, 'rb') as handle:
            for _, channel, message in make_reader(handle).iter_messages(log_time_order=False):
                name = topics.get(channel.topic)
                if name is None:
                    continue
                msg = deserialize_message(bytes(message.data), STAMPED[name])
                if msg.header.frame_id.startswith('/sim_node#'):
                    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                    msg.header.frame_id = ''
                    out[name].setdefault(stamp, msg)
    return out


def decision(stdout: str) -> tuple:
    said = re.search(r'\[classifier_node\].*recognised (\w+) \(confidence ([\d.]+); (?:early, )?at contact (\d+)'
                     r'(?: \([^)]*\))?\)', stdout)
    until = re.search(r'decided at contact \d+ \((?:early, )?of \d+, ([\d.]+) s of sim time\)', stdout)
    assert said and until, stdout[-2000:]
    return said.groups(), float(until.group(1))


def test_composed_and_processes_record_the_same_run_for_a_head(tmp_path):
    head = True
    flags = ['--pair']
    composed = demo(tmp_path / 'composed', *flags)
    apart = demo(tmp_path / 'processes', *flags, '--processes')
    assert 'demo: composed: process contour_net' in composed['stdout'], composed['stdout'][:1500]
    assert 'every node a process of its own' in apart['stdout'], apart['stdout'][:1500]
    said, until_s = decision(composed['stdout'])
    assert decision(apart['stdout']) == (said, until_s)
    until_ns = int(round(until_s * 1e9)) + 10_000_000          # the printed time is rounded to 0.1 s
    seen = 0
    for prefix in (('left/', 'right/') if head else ('',)):
        a, b = frames(composed['bag'], prefix), frames(apart['bag'], prefix)
        for name in STAMPED:
            upto_a = {k: v for k, v in a[name].items() if k <= until_ns}
            upto_b = {k: v for k, v in b[name].items() if k <= until_ns}
            common = upto_a.keys() & upto_b.keys()
            assert all(upto_a[k] == upto_b[k] for k in common), f'{prefix}{name} differs'
            # every frame before the decision's is in both bags: the deciding frame itself may
            # miss a recorder stopped at once after the decision (the demo stops the system then)
            assert set(upto_a) ^ set(upto_b) <= {k for k in upto_a.keys() | upto_b.keys()
                                                 if k > until_ns - 50_000_000}, f'{prefix}{name}: a frame is missing'
            if name in ('joint_states', 'contact'):
                assert len(common) >= until_s / 0.02 - 3, (prefix, name, len(common))   # every frame is there
        seen += len([k for k in a['contact_point'] if k <= until_ns])
    assert seen >= int(said[2])          # the readings of every contact in the decision (a head: of both)
