"""The supervisor with real processes: respawn, required nodes, signals, no orphans, refusals."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from contour_net.system.system_file import SystemFileError, load_system

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')


def alive(pid: int) -> bool:
    """Running (not gone and not a zombie waiting to be reaped)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def still_alive_after(pids, seconds: float) -> list:
    """The pids still running once ``seconds`` have passed (or earlier, when none is)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(pid) for pid in pids):
        time.sleep(0.05)
    return [pid for pid in pids if alive(pid)]


def write_system(tmp_path, cpg_extra=(), sim_extra=(), name='system.yaml'):
    """A two-node lock-step system (no classifier) using the params files of config/."""
    lines = [
        'system:',
        '  name: test_system',
        f'  log_dir: {tmp_path}/logs',
        '  ready_timeout: 60.0',
        '  sigint_timeout: 5.0',
        '  sigterm_timeout: 3.0',
        'nodes:',
        '  - name: cpg_node',
        '    module: contour_net.nodes.cpg_node',
        f'    params_files: [{CONFIG}/contour_net_3d.yaml, {CONFIG}/cpg_node.yaml]',
        '    parameters:',
        '      contact_timeout: 30.0',
        *[f'    {line}' for line in cpg_extra],
        '  - name: sim_node',
        '    module: sim_bridge.sim_node',
        f'    params_files: [{CONFIG}/sim_node_3d.yaml]',
        '    parameters:',
        '      seed: 3',
        '      lockstep_timeout: 0.5',
        '      wait_for_subscribers: [antenna/contact@cpg_node, antenna/joint_states@cpg_node]',
        '    after: [cpg_node]',
        *[f'    {line}' for line in sim_extra],
    ]
    path = tmp_path / name
    path.write_text('\n'.join(lines) + '\n')
    return path


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


class OutputLines:
    """A child process's merged output, read line by line as it comes (a thread of its own), so a
    test can wait for a line the process says and still have all of it at the end."""

    def __init__(self, proc):
        self.proc, self.lines = proc, []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def wait_for(self, pattern, timeout=60.0, start=0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for i, line in enumerate(self.lines[start:], start):
                match = re.search(pattern, line)
                if match:
                    return match, i
            time.sleep(0.02)
        raise AssertionError(f'no line matching {pattern!r} within {timeout} s:\n' + '\n'.join(self.lines[-40:]))

    def text(self, timeout: float) -> str:
        """All the process said, once it has exited (killed after ``timeout`` s)."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=10)
        return '\n'.join(self.lines)


class Running(OutputLines):
    """`python -m contour_net.system.supervisor FILE` with its output collected line by line."""

    def __init__(self, system_file, env):
        super().__init__(subprocess.Popen([sys.executable, '-m', 'contour_net.system.supervisor', str(system_file)],
                                          cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                          text=True))

    def pids(self):
        return [int(m) for line in self.lines for m in re.findall(r'started \S+ \(pid (\d+)\)', line)]

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        for pid in self.pids():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def env():
    from contour_net.nodes.testing import unique_domain_id
    return {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id()), 'PYTHONUNBUFFERED': '1'}


def frames_counter(domain):
    """A probe in the test process counting sim_node's frames."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from contour_net.nodes.node_shell import OBSERVER_QOS
    from contour_net.nodes.testing import RosHarness

    harness = RosHarness(domain_id=domain)
    frames = []
    probe = Node('frame_probe', context=harness.context)
    probe.create_subscription(JointState, 'antenna/joint_states', frames.append, OBSERVER_QOS)
    harness.add_node(probe)
    return harness, frames


def frame_step(frame, dt=0.02) -> int:
    return round((frame.header.stamp.sec + frame.header.stamp.nanosec * 1e-9) / dt)


def test_a_killed_child_is_respawned_and_tracing_goes_on(tmp_path, env):
    system = write_system(tmp_path, cpg_extra=['respawn: true', 'respawn_delay: 0.5', 'max_respawns: 2'])
    harness, frames = frames_counter(int(env['ROS_DOMAIN_ID']))
    run = Running(system, env)
    try:
        run.wait_for(r'sim_node is up')
        assert harness.spin_until(lambda: len(frames) > 200, timeout=60)
        (match, _), = [run.wait_for(r'started cpg_node \(pid (\d+)\)')]
        old = int(match.group(1))
        killed = time.time()                                                # wall clock, as the log's
        os.kill(old, signal.SIGKILL)
        # keep the probe spinning meanwhile, so the frames queued before the kill are counted as such
        assert harness.spin_until(lambda: any('(respawn 1)' in line for line in run.lines), timeout=10)
        _, after = run.wait_for(r'cpg_node \(pid \d+\) exited with signal SIGKILL', timeout=1)
        match, started = run.wait_for(r'started cpg_node \(pid (\d+)\) \(respawn 1\)', timeout=1, start=after)
        # by the times the supervisor logged (not when this test got round to reading its lines):
        # respawned within respawn_delay + 1 s of the kill, and not before respawn_delay had passed
        run_dir, = (tmp_path / 'logs').iterdir()
        stamped = [line.split(' ', 1) for line in (run_dir / 'supervisor.log').read_text().splitlines()]
        exited = next(float(t) for t, line in stamped if 'exited with signal SIGKILL' in line)
        respawned = next(float(t) for t, line in stamped if '(respawn 1)' in line)
        print(f'respawned {respawned - killed:.3f} s after the kill ({respawned - exited:.3f} s after the exit was seen)')
        assert respawned - killed <= 0.5 + 1.0
        assert respawned - exited >= 0.5
        new = int(match.group(1))
        assert new != old and alive(new)
        # tracing goes on: sim_node steps again (frame stamps, not a count a backlog could fill),
        # and the new cpg_node is seen up as a new instance, not the killed one's lingering name
        last_before = max(frame_step(f) for f in frames)
        assert harness.spin_until(lambda: max(frame_step(f) for f in frames) > last_before + 200, timeout=60), \
            'tracing stopped'
        up, _ = run.wait_for(r'cpg_node is up \((\d+\.\d) s\)', timeout=10, start=started)
        assert float(up.group(1)) > 0.0
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=20) == 0
    finally:
        run.close()
        harness.close()


def test_the_exit_of_a_required_node_stops_the_system(tmp_path, env):
    system = write_system(tmp_path, sim_extra=['required: true'])
    run = Running(system, env)
    try:
        match, _ = run.wait_for(r'started sim_node \(pid (\d+)\)')
        run.wait_for(r'sim_node is up')
        os.kill(int(match.group(1)), signal.SIGKILL)
        assert run.proc.wait(timeout=30) == 1                               # a failure, said so
        run.wait_for(r'sim_node is required: shutting the system down', timeout=5)
        assert not any(alive(pid) for pid in run.pids())
    finally:
        run.close()


def test_sigint_to_the_supervisor_leaves_no_child_alive(tmp_path, env):
    run = Running(write_system(tmp_path), env)
    try:
        run.wait_for(r'sim_node is up')
        pids = run.pids()
        assert len(pids) == 2 and all(alive(pid) for pid in pids)
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=10) == 0
        assert not still_alive_after(pids, 10)
        run.wait_for(r'stopped cleanly', timeout=5)
        logs = tmp_path / 'logs'
        run_dir, = logs.iterdir()
        assert 'Contour-Net CPG' in (run_dir / 'cpg_node.log').read_text()   # per-run log folder
    finally:
        run.close()


def test_sigkill_to_the_supervisor_leaves_no_child_behind(tmp_path, env):
    run = Running(write_system(tmp_path), env)
    try:
        run.wait_for(r'sim_node is up')
        pids = run.pids()
        assert len(pids) == 2
        run.proc.kill()
        run.proc.wait(timeout=5)
        assert not still_alive_after(pids, 10), 'orphans left behind'
    finally:
        run.close()


# -- refusals, before anything starts --------------------------------------------------------------

@pytest.mark.parametrize('old, new, needle, message', [
    ('  name: test_system', '  name: test_system\n  colour: blue', 'colour', "system: unknown key 'colour'"),
    ('    after: [cpg_node]', '    after: [cpg_node]\n    respawns: 3', 'respawns', "node: unknown key 'respawns'"),
    ('module: sim_bridge.sim_node', 'executable: no_such_program_anywhere', 'no_such_program',
     "node 'sim_node': executable 'no_such_program_anywhere' not found"),
    ('module: sim_bridge.sim_node', 'module: sim_bridge.no_such_node', 'no_such_node',
     "node 'sim_node': no Python module 'sim_bridge.no_such_node'"),
    ('- name: sim_node', '- name: cpg_node', None, 'duplicate node name'),
    ('sim_node_3d.yaml]', 'no_such_params.yaml]', 'no_such_params', "node 'sim_node': bad params file: .*cannot read"),
    ('sim_node_3d.yaml]', 'cpg_node.yaml]\n', 'cpg_node.yaml]\n', "node 'sim_node': .* has no section for this node"),
    ('    after: [cpg_node]', '    after: [cpg_node]\n    respawn_delay: -1', 'respawn_delay',
     "node 'sim_node': respawn_delay must be a number >= 0"),
    ('      contact_timeout: 30.0', '      contact_timeout: 30.0\n    after: [sim_node]', '- name: cpg_node',
     'after forms a cycle'),
    ('nodes:', 'nodes:\n  - [not, a, mapping', '[not, a', 'not valid YAML'),
    ('    after: [cpg_node]', '    after: [cpg_node]\n    after: []', 'after: []',
     r"not valid YAML: duplicate key 'after' \(first at line \d+\)"),
])
def test_bad_system_files_are_refused_with_file_and_line(tmp_path, old, new, needle, message):
    path = write_system(tmp_path)
    text = path.read_text()
    assert old in text
    text = text.replace(old, new, 1) if needle != '- name: cpg_node' else text.replace(old, new)
    path.write_text(text)
    if needle is None:                                   # the duplicate: the second cpg_node's line
        line = [i for i, l in enumerate(text.splitlines(), 1) if '- name: cpg_node' in l][1]
    elif needle.endswith('\n'):
        line = line_of(text, 'params_files: [' + CONFIG + '/cpg_node.yaml]')
    else:
        line = line_of(text, needle)
    where = re.escape(f'{path}:{line}: ') if message != 'not valid YAML' else re.escape(f'{path}:') + r'\d+: '
    with pytest.raises(SystemFileError, match=where + message):     # the parser reports where it noticed
        load_system(path)


def test_a_bad_system_file_starts_no_process(tmp_path, env):
    path = write_system(tmp_path)
    path.write_text(path.read_text().replace('- name: sim_node', '- name: cpg_node'))
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'up', str(path)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert re.search(re.escape(str(path)) + r':\d+: duplicate node name', proc.stderr), proc.stderr
    assert 'started' not in proc.stdout and not (tmp_path / 'logs').exists()


def test_a_file_with_nodes_only_takes_the_defaults(tmp_path):
    path = tmp_path / 'minimal.yaml'
    path.write_text('nodes:\n  - name: cpg_node\n    module: contour_net.nodes.cpg_node\n')
    system = load_system(path)
    assert system.name == 'minimal' and system.ready_timeout == 30.0 and system.nodes[0].respawn is False
    assert system.nodes[0].ros_args == ['-r', '__node:=cpg_node', '-r', '__ns:=/']


def test_the_shipped_system_files_load():
    for name in ('system_3d.yaml', 'system_2d.yaml', 'system_real_antenna.yaml', 'system_dynamixel.yaml',
                 'system_dynamixel_emulated.yaml', 'system_pair_3d.yaml'):
        system = load_system(os.path.join(CONFIG, name))
        assert system.nodes and all(node.command for node in system.nodes)
    real = load_system(os.path.join(CONFIG, 'system_real_antenna.yaml'))
    assert {n.name for n in real.nodes} == {'cpg_node', 'classifier_node'}      # no simulator
    robot = load_system(os.path.join(CONFIG, 'system_dynamixel.yaml'))
    emulated = load_system(os.path.join(CONFIG, 'system_dynamixel_emulated.yaml'))
    assert not any('sim_bridge' in ' '.join(n.command) for n in robot.nodes)      # nothing of the simulator
    assert {n.name for n in emulated.nodes} == {n.name for n in robot.nodes} | {'dynamixel_emulator'}
    driver = emulated.node('dynamixel_node')
    assert driver.parameter('port') == emulated.node('dynamixel_emulator').parameter('link')   # the driver finds the bus
    for name in ('zero_offsets', 'directions', 'ids'):                                       # and mounts it as it is
        assert driver.parameter(name) == emulated.node('dynamixel_emulator').parameter(name), name
    # on servos a touch is placed along a flexible shaft from the currents, and the model is the one
    # trained on scans sensed that way: the emulated rod's calibration is shipped, a robot's is measured
    from contour_net.hardware.contact_distance import ShaftCalibration
    assert emulated.node('dynamixel_emulator').parameter('shaft') == 'flexible'
    assert ShaftCalibration.read(emulated.node('contact_node').parameter('contact_calibration')).current_per_radian > 0
    assert robot.node('contact_node').parameter('contact_calibration') == 'contact_calibration.yaml'
    for system in (robot, emulated):
        assert system.node('classifier_node').parameter('model') == 'sensed'


def test_the_pair_systems_name_each_cpg_nodes_side_and_the_demo_couples_both_or_refuses_saying_why(tmp_path):
    from contour_net.system.demo import head_overrides
    for name in ('system_pair_3d.yaml', 'system_pair_dynamixel.yaml', 'system_pair_dynamixel_emulated.yaml'):
        system = load_system(os.path.join(CONFIG, name), overrides=head_overrides('attention', 'pass_through'))
        for side in ('left', 'right'):
            cpg = system.node(f'{side}/cpg_node')
            assert (cpg.parameter('head_side'), cpg.parameter('coordination')) == (side, 'attention'), name
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--coordination', 'territory'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'couples the two antennae of a head: add --pair' in proc.stderr
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--shafts', 'obstacles'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and '--shafts obstacles is for the two antennae of a head: add --pair' in proc.stderr


def first_contact_steps(phase, seeds, steps=400):
    """Steps to the first contact of a CPG at ``phase`` against sim_node's scene of each seed."""
    import numpy as np
    from contour_net.model.controller import ContourNetController
    from contour_net.model.params import default_params
    from sim_bridge.simulated_antenna import SimulatedAntenna
    params, firsts = default_params(3), []
    for seed in seeds:
        with SimulatedAntenna(3, 'random', seed, params.dt) as antenna:
            controller, frame = ContourNetController(params, 1, phase=phase), antenna.frame
            for step in range(1, steps + 1):
                frame = antenna.step(controller.step(np.array([frame.contact])).velocity[0])
                if frame.contact:
                    break
            firsts.append(step if frame.contact else None)
    return firsts


def test_a_cpg_the_world_did_not_place_its_object_for_is_refused():
    # sim_node's scenes are placed for a CPG at phase 0: it meets the object at once, another misses
    at_zero, other = first_contact_steps(0.0, range(8)), first_contact_steps(1.5, range(8))
    assert all(step is not None and step <= 20 for step in at_zero), at_zero
    assert sum(step is None or step > 20 for step in other) >= 5, other
    with pytest.raises(SystemFileError, match=r"'cpg_node' runs with initial_phase=1\.5, but 'sim_node' places .*"
                                              r"initial_phase=0\.0"):
        load_system(os.path.join(CONFIG, 'system_3d.yaml'), overrides={'cpg_node': {'initial_phase': 1.5}})
    with pytest.raises(SystemFileError, match=r"s1=0\.3.*'dynamixel_emulator' places .*s1=0\.5"):
        load_system(os.path.join(CONFIG, 'system_dynamixel_emulated.yaml'), overrides={'cpg_node': {'s1': 0.3}})
    with pytest.raises(SystemFileError, match=r"omega_searching=1\.5.* \(2D, Table 1\)"):
        load_system(os.path.join(CONFIG, 'system_2d.yaml'), overrides={'cpg_node': {'omega_searching': 1.5}})
    # what the free motion does not depend on may change; a system without a world is not checked
    load_system(os.path.join(CONFIG, 'system_3d.yaml'), overrides={'cpg_node': {'omega_sampling': 3.0}})
    load_system(os.path.join(CONFIG, 'system_real_antenna.yaml'), overrides={'cpg_node': {'initial_phase': 1.5}})
    # a head's scenes are placed for phase -pi: one antenna's CPG at phase 0 is refused, by its ns/name
    with pytest.raises(SystemFileError, match=r"'cpg_node' runs with initial_phase=0\.0, but 'sim_node' places .*"
                                              r"initial_phase=-3\.14159"):
        load_system(os.path.join(CONFIG, 'system_pair_3d.yaml'), overrides={'right/cpg_node': {'initial_phase': 0.0}})


def test_two_nodes_of_one_name_run_in_two_namespaces_and_are_named_by_both(tmp_path):
    pair = load_system(os.path.join(CONFIG, 'system_pair_3d.yaml'), overrides={'left/cpg_node': {'s2': 0.5},
                                                                              'cpg_node': {'contact_timeout': 9.0}})
    assert [n.key for n in pair.nodes] == ['recorder', 'classifier_node', 'left/cpg_node', 'right/cpg_node', 'sim_node']
    left, right = pair.node('left/cpg_node'), pair.node('right/cpg_node')
    assert (left.fqn, right.fqn) == ('/left/cpg_node', '/right/cpg_node')
    assert left.ros_args[:4] == ['-r', '__node:=cpg_node', '-r', '__ns:=/left']
    assert left.parameter('s2') == 0.5 and 's2' not in right.parameters               # ns/name: that node only
    assert left.parameter('contact_timeout') == right.parameter('contact_timeout') == 9.0   # the plain name: both
    assert pair.node('sim_node').after == ['left/cpg_node', 'right/cpg_node']
    text = open(os.path.join(CONFIG, 'system_pair_3d.yaml')).read().replace('namespace: /right', 'namespace: /left')
    (tmp_path / 'same.yaml').write_text(text)
    for name in ('classifier_node.yaml', 'contour_net_3d.yaml', 'cpg_node.yaml', 'sim_node_3d.yaml'):
        (tmp_path / name).write_text(open(os.path.join(CONFIG, name)).read())
    with pytest.raises(SystemFileError, match=r"same\.yaml:\d+: duplicate node name 'left/cpg_node'"):
        load_system(tmp_path / 'same.yaml')


def test_a_node_spec_tells_the_value_each_parameter_gets_as_ros_would(tmp_path):
    """-p overrides win over params files, a later file over an earlier one, a section for the
    node or /** alike; checked against the files read with yaml directly."""
    import yaml
    (tmp_path / 'a.yaml').write_text('/**:\n  ros__parameters:\n    dt: 0.01\n    contacts: 20\n')
    (tmp_path / 'b.yaml').write_text('cpg_node:\n  ros__parameters:\n    dt: 0.04\n')
    (tmp_path / 's.yaml').write_text('nodes:\n  - name: cpg_node\n    module: contour_net.nodes.cpg_node\n'
                                    '    params_files: [a.yaml, b.yaml]\n    parameters: {contacts: 7}\n')
    node = load_system(tmp_path / 's.yaml', overrides={'cpg_node': {'gamma': 2.5}}).nodes[0]
    assert node.parameter('dt') == yaml.safe_load((tmp_path / 'b.yaml').read_text())['cpg_node']['ros__parameters']['dt']
    assert node.parameter('contacts') == 7 and node.parameter('gamma') == 2.5
    assert node.parameter('mu', 'unset') == 'unset'
    assert node.ros_args[4:] == ['--params-file', str(tmp_path / 'a.yaml'), '--params-file', str(tmp_path / 'b.yaml'),
                                 '-p', 'contacts:=7', '-p', 'gamma:=2.5']


def system_whose_sim_node_never_joins(tmp_path, ready_timeout):
    """The test system with sim_node replaced by a process that runs but never joins the graph."""
    path = write_system(tmp_path)
    path.write_text(path.read_text().replace(
        '  - name: sim_node\n    module: sim_bridge.sim_node',
        f'  - name: sim_node\n    executable: {ROOT}/test/never_joins_the_graph.py\n    ready_timeout: {ready_timeout}'))
    return path


def test_a_node_that_does_not_come_up_in_time_is_an_error_naming_it(tmp_path, env):
    run = Running(system_whose_sim_node_never_joins(tmp_path, ready_timeout=2.0), env)
    try:
        assert run.proc.wait(timeout=60) == 1
        run.wait_for(r'ERROR: sim_node did not appear in the ROS graph within 2 s', timeout=5)
        assert not any(alive(pid) for pid in run.pids())
    finally:
        run.close()


def test_a_node_still_starting_when_the_system_stops_is_no_failure(tmp_path, env):
    """Ctrl-C can land while a node is still starting (in Python's start-up a KeyboardInterrupt
    traceback and exit 1); that node stopped before it came up, and the stop is still clean."""
    run = Running(system_whose_sim_node_never_joins(tmp_path, ready_timeout=60.0), env)
    try:
        run.wait_for(r'started sim_node')
        time.sleep(0.5)
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=30) == 0
        run.wait_for(r'sim_node \(pid \d+\) stopped before it came up: (code 1|signal SIGINT)', timeout=5)
        run.wait_for(r'stopped cleanly', timeout=5)
        assert not any(alive(pid) for pid in run.pids())
    finally:
        run.close()


# the paper's demo itself: test_determinism.py, which runs it three times and checks what it prints
@pytest.mark.parametrize('variant', ['search_recovery', 'pair'])
def test_the_demo_recognises_its_object_and_exits_cleanly(tmp_path, env, variant):
    # the head as a real one: its shafts stop each other, and both CPGs tell the partner's from the object
    flags = {'search_recovery': ['--recover'], 'pair': ['--pair', '--shafts', 'obstacles']}[variant]
    proc = subprocess.run([sys.executable, '-m', 'contour_net', 'demo', '--seed', '7', '--out-dir', str(tmp_path)]
                          + flags, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    recover = variant == 'search_recovery'
    assert ('cpg_node with search_recovery, classifier model search_recovery' in proc.stdout) == recover
    truth = re.search(r'true object:\s+(\w+)', proc.stdout).group(1)
    label = re.search(r'recognised:\s+(\w+), confidence ([\d.]+)', proc.stdout)
    assert truth in ('soccer_ball', 'cube', 'tetrahedron')
    assert label.group(1) == truth and 0.5 < float(label.group(2)) <= 1.0
    decided = re.search(r'the classifier decided at contact (\d+) \((early, )?of 35, ([\d.]+) s of sim time\)', proc.stdout)
    assert decided and 10 <= int(decided.group(1)) <= 35         # early decisions from the 10th contact on
    if variant == 'pair':                                          # both antennae gave contacts, and they add up
        given = re.search(r'per antenna:\s+left (\d+), right (\d+) contacts in the decision', proc.stdout)
        assert given and min(map(int, given.groups())) >= 1
        assert int(given.group(1)) + int(given.group(2)) == int(decided.group(1))
        assert '[left/cpg_node]' in proc.stdout and '[right/cpg_node]' in proc.stdout
        assert '(independent; shafts obstacles)' in proc.stdout
        told = re.findall(r'\[(left|right)/cpg_node\].*?(\d+) contacts told the partner', proc.stdout)
        met = re.search(r'\[sim_node\].*?(\d+) partner contacts', proc.stdout)
        assert met and int(met.group(1)) > 0 and sorted(side for side, _ in told) == ['left', 'right']
        assert all(int(count) >= int(met.group(1)) for _, count in told)     # each felt every meeting
    png = tmp_path / ('demo_pair_trace.png' if variant == 'pair' else 'demo_trace.png')
    assert png.stat().st_size > 10_000
    assert 'stopped cleanly' in proc.stdout


def test_respawn_backs_off_and_gives_up_after_max_respawns(tmp_path, env):
    system = write_system(tmp_path, cpg_extra=['respawn: true', 'respawn_delay: 0.3', 'max_respawns: 2'])
    run = Running(system, env)
    try:
        start = 0
        for delay, count in ((0.3, 1), (0.6, 2)):
            match, start = run.wait_for(r'started cpg_node \(pid (\d+)\)', start=start)
            os.kill(int(match.group(1)), signal.SIGKILL)
            _, start = run.wait_for(rf'respawning cpg_node in {delay:g} s \({count} of 2\)', timeout=10, start=start)
        match, start = run.wait_for(r'started cpg_node \(pid (\d+)\) \(respawn 2\)', start=start)
        os.kill(int(match.group(1)), signal.SIGKILL)
        run.wait_for(r'ERROR: cpg_node exited 3 times; giving up \(max_respawns 2\)', timeout=10, start=start)
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=20) == 1                 # giving up is a failure
        assert not still_alive_after(run.pids(), 10)
    finally:
        run.close()


# -- composition -------------------------------------------------------------------------------------

def composed_system(tmp_path, extra_node: str):
    """cpg_node and another node in one process (``process: group``), the test folder importable."""
    path = tmp_path / 'composed.yaml'
    path.write_text(textwrap.dedent(f"""\
        system:
          name: composed_test
          log_dir: {tmp_path}/logs
          environment: {{PYTHONPATH: {os.path.join(ROOT, 'test')}}}
        nodes:
          - name: cpg_node
            module: contour_net.nodes.cpg_node
            params_files: [{CONFIG}/contour_net_3d.yaml, {CONFIG}/cpg_node.yaml]
            parameters: {{contact_timeout: 30.0}}
            remappings: {{antenna/joint_commands: /elsewhere/joint_commands}}
            process: group
        """) + textwrap.indent(textwrap.dedent(extra_node), '  '))
    return path


def test_a_composed_node_that_raises_takes_its_process_down_and_is_named(tmp_path, env):
    """Both nodes of the group report up on their own, log under their own names, keep their own
    parameters and remappings; then one's callback raises: the process exits 1 and the
    supervisor says which node it was."""
    trigger = tmp_path / 'raise_now'
    system = composed_system(tmp_path, f"""\
        - name: raises_in_a_callback
          module: raises_in_a_callback
          parameters: {{trigger: {trigger}}}
          after: [cpg_node]
          process: group
        """)
    run = Running(system, {**env, 'PYTHONPATH': os.path.join(ROOT, 'test')})
    try:
        run.wait_for(r'started process group \(cpg_node, raises_in_a_callback\) \(pid \d+\)')
        run.wait_for(r'^\[supervisor\] cpg_node is up')
        run.wait_for(r'^\[supervisor\] raises_in_a_callback is up')
        run.wait_for(r'^\[cpg_node\] .*Contour-Net CPG')                  # its own line, under its own name
        trigger.touch()                                                     # now its timer raises
        match, _ = run.wait_for(r'process group \(cpg_node, raises_in_a_callback\) \(pid \d+\) exited with code 1: '
                                r'raises_in_a_callback: ZeroDivisionError: division by zero')
        assert run.proc.wait(timeout=30) == 1
        out = run.text(timeout=10)
        assert re.search(r'^\[raises_in_a_callback\] .*about to divide by zero', out, re.M), out
        assert 'every node has exited' in out
        logs = next((tmp_path / 'logs').iterdir())
        assert 'Contour-Net CPG' in (logs / 'cpg_node.log').read_text()
        assert 'about to divide by zero' in (logs / 'raises_in_a_callback.log').read_text()
        assert 'Traceback' in (logs / 'group.log').read_text()              # what no node claims: the group's
        group = json.loads((logs / 'group.process.json').read_text())
        cpg = next(n for n in group['nodes'] if n['key'] == 'cpg_node')
        assert 'antenna/joint_commands:=/elsewhere/joint_commands' in cpg['ros_args']
        assert not any(alive(pid) for pid in run.pids())
    finally:
        run.close()


def test_a_composed_system_stops_cleanly_on_sigint(tmp_path, env):
    system = composed_system(tmp_path, """\
        - name: sim_node
          module: sim_bridge.sim_node
          params_files: [{config}/sim_node_3d.yaml]
          parameters: {{seed: 3, wait_for_subscribers: [antenna/contact@cpg_node]}}
          remappings: {{antenna/joint_commands: /elsewhere/joint_commands}}
          after: [cpg_node]
          process: group
        """.format(config=CONFIG))
    run = Running(system, env)
    try:
        run.wait_for(r'^\[sim_node\] .*stepping from frame 0')
        run.wait_for(r'^\[cpg_node\] .*Contour-Net CPG')
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=30) == 0
        out = run.text(timeout=10)
        assert re.search(r'^\[sim_node\] .*stopped after \d+ steps', out, re.M), out
        assert re.search(r'process group \(cpg_node, sim_node\) \(pid \d+\) stopped: code 0', out), out
        assert 'stopped cleanly' in out
    finally:
        run.close()


@pytest.mark.parametrize('extra, message', [
    ('- name: odd\n  executable: {root}/test/never_joins_the_graph.py\n  process: group\n',
     "node 'odd': process 'group' needs a module that names a COMPONENT"),
    ('- name: other\n  module: contour_net.nodes.marker_node\n  environment: {{X: \'1\'}}\n  process: group\n',
     "node 'other': its environment differs from 'cpg_node'"),
    ('- name: group\n  module: contour_net.nodes.marker_node\n',
     "process 'group' has the name of a node outside it"),
    ('- name: watcher\n  module: contour_net.nodes.marker_node\n  after: [cpg_node]\n'
     '- name: late\n  module: contour_net.nodes.marker_node\n  after: [watcher]\n  process: group\n',
     'after between processes forms a cycle'),
])
def test_a_process_group_that_cannot_run_as_one_is_refused_with_the_reason(tmp_path, extra, message):
    with pytest.raises(SystemFileError, match=message):
        load_system(composed_system(tmp_path, extra.format(root=ROOT)))


def test_up_compose_puts_every_composable_node_in_one_process_and_leaves_the_rest():
    system = load_system(os.path.join(CONFIG, 'system_3d.yaml'), compose=True)
    assert [(name, [n.key for n in nodes]) for name, nodes in system.processes()] == \
        [('contour_net_3d', ['recorder', 'classifier_node', 'cpg_node', 'sim_node'])]
    assert [name for name, _ in load_system(os.path.join(CONFIG, 'system_3d.yaml')).processes()] == \
        ['recorder', 'classifier_node', 'cpg_node', 'sim_node']


def test_a_killed_composed_process_is_respawned_and_its_nodes_come_up_again(tmp_path, env):
    """The group respawns as the first of its nodes that respawns says; each node is up again only
    as a new instance (the killed one lingers in the graph under its name)."""
    system = composed_system(tmp_path, """\
        - name: marker_node
          module: contour_net.nodes.marker_node
          process: group
        """)
    system.write_text(system.read_text().replace('    process: group\n', '    process: group\n    respawn: true\n'
                                                 '    respawn_delay: 0.5\n', 1))
    run = Running(system, env)
    try:
        match, _ = run.wait_for(r'started process group \(cpg_node, marker_node\) \(pid (\d+)\)$')
        run.wait_for(r'^\[supervisor\] marker_node is up')
        run.wait_for(r'^\[supervisor\] cpg_node is up')
        os.kill(int(match.group(1)), signal.SIGKILL)
        run.wait_for(r'respawning process group \(cpg_node, marker_node\) in 0\.5 s \(1 of 3\)')
        _, again = run.wait_for(r'started process group \(cpg_node, marker_node\) \(pid \d+\) \(respawn 1\)')
        run.wait_for(r'^\[supervisor\] cpg_node is up', start=again)
        run.wait_for(r'^\[supervisor\] marker_node is up', start=again)
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=30) == 0
        assert 'stopped cleanly' in run.text(timeout=10)
        assert not any(alive(pid) for pid in run.pids())
    finally:
        run.close()
