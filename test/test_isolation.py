"""Systems that cannot hear each other by accident: domain leases, the system file's domain, the
supervisor's refusal to share a domain with another system's nodes, and the suite's own check
that a test leaves no process running."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from contour_net.system.ros_domain import DomainLease
from contour_net.system.system_file import SystemFileError, load_system

from conftest import TEST_MARK, _processes_marked

HOLD = textwrap.dedent('''
    import sys
    from contour_net.system.ros_domain import DomainLease
    lease = DomainLease(range(int(sys.argv[1]), int(sys.argv[1]) + 1))
    print(lease.domain_id, flush=True)
    sys.stdin.read()
''')


def test_a_leased_domain_is_no_other_leases_until_its_holder_dies(ros_domain):
    with DomainLease() as first, DomainLease() as second:
        assert len({ros_domain, first.domain_id, second.domain_id}) == 3      # the test's own is leased too
        wanted = first.domain_id
    # another process takes that id; while it lives nobody else gets it, not even this process
    holder = subprocess.Popen([sys.executable, '-c', HOLD, str(wanted)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == str(wanted)
        with pytest.raises(RuntimeError, match='every ROS domain id'):
            DomainLease(range(wanted, wanted + 1))
    finally:
        holder.kill()                                       # no clean release: the kernel drops the lock
        holder.wait()
    with DomainLease(range(wanted, wanted + 1)) as again:
        assert again.domain_id == wanted


def test_the_suites_leftover_check_sees_what_a_test_started_and_its_children():
    mark = os.environ[TEST_MARK]
    shell = subprocess.Popen(['sh', '-c', 'sleep 60 & echo $!; wait'], stdout=subprocess.PIPE, text=True)
    unmarked = subprocess.Popen(['sleep', '60'], env={k: v for k, v in os.environ.items() if k != TEST_MARK})
    try:
        sleeper = int(shell.stdout.readline())
        assert set(_processes_marked(mark)) == {shell.pid, sleeper}     # not this process, not the unmarked one
    finally:
        os.kill(sleeper, signal.SIGKILL)
        unmarked.kill()
        shell.wait()
        unmarked.wait()
    assert _processes_marked(mark) == []


@pytest.mark.parametrize('value, expected', [('own', 'own'), ('17', 17), (None, None)])
def test_a_system_file_may_name_its_domain(tmp_path, value, expected):
    path = tmp_path / 'system.yaml'
    domain = f'  domain_id: {value}\n' if value is not None else ''
    path.write_text(f'system:\n  name: s\n{domain}nodes:\n  - name: a\n    module: contour_net.nodes.cpg_node\n')
    assert load_system(path).domain_id == expected


@pytest.mark.parametrize('value', ['233', '-1', 'mine', 'true'])
def test_a_bad_domain_is_refused_with_file_and_line(tmp_path, value):
    path = tmp_path / 'system.yaml'
    path.write_text(f'system:\n  name: s\n  domain_id: {value}\nnodes:\n  - name: a\n    module: contour_net.nodes.cpg_node\n')
    with pytest.raises(SystemFileError, match=rf'{path}:3: system: domain_id must be a ROS domain id 0-232'):
        load_system(path)


def test_the_supervisor_will_not_start_nodes_another_system_runs_on_a_shared_domain(tmp_path, ros_domain):
    # a node no supervisor started holds no claim: only the look finds it, on a domain whose
    # discovery reaches beyond this machine (the suite keeps it on the machine: test/conftest.py)
    env = {k: v for k, v in os.environ.items() if k != 'ROS_AUTOMATIC_DISCOVERY_RANGE'}
    env['PYTHONUNBUFFERED'] = '1'
    other = subprocess.Popen([sys.executable, '-m', 'contour_net.nodes.cpg_node'], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in other.stdout:
            if 'Contour-Net CPG' in line:
                break
        system = tmp_path / 'system.yaml'
        system.write_text('system:\n  name: second\n  log_dir: logs\nnodes:\n'
                          '  - name: cpg_node\n    module: contour_net.nodes.cpg_node\n')
        proc = subprocess.run([sys.executable, '-m', 'contour_net', 'up', str(system)], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        said = proc.stdout + proc.stderr
        assert f'ROS domain {ros_domain} (from ROS_DOMAIN_ID' in said and 'already runs /cpg_node' in said
        assert 'started cpg_node' not in said
    finally:
        other.send_signal(signal.SIGINT)
        other.communicate(timeout=30)


def test_one_source_binds_the_first_refuses_the_rest_and_lets_only_a_respawn_take_over():
    from contour_net.nodes.node_shell import OneSource
    source = OneSource('commands', name='cpg_node', takeover_s=2.0)
    assert source.accepts('/stray#1.aa', now_s=0.0) == (False, 'commands: refused a message from /stray#1.aa, not cpg_node')
    assert source.accepts('/cpg_node#1.bb', now_s=0.1) == (True, None)          # the first of that name binds
    for t in (0.2, 0.3, 2.2, 4.0):                       # a second instance beside the live one, ever
        assert source.accepts('/cpg_node#2.cc', now_s=t)[0] is False
        assert source.accepts('/cpg_node#1.bb', now_s=t) == (True, None)
    assert source.refused == {'/stray#1.aa': 1, '/cpg_node#2.cc': 4}
    # the bound one falls silent: a new instance of its name takes over after 2 s, a stranger never
    assert source.accepts('/cpg_node#3.dd', now_s=5.9)[0] is False
    assert source.accepts('/other#4.ee', now_s=6.0)[0] is False
    taken, line = source.accepts('/cpg_node#3.dd', now_s=6.1)
    assert taken and 'now from /cpg_node#3.dd (/cpg_node#1.bb silent for more than 2 s' in line
    assert source.accepts('/cpg_node#1.bb', now_s=6.2)[0] is False               # the old one is out now
    assert source.take_over('/cpg_node#5.ff', now_s=6.3) is None and source.refused_count == 8


def test_in_a_supervised_system_a_source_binds_only_a_sender_of_that_system_even_one_there_later():
    """A node that has its system's token refuses a sender without it, or with another system's,
    even as the first on the topic (where "the first binds" would have taken it); one of its own
    system binds when it comes, and a respawn of it (same system) takes over as before."""
    from contour_net.nodes.node_shell import OneSource
    source = OneSource('antenna/contact messages', system='contour_net_3d.abc123')
    taken, line = source.accepts('/stray_sensor#7.aa', now_s=0.0)
    assert not taken and line == ('antenna/contact messages: refused a message from /stray_sensor#7.aa, '
                                  'not of this system (contour_net_3d.abc123)')
    assert source.accepts('/sim_node#8.bb@contour_net_3d.def456', now_s=0.1)[0] is False   # another run's
    assert source.accepts('/sim_node#9.cc@contour_net_3d.abc123', now_s=0.2) == (True, None)
    assert source.accepts('/stray_sensor#7.aa', now_s=0.3) == (False, None)                # counted, said once
    assert source.accepts('/sim_node#10.dd@contour_net_3d.abc123', now_s=3.0)[0]           # our respawned sim
    assert source.refused == {'/stray_sensor#7.aa': 2, '/sim_node#8.bb@contour_net_3d.def456': 1}
    unsupervised = OneSource('antenna/contact messages', system='')                         # started by hand
    assert unsupervised.accepts('/stray_sensor#7.aa', now_s=0.0) == (True, None)


def test_of_two_systems_started_together_on_one_domain_the_second_is_refused_at_once_naming_the_first(tmp_path):
    """Both start at the same moment on one domain (the claim on it is atomic): the second exits 2
    before it starts a node, naming the first's supervisor, and the first runs on and stops cleanly."""
    system = tmp_path / 'system.yaml'
    system.write_text('system:\n  name: first_or_second\n  log_dir: logs\nnodes:\n'
                      '  - name: cpg_node\n    module: contour_net.nodes.cpg_node\n')
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    procs = [subprocess.Popen([sys.executable, '-m', 'contour_net', 'up', str(system)], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for _ in range(2)]
    try:
        deadline = time.monotonic() + 60
        while all(proc.poll() is None for proc in procs) and time.monotonic() < deadline:
            time.sleep(0.05)                             # the refused one ends by itself
        refused = next(proc for proc in procs if proc.poll() is not None)
        first = procs[1 - procs.index(refused)]
        said = refused.stdout.read()
        assert refused.returncode == 2, said
        assert re.search(rf'refused: ROS domain {os.environ["ROS_DOMAIN_ID"]} already runs a system of this machine '
                         rf'\(supervisor pid {first.pid} first_or_second\)', said), said
        assert 'started' not in said                     # not a node of its own started
        for line in first.stdout:
            if 'cpg_node is up' in line:
                break
        assert first.poll() is None
        first.send_signal(signal.SIGINT)
        rest = first.communicate(timeout=60)[0]
        assert first.returncode == 0 and 'stopped cleanly' in rest, rest
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
