"""cpg_node: the Contour-Net controller (contour_net.model.controller) on ROS topics.

Subscribes ``antenna/contact`` (std_msgs/Bool, one per control step) and, for the
surface-normal variant, ``antenna/contact_normal``; publishes ``antenna/joint_commands``
(sensor_msgs/JointState, velocity field) and, at each contact event, the oscillator's
(x', y') on ``antenna/oscillator_event`` for the classifier. msg_docs/README.md has the
contract; this file only moves messages in and out of ``ContourNetController.step``.

Each command and event answers one frame: its header stamp is the stamp of the joint state
the contact message came with (``antenna/joint_states``, published before it), its frame_id
this node's instance tag, so a lock-step sim_node takes only the command for the step it
awaits, from this node (msg_docs/README.md, "Lock-step"). A contact whose frame was answered
already (a frame sent again) is not stepped twice. Without a joint-state publisher (a bare
contact source) commands carry the node's clock.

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
from geometry_msgs.msg import Vector3Stamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from contour_net.model.controller import ContourNetController
from contour_net.nodes.settings import CPG_NODE_SETTINGS, defaults
from contour_net.model.params import CONTOUR_NET_PARAMS, ContourNetParams, ParameterError, default_params
from contour_net.nodes.node_shell import (CONTROL_QOS, FLUSH_S, cdr_stamp_ns, declare, flush_publishers, instance_tag,
                                          ns_to_stamp, refuse_or_accept, run, say_on_exit, split_wait_entry,
                                          waiting_for)

OSCILLATOR_NAMES = ['hopf_x', 'hopf_y']
WARN_EVERY_S = 2.0


class CpgNode(Node):
    NODE_NAME = 'cpg_node'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        model = declare(self, CONTOUR_NET_PARAMS, default_params(3).as_dict())
        self.params = ContourNetParams(**model)
        self.settings = declare(self, CPG_NODE_SETTINGS, defaults(CPG_NODE_SETTINGS))
        self.controller = ContourNetController(self.params, 1, phase=self.settings['initial_phase'])
        specs = {s.name: s for s in CONTOUR_NET_PARAMS + CPG_NODE_SETTINGS}
        self.add_on_set_parameters_callback(refuse_or_accept(specs, self._check_changes))
        self.add_post_set_parameters_callback(self._apply_changes)

        if self.settings['command_interface'] == 'ros2_control':
            self.command_pub = self.create_publisher(Float64MultiArray, self.settings['command_topic'], CONTROL_QOS)
        else:
            self.command_pub = self.create_publisher(JointState, 'antenna/joint_commands', CONTROL_QOS)
        self.event_pub = self.create_publisher(JointState, 'antenna/oscillator_event', CONTROL_QOS)
        self.tag = instance_tag(self)
        # The joint state and normal subscriptions come first: when several are ready, the executor
        # takes them first, so a contact finds its frame's stamp and normal already in. Raw: only
        # the stamp is read.
        self.joint_sub = self.create_subscription(JointState, 'antenna/joint_states', self._on_joint_state,
                                                  CONTROL_QOS, raw=True)
        self.create_subscription(Vector3Stamped, 'antenna/contact_normal', self._on_normal, CONTROL_QOS)
        self.create_subscription(Bool, 'antenna/contact', self._on_contact, CONTROL_QOS)

        # 'antenna/joint_commands' names the commands whichever the interface (the default waits for it)
        outputs = {'antenna/joint_commands': self.command_pub, self.settings['command_topic']: self.command_pub,
                   'antenna/oscillator_event': self.event_pub}
        waits = [(entry, *split_wait_entry(entry)) for entry in self.settings['wait_for_subscribers']]
        unknown = [topic for _, topic, _ in waits if topic not in outputs]
        if unknown:
            raise ParameterError('wait_for_subscribers', f'{unknown} are not topics cpg_node publishes; '
                                 f'known: {", ".join(outputs)}')
        self.waited_for = [(entry, outputs[topic], node) for entry, topic, node in waits]
        self.frame_ns = None             # stamp of the latest joint state: the frame a contact belongs to
        self.answered_ns = None          # the frame the last step answered
        self.step_ns = None              # the frame the step under way answers (a pending one's too)
        self.repeated_frames = 0         # contacts of a frame answered already (sent again), not stepped
        self.unstamped_contact = None    # a contact held until the first joint state brings its frame's stamp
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
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(min(0.05, self.settings['contact_timeout'] / 4), self._watchdog, clock=steady)
        if self.settings['step_mode'] == 'timer':
            self.create_timer(self.params.dt, self._on_tick)
        self.get_logger().info(
            f'Contour-Net CPG: {self.settings["step_mode"]} stepping at dt={self.params.dt:g} s, '
            f'{self.params.forward_rule}, '
            f'joints {self.settings["joint_names"]}')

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

    # -- inputs -----------------------------------------------------------------------------
    def _on_normal(self, msg: Vector3Stamped) -> None:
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
        self.frame_ns = cdr_stamp_ns(raw)
        if self.unstamped_contact is not None:     # the contact that came first (a new subscription)
            msg, self.unstamped_contact = self.unstamped_contact, None
            self._on_contact(msg)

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

    def _on_contact(self, msg: Bool) -> None:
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
        contact = bool(msg.data)
        if self.settings['step_mode'] == 'timer':
            self.latest_contact = contact
            return
        if self.frame_ns is None and self.joint_sub.get_publisher_count() > 0:
            self.unstamped_contact = msg  # joint states are published but the first is not in yet
            return
        if self.pending_event:           # the next step came before the normal: forward 180 degrees
            self._finish_pending()
        if self.frame_ns is not None:
            if self.frame_ns == self.answered_ns:
                self.repeated_frames += 1    # the same frame again (a simulator re-sending it): answered
                return
            self.answered_ns = self.frame_ns
        self.step_ns = self.frame_ns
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
        self._publish_command(out.velocity[0], stamp)
        if out.event[0]:
            event = JointState(name=OSCILLATOR_NAMES, velocity=out.state_derivative[0].tolist())
            event.header.stamp, event.header.frame_id = stamp, self.tag
            self.event_pub.publish(event)
        self.controller.advance()        # off the contact-to-command path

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
        late = flush_publishers(self)
        repeated += f'; not every reader had {", ".join(late)} within {FLUSH_S:g} s' if late else ''
        say_on_exit(self, f'stopped after {self.controller.steps} steps, {self.commands_sent} commands{repeated}')
        return super().destroy_node()


def main(args=None) -> int:
    return run(CpgNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
