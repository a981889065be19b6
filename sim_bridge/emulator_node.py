"""dynamixel_emulator: hardware in the loop without hardware: an emulated Dynamixel bus as a ROS process.

Opens a pseudo-terminal, links it at ``link`` (``out/dynamixel_bus``), and serves protocol 2.0
for two X-series servos that move the PyBullet 3D antenna in real time
(sim_bridge.dynamixel_emulator, test equipment that shares no code with the driver). Start
dynamixel_node on ``port: <link>`` beside it with a ``port_wait`` (the emulated system files), or
once this node is up (the supervisor's ``after``): the link exists before the node joins the ROS
graph.

Publishes the object (``antenna/object_marker``, latched, as sim_node does) and, for
measurements only, ``emulator/true_contact`` (std_msgs/Bool at 50 Hz: did the world report a
contact since the last message); nothing on the robot's path may use the latter.

``head: pair`` emulates four servos on the bus moving a head of two antennae
(sim_bridge.simulated_head, left antenna's alpha and beta, then the right's), the object in the
head frame.
"""
from __future__ import annotations

if __name__ == '__main__':        # run as a program: a stop during the imports below ends it quietly
    from contour_net.stop_signals import leave_quietly_on_stop
    leave_quietly_on_stop()

import os

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import Bool
from visualization_msgs.msg import Marker

from contour_net.nodes.settings import EMULATOR_NODE_SETTINGS, defaults
from contour_net.nodes.markers import mesh_marker
from contour_net.nodes.node_shell import CONTROL_QOS, LATCHED_QOS, declare, run, say_on_exit, component_of
from contour_net.model.params import ParameterError

from sim_bridge.bending_rod import RodStiffness
from sim_bridge.dynamixel_emulator import TICK_S, EmulatedAntennaBus, EmulatedServo, Faults, ServoPhysics, WriteLog
from sim_bridge.simulated_antenna import SimulatedAntenna, post_scene
from sim_bridge.simulated_head import SimulatedHead

TRUE_CONTACT_PERIOD_S = 0.02
# On a stop, serve on until the driver has closed the port (its torque-off writes land), at most this.
DRIVER_CLOSE_WAIT_S = 3.0


class EmulatorNode(Node):
    NODE_NAME = 'dynamixel_emulator'

    def __init__(self, **node_options):
        super().__init__(self.NODE_NAME, **node_options)
        s = self.settings = declare(self, EMULATOR_NODE_SETTINGS, defaults(EMULATOR_NODE_SETTINGS))
        # every setting is fixed at start: read_only in its descriptor, so rclpy refuses a change
        pair = s['head'] == 'pair'
        n = 4 if pair else 2
        if any(len(s[name]) != n for name in ('ids', 'zero_offsets', 'directions')):
            raise ParameterError('ids', f'{"a head" if pair else "an antenna"} has {n} servos: ids, zero_offsets and '
                                 f'directions need {n} entries each, got {s["ids"]}, {s["zero_offsets"]}, '
                                 f'{s["directions"]}')
        if any(d not in (1, -1) for d in s['directions']) or len(set(s['ids'])) != n:
            raise ParameterError('directions', f'need {n} different ids and directions of +-1, got ids {s["ids"]}, '
                                 f'directions {s["directions"]}')
        seed = s['seed'] if s['seed'] >= 0 else int.from_bytes(os.urandom(4), 'little') >> 1
        rod = RodStiffness(s['bending_stiffness'], s['shaft_length_m']) if s['shaft'] == 'flexible' else None
        if s['shafts'] == 'obstacles' and (not pair or rod is not None):
            raise ParameterError('shafts', 'obstacles is for a head (head: pair) of rigid shafts (shaft: rigid): '
                                 'two flexible rods stopping each other are not modelled')
        try:
            if s['calibration_post'] and pair:
                raise ValueError('a calibration post stands beside one antenna: head single')
            post = post_scene(s['calibration_post']) if s['calibration_post'] else None
            self.antenna = (SimulatedHead(s['shape'], seed, TICK_S, free_start_s=s['free_start'], rod=rod,
                                          shafts=s['shafts']) if pair else
                            SimulatedAntenna(3, s['shape'], seed, TICK_S, free_start_s=s['free_start'], rod=rod,
                                             scene=post))
        except (ValueError, RuntimeError) as exc:
            raise ParameterError('shape', str(exc)) from None
        faults = Faults(silent_after={s['silent_servo']: s['silent_after']} if s['silent_servo'] else {},
                        silent_for={s['silent_servo']: s['silent_for']} if s['silent_servo'] and s['silent_for'] else {},
                        overload_after={s['overload_servo']: s['overload_after']} if s['overload_servo'] else {})
        servos = [EmulatedServo(i, z, d, s['model']) for i, z, d in zip(s['ids'], s['zero_offsets'], s['directions'])]
        self.bus = EmulatedAntennaBus(self.antenna, servos, ServoPhysics(torque_constant=s['torque_constant']),
                                      faults=faults, log=WriteLog(s['write_log'] or None), seed=seed)
        link = s['link']
        if os.path.dirname(link):
            os.makedirs(os.path.dirname(link), exist_ok=True)
        self.object_pub = self.create_publisher(Marker, 'antenna/object_marker', LATCHED_QOS)
        vertices, triangles = self.antenna.scene.mesh()
        self.object_pub.publish(mesh_marker(vertices, triangles, s['frame_id'], Time().to_msg()))
        self.contact_pub = self.create_publisher(Bool, 'emulator/true_contact', CONTROL_QOS)
        self.contact_ticks_seen = 0
        self.create_timer(TRUE_CONTACT_PERIOD_S, self._publish_true_contact,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # the link last: a driver waiting for it (port_wait) finds servos that answer at once, not
        # a bus whose node still holds the interpreter building its publishers (late statuses)
        port = self.bus.open(link)
        self.bus.start()
        scene = self.antenna.scene
        self.get_logger().info(f'emulated {s["model"]} servos {s["ids"]} on {port} ({self.bus.slave_path}); '
                               f'scene: {self.antenna.shape}, scale {scene.scale:.3f}, position '
                               f'{np.round(scene.position, 2).tolist()}, seed {seed}; '
                               + (f'a flexible shaft, EI {rod.bending_stiffness:g} N m^2 over {rod.length_m:g} m'
                                  if rod else 'a rigid shaft'))

    def _publish_true_contact(self) -> None:
        ticks = self.bus.contact_ticks
        self.contact_pub.publish(Bool(data=ticks > self.contact_ticks_seen))
        self.contact_ticks_seen = ticks

    def destroy_node(self):
        self.bus.stop(linger_s=DRIVER_CLOSE_WAIT_S)
        writes = len(self.bus.log.entries)
        self.antenna.close()
        partner = (f', {self.antenna.partner_contacts} partner contacts (the shafts stopped each other)'
                   if self.settings['shafts'] == 'obstacles' else '')
        say_on_exit(self, f'bus closed after {self.bus.ticks} ticks, {writes} writes, '
                          f'{self.bus.contact_ticks} contact ticks{partner}')
        return super().destroy_node()


# composed with other nodes in one process (contour_net.system.container)
COMPONENT = component_of(EmulatorNode)


def main(args=None) -> int:
    return run(EmulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
