"""Recognising a shape from contact samples as they arrive: the ROS-free core of classifier_node.

A sample needs the oscillator's (x', y') at the contact event, which the CPG knows, and the
contact point and distance, which the antenna senses. They come on different topics, in no order
against each other. The readings are grouped into *contact runs* (a
run starts where they are more than 1.5 control periods apart). cpg_node stamps each event with
the frame it answered, which is the first frame of its run, so ``ContactScan`` pairs an event with
the run that starts at its stamp: whatever order the topics arrive in, and a lost message leaves
its contact out (counted by ``unpaired``) instead of shifting every pair after it. Events without a
stamp (offline callers) pair by order: the n-th event with the n-th run.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from contour_net.model.shapes import check_dims
from contour_net.recognition.novelty import UNKNOWN_ABOVE
from contour_net.recognition.scans import SCAN_CONTACTS, single_scan


class ContactScan:
    """The contact samples of one object, from CPG events and stamped antenna readings."""

    def __init__(self, dims: int, dt: float, contacts: int = SCAN_CONTACTS, object_size: float | None = None):
        check_dims(dims)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f'dt must be > 0, got {dt!r}')
        if dims == 2 and not (object_size and np.isfinite(object_size) and object_size > 0):
            raise ValueError('a 2D scan needs the object size (the paper\'s third 2D component)')
        self.dims, self.dt, self.contacts, self.object_size = dims, float(dt), int(contacts), object_size
        self.clear()

    def clear(self) -> None:
        self.events: list[np.ndarray] = []        # in arrival order
        self._event_stamps: list[int] = []        # sorted stamps of stamped events
        self._event_at: dict[int, np.ndarray] = {}
        self.readings: dict[int, dict] = {}      # stamp [ns] -> {'point': (3,), 'distance': float}
        self._complete: list[int] = []           # stamps of complete readings, sorted
        self._starts: list[int] = []             # stamps that start a contact run
        self._pairs = None                       # pairs() until the next message changes them

    def add_event(self, derivative, stamp_ns: int | None = None) -> None:
        """The CPG's (x', y') at a contact event, with the stamp of the frame it answered."""
        derivative = np.asarray(derivative, float).reshape(2)
        self._pairs = None
        self.events.append(derivative)
        if stamp_ns is not None:
            stamp = int(stamp_ns)
            if stamp not in self._event_at:
                bisect.insort(self._event_stamps, stamp)
            self._event_at[stamp] = derivative

    def add_reading(self, stamp_ns: int, point=None, distance=None) -> None:
        """Part or all of one contact step's reading; parts with the same stamp are merged."""
        stamp = int(stamp_ns)
        reading = self.readings.setdefault(stamp, {})
        was_complete = self._is_complete(reading)
        if point is not None:
            reading['point'] = np.asarray(point, float).reshape(3)
        if distance is not None:
            reading['distance'] = float(distance)
        if not was_complete and self._is_complete(reading):
            self._pairs = None
            self._completed(stamp)

    def _is_complete(self, reading: dict) -> bool:
        return 'point' in reading and (self.dims == 2 or 'distance' in reading)

    def _completed(self, stamp: int) -> None:
        """Keep the run starts up to date: O(1) for readings in time order (the usual case)."""
        gap = int(round(1.5 * self.dt * 1e9))
        if not self._complete or stamp > self._complete[-1]:
            if not self._complete or stamp - self._complete[-1] > gap:
                self._starts.append(stamp)
            self._complete.append(stamp)
            return
        bisect.insort(self._complete, stamp)
        self._starts = [s for i, s in enumerate(self._complete)
                        if i == 0 or s - self._complete[i - 1] > gap]

    def run_starts(self) -> list[tuple[int, dict]]:
        """The first complete reading of every contact run, in time order."""
        return [(s, self.readings[s]) for s in self._starts]

    def _event_near(self, stamp: int):
        """The stamp of the event within half a control period of ``stamp``, or None."""
        i = bisect.bisect_left(self._event_stamps, stamp - self.dt * 0.5e9)
        if i < len(self._event_stamps) and abs(self._event_stamps[i] - stamp) <= self.dt * 0.5e9:
            return self._event_stamps[i]
        return None

    def pairs(self) -> list[tuple[int, np.ndarray, dict]]:
        """(run start stamp, event, reading) of every contact complete on both sides, in time order
        (worked out once per change: a classifier asks for them several times a message)."""
        if self._pairs is None:
            if not self._event_at:                     # unstamped events: by order
                self._pairs = [(s, e, self.readings[s]) for s, e in zip(self._starts, self.events)]
            else:
                found = ((s, self._event_near(s)) for s in self._starts)
                self._pairs = [(s, self._event_at[e], self.readings[s]) for s, e in found if e is not None]
        return self._pairs

    def unpaired(self) -> tuple[int, int]:
        """(contact runs without their event, events without their run) among those older than the
        newest pair: each stream comes in order from one publisher, so a later pair proves that
        these were lost, not late."""
        pairs = self.pairs()
        if not self._event_at or not pairs:
            return 0, 0
        newest = pairs[-1][0]
        runs = sum(1 for s in self._starts if s < newest) - (len(pairs) - 1)
        paired_events = {self._event_near(s) for s, _, _ in pairs}
        events = sum(1 for e in self._event_stamps if e < newest and e not in paired_events)
        return runs, events

    def __len__(self) -> int:
        """Contact samples complete on both sides so far."""
        return len(self.pairs())

    def dataset(self, class_names):
        """The paired samples as a 1-row Dataset (first ``contacts`` events), as in training."""
        pairs = self.pairs()[:self.contacts]
        k = len(pairs)
        stamps = np.array([s for s, _, _ in pairs], dtype=np.int64)
        steps = np.rint((stamps - (stamps[0] if k else 0)) / (self.dt * 1e9)).astype(np.int64)
        if self.dims == 3:
            third = [r['distance'] for _, _, r in pairs]
        else:
            third = [self.object_size] * k
        points = np.array([r['point'] for _, _, r in pairs]).reshape(k, 3)
        events = np.array([e for _, e, _ in pairs]).reshape(k, 2)
        return single_scan(self.dims, events, third, steps, points, class_names, self.contacts)


UNKNOWN = 'unknown'              # the label of an object the model was not trained on


@dataclass
class Recognition:
    label: str                   # a class name, or UNKNOWN
    confidence: float            # the model's probability of its best class (calibrated if the model is)
    probabilities: dict
    contacts: int                # the contact the decision was made at
    early: bool                  # decided before the configured number of contacts
    novelty: float | None = None  # with reject_unknown: the scan's novelty over the threshold (> 1: unknown)


class Recognizer:
    """When to decide, and what: the configured number of contacts, or earlier when confident;
    with ``reject_unknown``, UNKNOWN for a scan unlike every trained object."""

    def __init__(self, model, contacts: int = SCAN_CONTACTS, confidence_threshold: float = 1.0, min_contacts: int = 10,
                 reject_unknown: bool = False):
        if not 1 <= min_contacts <= contacts:
            raise ValueError(f'need 1 <= min_contacts <= contacts, got {min_contacts}, {contacts}')
        if not 0.0 < confidence_threshold <= 1.0:
            raise ValueError(f'confidence_threshold must be in (0, 1], got {confidence_threshold}')
        if reject_unknown:
            novelty = getattr(model, 'novelty', None)
            if novelty is None or getattr(novelty, 'threshold_', None) is None:
                raise ValueError('reject_unknown needs a model with an unknown-object detector '
                                 '(contour-net train --novelty)')
            if confidence_threshold < 1.0:
                # its threshold holds for whole scans: the silhouette needs the trace round the object
                raise ValueError('reject_unknown decides on whole scans: set confidence_threshold to 1 '
                                 '(no early decisions)')
        self.model, self.contacts = model, int(contacts)
        self.confidence_threshold, self.min_contacts = float(confidence_threshold), int(min_contacts)
        self.reject_unknown = bool(reject_unknown)

    def worth_asking(self, count):
        """Whether the model is asked at all with ``count`` contacts in (array-friendly)."""
        return np.asarray(count) >= (self.min_contacts if self.confidence_threshold < 1.0 else self.contacts)

    def decides(self, count, confidence):
        """Whether a scan of ``count`` contacts whose best class has ``confidence`` is decided now:
        the whole scan always, a partial one once confident enough (array-friendly: the offline
        study of early decisions, contour_net.experiments.decision_study, asks this same rule)."""
        count = np.asarray(count)
        return self.worth_asking(count) & ((count >= self.contacts) | (np.asarray(confidence) >= self.confidence_threshold))

    def decide(self, scan: ContactScan) -> Recognition | None:
        count = len(scan)
        if not self.worth_asking(count):
            return None
        samples = scan.dataset(self.model.class_names)
        probabilities = self.model.probabilities(samples)[0]
        best = int(np.argmax(probabilities))
        if not self.decides(count, probabilities[best]):
            return None
        label, novelty = self.model.class_names[best], None
        if self.reject_unknown:
            novelty = float(self.model.novelty.relative(samples)[0])
            if novelty > UNKNOWN_ABOVE:
                label = UNKNOWN
        return Recognition(label, float(probabilities[best]),
                           {n: float(p) for n, p in zip(self.model.class_names, probabilities)},
                           min(count, self.contacts), count < self.contacts, novelty)
