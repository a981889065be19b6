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
- the Bus Watchdog (98, firmware 38 on): armed with 1..127 (20 ms units), a servo whose torque is
  on and that has had no instruction packet for that long stops (Goal Velocity 0), latches -1 and
  refuses goal writes (data range error) until 0 is written, as the e-Manual describes;
- faults on demand: a servo that stops answering after some seconds, one that loses every k-th
  status from power-on (start-up included), or one that latches a
  hardware error (then it turns its own torque off, as an X-series does on overload).

A pseudo-terminal has no line speed: any baud rate the driver sets works, and bytes arrive
as fast as the processes exchange them (a real 1 Mbaud bus adds ~10 µs a byte).

Every write that reaches a servo's table is logged as one JSON line (``WriteLog``) with the
monotonic time, so a test reads what the driver actually put on the bus.
"""
from __future__ import annotations

from sim_bridge.dynamixel_emulator.bus import MAX_BEHIND_S, TICK_S, EmulatedAntennaBus
from sim_bridge.dynamixel_emulator.faults import Faults
from sim_bridge.dynamixel_emulator.physics import ServoPhysics
from sim_bridge.dynamixel_emulator.protocol import (ACCESS_ERROR, ALERT, BROADCAST_ID, CRC_ERROR, DATA_LENGTH_ERROR,
                                                    DATA_LIMIT_ERROR, DATA_RANGE_ERROR, HEADER, INSTRUCTION_ERROR, PING,
                                                    READ, REBOOT, RESULT_FAIL, STATUS, SYNC_READ, SYNC_WRITE, WRITE,
                                                    PacketReader, Received, crc16, packet, status_packet, stuff, unstuff)
from sim_bridge.dynamixel_emulator.servo import (EMULATED_MODELS, FIELDS, LOAD_FULL_SCALE_A, OVERLOAD_ERROR,
                                                 POSITION_UNIT, TABLE_SIZE, VELOCITY_UNIT, EmulatedServo, WriteLog)

__all__ = [
    'MAX_BEHIND_S',
    'TICK_S',
    'EmulatedAntennaBus',
    'Faults',
    'ServoPhysics',
    'ACCESS_ERROR',
    'ALERT',
    'BROADCAST_ID',
    'CRC_ERROR',
    'DATA_LENGTH_ERROR',
    'DATA_LIMIT_ERROR',
    'DATA_RANGE_ERROR',
    'HEADER',
    'INSTRUCTION_ERROR',
    'PING',
    'READ',
    'REBOOT',
    'RESULT_FAIL',
    'STATUS',
    'SYNC_READ',
    'SYNC_WRITE',
    'WRITE',
    'PacketReader',
    'Received',
    'crc16',
    'packet',
    'status_packet',
    'stuff',
    'unstuff',
    'EMULATED_MODELS',
    'FIELDS',
    'LOAD_FULL_SCALE_A',
    'OVERLOAD_ERROR',
    'POSITION_UNIT',
    'TABLE_SIZE',
    'VELOCITY_UNIT',
    'EmulatedServo',
    'WriteLog',
]
