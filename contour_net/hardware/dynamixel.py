"""Dynamixel X-series servos as the antenna's joints, through the vendor's dynamixel-sdk (protocol 2.0).

The ROS-free core of dynamixel_node: joint angles, velocities and currents in SI units out,
joint velocities in, and the safety rules that keep the servos from hurting the antenna
(``JointGuard``). One antenna has two servos, a head of two antennae four, all on one bus. Per
control period the driver sends one SYNC_READ (Realtime Tick, Present Current, Velocity and
Position of every servo: 16 bytes each from address 120) and one SYNC_WRITE (Goal Velocity of
every servo).

Mounting: joint angle = direction * (Present Position - zero) * 2 pi / 4096, so the servo's
horn may sit at any tick for the antenna's straight-ahead pose and turn either way.
"""
from __future__ import annotations

import math
import os
import termios
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# X-series control table (protocol 2.0; XM430/XL430/XH430 share these addresses)
ADDR_MODEL_NUMBER, ADDR_OPERATING_MODE, ADDR_VELOCITY_LIMIT = 0, 11, 44
ADDR_TORQUE_ENABLE, ADDR_HARDWARE_ERROR = 64, 70
ADDR_BUS_WATCHDOG = 98                  # 0 off (and clears a trip), 1..127 armed in WATCHDOG_UNIT_S, -1 tripped
WATCHDOG_UNIT_S = 0.020
WATCHDOG_MAX_S = 127 * WATCHDOG_UNIT_S
WATCHDOG_TRIPPED = -1
ADDR_GOAL_VELOCITY = 104
ADDR_PRESENT = 126                      # Present Current (2), Present Velocity (4), Present Position (4)
PRESENT_LENGTH = 10
# The period's read: from Realtime Tick (120, 2 bytes: the servo's own clock, ms mod 32768) past
# Moving, Moving Status and Present PWM to the end of Present Position.
ADDR_REALTIME_TICK = 120
READ_LENGTH = ADDR_PRESENT + PRESENT_LENGTH - ADDR_REALTIME_TICK
TICK_WRAP = 32768                       # Realtime Tick counts ms modulo this
VELOCITY_MODE = 1
VELOCITY_UNIT = 0.229 * 2 * math.pi / 60    # rad/s per velocity unit (0.229 rev/min)
POSITION_UNIT = 2 * math.pi / 4096          # rad per position unit
TORQUE_OFF_ATTEMPTS = 3                      # a torque-off write not confirmed is sent again, this often in all
REBOOT_TIMEOUT_S = 2.0                       # a rebooted servo answers again within this (X series: ~0.5 s)
ALERT_BIT = 0x80                             # status error field: a hardware error is latched
HARDWARE_ERROR_BITS = {0: 'input voltage', 2: 'overheating', 3: 'motor encoder', 4: 'electrical shock',
                       5: 'overload'}
SERVO_COUNTS = (2, 4)                        # one antenna's two joints, or a head's four
STATUS_ERRORS = {1: 'result fail', 2: 'instruction error', 3: 'CRC error', 4: 'data range error',
                 5: 'data length error', 6: 'data limit error', 7: 'access error'}


@dataclass(frozen=True)
class ServoModel:
    """What the driver needs to know of an X-series model: its name, and what address 126 holds."""

    name: str
    current_unit: float | None      # A per Present Current unit; None: it is Present Load (0.1 %), not current

    @property
    def reports_current(self) -> bool:
        return self.current_unit is not None


# The X-series servos this driver knows, by the model number each answers a ping with (ROBOTIS
# e-Manual control tables). The XL430 and XC430 families report load, not motor current.
SERVO_MODELS = {
    1020: ServoModel('XM430-W350', 2.69e-3), 1030: ServoModel('XM430-W210', 2.69e-3),
    1120: ServoModel('XM540-W270', 2.69e-3), 1130: ServoModel('XM540-W150', 2.69e-3),
    1010: ServoModel('XH430-W350', 1.34e-3), 1000: ServoModel('XH430-W210', 1.34e-3),
    1200: ServoModel('XL330-M288', 1.0e-3), 1190: ServoModel('XL330-M077', 1.0e-3),
    1060: ServoModel('XL430-W250', None), 1090: ServoModel('2XL430-W250', None),
    1070: ServoModel('XC430-W150', None), 1160: ServoModel('2XC430-W250', None),
}


def models_reporting_current() -> list:
    """The families (XM430, ...) of SERVO_MODELS whose servos report motor current."""
    return list(dict.fromkeys(m.name.split('-')[0] for m in SERVO_MODELS.values() if m.reports_current))


class DynamixelError(RuntimeError):
    """The bus or a servo cannot be used; the message says which and why."""


class PortLost(DynamixelError):
    """The serial port failed under the driver (unplugged adapter, closed pseudo-terminal)."""


class ServoSilent(DynamixelError):
    def __init__(self, servo_id: int, detail: str):
        super().__init__(f'servo {servo_id} stopped answering ({detail})')
        self.servo_id = servo_id


class ServoHardwareError(DynamixelError):
    def __init__(self, servo_id: int, bits: int):
        names = [name for bit, name in HARDWARE_ERROR_BITS.items() if bits & (1 << bit)] or ['unknown']
        super().__init__(f'servo {servo_id} reports a hardware error: {", ".join(names)} (status 0x{bits:02x})')
        self.servo_id, self.bits = servo_id, bits


class MountError(ValueError):
    """A servo mount that cannot be: ``setting`` names the node setting it came from."""

    def __init__(self, setting: str, reason: str):
        super().__init__(reason)
        self.setting = setting


@dataclass(frozen=True)
class ServoMount:
    """Which servo is a joint and how its horn is mounted."""

    servo_id: int
    zero: int            # Present Position at joint angle 0 [position units]
    direction: int       # +1 or -1

    def __post_init__(self):
        if not 0 <= self.servo_id <= 252:
            raise MountError('ids', f'servo id must be 0-252, got {self.servo_id}')
        if self.direction not in (1, -1):
            raise MountError('directions', f'direction must be 1 or -1, got {self.direction}')


@dataclass
class JointReading:
    position: np.ndarray     # rad
    velocity: np.ndarray     # rad/s
    current: np.ndarray      # A; NaN for a servo that reports load, not current
    alerts: list             # ids whose status had the hardware-error alert bit
    servo_ms: int | None = None   # the first servo's Realtime Tick: when it sampled, by its own clock [ms mod TICK_WRAP]


class ServoClock:
    """The first servo's Realtime Tick, unwrapped: when each reading was sampled, in ns of the
    servo's own clock. Timing by the servo, a late host or an emulator behind real time changes
    the stamps as it changes what the servo did between them (calibrate-contact integrates the
    velocity over them)."""

    def __init__(self):
        self._last = None
        self._base_ms = 0

    def stamp_ns(self, servo_ms: int) -> int:
        if self._last is not None and servo_ms < self._last:
            self._base_ms += TICK_WRAP
        self._last = int(servo_ms)
        return (self._base_ms + int(servo_ms)) * 1_000_000


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def decode_present(raw: bytes, mount: ServoMount, current_unit: float | None) -> tuple:
    """(current [A] or NaN for a load servo, velocity [rad/s], position [rad]) of one servo's
    Present Current, Velocity and Position (the 10 bytes at address 126), in joint terms."""
    current = mount.direction * _signed(int.from_bytes(raw[0:2], 'little'), 16) * current_unit if current_unit \
        else np.nan
    velocity = mount.direction * _signed(int.from_bytes(raw[2:6], 'little'), 32) * VELOCITY_UNIT
    ticks = _signed(int.from_bytes(raw[6:10], 'little'), 32)
    return current, velocity, mount.direction * (ticks - mount.zero) * POSITION_UNIT


def goal_units(mounts, limits, velocity) -> list:
    """Joint velocities [rad/s] as each servo's Goal Velocity units, within its Velocity Limit."""
    return [int(np.clip(round(mount.direction * float(v) / VELOCITY_UNIT), -limit, limit))
            for mount, limit, v in zip(mounts, limits, velocity)]


class DynamixelAntenna:
    """The joint servos on one port (two: an antenna; four: a head of two). Every failure raises
    DynamixelError naming the servo.

    A noisy bus loses a status now and then: a one-servo transaction (ping, read, write) whose
    status did not come, or came corrupt, is asked again for up to ``patience_s`` (the driver's
    error_timeout) before the servo counts as silent. Each instruction asked again is one that
    is safe to repeat: a register read, a register write of the same value, a ping."""

    def __init__(self, port: str, baud_rate: int, mounts: list, patience_s: float = 0.0, watchdog_s: float = 0.0):
        import dynamixel_sdk as sdk      # the vendor's SDK (pyserial underneath)
        if not (math.isfinite(watchdog_s) and 0.0 <= watchdog_s <= WATCHDOG_MAX_S):
            raise ValueError(f'the bus watchdog is 0 (off) to {WATCHDOG_MAX_S:g} s, got {watchdog_s!r}')
        self.sdk = sdk
        if len(mounts) not in SERVO_COUNTS or len({m.servo_id for m in mounts}) != len(mounts):
            raise ValueError(f'an antenna needs two servos and a head of two four, each with its own id; got ids '
                             f'{[m.servo_id for m in mounts]}')
        self.mounts = list(mounts)
        self.ids = [m.servo_id for m in mounts]
        self.port_name, self.baud_rate = port, int(baud_rate)
        self.port = sdk.PortHandler(port)
        self.packets = sdk.PacketHandler(2.0)
        self.reader = sdk.GroupSyncRead(self.port, self.packets, ADDR_REALTIME_TICK, READ_LENGTH)
        self.writer = sdk.GroupSyncWrite(self.port, self.packets, ADDR_GOAL_VELOCITY, 4)
        for servo_id in self.ids:
            self.reader.addParam(servo_id)
            self.writer.addParam(servo_id, bytes(4))
        self.velocity_limit = {}            # id -> velocity units
        self.models = {}                    # id -> ServoModel, from the ping at open
        self.torque = {servo_id: False for servo_id in self.ids}
        self.is_open = False
        self.patience_s = float(patience_s)
        self.lost_statuses = 0              # statuses that did not come (or came corrupt) and were asked again
        self._lost = (sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT)
        # Bus Watchdog: each servo stops by itself after this long without a packet (a driver
        # killed, hung or stalled); the units it is armed with, 0 for off
        self.watchdog_units = math.ceil(round(watchdog_s / WATCHDOG_UNIT_S, 6))
        self.watchdog_trips = []            # ids of servos whose watchdog stopped them, found and re-armed
        self._spoke_s = time.monotonic()    # the last packet this driver sent
        self._watchdog_unchecked = False    # silent long enough that a servo may have stopped itself
        self._checking_watchdog = False

    # --- start ---------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port and find every servo; refuse with the reason if anything is missing."""
        try:
            opened = self.port.openPort()
        except Exception as exc:                              # pyserial's SerialException, OSError
            raise DynamixelError(f'cannot open port {self.port_name}: {exc}') from None
        if not opened or not self.port.setBaudRate(self.baud_rate):
            raise DynamixelError(f'cannot open port {self.port_name} at {self.baud_rate} baud '
                                 f'(a Dynamixel rate such as 57600 or 1000000 is needed)')
        self.is_open = True
        for servo_id in self.ids:
            model, result, error = self._asked(lambda: self.packets.ping(self.port, servo_id))
            if result != self.sdk.COMM_SUCCESS:
                raise DynamixelError(f'servo {servo_id} does not answer on {self.port_name} at {self.baud_rate} baud '
                                     f'({self.packets.getTxRxResult(result)}): check its id, baud rate and power')
            if model not in SERVO_MODELS:
                raise DynamixelError(f'servo {servo_id} is a model {model}, not an X-series servo this driver knows '
                                     f'({", ".join(m.name for m in SERVO_MODELS.values())})')
            self.models[servo_id] = SERVO_MODELS[model]
            if error & ALERT_BIT:
                raise ServoHardwareError(servo_id, self._read(servo_id, ADDR_HARDWARE_ERROR, 1))

    @property
    def reports_current(self) -> bool:
        """Whether every servo reports motor current (else ``JointReading.current`` is NaN for some)."""
        return all(model.reports_current for model in self.models.values())

    def configure(self) -> None:
        """Every servo set up for the driver (``_set_up``)."""
        for servo_id in self.ids:
            self._set_up(servo_id)

    def _set_up(self, servo_id: int) -> None:
        """Torque off, velocity operating mode, the servo's own velocity limit read back, and its
        Bus Watchdog cleared (a driver that died before left it tripped, goals refused) and armed."""
        self._write(servo_id, ADDR_TORQUE_ENABLE, 1, 0)
        self.torque[servo_id] = False
        self._write(servo_id, ADDR_OPERATING_MODE, 1, VELOCITY_MODE)
        self.velocity_limit[servo_id] = self._read(servo_id, ADDR_VELOCITY_LIMIT, 4)
        self._write(servo_id, ADDR_BUS_WATCHDOG, 1, 0)
        if self.watchdog_units:
            self._write(servo_id, ADDR_BUS_WATCHDOG, 1, self.watchdog_units)

    @property
    def watchdog_s(self) -> float:
        return self.watchdog_units * WATCHDOG_UNIT_S

    def _after_silence(self) -> None:
        """Before a packet: if this driver was silent for half the watchdog or more (a stall), a
        servo may have stopped itself and refuse goals, which a sync write would never hear: each
        is asked, and one that tripped is cleared and armed again (its id in watchdog_trips). A
        check cut short by a lost status is made again before the next packet."""
        now = time.monotonic()
        if self.watchdog_units and now - self._spoke_s >= 0.5 * self.watchdog_s:
            self._watchdog_unchecked = True
        self._spoke_s = now
        if not self._watchdog_unchecked or self._checking_watchdog:
            return
        self._checking_watchdog = True          # its own reads and writes come back here
        try:
            for servo_id in self.ids:
                if self._read(servo_id, ADDR_BUS_WATCHDOG, 1) == WATCHDOG_TRIPPED:
                    self._write(servo_id, ADDR_BUS_WATCHDOG, 1, 0)
                    self._write(servo_id, ADDR_BUS_WATCHDOG, 1, self.watchdog_units)
                    self.watchdog_trips.append(servo_id)
            self._watchdog_unchecked = False
        finally:
            self._checking_watchdog = False

    # --- each period ---------------------------------------------------------------------------
    @contextmanager
    def _port(self):
        """The serial layer's own errors (pyserial's, termios's) as PortLost naming the port."""
        try:
            yield
        except (OSError, termios.error) as exc:
            raise PortLost(f'port {self.port_name} failed: {exc}') from None

    def read(self, patient: bool = False) -> JointReading:
        """One SYNC_READ of every servo; ServoSilent names the first one that did not answer.
        ``patient``: asked again within patience_s (the start-up's first read; each period
        has its own window, error_timeout over missed reads, in the driver)."""
        deadline = time.monotonic() + (self.patience_s if patient else 0.0)
        while True:
            try:
                with self._port():
                    return self._read_present()
            except ServoSilent:
                if time.monotonic() >= deadline:
                    raise
                self.lost_statuses += 1

    def _read_present(self) -> JointReading:
        self._after_silence()
        result = self.reader.txPacket()
        if result != self.sdk.COMM_SUCCESS:
            raise DynamixelError(f'sync read not sent on {self.port_name}: {self.packets.getTxRxResult(result)}')
        n = len(self.mounts)
        position, velocity, current, alerts, servo_ms = np.zeros(n), np.zeros(n), np.zeros(n), [], None
        for j, mount in enumerate(self.mounts):
            data, result, error = self.packets.readRx(self.port, mount.servo_id, READ_LENGTH)
            if result != self.sdk.COMM_SUCCESS:
                raise ServoSilent(mount.servo_id, self.packets.getTxRxResult(result))
            data = bytes(data)
            current[j], velocity[j], position[j] = decode_present(data[ADDR_PRESENT - ADDR_REALTIME_TICK:], mount,
                                                                 self.models[mount.servo_id].current_unit)
            if j == 0:
                servo_ms = int.from_bytes(data[:2], 'little')
            if error & ALERT_BIT:
                alerts.append(mount.servo_id)
        return JointReading(position, velocity, current, alerts, servo_ms)

    def goal_units(self, velocity) -> list:
        """Joint velocities [rad/s] as Goal Velocity units, each within its servo's Velocity Limit."""
        return goal_units(self.mounts, [self.velocity_limit.get(m.servo_id, 0) for m in self.mounts], velocity)

    def write_velocity(self, velocity) -> None:
        """One SYNC_WRITE of Goal Velocity (no answer comes: a sync write has no status)."""
        velocity = np.asarray(velocity, float)
        if velocity.shape != (len(self.mounts),) or not np.all(np.isfinite(velocity)):
            raise ValueError(f'joint velocity must be {len(self.mounts)} finite numbers, got {velocity.tolist()}')
        for servo_id, units in zip(self.ids, self.goal_units(velocity)):
            self.writer.changeParam(servo_id, (units % (1 << 32)).to_bytes(4, 'little'))
        with self._port():
            self._after_silence()
            result = self.writer.txPacket()
        if result != self.sdk.COMM_SUCCESS:
            raise DynamixelError(f'sync write not sent on {self.port_name}: {self.packets.getTxRxResult(result)}')

    def set_torque(self, servo_id: int, on: bool) -> None:
        self._write(servo_id, ADDR_TORQUE_ENABLE, 1, int(on))
        self.torque[servo_id] = bool(on)

    def hardware_error(self, servo_id: int) -> ServoHardwareError:
        return ServoHardwareError(servo_id, self._read(servo_id, ADDR_HARDWARE_ERROR, 1))

    def reboot(self, servo_id: int, timeout_s: float = REBOOT_TIMEOUT_S) -> None:
        """REBOOT one servo (it clears a latched hardware error), wait until it answers a ping
        again, and set it up as ``configure`` does (``_set_up``: a reboot clears its RAM). DynamixelError
        if it does not come back within ``timeout_s`` or still reports the error."""
        with self._port():
            result, error = self.packets.reboot(self.port, servo_id)
        if result not in self._lost:                # a lost status: the pings below tell whether it rebooted
            self._check(servo_id, 'reboot', result, error & ~ALERT_BIT)
        self.torque[servo_id] = False
        deadline = time.monotonic() + timeout_s
        while True:
            with self._port():
                _, result, error = self.packets.ping(self.port, servo_id)
            if result == self.sdk.COMM_SUCCESS:
                break
            if time.monotonic() > deadline:
                raise ServoSilent(servo_id, f'not back {timeout_s:g} s after a reboot')
        if error & ALERT_BIT:
            raise self.hardware_error(servo_id)
        self._set_up(servo_id)

    # --- stop ----------------------------------------------------------------------------------
    def torque_off_all(self, skip=(), attempts: int = TORQUE_OFF_ATTEMPTS) -> list:
        """Best effort, servo by servo: torque off, asked again when a servo does not confirm
        (one lost status must not leave a servo powered); the ids that confirmed it."""
        done = []
        for servo_id in self.ids:
            if servo_id in skip or not self.is_open:
                continue
            for _attempt in range(attempts):
                try:
                    self._write(servo_id, ADDR_TORQUE_ENABLE, 1, 0, patient=False)   # a stop does not wait
                except PortLost:
                    return done                     # nothing more can reach any servo
                except DynamixelError:
                    continue
                self.torque[servo_id] = False
                done.append(servo_id)
                break
        return done

    def disarm_watchdog(self) -> None:
        """Best effort, after torque off: the Bus Watchdog back to off, so another tool that turns
        torque on later does not find the servo stopping by itself."""
        for servo_id in self.ids:
            if not (self.is_open and self.watchdog_units):
                return
            try:
                self._write(servo_id, ADDR_BUS_WATCHDOG, 1, 0, patient=False)
            except PortLost:
                return
            except DynamixelError:
                continue

    def close(self) -> None:
        if self.is_open:
            self.is_open = False
            try:
                self.port.closePort()
            except (OSError, termios.error):
                pass                        # the port is gone already: nothing left to close

    # --- one servo -----------------------------------------------------------------------------
    def _asked(self, transaction, patient: bool = True) -> tuple:
        """``transaction()``'s (..., result, error), asked again while its status is lost, for up
        to patience_s; the last answer, lost or not, when that runs out."""
        deadline = time.monotonic() + (self.patience_s if patient else 0.0)
        while True:
            with self._port():
                if patient:
                    self._after_silence()       # whichever packet comes first after a stall
                else:
                    self._spoke_s = time.monotonic()    # a stop does not wait for the check
                try:
                    answer = transaction()
                except IndexError:
                    # dynamixel-sdk indexes a status with fewer parameters than the instruction asks for
                    # (a late status of an earlier packet, taken for this one's) past its end
                    if time.monotonic() >= deadline:
                        raise DynamixelError(f'a servo on {self.port_name} kept answering with a status too short '
                                             f'for the instruction (late statuses of earlier packets)') from None
                    self.lost_statuses += 1
                    continue
            if answer[-2] not in self._lost or time.monotonic() >= deadline:
                return answer
            self.lost_statuses += 1

    def _write(self, servo_id: int, address: int, size: int, value: int, patient: bool = True) -> None:
        write = {1: self.packets.write1ByteTxRx, 2: self.packets.write2ByteTxRx, 4: self.packets.write4ByteTxRx}[size]
        result, error = self._asked(lambda: write(self.port, servo_id, address, value % (1 << (8 * size))), patient)
        self._check(servo_id, f'write of {value} at address {address}', result, error)

    def _read(self, servo_id: int, address: int, size: int) -> int:
        read = {1: self.packets.read1ByteTxRx, 2: self.packets.read2ByteTxRx, 4: self.packets.read4ByteTxRx}[size]
        value, result, error = self._asked(lambda: read(self.port, servo_id, address))
        self._check(servo_id, f'read at address {address}', result, error & ~ALERT_BIT)
        return _signed(int(value), 8 * size)

    def _check(self, servo_id: int, what: str, result: int, error: int) -> None:
        if result != self.sdk.COMM_SUCCESS:
            raise ServoSilent(servo_id, f'{what}: {self.packets.getTxRxResult(result)}')
        number = error & ~ALERT_BIT
        if number:
            raise DynamixelError(f'servo {servo_id} refused the {what}: {STATUS_ERRORS.get(number, number)}')


class RebootBudget:
    """At most ``limit`` reboots within any ``window_s``: a servo that keeps failing is not rebooted
    for ever (a stalled joint overloads again at once), and the driver stops instead."""

    def __init__(self, limit: int, window_s: float):
        self.limit, self.window_s = int(limit), float(window_s)
        self.times: list[float] = []

    def take(self, now_s: float | None = None) -> bool:
        """Whether a reboot may go now (and count it)."""
        now_s = time.monotonic() if now_s is None else now_s
        self.times = [t for t in self.times if now_s - t < self.window_s]
        if len(self.times) >= self.limit:
            return False
        self.times.append(now_s)
        return True


def wait_for_port(port: str, timeout_s: float, poll_s: float = 0.02) -> bool:
    """Whether ``port`` exists within ``timeout_s``: a USB adapter still being enumerated, or an
    emulator's link made by a process started beside the driver. A dangling link counts as absent."""
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(port):
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def latency_timer_warning(port: str, sysfs: Path = Path('/sys')) -> str | None:
    """For a USB serial adapter (FTDI, as in the U2D2) whose ``latency_timer`` is above 1 ms, the
    warning and its fix: at the Linux default of 16 ms each status waits up to 16 ms in the
    adapter, which breaks sync reads at the control rate. None where there is no such file."""
    device = Path(os.path.realpath(port)).name
    path = sysfs / 'bus' / 'usb-serial' / 'devices' / device / 'latency_timer'
    try:
        value = int(path.read_text().strip())
    except (OSError, ValueError):
        return None
    if value <= 1:
        return None
    return (f'{port} ({device}): the USB serial adapter\'s latency_timer is {value} ms, so every status waits up to '
            f'{value} ms in the adapter and sync reads may miss their window; set it to 1 ms: '
            f'echo 1 | sudo tee {path}  (for good: a udev rule, ATTR{{latency_timer}}="1")')


class JointGuard:
    """The command rules between the CPG and the servos: clamp to +-max velocity, and no motion
    past a joint limit: a joint at its limit commanded further out gets zero velocity and its
    torque off (``allowed`` False) until a command moves it back inside."""

    def __init__(self, lower, upper, max_velocity: float):
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        if self.lower.ndim != 1 or self.lower.shape != self.upper.shape or not np.all(self.lower < self.upper):
            raise ValueError(f'joint limits need lower < upper for every joint, got {self.lower.tolist()}, '
                             f'{self.upper.tolist()}')
        if not (math.isfinite(max_velocity) and max_velocity > 0):
            raise ValueError(f'max_joint_velocity must be > 0, got {max_velocity!r}')
        self.max_velocity = float(max_velocity)

    def apply(self, position, velocity):
        """(velocity to send, per-joint torque allowed) for a checked command at ``position``."""
        velocity = np.clip(np.asarray(velocity, float), -self.max_velocity, self.max_velocity)
        position = np.asarray(position, float)
        outward = ((position >= self.upper) & (velocity > 0)) | ((position <= self.lower) & (velocity < 0))
        return np.where(outward, 0.0, velocity), ~outward
