"""One emulated X-series servo: its control table (protocol 2.0 addresses), the access rules
of its fields, the models it can be, and the log of every write that reaches it."""
from __future__ import annotations

import json
import math
import time

from sim_bridge.dynamixel_emulator.protocol import ACCESS_ERROR, ALERT, DATA_LIMIT_ERROR, DATA_RANGE_ERROR, RESULT_FAIL

# Hardware Error Status bits (address 70)
OVERLOAD_ERROR = 0x20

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
    'bus_watchdog': (98, 1, True, False), 'goal_current': (102, 2, True, False), 'goal_velocity': (104, 4, True, False),
    'profile_acceleration': (108, 4, True, False), 'profile_velocity': (112, 4, True, False),
    'goal_position': (116, 4, True, False), 'realtime_tick': (120, 2, False, False), 'moving': (122, 1, False, False),
    'present_current': (126, 2, False, False), 'present_velocity': (128, 4, False, False),
    'present_position': (132, 4, False, False), 'present_input_voltage': (144, 2, False, False),
    'present_temperature': (146, 1, False, False),
}
TABLE_SIZE = 147
# Bus Watchdog (98): 1..127 arm it in units of this [s]; the servo then stops when no instruction
# packet has come for that long with torque on, sets -1 and refuses goal writes until 0 is written.
WATCHDOG_UNIT_S = 0.020
WATCHDOG_TRIPPED = -1
GOAL_FIELDS = ('goal_current', 'goal_velocity', 'goal_position')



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
        self.heard_s = time.monotonic()             # the last instruction packet this servo received

    def hear(self, now_s: float) -> bool:
        """An instruction packet reached this servo at ``now_s``: its watchdog fires first if the
        silence before it was too long (as a servo's own timer would have); True if it fired."""
        fired = self.watch(now_s)
        self.heard_s = now_s
        return fired

    def watch(self, now_s: float) -> bool:
        """The Bus Watchdog's check: with torque on and 1..127 set, a silence longer than that stops
        the servo (Goal Velocity 0) and latches -1. True if it fired now."""
        setting = self.get('bus_watchdog')
        if not (self.torque_on and 0 < setting and now_s - self.heard_s > setting * WATCHDOG_UNIT_S):
            return False
        self.set('goal_velocity', 0)
        self.set('bus_watchdog', WATCHDOG_TRIPPED)
        return True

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
        if self.get('bus_watchdog') == WATCHDOG_TRIPPED and any(name in GOAL_FIELDS for name, _ in touched):
            return DATA_RANGE_ERROR                 # goals are read-only until the watchdog is cleared (0)
        if any(name == 'bus_watchdog' for name, _ in touched):
            value = _signed(data[FIELDS['bus_watchdog'][0] - address], 1)
            if not 0 <= value <= 127:
                return DATA_LIMIT_ERROR             # 0 clears and disarms, 1..127 arm; -1 is the servo's to set
        if any(name == 'goal_velocity' for name, _ in touched):
            start = FIELDS['goal_velocity'][0] - address
            goal = _signed(int.from_bytes(data[start:start + 4], 'little'), 4)
            if abs(goal) > self.get('velocity_limit'):
                return DATA_LIMIT_ERROR
        self.table[address:address + len(data)] = data
        return 0

    def alert(self) -> int:
        return ALERT if self.get('hardware_error_status') else 0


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
