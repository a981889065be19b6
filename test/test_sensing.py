"""The sensed chain offline (contour_net.experiments.sensing) and a flexible shaft's contact as the
CPG hears it (PushedAgain): scored against the world's own contacts and distances."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from contour_net.hardware.contact_distance import ShaftCalibration
from contour_net.hardware.contact_sensing import PushedAgain

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CALIBRATION = os.path.join(ROOT, 'config', 'contact_calibration_emulated.yaml')


def test_a_push_into_a_held_touch_is_a_new_touch_and_an_easing_one_is_not():
    pushed = PushedAgain(rising=2, step=1.0, settle=3)
    assert pushed.update(False, 0.0) is False
    levels = [6.0, 9.0, 7.0, 5.0, 4.0, 3.0]              # the CPG turned away: the load eases
    assert [pushed.update(True, x) for x in levels] == [True] * 6
    pushed = PushedAgain(rising=2, step=1.0, settle=3)
    levels = [6.0, 7.0, 8.5, 10.0, 12.0, 14.0, 16.0]     # the motors press on
    reported = [pushed.update(True, x) for x in levels]
    assert reported == [True, True, True, False, True, True, True]     # one period apart, then a new event
    assert pushed.pushes == 1
    assert pushed.update(False, 0.0) is False and pushed.update(True, 6.0) is True


def test_by_default_a_push_is_heard_from_the_tenth_period_after_its_event_as_contact_node_hears_it():
    """settle 10 (0.2 s): a rod held at an edge, pressed on, is not reported pushed again every four
    periods, each flipping the CPG (settle 3 before; docs/MODEL.md); contact_node's sensing and the
    offline chain's take the same default, and the chain can set another."""
    from contour_net.experiments.sensing import BatchedSensedChain
    from contour_net.hardware.contact_distance import FlexibleShaftSensing
    from contour_net.hardware.contact_sensing import CurrentContactSensor
    pushed = PushedAgain()
    reported = [pushed.update(True, 6.0 + 2.0 * k) for k in range(14)]    # pressed on, the load rising
    assert reported.index(False) == 10 and all(reported[:10]) and pushed.pushes == 1
    calibration = ShaftCalibration.read(CALIBRATION)
    assert FlexibleShaftSensing(CurrentContactSensor(), calibration).pushed.settle == 10
    chain = BatchedSensedChain([('cube', 1008)], calibration, contacts=1, push_settle=3)
    try:
        assert [s.pushed.settle for s in chain.sensing] == [3]
    finally:
        chain.world.close()


def test_a_touch_let_go_of_and_touched_again_is_a_new_touch_though_the_detector_stayed_in_contact():
    # levels as the offline chain logged them where the world let go for 2-3 periods (seed 70000 on)
    released_and_back = [700.0, 711.0, 1.2, 4.1, 2.8, 728.0, 726.0, 726.0]
    pushed = PushedAgain(dip=2.5, again=5.0, again_periods=2)
    reported = [pushed.update(True, x) for x in released_and_back]
    assert reported == [True, True, True, True, True, True, False, True]   # back for 2 periods: apart, then new
    assert pushed.pushes == 1
    # a small touch: the load fell under the off threshold, and is back over the on one
    pushed = PushedAgain(dip=2.5, again=5.0, again_periods=2)
    assert [pushed.update(True, x) for x in [40.0, 145.0, 2.2, 12.0, 11.5, 9.0]] == [True] * 4 + [False, True]
    no_dip = PushedAgain()                               # the push rule alone: no rise, no new touch
    assert all(no_dip.update(True, x) for x in [40.0, 145.0, 2.2, 12.0, 11.5, 9.0])
    # a held touch whose load wanders but never falls away is one touch; nor does the rod's ringing
    # after a release, far under the load it had
    for levels in ([300.0, 250.0, 200.0, 260.0, 240.0, 255.0], [900.0, 2.8, 9.6, 3.1, 4.0, 3.0]):
        pushed = PushedAgain(dip=2.5, again=5.0, again_periods=2)
        assert all(pushed.update(True, x) for x in levels) and pushed.pushes == 0
    # the peak carries over a push: a release just after one is still seen
    pushed = PushedAgain(rising=2, step=1.0, settle=3, dip=2.5, again=5.0, again_periods=2)
    levels = [1000.0, 1004.0, 1020.0, 1022.0, 2.8, 9.6, 3.1, 1057.0, 1053.0, 1053.0]
    reported = [pushed.update(True, x) for x in levels]
    assert reported == [True, True, True, False, True, True, True, True, False, True] and pushed.pushes == 2
    with pytest.raises(ValueError):
        PushedAgain(dip=5.0, again=2.5)


def test_the_sensed_chain_places_touches_where_the_world_touched_and_runs_the_same_twice():
    from contour_net.experiments.sensing import score_run, sensed_run
    calibration = ShaftCalibration.read(CALIBRATION)
    runs = [sensed_run('cube', 1003, 1200, calibration) for _ in range(2)]
    assert runs[0].touches and [t[:4] for t in runs[0].touches] == [t[:4] for t in runs[1].touches]
    assert runs[0].sensed_contact == runs[1].sensed_contact
    score = score_run(runs[0])
    assert score['true'] >= 5 and score['missed'] <= score['true'] // 2
    truth, estimate, sigma = np.array(score['distances']).T
    placed = np.isfinite(estimate)
    assert placed.mean() >= 0.8
    error = np.abs(estimate[placed] - truth[placed]) / 38.0
    assert np.median(error) < 0.2                          # a fifth of the shaft; the tip would be 0.3 off
    assert np.median(np.abs(truth - 38.0)) / 38.0 > 0.2    # the tip is not where this object is touched


def test_sensed_scans_pair_each_event_with_its_touch():
    from contour_net.experiments.sensing import scan_contacts, sensed_run
    calibration = ShaftCalibration.read(CALIBRATION)
    run = sensed_run('soccer_ball', 1000, 1200, calibration)
    derivatives, distances, periods, points = scan_contacts(run, 38.0)
    assert len(periods) == len([e for e in run.events if e[0] in {t[0] for t in run.touches}]) >= 5
    assert np.all(distances <= 38.0) and np.all(distances > 0)
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), distances, rtol=1e-9)   # along the shaft
    assert derivatives.shape == (len(periods), 2) and np.all(np.isfinite(derivatives))


def test_the_chain_over_the_emulated_bus_senses_the_same_touches_as_offline_to_the_period():
    """The offline chain reads and writes the servos' tables; BusSensedChain does it through the
    Dynamixel driver (dynamixel-sdk's Sync Read and Sync Write on a pseudo-terminal), the bus
    stepped by each write. Same scene, same seeds: the same contact every period, the same touches
    at the same distances, the same CPG events."""
    pytest.importorskip('dynamixel_sdk')
    from contour_net.experiments.sensing import BusSensedChain, SensedChain
    calibration = ShaftCalibration.read(CALIBRATION)
    runs = []
    for chain_type in (SensedChain, BusSensedChain):
        chain = chain_type('tetrahedron', 1004, calibration)
        try:
            while chain.period < 900:
                chain.step()
        finally:
            chain.close()
        runs.append(chain.run)
    offline, bus = runs
    assert sum(offline.sensed_contact) > 20 and len(offline.touches) >= 3
    assert bus.sensed_contact == offline.sensed_contact
    assert [t[:4] for t in bus.touches] == [t[:4] for t in offline.touches]
    assert [p for p, _ in bus.events] == [p for p, _ in offline.events]
    np.testing.assert_array_equal(np.array([d for _, d in bus.events]), np.array([d for _, d in offline.events]))


def test_the_batched_chain_runs_each_scene_as_the_chain_of_one_does():
    """BatchedSensedChain (one world, one controller, the motors stepped together) against
    SensedChain scene by scene: the same contacts, touches, events and truth every period."""
    from contour_net.experiments.sensing import BatchedSensedChain, sensed_run
    calibration = ShaftCalibration.read(CALIBRATION)
    scenes = [('tetrahedron', 1004), ('cube', 1005), ('soccer_ball', 1006), ('cube', 1007)]
    batched = BatchedSensedChain(scenes, calibration, contacts=4, max_periods=700).run()
    for (shape, seed), run in zip(scenes, batched):
        alone = sensed_run(shape, seed, 700, calibration, contacts=4)
        assert len(alone.touches) >= 3 and run.shape == alone.shape == shape
        assert run.sensed_contact == alone.sensed_contact and run.true_contact == alone.true_contact
        assert [t[:4] for t in run.touches] == [t[:4] for t in alone.touches]
        assert [p for p, _ in run.events] == [p for p, _ in alone.events]


def test_a_command_delayed_by_a_whole_period_moves_the_joints_a_period_later():
    """command_delay_ticks: in free motion the CPG's goals do not depend on the motion, so with
    every goal arriving one period (four ticks) late the joints go through the same positions one
    period later (standing still the first period), and half a period late they move less in the
    first period than at once: the goal before (zero) holds for its first two ticks."""
    from contour_net.experiments.sensing import BatchedSensedChain
    calibration = ShaftCalibration.read(CALIBRATION)
    joints = {}
    for delay in (0, 2, 4):
        chain = BatchedSensedChain([('cube', 1008)], calibration, contacts=1, command_delay_ticks=delay)
        try:
            start = chain.world.joints.reshape(-1).copy()
            joints[delay] = []
            for _ in range(40):                      # free start: 4 s before the object is reachable
                chain.step()
                joints[delay].append(chain.world.joints.reshape(-1).copy())
        finally:
            chain.world.close()
        joints[delay] = np.array(joints[delay])
    assert np.abs(joints[0][-1] - start).max() > 0.05       # it moved
    np.testing.assert_array_equal(joints[4][0], start)
    np.testing.assert_allclose(joints[4][1:], joints[0][:-1], atol=1e-12)
    first = [np.abs(joints[d][0] - start).max() for d in (0, 2)]
    assert 0 < first[1] < first[0]
    with pytest.raises(ValueError, match='command_delay_ticks'):
        BatchedSensedChain([('cube', 1008)], calibration, contacts=1, command_delay_ticks=17)


def test_the_packaged_sensed_model_names_sensed_scans_it_never_saw_better_than_the_tip_model():
    """Twenty-four scenes (seed 61000 on, no model saw them) traced through the batched sensed
    chain on the emulator's default rod, whole scans: the shipped `sensed` model, merging repeated
    contacts as it was trained to, names nearly all, more than `tip_distance` (the servos' model
    before, every touch at the tip; 68.2 % against 97.3 % on the 450 such scans of seed 60000, docs/MODEL.md)."""
    from contour_net.experiments.sensing import sensed_dataset
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.models import model_path
    scans = sensed_dataset(8, 61000, ShaftCalibration.read(CALIBRATION), workers=2)
    assert ShapeModel.load(model_path('sensed')).features.merge == pytest.approx(0.2)
    right = {}
    for name, data in (('sensed', scans), ('tip_distance', scans.with_tip_distance(38.0))):
        model = ShapeModel.load(model_path(name))
        right[name] = int((model.predict_index(data) == data.labels_in(model.class_names)).sum())
    print(right)
    assert right['sensed'] >= 21 and right['sensed'] > right['tip_distance'], right
