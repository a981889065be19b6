"""sim_node: a simulated antenna with the topics of a hardware driver (msg_docs/README.md).

Subscribes ``antenna/joint_commands`` (sensor_msgs/JointState, velocity), steps a
``SimulatedAntenna`` (PyBullet, 2D or 3D scene of the paper) and publishes per step, stamped
with the sim time k * dt, in this order: ``/clock``, ``antenna/joint_states``, on contact
steps ``antenna/contact_point``, ``antenna/contact_distance`` (3D) and
``antenna/contact_normal``, and last ``antenna/contact``. Every reading's header.frame_id is this
node's instance tag, so a node beside a stray publisher on these topics takes only ours.

Both modes publish step 0 once every entry of ``wait_for_subscribers`` is heard (``topic``: any
subscriber; ``topic@node``: that node, with every subscriber the graph lists matched) and, in
lockstep, once a publisher of joint commands is matched.
Modes: ``lockstep`` then takes exactly one command per step (step k+1 waits for the command of step
k): the command stamped with the awaited frame's stamp, from the commander that answered first (its
instance tag in frame_id; a respawned one of the same name takes over once the old one is silent).
Commands for other frames (late, repeated, a bag playing commands) and from other commanders are
dropped and counted, and a second commander is named in a warning. It runs as fast as the nodes answer (a new contact subscriber that gets no answer for
``lockstep_timeout``, such as a respawned cpg_node, is sent the frame again); ``realtime`` steps on a wall timer at dt with the
latest command, or zero velocity when there is none younger than ``command_timeout``.
A command with NaN/inf, the wrong length or the wrong joint names is dropped with a
throttled warning and never moves the antenna.

``head: pair`` (3D, beyond the paper) simulates a head of two antennae against one object
(sim_bridge.simulated_head): each antenna has the topics above under its side's namespace
(``left/antenna/...``, ``right/antenna/...``), its joints are ``left_<name>`` and ``right_<name>``,
its commander is the one node in that namespace, and lock-step takes one command per antenna per
frame: step k+1 waits for both antennae's commands of step k. Contact points are in the head frame.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import os
import time

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, Range
from visualization_msgs.msg import Marker

from contour_net.model.actuation import command_velocity
from contour_net.nodes.settings import SIM_NODE_SETTINGS, defaults
from contour_net.nodes.markers import mesh_marker, outline_marker
from contour_net.nodes.node_shell import (CLOCK_QOS, CONTROL_QOS, FLUSH_S, LATCHED_QOS, OneSource, contact_message,
                                          declare, flush_publishers, instance_tag, refuse_or_accept, run, say_on_exit, split_wait_entry,
                                          stamp_to_ns, waiting_for, component_of)
from contour_net.model.pair import side_joint_names, side_node, topic_prefix
from contour_net.model.params import ParameterError

from sim_bridge.simulated_antenna import SimulatedAntenna
from sim_bridge.simulated_head import SimulatedHead

WARN_EVERY_S = 2.0
FIRST_FRAME_RESEND_S = 0.5


class AntennaPort:
    """One antenna's topics on sim_node: its publishers under ``prefix`` ('' for the single antenna,
    'left/' or 'right/' on a head), its joint names, the node its commands are taken from, and, in
    lock-step, the command it has sent for the awaited frame."""

    def __init__(self, node: Node, prefix: str, joint_names: list, commander: str):
        self.prefix, self.joint_names = prefix, list(joint_names)
        qos = CONTROL_QOS
        self.joint_pub = node.create_publisher(JointState, prefix + 'antenna/joint_states', qos)
        self.point_pub = node.create_publisher(PointStamped, prefix + 'antenna/contact_point', qos)
        self.distance_pub = node.create_publisher(Range, prefix + 'antenna/contact_distance', qos)
        self.normal_pub = node.create_publisher(Vector3Stamped, prefix + 'antenna/contact_normal', qos)
        self.contact_pub = node.create_publisher(
            Range, prefix + 'antenna/contact', qos,
            event_callbacks=PublisherEventCallbacks(matched=node._on_contact_matched))
        self.publishers = {prefix + 'antenna/joint_states': self.joint_pub,
                           prefix + 'antenna/contact_point': self.point_pub,
                           prefix + 'antenna/contact_distance': self.distance_pub,
                           prefix + 'antenna/contact_normal': self.normal_pub,
                           prefix + 'antenna/contact': self.contact_pub}
        self.commander = OneSource(f'{prefix}joint commands', commander)
        self.command_sub = node.create_subscription(JointState, prefix + 'antenna/joint_commands',
                                                    lambda msg: node._on_command(self, msg), qos)
        self.pending = None          # lockstep: the velocity taken for the awaited frame
        self.candidate = None        # lockstep: (tag, velocity) a same-named new commander sent for the awaited frame
        self.latest = None           # realtime: (velocity, monotonic time received)


class SimNode(Node):
    NODE_NAME = 'sim_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        self.settings = declare(self, SIM_NODE_SETTINGS, defaults(SIM_NODE_SETTINGS))
        specs = {s.name: s for s in SIM_NODE_SETTINGS}
        self.add_on_set_parameters_callback(refuse_or_accept(specs))      # the fixed ones are read_only
        self.add_post_set_parameters_callback(self._apply_changes)
        s = self.settings
        seed = s['seed'] if s['seed'] >= 0 else int.from_bytes(os.urandom(4), 'little') >> 1
        pair = s['head'] == 'pair'
        if pair and s['dims'] != 3:
            raise ParameterError('head', f'a head of two antennae is simulated in 3D only, not with dims {s["dims"]}')
        try:
            self.antenna = SimulatedHead(s['shape'], seed, s['dt'], shafts=s['shafts']) if pair else \
                SimulatedAntenna(s['dims'], s['shape'], seed, s['dt'])
        except ValueError as exc:
            raise ParameterError('shape', str(exc)) from None
        self.seed = seed

        self.clock_pub = self.create_publisher(ClockMsg, '/clock', CLOCK_QOS)
        self.tag = instance_tag(self)
        self.new_listener = False         # a contact subscriber matched since the current frame went out
        self.ports = []
        for side in self.antenna.sides:
            self.ports.append(AntennaPort(self, topic_prefix(side), side_joint_names(side, s['joint_names']),
                                          side_node(side, s['commander'])))
        publishers = {topic: pub for port in self.ports for topic, pub in port.publishers.items()}
        waits = [(entry, *split_wait_entry(entry)) for entry in s['wait_for_subscribers']]
        unknown = [topic for _, topic, _ in waits if topic not in publishers]
        if unknown:
            raise ParameterError('wait_for_subscribers', f'{unknown} are not topics of sim_node; '
                                 f'known: {", ".join(publishers)}')
        self.waited_for = [(entry, publishers[topic], node) for entry, topic, node in waits]
        self.object_pub = self.create_publisher(Marker, 'antenna/object_marker', LATCHED_QOS)
        self.object_pub.publish(self._object_marker())      # latched: viewers and marker_node get it later

        self.awaiting_command = False     # lockstep: the current frame is out, its commands are not all in
        self.frame_sent_s = None
        self.dropped_commands = 0         # not a usable velocity
        self.commands_received = 0
        self.awaited_ns = None            # lockstep: the stamp of the frame whose commands are awaited
        self.other_frames = 0             # lockstep: commands stamped for another frame than the awaited one
        self.finished = False
        self.started = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.start_timer = self.create_timer(0.02, self._start_when_subscribed, clock=steady)
        if s['mode'] == 'lockstep':
            self.create_timer(0.25, self._check_stall, clock=steady)
        scene = self.antenna.scene
        where = (f'position {np.round(scene.position, 2).tolist()}' if s['dims'] == 3
                 else f'rotation {np.degrees(scene.rotation):.0f} deg')
        head = ', a head of two antennae (left/, right/)' if pair else ''
        self.get_logger().info(f'{s["dims"]}D scene: {self.antenna.shape}, scale {scene.scale:.3f}, {where}, '
                               f'seed {seed}{head}; {s["mode"]} at dt={s["dt"]:g} s')

    @property
    def commander(self) -> OneSource:
        """The single antenna's commander (a head has one per port: ``ports[i].commander``)."""
        return self.ports[0].commander

    def _object_marker(self) -> Marker:
        scene, stamp, frame = self.antenna.scene, Time().to_msg(), self.settings['frame_id']
        if self.settings['dims'] == 3:
            vertices, triangles = scene.mesh()
            return mesh_marker(vertices, triangles, frame, stamp)
        return outline_marker(scene.contour.points, 0.01, frame, stamp)

    # -- parameters ---------------------------------------------------------------------------
    def _apply_changes(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name in self.settings:
                self.settings[parameter.name] = parameter.value

    # -- stepping -----------------------------------------------------------------------------
    def _start_when_subscribed(self) -> None:
        # A flag, not only destroy_timer: an executor may still hold a queued tick of this timer.
        # In lock-step a commander must be matched too: a recorder alone can satisfy the topic
        # counts, and the CPG's first command would then find no reader here.
        commander = self.settings['mode'] != 'lockstep' or all(port.command_sub.get_publisher_count() > 0
                                                                for port in self.ports)
        if not self.started and commander and not waiting_for(self, self.waited_for):
            self.started = True
            self.start_timer.cancel()
            self.get_logger().info(f'every listener is in: stepping from frame 0 ({self.settings["mode"]})')
            self._publish_frame()
            if self.settings['mode'] == 'realtime':
                self.create_timer(self.settings['dt'], self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_command(self, port: AntennaPort, msg: JointState) -> None:
        try:
            velocity = command_velocity(msg.name, msg.velocity, port.joint_names)
        except ValueError as exc:
            self.dropped_commands += 1
            self.get_logger().warning(f'dropped a {port.prefix}joint command: {exc} ({self.dropped_commands} so far)',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self.commands_received += 1
        lockstep = self.settings['mode'] == 'lockstep'
        if lockstep and not (self.awaiting_command and port.pending is None
                             and stamp_to_ns(msg.header.stamp) == self.awaited_ns):
            self.other_frames += 1
            return
        tag = msg.header.frame_id
        taken, line = port.commander.accepts(tag)
        if line:
            self.get_logger().warning(line + self._commanders(port))
        if not taken:
            if lockstep:
                port.candidate = (tag, velocity)
            return
        if lockstep:
            port.pending = velocity
            self._step_when_all_in()
        else:
            port.latest = (velocity, time.monotonic())

    def _step_when_all_in(self) -> None:
        """Lock-step: the frame's step once every antenna's command for it is in."""
        if all(port.pending is not None for port in self.ports):
            self._advance(np.array([port.pending for port in self.ports]))

    def _commanders(self, port: AntennaPort) -> str:
        publishers = self.get_publishers_info_by_topic(port.command_sub.topic_name)
        names = sorted(info.node_namespace.rstrip('/') + '/' + info.node_name for info in publishers)
        return f'; publishers of {port.command_sub.topic_name}: {", ".join(names)}'

    def _on_tick(self) -> None:
        velocities = np.zeros((len(self.ports), 2))
        for row, port in enumerate(self.ports):
            if port.latest is not None:
                command, received = port.latest
                if time.monotonic() - received <= self.settings['command_timeout']:
                    velocities[row] = command
        self._advance(velocities)

    def _advance(self, velocities: np.ndarray) -> None:
        """One step with each antenna's velocity ((ports, 2)), then the new frame out."""
        if self.finished:
            return
        max_steps = self.settings['max_steps']
        if max_steps and self.antenna.step_count >= max_steps:
            self.finished = True
            self.awaiting_command = False
            self.get_logger().info(f'max_steps {max_steps} reached; holding still')
            return
        self.antenna.step_all(velocities)
        for port in self.ports:
            port.pending = port.candidate = None
        self._publish_frame()

    def _publish_frame(self) -> None:
        """The frame's messages, per antenna those cpg_node answers first: its joint state (the
        stamp a command answers), the surface normal it may wait for, then the contact that makes
        it step; the clock and the classifier's readings after, off the lock-step's critical path."""
        frames = self.antenna.frames
        stamp = Time(nanoseconds=self.antenna.stamp_ns(frames[0].step)).to_msg()
        tag = self.tag                    # every reading says who sent it: msg_docs/README.md, "Who sent it"
        for port, frame in zip(self.ports, frames):
            joints = JointState(name=port.joint_names, position=frame.joints.tolist(),
                                velocity=frame.velocity.tolist())
            joints.header.stamp, joints.header.frame_id = stamp, tag
            port.joint_pub.publish(joints)
            if frame.contact and np.all(np.isfinite(frame.normal)):
                normal = Vector3Stamped()
                normal.header.stamp, normal.header.frame_id = stamp, tag
                normal.vector.x, normal.vector.y = float(frame.normal[0]), float(frame.normal[1])
                port.normal_pub.publish(normal)
            port.contact_pub.publish(contact_message(frame.contact, stamp, tag))
        self.clock_pub.publish(ClockMsg(clock=stamp))
        for port, frame in zip(self.ports, frames):
            if not (frame.contact and np.all(np.isfinite(frame.point))):
                continue                  # no contact, or the partner's shaft (no point): no reading
            point = PointStamped()
            point.header.stamp, point.header.frame_id = stamp, tag
            point.point.x, point.point.y, point.point.z = (float(v) for v in frame.point)
            port.point_pub.publish(point)
            if self.antenna.dims == 3:
                distance = Range(radiation_type=Range.INFRARED, field_of_view=0.0, min_range=0.0,
                                 max_range=float(self._antenna_length), range=frame.distance)
                distance.header.stamp, distance.header.frame_id = stamp, tag
                port.distance_pub.publish(distance)
        self.awaiting_command = self.settings['mode'] == 'lockstep'
        self.awaited_ns = self.antenna.stamp_ns(frames[0].step)
        self.frame_sent_s = time.monotonic()
        self.new_listener = False

    @property
    def _antenna_length(self) -> float:
        world = self.antenna.world
        return world.length if hasattr(world, 'length') else world.antenna.length

    def _on_contact_matched(self, status) -> None:
        if status.current_count_change > 0:
            self.new_listener = True

    def _check_stall(self) -> None:
        if not (self.awaiting_command and self.frame_sent_s is not None):
            return
        waited = time.monotonic() - self.frame_sent_s
        for port in self.ports:
            if port.pending is None and port.candidate is not None:
                # a new instance of the commander's name answered this frame; the bound one may be gone
                tag, velocity = port.candidate
                line = port.commander.take_over(tag)
                if line:
                    self.get_logger().warning(line)
                    port.pending, port.candidate = velocity, None
        if all(port.pending is not None for port in self.ports):
            self._step_when_all_in()
            return
        # Step 0 can go out while a subscriber's match is still under way (a recorder's
        # subscription can complete the counts first), and a respawned cpg_node never saw the
        # frame out: both are sent it again sooner than a frame whose command is merely late.
        # Sending a frame again is safe: cpg_node answers each frame (stamp) once.
        first = self.antenna.step_count == 0 and not self.commands_received
        quick = first or self.new_listener
        limit = min(FIRST_FRAME_RESEND_S, self.settings['lockstep_timeout']) if quick else self.settings['lockstep_timeout']
        if waited > limit:
            why = ('a subscriber matched after it went out' if self.new_listener
                   else 'no command came for it; is cpg_node running?')
            line = f'lockstep: sending step {self.antenna.step_count} again ({why}; {waited:.1f} s without a command)'
            if first:
                self.get_logger().info(line)
            elif quick:
                self.get_logger().warning(line)
            else:              # rclpy wants one call site per throttle setting
                self.get_logger().warning(line, throttle_duration_sec=max(WARN_EVERY_S, self.settings['lockstep_timeout']))
            self._publish_frame()

    def destroy_node(self):
        counts = [f'{self.commands_received} commands received']
        if self.other_frames:
            counts.append(f'{self.other_frames} for another frame than the awaited one dropped')
        counts += [port.commander.summary() for port in self.ports if port.commander.refused]
        if self.settings['head'] == 'pair' and self.settings['shafts'] == 'obstacles':
            counts.append(f'{self.antenna.partner_contacts} partner contacts (the shafts stopped each other)')
        late = flush_publishers(self)
        if late:
            counts.append(f'not every reader had {", ".join(late)} within {FLUSH_S:g} s')
        say_on_exit(self, f'stopped after {self.antenna.step_count} steps; {"; ".join(counts)}')
        self.antenna.close()
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(SimNode)


def main(args=None) -> int:
    return run(SimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
