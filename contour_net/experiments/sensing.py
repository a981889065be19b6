"""Scans as the robot senses them, without ROS: the emulated servos on a flexible shaft, read
and commanded as the driver does, contact and distance from the currents as contact_node does,
and the CPG (issue 41, item 3).

One period of ``SensedChain.step`` is what the hardware-in-the-loop system does in one driver
period, with the same code on both sides of the bus:

- the emulator: ``EmulatedAntennaBus.tick`` four times (200 Hz physics: the velocity loop's lag,
  the rod's bending torque in the current, its noise) on ``SimulatedAntenna(rod=...)``;
- the driver's decoding of Present Current, Velocity and Position from the servos' tables
  (``decode_present``) and its Goal Velocity units (``goal_units``);
- contact_node's ``CurrentContactSensor`` and ``TouchSampler`` with a ``ShaftCalibration``;
- cpg_node's ``ContourNetController`` answering each period's contact.

What the world knew is kept beside it, per period (the rod's contact, distance and load), so
events and distances can be scored against the truth (``sensing_figures``). ``BatchedSensedChain``
runs many scenes at once, each as SensedChain would; ``BusSensedChain`` puts the Dynamixel driver
and a pseudo-terminal between the chain and the servos.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contour_net.hardware.contact_distance import FlexibleShaftSensing, ShaftCalibration
from contour_net.hardware.contact_sensing import CurrentContactSensor, Hysteresis
from contour_net.hardware.dynamixel import ServoMount, decode_present, goal_units
from contour_net.model.controller import ContourNetController
from contour_net.model.params import default_params

from sim_bridge.bending_rod import RodStiffness
from sim_bridge.dynamixel_emulator import TICK_S, EmulatedAntennaBus, EmulatedServo, ServoPhysics
from sim_bridge.simulated_antenna import SimulatedAntenna

MOUNTS = (ServoMount(1, 2048, 1), ServoMount(2, 1024, -1))    # as the emulated system mounts its servos
# The emulator's default rod, as calibrate-contact measured it on the emulated bus (config/).
EMULATED_CALIBRATION = 'contact_calibration_emulated.yaml'
# The sensing experiment's emulator: its rod's EI and its motors' torque constant this far off the
# defaults, and calibrate-contact's measurement of it on the emulated bus (bench/calibrate_emulated.py),
# so that the calibration, not constants shared with the emulator, makes the distances right.
OFF_DEFAULTS = {'bending_stiffness': 1.2, 'torque_constant': 0.8}
OFF_CALIBRATION = 'contact_calibration_emulated_ei120_kt80.yaml'


def off_default_chain() -> dict:
    """The SensedChain keywords of the emulator OFF_DEFAULTS describes."""
    rod = RodStiffness(OFF_DEFAULTS['bending_stiffness'] * RodStiffness().bending_stiffness)
    return {'rod': rod, 'physics': ServoPhysics(torque_constant=OFF_DEFAULTS['torque_constant']
                                                * ServoPhysics().torque_constant)}


CURRENT_UNIT = 2.69e-3                                          # an XM430's Present Current unit [A]
VELOCITY_LIMIT = 200                                            # the emulated servos' Velocity Limit [units]


def read_tables(servos) -> tuple:
    """(position, velocity, current) of one antenna's servos as the driver decodes them from
    their tables (Present Current, Velocity and Position, one read of 10 bytes each)."""
    values = [decode_present(bytes(servo.table[126:136]), mount, CURRENT_UNIT) for servo, mount in zip(servos, MOUNTS)]
    current, velocity, position = (np.array(x) for x in zip(*values))
    return position, velocity, current


@dataclass
class SensedRun:
    """One scene's run: per period the world's contact and distance and the sensed contact; per
    sensed touch its onset period, estimate and the world's distance there."""

    shape: str
    true_contact: list = field(default_factory=list)
    true_distance: list = field(default_factory=list)
    true_load: list = field(default_factory=list)    # per period (2,): the rod's torque in current [A], at its largest
    sensed_contact: list = field(default_factory=list)
    touches: list = field(default_factory=list)      # (period, estimated distance, sigma, samples, joints)
    events: list = field(default_factory=list)       # (period, the oscillator's (x', y') then): the CPG's events
    noise: tuple = ()                                # the detector's free-motion noise per joint [A], once fitted
    rule: Hysteresis | None = None                   # and its rule


class SensedChain:
    """The emulated servos under one antenna, the driver's units, contact_node's sensing and a CPG."""

    def __init__(self, shape: str, seed: int, calibration: ShaftCalibration, rod: RodStiffness = RodStiffness(),
                 physics: ServoPhysics = ServoPhysics(), free_start_s: float = 4.0, calibration_periods: int = 150,
                 rule: Hysteresis = Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3)):
        self.params = default_params(3)
        self.antenna = SimulatedAntenna(3, shape, seed, TICK_S, free_start_s=free_start_s, rod=rod)
        self.servos = [EmulatedServo(m.servo_id, m.zero, m.direction) for m in MOUNTS]
        self.bus = EmulatedAntennaBus(self.antenna, self.servos, physics, seed=seed)
        for servo in self.servos:
            servo.set('operating_mode', 1)
            servo.set('torque_enable', 1)
        self.ticks = int(round(self.params.dt / TICK_S))
        self.physics = physics
        self.sensing = FlexibleShaftSensing(CurrentContactSensor(calibration_periods, rule, deadband=0.03), calibration)
        self.controller = ContourNetController(self.params, 1)
        self.period = 0
        self.run = SensedRun(self.antenna.shape, rule=rule)

    def read(self):
        """(position, velocity, current) as the driver decodes them from the servos' tables."""
        return read_tables(self.servos)

    def step(self) -> None:
        position, velocity, current = self.read()
        stamp_ns = self.period * int(round(self.params.dt * 1e9))
        contact, touch = self.sensing.update(stamp_ns, position, velocity, current)
        if touch is not None:
            self._record(touch)
        if not self.run.noise and self.sensing.sensor.calibrated:
            self.run.noise = tuple(float(x) for x in self.sensing.sensor.detector.model.noise)
        self.run.sensed_contact.append(contact)
        answer = self.controller.respond(np.array([contact]))
        self.controller.advance()
        if answer.event[0]:
            self.run.events.append((self.period, answer.state_derivative[0].copy()))
        self.command(answer.velocity[0])
        self.period += 1

    def command(self, velocity) -> None:
        """The period's Goal Velocity in the servos' tables, then the period's physics, keeping
        what the world knew."""
        for servo, units in zip(self.servos, goal_units(MOUNTS, (VELOCITY_LIMIT,) * 2, velocity)):
            servo.set('goal_velocity', units)
        touched, distance, load = False, math.nan, np.zeros(2)
        for _ in range(self.ticks):
            self.bus.tick()
            frame = self.antenna.frame
            if frame.contact and not touched:
                touched, distance = True, frame.distance
            load = np.maximum(load, np.abs(frame.torque) / self.physics.torque_constant)
        self.run.true_contact.append(touched)
        self.run.true_distance.append(distance)
        self.run.true_load.append(load)

    def _record(self, touch) -> None:
        _record(self.run, touch, self.params.dt)

    def close(self) -> None:
        self.antenna.close()


class _RowNoise:
    """The current readings' noise of a batch of scenes, each drawn from its own scene's generator
    in the order its bus would draw it (one draw of two per physics step)."""

    def __init__(self, generators):
        self.generators = list(generators)

    def normal(self, loc, scale, size):
        return np.concatenate([g.normal(loc, scale, size // len(self.generators)) for g in self.generators])


class BatchedSensedChain:
    """SensedChain for many scenes at once, at the batched engine's speed: one AntennaWorld of
    every scene (batched ray casts), every motor stepped together by the emulator's own
    ``ServoPhysics.respond``, one ContourNetController of N antennas; each scene's servos keep
    their control tables (written once a period, as the driver reads them once a period), their
    own noise generator and their own contact_node sensing. A scene's run ends when ``contacts``
    events have their touch (or at ``max_periods``), and its rows leave the batch. Each scene's
    run is the one SensedChain makes of it, to the period (test_sensing.py).

    ``command_delay_ticks``: each period's goal reaches the servos that many physics ticks after the
    read it answers (0: at once, as a driver in the same loop; the ROS path's messages take a few ms,
    docs/BENCHMARKS.md), the goal before it in force until then. ``push_settle``: PushedAgain's
    ``settle`` (None: its default, as contact_node runs it)."""

    def __init__(self, scenes, calibration: ShaftCalibration, contacts: int, max_periods: int = 12000,
                 rod: RodStiffness = RodStiffness(), physics: ServoPhysics = ServoPhysics(), free_start_s: float = 4.0,
                 calibration_periods: int = 150, rule: Hysteresis = Hysteresis(on=5.0, off=2.5, min_on=2, min_off=3),
                 command_delay_ticks: int = 0, push_settle: int | None = None):
        from sim_bridge.dynamixel_emulator.bus import sync_present
        from sim_bridge.simulated_antenna import scene_for
        from sim_bridge.world3d import AntennaWorld
        self.params = default_params(3)
        most = 4 * int(round(self.params.dt / TICK_S))
        if not 0 <= command_delay_ticks <= most:
            raise ValueError(f'command_delay_ticks must be in [0, {most}] (four periods), got {command_delay_ticks}')
        self.contacts, self.max_periods = int(contacts), int(max_periods)
        placed = [scene_for(3, shape, seed, free_start_s) for shape, seed in scenes]
        self.world = AntennaWorld([scene for _, scene in placed], dt=TICK_S, rod=rod)
        self.physics = physics
        self.n = len(placed)
        self.servos = [[EmulatedServo(m.servo_id, m.zero, m.direction) for m in MOUNTS] for _ in range(self.n)]
        for servos in self.servos:
            sync_present(servos, np.zeros(2), np.zeros(2), np.zeros(2), 0)
            for servo in servos:
                servo.set('operating_mode', 1)
                servo.set('torque_enable', 1)
        self.generators = [np.random.default_rng(seed) for _, seed in scenes]
        self.sensing = [FlexibleShaftSensing(CurrentContactSensor(calibration_periods, rule, deadband=0.03), calibration,
                                             push_settle) for _ in range(self.n)]
        self.runs = [SensedRun(shape, rule=rule) for shape, _ in placed]
        self.controller = ContourNetController(self.params, self.n)
        self.ticks = int(round(self.params.dt / TICK_S))
        self.command_delay_ticks = int(command_delay_ticks)
        self.goals = []                               # the latest periods' goals, newest last (rows as live)
        self.goals_kept = self.command_delay_ticks // self.ticks + 2   # the goals a tick of a period may still use
        self.velocity = np.zeros(2 * self.n)
        self.current = np.zeros(2 * self.n)
        self.live = np.arange(self.n)                 # row -> scene
        self.period = 0

    def run(self, progress=None) -> list:
        """Every scene's SensedRun; ``progress(1)`` as each ends."""
        try:
            while len(self.live):
                self.step()
                done = [row for row, i in enumerate(self.live) if self._done(i)]
                for row in done:
                    touch = self.sensing[self.live[row]].flush()
                    if touch is not None:
                        _record(self.runs[self.live[row]], touch, self.params.dt)
                    if progress:
                        progress(1)
                if done:
                    self._keep(np.setdiff1d(np.arange(len(self.live)), done))
            return self.runs
        finally:
            self.world.close()

    def _done(self, scene: int) -> bool:
        run = self.runs[scene]
        return self.period >= self.max_periods or (len(run.events) > self.contacts and
                                                   len(run.touches) >= self.contacts)

    def _keep(self, rows) -> None:
        joints = np.repeat(2 * rows, 2) + np.tile([0, 1], len(rows))
        self.world.keep(rows)
        self.controller = self.controller.take(rows)
        self.velocity, self.current = self.velocity[joints], self.current[joints]
        self.goals = [goal[joints] for goal in self.goals]
        self.live = self.live[rows]

    def step(self) -> None:
        from sim_bridge.dynamixel_emulator.bus import goal_velocity, sync_present
        stamp_ns = self.period * int(round(self.params.dt * 1e9))
        contacts = np.zeros(len(self.live), dtype=bool)
        for row, i in enumerate(self.live):
            position, velocity, current = read_tables(self.servos[i])
            sensing, run = self.sensing[i], self.runs[i]
            contacts[row], touch = sensing.update(stamp_ns, position, velocity, current)
            if touch is not None:
                _record(run, touch, self.params.dt)
            if not run.noise and sensing.sensor.calibrated:
                run.noise = tuple(float(x) for x in sensing.sensor.detector.model.noise)
            run.sensed_contact.append(bool(contacts[row]))
        answer = self.controller.respond(contacts)
        self.controller.advance()
        for row, i in enumerate(self.live):
            if answer.event[row]:
                self.runs[i].events.append((self.period, answer.state_derivative[row].copy()))
            for servo, units in zip(self.servos[i], goal_units(MOUNTS, (VELOCITY_LIMIT,) * 2, answer.velocity[row])):
                servo.set('goal_velocity', units)
        goal = np.concatenate([goal_velocity(self.servos[i]) for i in self.live])
        self.goals = (self.goals + [goal])[-self.goals_kept:]
        torque_on = np.ones(2 * len(self.live), dtype=bool)
        noise = _RowNoise([self.generators[i] for i in self.live])
        k = len(self.live)
        touched, distance, load = np.zeros(k, dtype=bool), np.full(k, math.nan), np.zeros((k, 2))
        for tick in range(self.ticks):
            back = (self.command_delay_ticks - tick + self.ticks - 1) // self.ticks     # periods back in force
            goal = self.goals[-1 - back] if back < len(self.goals) else np.zeros_like(self.goals[-1])
            wanted = self.physics.lagged(self.velocity, goal, TICK_S)
            before = self.world.joints.reshape(-1).copy()
            result = self.world.step(wanted.reshape(-1, 2))
            self.velocity, self.current = self.physics.respond(
                self.velocity, goal, wanted, before, result.joints.reshape(-1), result.contact, True,
                result.torque.reshape(-1), torque_on, noise, TICK_S)
            first = result.contact & ~touched
            distance[first], touched = result.distance[first], touched | result.contact
            load = np.maximum(load, np.abs(result.torque) / self.physics.torque_constant)
        joints, velocity, current = (x.reshape(-1, 2) for x in (self.world.joints, self.velocity, self.current))
        for row, i in enumerate(self.live):
            sync_present(self.servos[i], joints[row], velocity[row], current[row], (self.period + 1) * self.ticks)
            run = self.runs[i]
            run.true_contact.append(bool(touched[row]))
            run.true_distance.append(float(distance[row]))
            run.true_load.append(load[row].copy())
        self.period += 1


def _record(run: SensedRun, touch, dt: float) -> None:
    """A sensed touch into ``run.touches``, at the period of its reported onset."""
    period = touch.onset_ns // int(round(dt * 1e9))
    estimate = touch.estimate
    run.touches.append((int(period), estimate.distance, estimate.sigma, estimate.samples,
                        np.asarray(touch.joints, float).copy()))


PATIENCE_S = 5.0      # how long BusSensedChain asks a lost status again [s]


class BusSensedChain(SensedChain):
    """The same chain with the Dynamixel driver (dynamixel-sdk) between it and the servos: a Sync
    Read and a Sync Write a period over a pseudo-terminal, the emulated bus stepped by its writes
    (``ticks_per_goal``), so each period sees what the offline chain's does. The world's truth is
    not kept (the bus's thread steps it)."""

    def __init__(self, shape: str, seed: int, calibration: ShaftCalibration, **chain):
        from contour_net.hardware.dynamixel import DynamixelAntenna
        super().__init__(shape, seed, calibration, **chain)
        for servo in self.servos:                       # as the driver finds them: torque off
            servo.set('torque_enable', 0)
        self.bus.ticks_per_goal = self.ticks
        self.port = self.bus.open()
        self.bus.start()
        # a loaded machine may keep the bus's thread past the SDK's status timeout: a read asked
        # again finds the same tables (only a goal write steps the stepped bus), as the driver
        # node rides out a lost status within its error_timeout
        self.driver = DynamixelAntenna(self.port, 1_000_000, list(MOUNTS), patience_s=PATIENCE_S)
        self.driver.open()
        self.driver.configure()
        for mount in MOUNTS:
            self.driver.set_torque(mount.servo_id, True)

    def read(self):
        reading = self.driver.read(patient=True)
        return reading.position, reading.velocity, reading.current

    def command(self, velocity) -> None:
        self.driver.write_velocity(np.array(velocity, float))

    def close(self) -> None:
        try:
            self.driver.torque_off_all()
            self.driver.close()
        finally:
            self.bus.stop()
            super().close()


def sensed_run(shape: str, seed: int, periods: int, calibration: ShaftCalibration, contacts: int | None = None,
               **chain) -> SensedRun:
    """One scene's run of ``periods`` driver periods through the sensed chain (ended sooner once
    ``contacts`` events have their touch, when given)."""
    sensed = SensedChain(shape, seed, calibration, **chain)
    try:
        while sensed.period < periods:
            sensed.step()
            if contacts is not None and len(sensed.run.events) > contacts and len(sensed.run.touches) >= contacts:
                break
        touch = sensed.sensing.flush()
        if touch is not None:
            sensed._record(touch)
        return sensed.run
    finally:
        sensed.close()


def _edges(flags) -> tuple:
    flags = np.asarray(flags, bool)
    onsets = np.flatnonzero(flags & ~np.r_[False, flags[:-1]])
    releases = np.flatnonzero(~flags & np.r_[False, flags[:-1]])
    return onsets, releases


# A sensed onset this many periods after a true one (or at it) is that touch's.
MATCH_PERIODS = 3


def score_run(run: SensedRun) -> dict:
    """Events and distances of one run against the world's truth (periods after calibration only:
    the sensor reports nothing while it fits the free-motion current). Period k's reading is taken
    at the end of period k - 1 (the world's ticks then), so sensed flags are moved back by one: a
    touch reported at the first reading after the period it began in is on time (latency 0)."""
    true_on, true_off = _edges(run.true_contact)
    sensed_on, sensed_off = _edges(run.sensed_contact[1:] + [False])
    start = int(np.argmax(np.asarray(run.sensed_contact))) if any(run.sensed_contact) else len(run.sensed_contact)
    start = min(start, int(true_on[true_on >= 0][0]) if len(true_on) else start)
    matched, onset_latency, release_latency, sensed_matched = set(), [], [], set()
    for k in sensed_on:
        candidates = [t for t in true_on if t <= k <= t + MATCH_PERIODS and t not in matched]
        if candidates:
            t = candidates[0]
            matched.add(t)
            sensed_matched.add(k)
            onset_latency.append(int(k - t))
            true_end = next((r for r in true_off if r > t), None)
            sensed_end = next((r for r in sensed_off if r > k), None)
            if true_end is not None and sensed_end is not None:
                release_latency.append(int(sensed_end - true_end))
    distances = []
    for period, estimate, sigma, samples, _ in run.touches:
        onsets = [t for t in true_on if t <= period - 1 <= t + MATCH_PERIODS]
        if onsets:
            distances.append((run.true_distance[onsets[-1]], estimate, sigma))
    considered = [t for t in true_on if t >= start]
    truth = np.asarray(run.true_contact, bool)
    unmatched = [k for k in sensed_on if k not in sensed_matched]
    # a push reported as a new touch comes within a touch the world never let go of
    pushes = sum(1 for k in unmatched if k >= 1 and truth[k - 1] and truth[k])
    missed = [t for t in considered if t not in matched]
    late = [t for t in missed if any(t < k < next((r for r in true_off if r > t), len(truth)) for k in sensed_on)]
    return {'true': len(considered), 'missed': len(missed), 'late': len(late),
            'unfelt': sum(1 for t in considered if not felt(run, t)), 'missed_felt': sum(1 for t in missed if felt(run, t)),
            'false': int(len(unmatched) - pushes), 'pushes': int(pushes), 'onset_latency': onset_latency,
            'release_latency': release_latency, 'distances': distances}


def felt(run: SensedRun, onset: int) -> bool:
    """Whether the touch the world began at period ``onset`` bent the rod enough for the current to
    show it in time: its torque, in current, at the detector's on-threshold times its noise on some
    joint for min_on of the MATCH_PERIODS + 1 periods an onset may be reported in. A touch that
    slides along a surface bends the rod by less; no threshold that the free-motion noise does not
    cross as often can report it."""
    if not run.noise or run.rule is None:
        return True
    window = np.asarray(run.true_load[onset:onset + MATCH_PERIODS + 1], float).reshape(-1, 2)
    over = np.any(window >= run.rule.on * np.asarray(run.noise), axis=1)
    return int(over.sum()) >= run.rule.min_on


def score_scenes(job) -> list:
    """``score_run`` of each (shape, seed) scene of one (scenes, contacts, calibration, chain
    keywords) batch run until ``contacts`` events have their touch, with its scan
    (``scan_contacts``, as lists): a process pool's unit."""
    scenes, contacts, calibration, chain = job
    scores = []
    for (shape, _), run in zip(scenes, BatchedSensedChain(scenes, calibration, contacts, **chain).run()):
        score = score_run(run)
        score['scan'] = [x[:contacts].tolist() for x in scan_contacts(run, calibration.antenna_length)]
        score['shape'], score['periods'] = shape, len(run.true_contact)
        scores.append(score)
    return scores


# Scenes per batch of the batched chain: enough that a step's ray casts are one call for many
# (docs/BENCHMARKS.md), few enough that progress moves.
BATCH_SCENES = 60


def batches(items: list, workers: int) -> list:
    """``items`` in batches for ``workers`` processes: at most BATCH_SCENES each, at least two per worker."""
    size = max(1, min(BATCH_SCENES, math.ceil(len(items) / (2 * max(1, workers)))))
    return [items[i:i + size] for i in range(0, len(items), size)]


def sensed_scenes(jobs: list, workers: int, progress=None) -> list:
    """``score_scenes`` over (scenes, contacts, calibration, chain) batches in ``workers``
    processes, the scores in the scenes' order; ``progress(n)`` as each batch ends."""
    from concurrent.futures import ProcessPoolExecutor
    scores = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for batch in pool.map(score_scenes, jobs):
            scores.extend(batch)
            if progress:
                progress(len(batch))
    return scores


def sensing_figures(scores: list, antenna_length: float) -> dict:
    """The sensing experiment's figures over many runs' ``score_run`` results."""
    onset = [x for s in scores for x in s['onset_latency']]
    release = [x for s in scores for x in s['release_latency']]
    pairs = np.array([d for s in scores for d in s['distances']], float).reshape(-1, 3)
    placed = pairs[np.isfinite(pairs[:, 1])]
    error = np.abs(placed[:, 1] - placed[:, 0]) / antenna_length
    return {
        'distance': {'touches': int(len(pairs)), 'placed': int(len(placed)),
                     'median_error_frac': float(np.median(error)) if len(error) else math.nan,
                     'p90_error_frac': float(np.percentile(error, 90)) if len(error) else math.nan},
        'events': {'true': int(sum(s['true'] for s in scores)), 'missed': int(sum(s['missed'] for s in scores)),
                   'late': int(sum(s['late'] for s in scores)), 'unfelt': int(sum(s['unfelt'] for s in scores)),
                   'missed_felt': int(sum(s['missed_felt'] for s in scores)),
                   'false': int(sum(s['false'] for s in scores)), 'pushes': int(sum(s['pushes'] for s in scores)),
                   'onset_latency_periods_median': float(np.median(onset)) if onset else math.nan,
                   'release_latency_periods_median': float(np.median(release)) if release else math.nan},
    }


def scan_contacts(run: SensedRun, antenna_length: float) -> tuple:
    """(derivatives (k, 2), distances (k,), event periods (k,), points (k, 3)) of a run's contacts
    as classifier_node pairs them: each CPG event with the touch reported at its period, placed at
    its estimated distance (the tip when the touch carried none, as contact_node publishes it)."""
    from contour_net.model.antenna import AntennaModel
    touches = {period: (distance, joints) for period, distance, _, _, joints in run.touches}
    rows = [(period, derivative, *touches[period]) for period, derivative in run.events if period in touches]
    if not rows:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    periods, derivatives, distances, joints = zip(*rows)
    distances = np.array([d if np.isfinite(d) else antenna_length for d in distances])
    points = distances[:, None] * AntennaModel(length=antenna_length).direction(np.array(joints))
    return np.array(derivatives), distances, np.array(periods, dtype=np.int64), points


def sensed_dataset(per_shape: int, seed: int, calibration: ShaftCalibration, contacts: int = 35, workers: int = 2,
                   progress=None):
    """A Dataset of sensed scans: ``per_shape`` scenes of each recognition shape (scene seeds from
    ``seed`` on, as the emulator draws them), traced through the batched sensed chain in
    ``workers`` processes."""
    from contour_net.model.shapes import RECOGNITION_SHAPES
    shapes = RECOGNITION_SHAPES[3]
    scenes = [(shape, seed + k * len(shapes) + label) for k in range(per_shape) for label, shape in enumerate(shapes)]
    jobs = [(batch, contacts, calibration, {}) for batch in batches(scenes, workers)]
    scores = sensed_scenes(jobs, workers, progress)
    rows = [[np.asarray(x) for x in score['scan']] for score in scores]
    return scans_dataset(rows, [shape for shape, _ in scenes], contacts,
                         {'per_shape': per_shape, 'seed': seed, 'calibration': calibration.current_per_radian})


def scans_dataset(rows, shapes, contacts: int, meta: dict):
    """Sensed scans (``scan_contacts`` rows) of objects ``shapes`` as a Dataset of the recognition
    classes, laid out as the simulator's datasets."""
    from contour_net.model.shapes import RECOGNITION_SHAPES
    from contour_net.recognition.scans import COMPONENT_NAMES, Dataset
    classes = RECOGNITION_SHAPES[3]
    n = len(rows)
    samples, steps = np.zeros((n, contacts, 3)), np.full((n, contacts), -1, dtype=np.int64)
    points, found = np.zeros((n, contacts, 3)), np.zeros(n, dtype=np.int64)
    for i, (derivatives, distances, periods, where) in enumerate(rows):
        k = len(distances)
        if k:
            samples[i, :k, :2], samples[i, :k, 2] = derivatives, distances
            steps[i, :k], points[i, :k], found[i] = periods, where, k
    labels = np.array([classes.index(shape) for shape in shapes], dtype=np.int64)
    return Dataset(samples=samples, n_contacts=found, labels=labels, class_names=tuple(classes),
                   components=COMPONENT_NAMES[3], encircled=np.zeros(n, dtype=bool), scale=np.zeros(n),
                   meta={'dims': 3, 'contacts': contacts, 'sensed': True, **meta}, event_steps=steps, points=points)
