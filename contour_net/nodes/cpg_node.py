"""cpg_node: the Contour-Net controller (contour_net.model.controller) on ROS topics.

Subscribes ``antenna/contact`` (sensor_msgs/Range, -inf touching, one per control step) and, for the
surface-normal variant, ``antenna/contact_normal``; publishes ``antenna/joint_commands``
(sensor_msgs/JointState, velocity field) and, at each contact event, the oscillator's
(x', y') on ``antenna/oscillator_event`` for the classifier. msg_docs/README.md has the
contract; this file only moves messages in and out of ``ContourNetController.step``.

Each command and event answers one frame: its header stamp is the stamp of the joint state
the contact message came with (``antenna/joint_states``, published before it), its frame_id
this node's instance tag, so a lock-step sim_node takes only the command for the step it
awaits, from this node (msg_docs/README.md, "Lock-step"). A contact whose frame was answered
already (a frame sent again) is not stepped twice. Without a joint-state publisher (a bare
contact source) commands carry the node's clock. Each topic's readings are taken from one sender
instance (the tag in their frame_id); a stray publisher's beside it are refused and counted.

On a head (``head_side`` left or right, the node in that antenna's namespace) the coupled modes
of contour_net.model.pair (``coordination``) go over a topic: each step the node says its joints,
its command and its latest touch on ``antenna/coordination`` and hears its partner's on
``/<other side>/antenna/coordination``; a frame is stepped once the partner's state of the frame
before is in (``AntennaCoupling``: what the offline pair does), or after ``partner_timeout``
uncoupled. msg_docs/README.md, "A head of two antennae".

Safety for hardware: no contact message for ``contact_timeout`` -> one zero-velocity command
and a warning, until messages resume; every command is clamped to ``max_joint_velocity`` and
checked finite; a normal with NaN/inf is dropped with a throttled warning.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import math
import time

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64MultiArray

from contour_net.model.actuation import SearchAnchor
from contour_net.model.controller import ContourNetController
from contour_net.model.pair import PAIR_PARAMS, SIDES, AntennaCoupling, PairParams, PartnerStates
from contour_net.nodes.settings import CPG_NODE_SETTINGS, defaults
from contour_net.model.params import CONTOUR_NET_PARAMS, ContourNetParams, ParameterError, default_params
from contour_net.nodes.node_shell import (CONTROL_QOS, FLUSH_S, ReadingSources, cdr_frame_id, cdr_stamp_ns, declare,
                                          flush_publishers, instance_tag, is_touching, ns_to_stamp, refuse_or_accept,
                                          run, say_on_exit, split_wait_entry, stamp_to_ns, tag_node, waiting_for,
                                          component_of)

OSCILLATOR_NAMES = ['hopf_x', 'hopf_y']
# antenna/coordination: the antenna's two joints, then its latest touch (head frame) as three named values
TOUCH_NAMES = ['touch_x', 'touch_y', 'touch_z']
PARTNER_FRAMES_KEPT = 8          # the partner's latest states, by frame stamp
WARN_EVERY_S = 2.0


class CpgNode(Node):
    NODE_NAME = 'cpg_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        model = declare(self, CONTOUR_NET_PARAMS, default_params(3).as_dict())
        self.params = ContourNetParams(**model)
        self.settings = declare(self, CPG_NODE_SETTINGS, defaults(CPG_NODE_SETTINGS))
        self.controller = ContourNetController(self.params, 1, phase=self.settings['initial_phase'])
        # a single antenna, or one of a head: independent unless told to couple with its partner
        self.pair = PairParams(**{spec.name: self.settings[spec.name] for spec in PAIR_PARAMS})
        self.coupled = self.pair.hears_partner      # coupled with it, or telling its shaft's touches
        gain = self.settings['search_anchor']
        if gain > 0 and self.settings['step_mode'] != 'contact':
            raise ParameterError('search_anchor', 'anchors a search stepped by the frames (step_mode: contact): a '
                                 'timer\'s steps are not the frames whose joints it compares')
        self.anchor = SearchAnchor(gain, self.params.dt) if gain > 0 else None
        self.blocked = False             # the frame stepped was a contact of any kind (the partner's shaft too)
        self.needs_joints = self.coupled or self.anchor is not None
        if self.coupled and self.settings['head_side'] == 'none':
            name, what = (('coordination', f'{self.pair.coordination} couples the two antennae of a head')
                          if self.pair.coordination != 'independent' else
                          ('shafts', 'obstacles tells the partner\'s shaft from the object'))
            raise ParameterError(name, f'{what}: set head_side (left or right) to say which antenna this one is')
        specs = {s.name: s for s in CONTOUR_NET_PARAMS + CPG_NODE_SETTINGS}
        self.add_on_set_parameters_callback(refuse_or_accept(specs, self._check_changes))
        self.add_post_set_parameters_callback(self._apply_changes)

        if self.settings['command_interface'] == 'ros2_control':
            self.command_pub = self.create_publisher(Float64MultiArray, self.settings['command_topic'], CONTROL_QOS)
        else:
            self.command_pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.event_pub = self.create_publisher(JointState, 'antenna/oscillator_event', CONTROL_QOS)
        self.tag = instance_tag(self)
        self.readings = ReadingSources(self)
        # 'antenna/joint_commands' names the commands whichever the interface (the default waits for it)
        outputs = {'antenna/joint_commands': self.command_pub, self.settings['command_topic']: self.command_pub,
                   'antenna/oscillator_event': self.event_pub}
        waits = [(entry, *split_wait_entry(entry)) for entry in self.settings['wait_for_subscribers']]
        if self.coupled:                 # its partner's state is subscribed first: taken before a contact
            self._set_up_coupling(outputs, waits)
        unknown = [topic for _, topic, _ in waits if topic not in outputs]
        if unknown:
            raise ParameterError('wait_for_subscribers', f'{unknown} are not topics cpg_node publishes; '
                                 f'known: {", ".join(outputs)}')
        # The joint state and normal subscriptions come (after the partner's) before the contact's: when
        # several are ready, the executor takes them first, so a contact finds its frame's stamp, normal
        # and partner state already in. Raw: only the stamp is read (and, coupled, the joints).
        self.joint_sub = self.create_subscription(JointState, 'antenna/joint_states', self._on_joint_state,
                                                  CONTROL_QOS, raw=True)
        self.create_subscription(Vector3Stamped, 'antenna/contact_normal', self._on_normal, CONTROL_QOS)
        self.create_subscription(Range, 'antenna/contact', self._on_contact_message, CONTROL_QOS)
        self.waited_for = [(entry, outputs[topic], node) for entry, topic, node in waits]
        self.frame_ns = None             # stamp of the latest joint state: the frame a contact belongs to
        self.answered_ns = None          # the frame the last step answered
        self.step_ns = None              # the frame the step under way answers (a pending one's too)
        self.repeated_frames = 0         # contacts of a frame answered already (sent again), not stepped
        # a contact that came before its frame's joint state, held for it: the first frame's (a new
        # subscription) until it comes, a later one's (two paths: a driver's and contact_node's) half a period
        self.early_contact = None
        self.early_timer = None          # the later frames' wait
        self.early_contacts = 0          # later frames' contacts stepped so
        self.held_contact = None         # the first contact message, held until the outputs are matched
        self.hold_timer = None
        self.normal = None               # (2,) latest usable normal of the current contact
        self.latest_contact = False      # timer mode: the contact flag the next tick uses
        self.pending_event = False       # a rising edge waiting for its normal
        self.normal_timer = None
        self.last_contact_s = None       # steady-clock time of the last contact message
        self.stopped = False             # the watchdog has zeroed the command
        self.dropped_normals = 0
        self.commands_sent = 0
        self.frame_joints = np.full(2, np.nan)   # coupled: the joints of the frame stepped (its joint state)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(min(0.05, self.settings['contact_timeout'] / 4), self._watchdog, clock=steady)
        if self.settings['step_mode'] == 'timer':
            self.create_timer(self.params.dt, self._on_tick)
        self.get_logger().info(
            f'Contour-Net CPG: {self.settings["step_mode"]} stepping at dt={self.params.dt:g} s, '
            f'{self.params.forward_rule}, '
            f'joints {self.settings["joint_names"]}'
            + (f', {self.pair.coordination} with {self.partner_topic}' if self.coupled else ''))

    def _set_up_coupling(self, outputs: dict, waits: list) -> None:
        """The coordination topics of a head's antenna, and a wait for the partner to listen."""
        side = SIDES.index(self.settings['head_side'])
        self.coupling = AntennaCoupling(self.pair, [side], self.params.dt)
        self.coordination_pub = self.create_publisher(JointState, 'antenna/coordination', CONTROL_QOS)
        outputs['antenna/coordination'] = self.coordination_pub
        partner_ns = f'/{SIDES[1 - side]}'
        self.partner_topic = f'{partner_ns}/antenna/coordination'
        self.partner_node = f'{partner_ns}/{self.get_name()}'      # this node's name in the other side's namespace
        waits.append((f'antenna/coordination@{self.partner_node}', 'antenna/coordination', self.partner_node))
        self.partner_said = {}           # frame stamp -> PartnerStates (one row) the partner said for it
        self.partner_silent = False      # it let a step wait partner_timeout: steps go on uncoupled till it speaks
        self.partner_held = None         # a contact held until the partner's state of the frame before is in
        self.partner_timer = None
        self.previous_ns = None          # the frame answered before the one under way
        self.prepared_ns = None          # the frame the coupling has prepared (AntennaCoupling.prepare)
        self.prepared_heard = False      # ... with a state of the partner's
        self.ahead = None                # the next frame's work done ahead: joints expected, partner stamp used
        self.ahead_taken = 0
        self.touch = np.full(3, np.nan)  # this antenna's latest touch (head frame)
        self.points = {}                 # frame stamp -> this antenna's contact point of that frame
        self.saying = None               # (stamp, joints, velocity) of an event frame waiting for its point
        self.say_timer = None
        self.partner_waits = self.uncoupled_steps = self.refused_partner = self.dropped_partner = 0
        self.own_said = None             # what this antenna said of the frame before (shafts: obstacles)
        self.partner_touches = 0         # contacts told the partner's shaft (shafts: obstacles)
        self.create_subscription(JointState, self.partner_topic, self._on_partner, CONTROL_QOS)
        self.create_subscription(PointStamped, 'antenna/contact_point', self._on_point, CONTROL_QOS)

    # -- parameters ---------------------------------------------------------------------------
    def _check_changes(self, changes: dict) -> None:
        if 'dt' in changes and self.settings['step_mode'] == 'timer' and changes['dt'] != self.params.dt:
            raise ParameterError('dt', 'is the timer period in timer mode; restart the node to change it')
        model = {**self.params.as_dict(), **{k: v for k, v in changes.items() if k in self.params.as_dict()}}
        ContourNetParams(**model)        # the cross-parameter checks (omega * dt < 1, ...)

    def _apply_changes(self, parameters) -> None:
        model = self.params.as_dict()
        for parameter in parameters:
            if parameter.name in model:
                model[parameter.name] = parameter.value
            elif parameter.name in self.settings:
                self.settings[parameter.name] = parameter.value
        self.params = ContourNetParams(**model)
        self.controller.set_params(self.params)
        if self.coupled:
            self.coupling.dt = self.params.dt

    # -- inputs -----------------------------------------------------------------------------
    def _on_normal(self, msg: Vector3Stamped) -> None:
        if not self.readings.take('antenna/contact_normal', msg.header.frame_id):
            return
        normal = np.array([msg.vector.x, msg.vector.y])
        if not np.all(np.isfinite(normal)) or not np.isfinite(msg.vector.z) or not np.any(normal):
            self.dropped_normals += 1
            self.get_logger().warning(f'dropped a contact normal that is not finite and non-zero: '
                                      f'{normal.tolist()} ({self.dropped_normals} so far)',
                                      throttle_duration_sec=WARN_EVERY_S)
            return
        self.normal = normal
        if self.pending_event:
            self._finish_pending()

    def _on_joint_state(self, raw: bytes) -> None:
        if not self.readings.take('antenna/joint_states', cdr_frame_id(raw)):
            return
        self.frame_ns = cdr_stamp_ns(raw)
        if self.needs_joints:            # the coupling and the anchor work on the joints too: this antenna's, by name
            msg = deserialize_message(raw, JointState)
            try:
                self.frame_joints = np.array([msg.position[msg.name.index(n)] for n in self.settings['joint_names']])
            except (ValueError, IndexError):
                self.frame_joints = np.full(2, np.nan)
                self.get_logger().warning(f'a joint state without positions of {self.settings["joint_names"]}: '
                                          'this frame is stepped uncoupled and unanchored',
                                          throttle_duration_sec=WARN_EVERY_S)
            if self.coupled:
                self._prepare_if_heard()
        if self.early_contact is not None and self.frame_ns != self.answered_ns:   # its frame is in now
            self.early_contacts += self.early_timer is not None
            self._on_contact(self._take_early())

    def _take_early(self):
        msg, self.early_contact = self.early_contact, None
        if self.early_timer is not None:
            self.destroy_timer(self.early_timer)
            self.early_timer = None
        return msg

    def _early_expired(self) -> None:
        """No new frame came for the held contact: its frame was answered already."""
        if self.early_contact is not None:
            self._take_early()
            self.repeated_frames += 1

    def _outputs_matched(self) -> bool:
        return not waiting_for(self, self.waited_for)

    def _retry_held(self) -> None:
        if self.held_contact is not None and self._outputs_matched():
            msg = self.held_contact
            self._drop_held()
            self._on_contact(msg)

    def _drop_held(self) -> None:
        self.held_contact = None
        if self.hold_timer is not None:
            self.destroy_timer(self.hold_timer)
            self.hold_timer = None

    def _on_contact_message(self, msg: Range) -> None:
        if self.readings.take('antenna/contact', msg.header.frame_id):
            self._on_contact(msg)

    def _on_contact(self, msg: Range) -> None:
        if self.waited_for is not None:
            if not self._outputs_matched():
                self.held_contact = msg     # keep only the newest until someone listens
                if self.hold_timer is None:
                    self.hold_timer = self.create_timer(0.01, self._retry_held,
                                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
                return
            self.waited_for = None          # matched once: from now on every message is answered
            self._drop_held()               # this newer message supersedes the one held
        self.last_contact_s = time.monotonic()
        if self.stopped:
            self.stopped = False
            self.get_logger().info('contact messages resumed')
        contact = is_touching(msg)
        if self.settings['step_mode'] == 'timer':
            self.latest_contact = contact
            return
        if self.frame_ns is None and self.joint_sub.get_publisher_count() > 0:
            self.early_contact = msg     # joint states are published but the first is not in yet
            return
        if self.pending_event:           # the next step came before the normal: forward 180 degrees
            self._finish_pending()
        if self.frame_ns is not None:
            if self.frame_ns == self.answered_ns:
                # Either the frame sent again (a simulator re-sending it: answered already), or this
                # contact overtook its frame's joint state (two publishers, two paths): wait half a
                # period for a new frame, then count it repeated.
                if self.early_contact is not None:
                    self.repeated_frames += 1
                    self._take_early()
                self.early_contact = msg
                self.early_timer = self.create_timer(self.params.dt / 2, self._early_expired,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
                return
            if self.coupled:
                self.previous_ns = self.answered_ns
            self.answered_ns = self.frame_ns
        self.step_ns = self.frame_ns
        if self.coupled and not self._partner_in(self.step_ns, self.previous_ns):
            self.partner_held = contact      # stepped by _on_partner, or uncoupled at partner_timeout
            self.partner_waits += 1
            self.partner_timer = self.create_timer(self.settings['partner_timeout'], self._partner_missing,
                                                   clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        self._step_frame(contact)

    def _step_frame(self, contact: bool) -> None:
        """The frame's step, once its inputs are in (a rising edge may still wait for its normal)."""
        self.blocked = contact
        if contact and self.pair.shafts == 'obstacles' and self.own_said is not None \
                and self.coupling.partner_touches(self.own_said, self._heard(self.step_ns))[0]:
            contact = False              # the partner's shaft: no contact to the CPG, no event for the recogniser
            self.partner_touches += 1
        rising = contact and not self.controller.in_contact[0]
        if rising and self.params.normal_phase and self.normal is None:
            self.pending_event = True
            self.normal_timer = self.create_timer(self.settings['normal_wait'], self._normal_missing,
                                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        self._step(contact)

    def _on_tick(self) -> None:
        if self.last_contact_s is not None and not self.stopped:
            self.step_ns = self.frame_ns
            self._step(self.latest_contact)

    def _normal_missing(self) -> None:
        if self.pending_event:
            self.get_logger().warning(f'no surface normal within {self.settings["normal_wait"]:g} s of a '
                                      'contact event: 180 degree forward instead',
                                      throttle_duration_sec=WARN_EVERY_S)
            self.normal = None
            self._finish_pending()

    def _finish_pending(self) -> None:
        self.pending_event = False
        if self.normal_timer is not None:
            self.destroy_timer(self.normal_timer)
            self.normal_timer = None
        self._step(True)

    # -- the step ---------------------------------------------------------------------------
    def _step(self, contact: bool) -> None:
        normal = self.normal[None] if (contact and self.normal is not None) else None
        out = self.controller.respond(contact, normal)
        self.normal = None               # a normal serves one step; the next edge needs its own
        stamp = ns_to_stamp(self.step_ns) if self.step_ns is not None else self.get_clock().now().to_msg()
        velocity = out.velocity
        if self.coupled:
            if self.prepared_ns != self.step_ns or self.step_ns is None:
                self._prepare(self.step_ns)
            self.prepared_ns = None
            self.uncoupled_steps += not self.prepared_heard
            velocity, _held = self.coupling.command(velocity, out.sampling)
        if self.anchor is not None:      # searching: on the circle its commands draw (real servos drift)
            searching = not (contact or self.blocked or out.sampling[0])   # a partner's shaft blocks it too
            sent = self._publish_command(self.anchor.command(velocity[0], self.frame_joints, searching), stamp)
            self.anchor.sent(sent)
        else:
            sent = self._publish_command(velocity[0], stamp)
        if out.event[0]:
            event = JointState(name=OSCILLATOR_NAMES, velocity=out.state_derivative[0].tolist())
            event.header.stamp, event.header.frame_id = stamp, self.tag
            self.event_pub.publish(event)
        self.controller.advance()        # off the contact-to-command path
        if self.coupled:
            self._say(stamp, sent, bool(out.event[0]))
            # where the command takes the antenna if nothing blocks it (the simulator's step, to the bit)
            self.ahead = {'after': self.step_ns, 'partner': None,
                          'joints': self.coupling.expected_joints(self.frame_joints[None], np.array([sent]))[0]}
            self._prepare_ahead()

    def _publish_command(self, velocity: np.ndarray, stamp=None) -> None:
        limit = self.settings['max_joint_velocity']
        values = velocity.tolist()       # plain floats: two numbers need no numpy calls on this path
        if not all(math.isfinite(v) for v in values):
            self.get_logger().error(f'the controller produced a non-finite velocity {values}; '
                                    'commanding zero', throttle_duration_sec=WARN_EVERY_S)
            values = [0.0] * len(values)
        clamped = [min(max(v, -limit), limit) for v in values]
        if self.settings['command_interface'] == 'ros2_control':
            msg = Float64MultiArray(data=clamped)      # joint_names order, as the controller's joints list
        else:
            msg = JointState(name=self.settings['joint_names'], velocity=clamped)
            msg.header.stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
            msg.header.frame_id = self.tag
        self.command_pub.publish(msg)
        self.commands_sent += 1
        return clamped

    # -- the partner (coupled modes) ---------------------------------------------------------
    def _partner_in(self, frame_ns, previous_ns) -> bool:
        """Whether the partner's state of the frame before ``frame_ns`` (``previous_ns``) is in, or no wait is due."""
        if previous_ns is None or self.partner_silent or frame_ns is None:
            return True
        return any(stamp >= previous_ns for stamp in self.partner_said)

    def _latest_said_before(self, frame_ns):
        """The stamp of the partner's latest state said for a frame before ``frame_ns`` (None: none)."""
        return max((stamp for stamp in self.partner_said if frame_ns is None or stamp < frame_ns), default=None)

    def _heard(self, frame_ns) -> PartnerStates:
        """The partner's latest state said for a frame before ``frame_ns`` (one row; NaN: none)."""
        stamp = self._latest_said_before(frame_ns)
        return self.partner_said[stamp] if stamp is not None else PartnerStates.unheard(1)

    def _prepare(self, frame_ns) -> None:
        heard = self._heard(frame_ns)
        self.prepared_heard = bool(np.isfinite(heard.joints).all())
        self.coupling.prepare(self.frame_joints[None], heard)
        self.prepared_ns = frame_ns

    def _prepare_if_heard(self) -> None:
        """The coupling's work for the newest frame ahead of its contact, once what the partner said
        of the frame before is in: the work done ahead (``_prepare_ahead``) where the frame's joints
        are the ones it expected and the partner has said nothing since, else now."""
        frame = self.frame_ns
        if not (self.settings['step_mode'] == 'contact' and frame is not None and frame != self.answered_ns
                and self.prepared_ns != frame and self._partner_in(frame, self.answered_ns)):
            return
        ahead = self.ahead
        if (ahead is not None and ahead['partner'] is not None and ahead['after'] == self.answered_ns
                and self._latest_said_before(frame) == ahead['partner']
                and np.array_equal(ahead['joints'], self.frame_joints)):
            self.prepared_ns, self.prepared_heard = frame, True       # done ahead, on the very same inputs
            self.ahead_taken += 1
        else:
            self._prepare(frame)

    def _prepare_ahead(self) -> None:
        """Once this antenna has stepped a frame and its partner has said its state of it, the
        coupling's work for the next frame at the joints the command takes it to, off the
        contact-to-command path: in the lock-step, where nothing blocks the move, the next frame
        brings exactly those joints and the contact finds the work done."""
        ahead = self.ahead
        if ahead is None or ahead['partner'] is not None or ahead['after'] is None:
            return
        said = [stamp for stamp in self.partner_said if stamp >= ahead['after']]
        if not said:
            return
        ahead['partner'] = max(self.partner_said)
        self.coupling.prepare(ahead['joints'][None], self.partner_said[ahead['partner']])

    def _on_partner(self, msg: JointState) -> None:
        tag = msg.header.frame_id
        if tag_node(tag) != self.partner_node:          # any instance of it: a respawned one takes over
            self.refused_partner += 1
            self.get_logger().warning(f'refused a coordination message from {tag or "an untagged source"} (the '
                                      f'partner is {self.partner_node})', throttle_duration_sec=WARN_EVERY_S)
            return
        values = np.array(msg.position, float), np.array(msg.velocity, float)
        if any(len(v) != 5 for v in values) or not (np.isfinite(values[0][:2]).all() and np.isfinite(values[1][:2]).all()):
            self.dropped_partner += 1
            self.get_logger().warning(f'dropped a coordination message from {tag}: it must hold two finite joint '
                                      f'positions and velocities and a touch point ({len(msg.position)} positions, '
                                      f'{len(msg.velocity)} velocities)', throttle_duration_sec=WARN_EVERY_S)
            return
        stamp = stamp_to_ns(msg.header.stamp)
        self.partner_said[stamp] = PartnerStates(values[0][None, :2], values[1][None, :2], values[0][None, 2:])
        for old in sorted(self.partner_said)[:-PARTNER_FRAMES_KEPT]:
            del self.partner_said[old]
        if self.partner_silent:
            self.partner_silent = False
            self.get_logger().info(f'{self.partner_topic} heard again: coupled once more')
        if self.partner_held is not None and self._partner_in(self.step_ns, self.previous_ns):
            self._resume_held()
        elif self.partner_held is None:
            self._prepare_ahead()
            self._prepare_if_heard()

    def _partner_missing(self) -> None:
        if self.partner_held is None:
            return
        self.partner_silent = True
        self.get_logger().warning(f'no state from the partner on {self.partner_topic} within '
                                  f'{self.settings["partner_timeout"]:g} s: stepping uncoupled until it is heard')
        self._resume_held()

    def _resume_held(self) -> None:
        contact, self.partner_held = self.partner_held, None
        if self.partner_timer is not None:
            self.destroy_timer(self.partner_timer)
            self.partner_timer = None
        self._step_frame(contact)

    def _on_point(self, msg: PointStamped) -> None:
        """This antenna's contact point of a frame: the touch its partner hears of at an event."""
        if not self.readings.take('antenna/contact_point', msg.header.frame_id):
            return
        stamp = stamp_to_ns(msg.header.stamp)
        point = np.array([msg.point.x, msg.point.y, msg.point.z])
        if self.saying is not None and self.saying[0] == stamp:
            self.touch = point if np.isfinite(point).all() else self.touch
            self._send_saying()
            return
        self.points[stamp] = point
        for old in sorted(self.points)[:-PARTNER_FRAMES_KEPT]:
            del self.points[old]

    def _say(self, stamp, velocity: list, event: bool) -> None:
        """This antenna's state of the frame, for its partner: at an event once its point is in."""
        ns = stamp_to_ns(stamp)
        if self.pair.shafts == 'obstacles':      # the partner rule's own half, for the next frame
            self.own_said = PartnerStates(self.frame_joints[None].copy(), np.array([velocity], float),
                                          np.full((1, 3), np.nan))
        if self.saying is not None:      # an earlier event's point never came: that state goes as it is
            self._send_saying()
        self.saying = (ns, self.frame_joints.copy(), list(velocity))
        if not event:
            self._send_saying()
            return
        point = self.points.pop(ns, None)
        if point is not None:
            self.touch = point if np.isfinite(point).all() else self.touch
            self._send_saying()
        else:                            # the point comes after the contact (sim_node, contact_node)
            self.say_timer = self.create_timer(self.settings['partner_timeout'], self._point_missing,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _point_missing(self) -> None:
        if self.saying is not None:
            self.get_logger().warning('no contact point for a contact event within partner_timeout: the partner '
                                      'hears the touch before', throttle_duration_sec=WARN_EVERY_S)
            self._send_saying()

    def _send_saying(self) -> None:
        ns, joints, velocity = self.saying
        self.saying = None
        if self.say_timer is not None:
            self.destroy_timer(self.say_timer)
            self.say_timer = None
        msg = JointState(name=list(self.settings['joint_names']) + TOUCH_NAMES,
                         position=joints.tolist() + self.touch.tolist(), velocity=list(velocity) + [0.0, 0.0, 0.0])
        msg.header.stamp, msg.header.frame_id = ns_to_stamp(ns), self.tag
        self.coordination_pub.publish(msg)

    def _watchdog(self) -> None:
        if self.last_contact_s is None or self.stopped:
            return
        silent = time.monotonic() - self.last_contact_s
        if silent > self.settings['contact_timeout']:
            self.stopped = True
            self.pending_event = False
            self._publish_command(np.zeros(2))
            self.get_logger().warning(f'no contact message for {silent:.2f} s (contact_timeout '
                                      f'{self.settings["contact_timeout"]:g} s): zero velocity commanded')


    def destroy_node(self):
        repeated = f', {self.repeated_frames} repeated frames not stepped again' if self.repeated_frames else ''
        repeated += (f', {self.early_contacts} contacts in before their frame\'s joint state (stepped when it came)'
                     if self.early_contacts else '')
        if self.coupled:
            repeated += (f'; {self.pair.coordination} with {self.partner_topic}: waited for it {self.partner_waits} '
                         f'times, {self.uncoupled_steps} steps without its state, {self.ahead_taken} prepared ahead'
                         + (f', refused {self.refused_partner} messages from others' if self.refused_partner else '')
                         + (f', dropped {self.dropped_partner} malformed' if self.dropped_partner else '')
                         + (f', {self.partner_touches} contacts told the partner\'s shaft (not the object)'
                            if self.pair.shafts == 'obstacles' else ''))
        if self.anchor is not None:
            repeated += f'; {self.anchor.corrected} searching commands anchored'
        late = flush_publishers(self)
        repeated += f'; not every reader had {", ".join(late)} within {FLUSH_S:g} s' if late else ''
        say_on_exit(self, f'stopped after {self.controller.steps} steps, {self.commands_sent} commands{repeated}'
                          f'{self.readings.summary()}')
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(CpgNode)


def main(args=None) -> int:
    return run(CpgNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
