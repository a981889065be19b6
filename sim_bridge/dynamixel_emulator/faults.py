"""Faults the emulated bus injects on demand: silences, lost statuses, a latched overload."""
from __future__ import annotations

from dataclasses import dataclass, field

from sim_bridge.dynamixel_emulator.servo import OVERLOAD_ERROR

@dataclass
class Faults:
    """Faults to emulate, in seconds after the first torque enable: id -> time. A silence lasts
    ``silent_for[id]`` seconds (a burst of lost statuses, as on a noisy bus), or for good where
    not given; an overload latches once (a reboot clears it for good). ``lose_every[id] = k``
    loses that servo's every k-th status from power-on, start-up included (noise on the return
    line: the instruction itself was carried out). ``late_every[id] = k`` sends that servo's every
    k-th status to a packet of its own (ping, read, write) late: after the status of the packet
    that follows (the driver's retry), just before the next one's, as a stalled bus would."""

    silent_after: dict = field(default_factory=dict)
    silent_for: dict = field(default_factory=dict)
    overload_after: dict = field(default_factory=dict)
    lose_every: dict = field(default_factory=dict)
    late_every: dict = field(default_factory=dict)


class FaultInjector:
    """One bus's faults as they happen: which overloads have latched, how many statuses were lost."""

    def __init__(self, faults: Faults):
        self.faults = faults
        self.overloaded = set()                 # servos whose overload has latched (once each)
        self.statuses_sent, self.statuses_lost = {}, {}     # per servo, where lose_every applies
        self.own_statuses = {}                  # per servo, where late_every applies
        self.held = {}                          # servo -> [its late status, statuses still to go before it]
        self.statuses_late = {}

    def loses(self, servo_id: int) -> bool:
        """Whether this status of ``servo_id`` is one ``lose_every`` loses (and count it)."""
        every = self.faults.lose_every.get(servo_id)
        if not every:
            return False
        self.statuses_sent[servo_id] = self.statuses_sent.get(servo_id, 0) + 1
        lost = self.statuses_sent[servo_id] % every == 0
        self.statuses_lost[servo_id] = self.statuses_lost.get(servo_id, 0) + lost
        return lost

    def in_turn(self, reply: bytes) -> list:
        """What goes on the line for ``reply``, a servo's status to a packet of its own, under
        late_every: nothing (held), or a held late status first and then it."""
        servo_id = reply[4]
        every = self.faults.late_every.get(servo_id)
        if not every:
            return [reply]
        out = []
        held = self.held.get(servo_id)
        if held is not None:
            if held[1] == 0:
                out.append(held[0])
                del self.held[servo_id]
            else:
                held[1] -= 1
        self.own_statuses[servo_id] = self.own_statuses.get(servo_id, 0) + 1
        if self.own_statuses[servo_id] % every == 0 and servo_id not in self.held:
            self.held[servo_id] = [reply, 1]
            self.statuses_late[servo_id] = self.statuses_late.get(servo_id, 0) + 1
            return out
        return out + [reply]

    def apply(self, servos: dict, elapsed: float) -> None:
        """Silence or overload the servos whose time has come, ``elapsed`` s after the first torque on."""
        for servo_id, after in self.faults.silent_after.items():
            if servo_id in servos:
                lasting = self.faults.silent_for.get(servo_id)
                servos[servo_id].silent = elapsed >= after and (lasting is None or elapsed < after + lasting)
        for servo_id, after in self.faults.overload_after.items():
            servo = servos.get(servo_id)
            if servo is not None and elapsed >= after and servo_id not in self.overloaded:
                self.overloaded.add(servo_id)
                servo.set('hardware_error_status', OVERLOAD_ERROR)
                servo.set('torque_enable', 0)          # an X-series turns its torque off on a hardware error
