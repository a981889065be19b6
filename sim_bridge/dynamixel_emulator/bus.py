"""The emulated bus: the servos on one pseudo-terminal (two for an antenna, four for a head of
two), answering the driver and stepping the 3D world in real time (the physics tick), with
faults on demand."""
from __future__ import annotations

import os
import select
import threading
import time
import tty

import numpy as np

from sim_bridge.dynamixel_emulator.faults import FaultInjector, Faults
from sim_bridge.dynamixel_emulator.physics import ServoPhysics
from sim_bridge.dynamixel_emulator.protocol import (BROADCAST_ID, CRC_ERROR, DATA_LENGTH_ERROR, INSTRUCTION_ERROR, PING,
                                                    READ, REBOOT, SYNC_READ, SYNC_WRITE, WRITE, PacketReader, Received,
                                                    status_packet)
from sim_bridge.dynamixel_emulator.servo import FIELDS, POSITION_UNIT, VELOCITY_UNIT, EmulatedServo, WriteLog
from sim_bridge.simulated_antenna import SimulatedAntenna

TICK_S = 0.005                           # physics step: 200 Hz, four ticks per 50 Hz driver period
MAX_BEHIND_S = 0.1                       # further behind real time than this, the physics skips ahead


class EmulatedAntennaBus:
    """Servos on one pseudo-terminal, driving a simulated 3D antenna (``SimulatedAntenna``: two
    servos) or a head of two (``SimulatedHead``: four, left antenna's first) in real time, or
    stepped: ``ticks_per_goal`` physics ticks at each Sync Write of Goal Velocity and none
    otherwise, so what a driver reads after its write is the world one control period on, however
    long either side took (a lock-stepped bus: the same run twice, and the offline chain's)."""

    def __init__(self, antenna: SimulatedAntenna, servos: list, physics: ServoPhysics | None = None,
                 faults: Faults | None = None, log: WriteLog | None = None, seed: int = 0, ticks_per_goal: int = 0):
        joints = 2 * len(antenna.sides)
        if len(servos) != joints:
            raise ValueError(f'{"a head of two antennae" if joints == 4 else "the antenna"} has {joints} joints: '
                             f'need {joints} servos, got {len(servos)}')
        if antenna.dt != TICK_S:
            raise ValueError(f'the antenna world must step at the physics tick {TICK_S} s, not {antenna.dt}')
        self.antenna = antenna
        self.flexible = antenna.flexible              # its shafts bend where they touch (sim_bridge.bending_rod)
        self.servos = {servo.id: servo for servo in servos}
        self.order = [servo.id for servo in servos]          # joint order: alpha, beta (of each antenna)
        self.physics = physics or ServoPhysics()
        self.faults = FaultInjector(faults or Faults())
        self.log = log or WriteLog(None)
        self.rng = np.random.default_rng(seed)
        if ticks_per_goal < 0:
            raise ValueError(f'ticks_per_goal must be >= 0 (0: real time), got {ticks_per_goal}')
        self.ticks_per_goal = int(ticks_per_goal)
        self.velocity = np.zeros(joints)                     # actual joint velocities [rad/s]
        self.current = np.zeros(joints)                      # motor currents [A]
        self.contact = False                                 # the world's contact at the latest tick (any antenna)
        self.contact_ticks = 0
        self.sync_reads = []                                 # when each Sync Read came (monotonic s): the driver's periods
        self.ticks = 0
        self.starved = 0                                     # times the host held the serving thread past MAX_BEHIND_S
        self.first_torque_on = None
        self.reader = PacketReader()
        self.master = self.slave = self.slave_path = None
        self.link = None
        self.attached = False                                # a driver has the port open and has spoken
        self._stop = threading.Event()
        self._thread = None
        self._lock = threading.Lock()
        self._sync_present()

    # --- the pseudo-terminal -------------------------------------------------------------------
    def open(self, link: str | None = None) -> str:
        """Open the pty (raw, no echo); return the port path, also made available at ``link``."""
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)                          # raw: no echo, no line editing, 8 bits through
        path = self.slave_path = os.ttyname(self.slave)
        if link:
            tmp = f'{link}.tmp{os.getpid()}'
            os.symlink(path, tmp)
            os.replace(tmp, link)                              # appears whole, like socat's link
            self.link = link
        return link or path

    def start(self) -> None:
        self._thread = threading.Thread(target=self.serve, name='dynamixel-bus', daemon=True)
        self._thread.start()

    def stop(self, linger_s: float = 0.0) -> None:
        """Stop serving; first, for up to ``linger_s``, serve on until the driver has closed the
        port, as servos stay powered while their driver shuts down (its torque-off must land)."""
        deadline = time.monotonic() + linger_s
        while self.attached and time.monotonic() < deadline and self._thread and self._thread.is_alive():
            time.sleep(0.01)
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None
        self.slave_path = None
        self.log.close()

    def serve(self) -> None:
        """Answer packets as they come and step the physics every TICK_S of wall time."""
        next_tick = time.monotonic() + TICK_S
        while not self._stop.is_set():
            if self.ticks_per_goal:
                next_tick = time.monotonic() + 0.05           # stepped: the writes tick, the clock does not
            timeout = max(0.0, next_tick - time.monotonic())
            ready, _, _ = select.select([self.master], [], [], timeout)
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:                 # EIO: no process has the port open
                    data = b''
                    self.attached = False
                    time.sleep(timeout)
                if data and not self.attached:
                    self.attached = True
                    if self.slave is not None:  # from now on the driver's close is seen (EIO)
                        os.close(self.slave)
                        self.slave = None
                for received in self.reader.feed(data):
                    for reply in self.handle(received):
                        os.write(self.master, reply)
            now = time.monotonic()
            if now >= next_tick and not self.ticks_per_goal:          # one tick, then the port again: a packet waits one tick at most
                self.tick()
                next_tick += TICK_S
                if now - next_tick > MAX_BEHIND_S:
                    next_tick = now + TICK_S                     # starved of CPU: skip ahead, stay real time
                    self.starved += 1

    # --- the protocol --------------------------------------------------------------------------
    def handle(self, received: Received) -> list:
        """The status packets to send back for one received packet."""
        with self._lock:
            replies = [reply for reply in self._handle(received) if not self.faults.loses(reply[4])]
            if received.servo_id == BROADCAST_ID:       # a sync read's: on time
                return replies
            return [out for reply in replies for out in self.faults.in_turn(reply)]

    def _answering(self, servo_id: int) -> EmulatedServo | None:
        servo = self.servos.get(servo_id)
        return servo if servo is not None and not servo.silent else None

    def _addressed(self, r: Received) -> list:
        """The servos an intact instruction packet reaches: its id's, or a broadcast's (a sync
        read's or write's listed ids, every servo for any other)."""
        if r.servo_id != BROADCAST_ID:
            return [self.servos[r.servo_id]] if r.servo_id in self.servos else []
        if r.instruction == SYNC_WRITE and len(r.params) >= 4:
            chunk = 1 + int.from_bytes(r.params[2:4], 'little')
            ids = r.params[4::chunk]
        elif r.instruction == SYNC_READ:
            ids = r.params[4:]
        else:
            ids = list(self.servos)
        return [self.servos[i] for i in ids if i in self.servos]

    def _watchdogs(self, servos, now_s: float, heard: bool) -> None:
        """Each servo's Bus Watchdog at ``now_s`` (``heard``: a packet reached it); a stop is logged
        as the servo's own write of Goal Velocity 0 and Bus Watchdog -1."""
        for servo in servos:
            if servo.hear(now_s) if heard else servo.watch(now_s):
                self.log.add(servo.id, FIELDS['goal_velocity'][0], bytes(4), 0, 'bus_watchdog')
                self.log.add(servo.id, FIELDS['bus_watchdog'][0], bytes([0xFF]), 0, 'bus_watchdog')

    def _handle(self, r: Received) -> list:
        if r.crc_ok:
            self._watchdogs(self._addressed(r), time.monotonic(), heard=True)
        if r.servo_id == BROADCAST_ID:
            if not r.crc_ok:
                return []
            if r.instruction == SYNC_WRITE:
                self._sync_write(r.params)
                return []
            if r.instruction == SYNC_READ:
                self.sync_reads.append(time.monotonic())
                return self._sync_read(r.params)
            if r.instruction == PING:
                return [status_packet(s.id, s.alert(), s.table[0:2] + s.table[6:7])
                        for s in self.servos.values() if not s.silent]
            return []
        servo = self._answering(r.servo_id)
        if servo is None:
            return []
        if not r.crc_ok:
            return [status_packet(servo.id, CRC_ERROR | servo.alert())]
        if r.instruction == PING:
            return [status_packet(servo.id, servo.alert(), servo.table[0:2] + servo.table[6:7])]
        if r.instruction == READ:
            if len(r.params) != 4:
                return [status_packet(servo.id, DATA_LENGTH_ERROR | servo.alert())]
            address, length = int.from_bytes(r.params[0:2], 'little'), int.from_bytes(r.params[2:4], 'little')
            error, data = servo.read(address, length)
            return [status_packet(servo.id, error | servo.alert(), data)]
        if r.instruction == WRITE:
            if len(r.params) < 3:
                return [status_packet(servo.id, DATA_LENGTH_ERROR | servo.alert())]
            address, data = int.from_bytes(r.params[0:2], 'little'), r.params[2:]
            error = servo.write(address, data)
            self.log.add(servo.id, address, data, error, 'write')
            self._on_write(servo)
            return [status_packet(servo.id, error | servo.alert())]
        if r.instruction == REBOOT:                    # RAM back to its power-on values
            servo.set('hardware_error_status', 0)
            servo.set('torque_enable', 0)
            servo.set('bus_watchdog', 0)
            return [status_packet(servo.id, 0)]
        return [status_packet(servo.id, INSTRUCTION_ERROR | servo.alert())]

    def _sync_write(self, params: bytes) -> None:
        if len(params) < 4:
            return
        address, length = int.from_bytes(params[0:2], 'little'), int.from_bytes(params[2:4], 'little')
        chunk = 1 + length
        for start in range(4, len(params) - chunk + 1, chunk):
            servo = self._answering(params[start])
            if servo is not None:                      # a sync write has no status: refusals are only logged
                data = params[start + 1:start + chunk]
                error = servo.write(address, data)
                self.log.add(servo.id, address, data, error, 'sync_write')
                self._on_write(servo)
        if self.ticks_per_goal and address == FIELDS['goal_velocity'][0]:
            for _ in range(self.ticks_per_goal):
                self._advance()

    def _sync_read(self, params: bytes) -> list:
        if len(params) < 5:
            return []
        address, length = int.from_bytes(params[0:2], 'little'), int.from_bytes(params[2:4], 'little')
        replies = []
        for servo_id in params[4:]:                    # each answers in the order asked, after the one before
            servo = self._answering(servo_id)
            if servo is None:
                break                                  # the next waits for a status that never comes
            error, data = servo.read(address, length)
            replies.append(status_packet(servo.id, error | servo.alert(), data))
        return replies

    def _on_write(self, servo: EmulatedServo) -> None:
        if servo.torque_on and self.first_torque_on is None:
            self.first_torque_on = time.monotonic()

    # --- the physics ---------------------------------------------------------------------------
    def goal_velocity(self) -> np.ndarray:
        """The joint velocities the servos are asked for [rad/s]: 0 where torque is off or not in velocity mode."""
        return goal_velocity([self.servos[servo_id] for servo_id in self.order])

    def tick(self) -> None:
        """One physics step of TICK_S."""
        with self._lock:
            self._advance()

    def _advance(self) -> None:
        """One physics step (the lock held)."""
        if self.first_torque_on is not None:
            self.faults.apply(self.servos, time.monotonic() - self.first_torque_on)
        self._watchdogs(self.servos.values(), time.monotonic(), heard=False)
        goal = self.goal_velocity()
        wanted = self.physics.lagged(self.velocity, goal, TICK_S)
        before = self.joints()
        frames = self.antenna.step_all(wanted.reshape(-1, 2))
        contact = np.array([frame.contact for frame in frames])
        self.contact = bool(contact.any())
        self.contact_ticks += int(self.contact)
        load = np.concatenate([frame.torque for frame in frames])
        torque = np.array([self.servos[i].torque_on for i in self.order])
        self.velocity, self.current = self.physics.respond(self.velocity, goal, wanted, before, self.joints(), contact,
                                                           self.flexible, load, torque, self.rng, TICK_S)
        self.ticks += 1
        self._sync_present()

    def joints(self) -> np.ndarray:
        """Every joint angle [rad], in servo order."""
        return np.concatenate([frame.joints for frame in self.antenna.frames])

    def _sync_present(self) -> None:
        sync_present([self.servos[servo_id] for servo_id in self.order], self.joints(), self.velocity, self.current,
                     self.ticks)


def goal_velocity(servos) -> np.ndarray:
    """The joint velocities ``servos`` (in joint order) are asked for [rad/s]: 0 where torque is
    off or not in velocity mode."""
    goal = np.zeros(len(servos))
    for j, servo in enumerate(servos):
        if servo.torque_on and servo.get('operating_mode') == 1:
            goal[j] = servo.direction * servo.get('goal_velocity') * VELOCITY_UNIT
    return goal


def sync_present(servos, joints, velocity, current, ticks: int) -> None:
    """The present values of ``servos`` (in joint order) in their tables, in their units, from the
    joints' angles and velocities and the motors' currents after ``ticks`` physics steps."""
    for j, servo in enumerate(servos):
        servo.set('present_position', servo.zero + servo.direction * int(round(joints[j] / POSITION_UNIT)))
        servo.set('present_velocity', servo.direction * int(round(velocity[j] / VELOCITY_UNIT)))
        servo.set('present_current', servo.direction * servo.present_126(current[j]))
        servo.set('moving', int(abs(velocity[j]) > VELOCITY_UNIT))
        servo.set('realtime_tick', int(ticks * TICK_S * 1000) % 32768)

