"""Protocol 2.0 framing as the emulated servos speak it: header, byte stuffing, CRC-16 and the
instruction and error codes, written from the ROBOTIS specification (no dynamixel-sdk)."""
from __future__ import annotations

from dataclasses import dataclass

HEADER = bytes((0xFF, 0xFF, 0xFD, 0x00))
BROADCAST_ID = 0xFE
PING, READ, WRITE, REBOOT, STATUS, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x08, 0x55, 0x82, 0x83
# status error field (protocol 2.0): the low 7 bits a number, bit 7 the hardware-error alert
RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE_ERROR, DATA_LENGTH_ERROR, DATA_LIMIT_ERROR, ACCESS_ERROR = range(1, 8)
ALERT = 0x80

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
