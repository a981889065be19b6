"""ContactScan pairs CPG events with stamped antenna readings whatever order they arrive in."""
import numpy as np
import pytest

from contour_net.model.controller import ContourNetController
from contour_net.recognition.scans import single_scan
from contour_net.model.params import default_params
from contour_net.recognition.live import ContactScan, Recognizer
from contour_net.experiments.tracing import run_closed_loop
from sim_bridge.simulated_antenna import SimulatedAntenna

STEPS = 2500


@pytest.fixture(scope='module')
def streams():
    """What sim_node and cpg_node would publish for one 3D trace, message by message."""
    params = default_params(3)
    readings, events = [], []
    with SimulatedAntenna(3, 'random', 3, params.dt) as antenna:
        controller = ContourNetController(params, 1)
        for _ in range(STEPS):
            frame = antenna.frame
            if frame.contact:
                readings.append((antenna.stamp_ns(frame.step), frame.point.copy(), frame.distance))
            out = controller.step(frame.contact)
            if out.event[0]:
                events.append(out.state_derivative[0].copy())
            antenna.step(out.velocity[0])
    with SimulatedAntenna(3, 'random', 3, params.dt) as antenna:        # the offline tracer, independently
        run = run_closed_loop(ContourNetController(params, 1), antenna.world, STEPS)
    return readings, events, run.events.for_antenna(0)


def expected_dataset(offline, contacts=35):
    steps, points, derivatives, distances = offline
    return single_scan(3, derivatives, distances, steps, points, ('a', 'b', 'c'), contacts)


def assert_same(scan_set, expected):
    np.testing.assert_array_equal(scan_set.n_contacts, expected.n_contacts)
    np.testing.assert_allclose(scan_set.samples, expected.samples, atol=0)
    np.testing.assert_array_equal(np.diff(scan_set.event_steps[0, :expected.n_contacts[0]]),
                                  np.diff(expected.event_steps[0, :expected.n_contacts[0]]))
    np.testing.assert_allclose(scan_set.points, expected.points, atol=0)


def test_in_order_streams_pair_exactly_as_the_offline_trace(streams):
    readings, events, offline = streams
    assert len(offline[0]) >= 20
    scan = ContactScan(3, 0.02, contacts=35)
    for stamp, point, distance in readings:
        scan.add_reading(stamp, point=point, distance=distance)
    for derivative in events:
        scan.add_event(derivative)
    assert len(scan) == len(offline[0])
    assert_same(scan.dataset(('a', 'b', 'c')), expected_dataset(offline))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_shuffled_parts_and_late_events_give_the_same_scan(streams, seed):
    readings, events, offline = streams
    rng = np.random.default_rng(seed)
    messages = [('point', s, p) for s, p, _ in readings] + [('distance', s, d) for s, _, d in readings]
    messages = [messages[i] for i in rng.permutation(len(messages))]
    scan = ContactScan(3, 0.02, contacts=35)
    cut = len(messages) // 2
    for kind, stamp, value in messages[:cut]:
        scan.add_reading(stamp, **{kind: value})
    for derivative in events[:10]:                    # events may come before or after their readings
        scan.add_event(derivative)
    for kind, stamp, value in messages[cut:]:
        scan.add_reading(stamp, **{kind: value})
    for derivative in events[10:]:
        scan.add_event(derivative)
    assert_same(scan.dataset(('a', 'b', 'c')), expected_dataset(offline))


def test_a_reading_half_in_does_not_count_and_2d_needs_the_size():
    scan = ContactScan(3, 0.02)
    scan.add_event([1.0, 0.0])
    scan.add_reading(20_000_000, point=[1.0, 2.0, 3.0])
    assert len(scan) == 0
    scan.add_reading(20_000_000, distance=5.0)
    assert len(scan) == 1
    scan.add_reading(40_000_000, point=[1.0, 2.0, 3.0], distance=5.0)   # the same run
    scan.add_reading(100_000_000, point=[1.0, 2.0, 3.0], distance=5.0)  # a new run, no event yet
    assert len(scan) == 1 and len(scan.run_starts()) == 2
    with pytest.raises(ValueError, match='object size'):
        ContactScan(2, 0.02)


class _Fixed:
    class_names = ('x', 'y')

    def __init__(self, p):
        self.p = p

    def probabilities(self, dataset):
        return np.array([[self.p, 1 - self.p]])


def test_recognizer_decides_at_the_contact_count_or_early_when_confident():
    scan = ContactScan(3, 0.02, contacts=5)
    for k in range(4):
        scan.add_event([1.0, 0.0])
        scan.add_reading(k * 100_000_000, point=[1.0, 0.0, 0.0], distance=1.0)
    assert Recognizer(_Fixed(0.99), contacts=5, min_contacts=3).decide(scan) is None   # 4 of 5, never early
    early = Recognizer(_Fixed(0.99), contacts=5, confidence_threshold=0.95, min_contacts=3).decide(scan)
    assert early.label == 'x' and early.early and early.contacts == 4
    assert Recognizer(_Fixed(0.9), contacts=5, confidence_threshold=0.95, min_contacts=3).decide(scan) is None
    scan.add_event([1.0, 0.0])
    scan.add_reading(1_000_000_000, point=[1.0, 0.0, 0.0], distance=1.0)
    final = Recognizer(_Fixed(0.2), contacts=5, min_contacts=3).decide(scan)
    assert final.label == 'y' and not final.early and final.confidence == pytest.approx(0.8)
    with pytest.raises(ValueError):
        Recognizer(_Fixed(0.5), contacts=5, min_contacts=6)


def stamped_streams(streams):
    """The events as cpg_node sends them now: each stamped with the first frame of its contact run."""
    readings, events, offline = streams
    steps = offline[0]
    return readings, [(int(round(k * 0.02 * 1e9)), d) for k, d in zip(steps, events)], offline


def test_stamped_events_pair_by_stamp_whatever_order_they_come_in(streams):
    readings, events, offline = stamped_streams(streams)
    scan = ContactScan(3, 0.02, contacts=35)
    for stamp, derivative in reversed(events):                 # every event before any reading, backwards
        scan.add_event(derivative, stamp)
    for stamp, point, distance in readings:
        scan.add_reading(stamp, point=point, distance=distance)
    assert len(scan) == len(offline[0]) and scan.unpaired() == (0, 0)
    assert_same(scan.dataset(('a', 'b', 'c')), expected_dataset(offline))


@pytest.mark.parametrize('lost', ['event', 'readings'])
def test_a_lost_message_leaves_its_contact_out_and_is_counted_not_paired_with_the_next(streams, lost):
    readings, events, offline = stamped_streams(streams)
    gone = 4                                                   # the fifth contact
    gone_stamp = events[gone][0]
    scan = ContactScan(3, 0.02, contacts=35)
    for i, (stamp, derivative) in enumerate(events):
        if not (lost == 'event' and i == gone):
            scan.add_event(derivative, stamp)
    # the readings of the fifth contact's whole run go missing (its start is what pairs)
    next_start = events[gone + 1][0]
    for stamp, point, distance in readings:
        if not (lost == 'readings' and gone_stamp <= stamp < next_start):
            scan.add_reading(stamp, point=point, distance=distance)
    assert len(scan) == len(offline[0]) - 1
    assert scan.unpaired() == ((1, 0) if lost == 'event' else (0, 1))
    keep = np.array([i for i in range(len(offline[0])) if i != gone])
    steps, points, derivatives, distances = offline
    expected = single_scan(3, derivatives[keep], distances[keep], steps[keep], points[keep], ('a', 'b', 'c'), 35)
    assert_same(scan.dataset(('a', 'b', 'c')), expected)     # every other contact with its own half
