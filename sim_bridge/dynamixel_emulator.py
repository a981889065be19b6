"""An emulated Dynamixel bus: two X-series servos behind a pseudo-terminal, moving the PyBullet antenna.

Test equipment for contour_net.hardware: it shares no code with the driver. Framing, byte
stuffing and CRC-16 are written here from the ROBOTIS protocol 2.0 specification (the driver
uses the vendor's dynamixel-sdk), so a test that passes proves the driver speaks the protocol,
not that two copies of one mistake agree.

What it emulates, per servo (X-series control table, velocity operating mode):

- instructions PING, READ, WRITE, SYNC_READ, SYNC_WRITE, REBOOT; status packets with the error
  field (CRC error, instruction error, data range/length/limit error, access error, and the
  alert bit while a hardware error is latched); no answer to broadcasts but the sync read's;
- EEPROM fields (operating mode, limits, ...) writable only with torque off, read-only fields
  refused, Goal Velocity refused beyond the Velocity Limit (data limit error);
- the motion: each physics tick (``TICK_S``) the goal velocities of the servos whose torque is on
  pass a first-order lag and step the 3D antenna world (``SimulatedAntenna``); a step into the
  object is not taken, the joints stay and the current rises with the blocked command (a
  velocity loop pushing a stalled motor), as it does on hardware;
- faults on demand: a servo that stops answering after some seconds, one that loses every k-th
  status from power-on (start-up included), or one that latches a
  hardware error (then it turns its own torque off, as an X-series does on overload).

A pseudo-terminal has no line speed: any baud rate the driver sets works, and bytes arrive
as fast as the processes exchange them (a real 1 Mbaud bus adds ~10 µs a byte).

Every write that reaches a servo's table is logged as one JSON line (``WriteLog``) with the
monotonic time, so a test reads what the driver actually put on the bus.
"""
from __future__ import annotations

import json
import math
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.simulated_antenna import SimulatedAntenna

HEADER = bytes((0xFF, 0xFF, 0xFD, 0x00))
BROADCAST_ID = 0xFE
PING, READ, WRITE, REBOOT, STATUS, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x08, 0x55, 0x82, 0x83
# status error field (protocol 2.0): the low 7 bits a number, bit 7 the hardware-error alert
RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE_ERROR, DATA_LENGTH_ERROR, DATA_LIMIT_ERROR, ACCESS_ERROR = range(1, 8)
ALERT = 0x80
# Hardware Error Status bits (address 70)
OVERLOAD_ERROR = 0x20

TICK_S = 0.005                           # physics step: 200 Hz, four ticks per 50 Hz driver period
MAX_BEHIND_S = 0.1                       # further behind real time than this, the physics skips ahead
VELOCITY_UNIT = 0.229 * 2 * math.pi / 60  # rad/s per Goal/Present Velocity unit (0.229 rpm)
POSITION_UNIT = 2 * math.pi / 4096        # rad per Present Position unit
# The models emulated: model number and what address 126 holds, Present Current in A per unit, or
# (None) Present Load in 0.1 % of LOAD_FULL_SCALE_A, as the XL430 reports (ROBOTIS e-Manual).
EMULATED_MODELS = {'XM430-W350': (1020, 2.69e-3), 'XH430-W350': (1010, 1.34e-3), 'XL430-W250': (1060, None)}
LOAD_FULL_SCALE_A = 1.4                   # the emulated load's 100 %: about an XL430's stall current

# X-series control table, protocol 2.0 (XM430-W350): name -> (address, size, writable, eeprom)
FIELDS = {
    'model_number': (0, 2, False, True), 'firmware_version': (6, 1, False, True), 'id': (7, 1, True, True),
    'baud_rate': (8, 1, True, True), 'return_delay_time': (9, 1, True, True), 'drive_mode': (10, 1, True, True),
    'operating_mode': (11, 1, True, True), 'homing_offset': (20, 4, True, True), 'current_limit': (38, 2, True, True),
    'velocity_limit': (44, 4, True, True), 'max_position_limit': (48, 4, True, True),
    'min_position_limit': (52, 4, True, True), 'torque_enable': (64, 1, True, False), 'led': (65, 1, True, False),
    'status_return_level': (68, 1, True, False), 'hardware_error_status': (70, 1, False, False),
    'goal_current': (102, 2, True, False), 'goal_velocity': (104, 4, True, False),
    'profile_acceleration': (108, 4, True, False), 'profile_velocity': (112, 4, True, False),
    'goal_position': (116, 4, True, False), 'realtime_tick': (120, 2, False, False), 'moving': (122, 1, False, False),
    'present_current': (126, 2, False, False), 'present_velocity': (128, 4, False, False),
    'present_position': (132, 4, False, False), 'present_input_voltage': (144, 2, False, False),
    'present_temperature': (146, 1, False, False),
}
TABLE_SIZE = 147


def _crc_table() -> list:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """Protocol 2.0's CRC: CRC-16 with polynomial 0x8005, initial value 0, no reflection."""
    crc = 0
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing: FF FF FD inside a packet's instruction and parameters becomes FF FF FD FD."""
    return bytes(body).replace(b'\xff\xff\xfd', b'\xff\xff\xfd\xfd')


def unstuff(body: bytes) -> bytes:
    return bytes(body).replace(b'\xff\xff\xfd\xfd', b'\xff\xff\xfd')


def packet(servo_id: int, instruction: int, params: bytes = b'') -> bytes:
    """A whole packet: header, id, length, stuffed instruction and parameters, CRC (little endian)."""
    body = stuff(bytes([instruction]) + bytes(params))
    head = HEADER + bytes([servo_id]) + (len(body) + 2).to_bytes(2, 'little')
    crc = crc16(head + body)
    return head + body + crc.to_bytes(2, 'little')


def status_packet(servo_id: int, error: int, params: bytes = b'') -> bytes:
    return packet(servo_id, STATUS, bytes([error]) + bytes(params))


@dataclass
class Received:
    """One packet off the wire: its id and unstuffed instruction and parameters, or a CRC failure."""

    servo_id: int
    instruction: int
    params: bytes
    crc_ok: bool


class PacketReader:
    """Bytes in, whole packets out: resynchronises on the header, checks length and CRC."""

    MAX_LENGTH = 1024

    def __init__(self):
        self.buffer = bytearray()

    def feed(self, data: bytes) -> list:
        self.buffer += data
        found = []
        while True:
            start = self.buffer.find(HEADER)
            if start < 0:
                del self.buffer[:max(0, len(self.buffer) - 3)]     # keep a header's possible beginning
                return found
            del self.buffer[:start]
            if len(self.buffer) < 7:
                return found
            length = int.from_bytes(self.buffer[5:7], 'little')
            if length < 3 or length > self.MAX_LENGTH:
                del self.buffer[:1]                                 # not a packet: look for the next header
                continue
            total = 7 + length
            if len(self.buffer) < total:
                return found
            raw = bytes(self.buffer[:total])
            del self.buffer[:total]
            crc_ok = crc16(raw[:-2]) == int.from_bytes(raw[-2:], 'little')
            body = unstuff(raw[7:-2])
            found.append(Received(raw[4], body[0], body[1:], crc_ok))


def _signed(value: int, size: int) -> int:
    bits = 8 * size
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


class EmulatedServo:
    """One X-series servo's control table and the access rules of protocol 2.0."""

    def __init__(self, servo_id: int, mounting_zero: int, mounting_direction: int, model: str = 'XM430-W350'):
        if model not in EMULATED_MODELS:
            raise ValueError(f'no emulated model {model!r}; one of {", ".join(EMULATED_MODELS)}')
        self.id = int(servo_id)
        self.model = model
        number, self.current_unit = EMULATED_MODELS[model]
        self.table = bytearray(TABLE_SIZE)
        self.zero = int(mounting_zero)              # Present Position at joint angle 0 [units]
        self.direction = int(mounting_direction)    # +1: joint angle grows with Present Position
        for name, value in (('model_number', number), ('firmware_version', 48), ('id', servo_id),
                            ('baud_rate', 3), ('operating_mode', 3), ('current_limit', 1193),
                            ('velocity_limit', 200), ('max_position_limit', 4095), ('min_position_limit', 0),
                            ('status_return_level', 2), ('present_input_voltage', 120),
                            ('present_temperature', 32)):
            self.set(name, value)
        self.silent = False                         # stopped answering (a fault on demand)

    def present_126(self, current: float) -> int:
        """Address 126 for this motor current [A]: Present Current in the model's unit, or its Present Load."""
        if self.current_unit is None:
            return int(round(1000 * current / LOAD_FULL_SCALE_A))
        return int(round(current / self.current_unit))

    def get(self, name: str) -> int:
        address, size, _, _ = FIELDS[name]
        return _signed(int.from_bytes(self.table[address:address + size], 'little'), size)

    def set(self, name: str, value: int) -> None:
        address, size, _, _ = FIELDS[name]
        self.table[address:address + size] = (int(value) % (1 << (8 * size))).to_bytes(size, 'little')

    @property
    def torque_on(self) -> bool:
        return bool(self.table[64])

    def read(self, address: int, length: int):
        """(error, data) for a READ of ``length`` bytes at ``address``."""
        if length < 1 or address + length > TABLE_SIZE:
            return DATA_RANGE_ERROR, b''
        return 0, bytes(self.table[address:address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE if every byte lies in writable fields; returns the status error (0: done)."""
        if not data or address + len(data) > TABLE_SIZE:
            return DATA_RANGE_ERROR
        touched = [(name, spec) for name, spec in FIELDS.items()
                   if spec[0] < address + len(data) and address < spec[0] + spec[1]]
        covered = sum(spec[1] for _, spec in touched)
        if not touched or covered != len(data) or touched[0][1][0] != address:
            return ACCESS_ERROR                     # a write must cover whole fields
        for name, (_, _, writable, eeprom) in touched:
            if not writable or (eeprom and self.torque_on):
                return ACCESS_ERROR
        if self.get('hardware_error_status') and any(name == 'torque_enable' and data[0] for name, _ in touched):
            return RESULT_FAIL                      # torque stays off until a reboot clears the error
        if any(name == 'goal_velocity' for name, _ in touched):
            start = FIELDS['goal_velocity'][0] - address
            goal = _signed(int.from_bytes(data[start:start + 4], 'little'), 4)
            if abs(goal) > self.get('velocity_limit'):
                return DATA_LIMIT_ERROR
        self.table[address:address + len(data)] = data
        return 0

    def alert(self) -> int:
        return ALERT if self.get('hardware_error_status') else 0


@dataclass
class ServoPhysics:
    """The motor's velocity loop and current, in joint units: a first-order velocity lag and
    i = kv v + kc sign(v) + ka a in free motion; blocked, the loop pushes kc + k_stall * (command)."""

    lag_s: float = 0.02
    kv: float = 0.15           # A per rad/s
    kc: float = 0.025          # A, Coulomb friction
    ka: float = 0.02           # A per rad/s^2
    k_stall: float = 1.5       # A per rad/s of blocked command
    noise: float = 0.004       # A, standard deviation of the current reading
    limit: float = 3.2         # A, the current limit (1193 units)


@dataclass
class Faults:
    """Faults to emulate, in seconds after the first torque enable: id -> time. A silence lasts
    ``silent_for[id]`` seconds (a burst of lost statuses, as on a noisy bus), or for good where
    not given; an overload latches once (a reboot clears it for good). ``lose_every[id] = k``
    loses that servo's every k-th status from power-on, start-up included (noise on the return
    line: the instruction itself was carried out)."""

    silent_after: dict = field(default_factory=dict)
    silent_for: dict = field(default_factory=dict)
    overload_after: dict = field(default_factory=dict)
    lose_every: dict = field(default_factory=dict)


class WriteLog:
    """Every write applied to (or refused by) a servo, one JSON object per line, flushed at once."""

    def __init__(self, path: str | None):
        self.file = open(path, 'a', buffering=1) if path else None
        self.entries = []

    def add(self, servo_id: int, address: int, data: bytes, error: int, via: str) -> None:
        names = [name for name, (a, size, _, _) in FIELDS.items() if address <= a and a + size <= address + len(data)]
        values = {name: _signed(int.from_bytes(data[FIELDS[name][0] - address:FIELDS[name][0] - address
                                                 + FIELDS[name][1]], 'little'), FIELDS[name][1]) for name in names}
        entry = {'t': time.monotonic(), 'id': servo_id, 'address': address, 'values': values, 'error': error, 'via': via}
        self.entries.append(entry)
        if self.file:
            self.file.write(json.dumps(entry) + '\n')

    def close(self) -> None:
        if self.file:
            self.file.close()


class EmulatedAntennaBus:
    """Two servos on one pseudo-terminal, driving one simulated 3D antenna in real time."""

    def __init__(self, antenna: SimulatedAntenna, servos: list, physics: ServoPhysics | None = None,
                 faults: Faults | None = None, log: WriteLog | None = None, seed: int = 0):
        if len(servos) != 2:
            raise ValueError(f'the antenna has two joints: need 2 servos, got {len(servos)}')
        if antenna.dt != TICK_S:
            raise ValueError(f'the antenna world must step at the physics tick {TICK_S} s, not {antenna.dt}')
        self.antenna = antenna
        self.servos = {servo.id: servo for servo in servos}
        self.order = [servo.id for servo in servos]          # joint order: alpha, beta
        self.physics = physics or ServoPhysics()
        self.faults = faults or Faults()
        self.overloaded = set()                     # servos whose overload fault has latched (once)
        self.statuses_sent, self.statuses_lost = {}, {}     # per servo, where Faults.lose_every applies
        self.log = log or WriteLog(None)
        self.rng = np.random.default_rng(seed)
        self.velocity = np.zeros(2)                          # actual joint velocities [rad/s]
        self.current = np.zeros(2)                           # motor currents [A]
        self.contact = False                                 # the world's contact at the latest tick
        self.contact_ticks = 0
        self.ticks = 0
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
            if now >= next_tick:          # one tick, then the port again: a packet waits one tick at most
                self.tick()
                next_tick += TICK_S
                if now - next_tick > MAX_BEHIND_S:
                    next_tick = now + TICK_S                     # starved of CPU: skip ahead, stay real time

    # --- the protocol --------------------------------------------------------------------------
    def handle(self, received: Received) -> list:
        """The status packets to send back for one received packet."""
        with self._lock:
            replies = self._handle(received)
            return [reply for reply in replies if not self._lost(reply[4])]

    def _lost(self, servo_id: int) -> bool:
        """Whether this status of ``servo_id`` is one ``Faults.lose_every`` loses (and count it)."""
        every = self.faults.lose_every.get(servo_id)
        if not every:
            return False
        self.statuses_sent[servo_id] = self.statuses_sent.get(servo_id, 0) + 1
        lost = self.statuses_sent[servo_id] % every == 0
        self.statuses_lost[servo_id] = self.statuses_lost.get(servo_id, 0) + lost
        return lost

    def _answering(self, servo_id: int) -> EmulatedServo | None:
        servo = self.servos.get(servo_id)
        return servo if servo is not None and not servo.silent else None

    def _handle(self, r: Received) -> list:
        if r.servo_id == BROADCAST_ID:
            if not r.crc_ok:
                return []
            if r.instruction == SYNC_WRITE:
                self._sync_write(r.params)
                return []
            if r.instruction == SYNC_READ:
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
        if r.instruction == REBOOT:
            servo.set('hardware_error_status', 0)
            servo.set('torque_enable', 0)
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
        goal = np.zeros(2)
        for j, servo_id in enumerate(self.order):
            servo = self.servos[servo_id]
            if servo.torque_on and servo.get('operating_mode') == 1:
                goal[j] = servo.direction * servo.get('goal_velocity') * VELOCITY_UNIT
        return goal

    def tick(self) -> None:
        """One physics step of TICK_S."""
        with self._lock:
            self._apply_faults()
            p = self.physics
            goal = self.goal_velocity()
            wanted = self.velocity + (goal - self.velocity) * min(1.0, TICK_S / p.lag_s)
            before = self.antenna.frame.joints.copy()
            frame = self.antenna.step(wanted)
            self.contact = frame.contact
            self.contact_ticks += int(frame.contact)
            moved = (frame.joints - before) / TICK_S                  # clamped at the world's joint limits too
            acceleration = (moved - self.velocity) / TICK_S
            self.velocity = moved
            blocked = frame.contact or np.any(np.abs(moved - wanted) > 1e-9)
            free = p.kv * moved + p.kc * np.sign(moved) + p.ka * np.clip(acceleration, -5, 5)
            push = p.kc * np.sign(goal) + p.k_stall * (goal - moved)
            current = np.where(blocked & (np.abs(goal) > 0), push, free)
            torque = np.array([self.servos[i].torque_on for i in self.order])
            current = np.where(torque, current, 0.0) + self.rng.normal(0.0, p.noise, 2)
            self.current = np.clip(current, -p.limit, p.limit)
            self.ticks += 1
            self._sync_present()

    def _sync_present(self) -> None:
        joints = self.antenna.frame.joints
        for j, servo_id in enumerate(self.order):
            servo = self.servos[servo_id]
            servo.set('present_position', servo.zero + servo.direction * int(round(joints[j] / POSITION_UNIT)))
            servo.set('present_velocity', servo.direction * int(round(self.velocity[j] / VELOCITY_UNIT)))
            servo.set('present_current', servo.direction * servo.present_126(self.current[j]))
            servo.set('moving', int(abs(self.velocity[j]) > VELOCITY_UNIT))
            servo.set('realtime_tick', int(self.ticks * TICK_S * 1000) % 32768)

    def _apply_faults(self) -> None:
        if self.first_torque_on is None:
            return
        elapsed = time.monotonic() - self.first_torque_on
        for servo_id, after in self.faults.silent_after.items():
            if servo_id in self.servos:
                lasting = self.faults.silent_for.get(servo_id)
                self.servos[servo_id].silent = elapsed >= after and (lasting is None or elapsed < after + lasting)
        for servo_id, after in self.faults.overload_after.items():
            servo = self.servos.get(servo_id)
            if servo is not None and elapsed >= after and servo_id not in self.overloaded:
                self.overloaded.add(servo_id)
                servo.set('hardware_error_status', OVERLOAD_ERROR)
                servo.set('torque_enable', 0)          # an X-series turns its torque off on a hardware error
