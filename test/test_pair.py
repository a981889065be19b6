"""A pair of feelers (contour_net.model.pair, sim_bridge.pair_world) against geometry computed
another way, the single antenna it must equal, and its mirror image."""
import numpy as np
import pytest
from scipy.optimize import minimize

from contour_net.experiments.tracing import count_rising_edges, run_closed_loop, start_controller
from contour_net.model.pair import (COORDINATION_MODES, HEAD_PAIR, SHAFT_CLEARANCE, AntennaCoupling, PairCoordinator,
                                    PairParams, PartnerStates, said_of_itself, segment_distance, shaft_distance)
from contour_net.model.params import default_params
from sim_bridge.pair_world import PairWorld, random_pair_scene, replace_joints, single_scene
from sim_bridge.world3d import AntennaWorld

P3 = default_params(3)


def brute_segment_distance(p0, p1, q0, q1):
    """The closest distance by bounded numerical minimisation from a grid's best point."""
    s = np.linspace(0, 1, 101)
    points_p = p0 + s[:, None] * (p1 - p0)
    points_q = q0 + s[:, None] * (q1 - q0)
    grid = np.linalg.norm(points_p[:, None] - points_q[None], axis=2)
    i, j = np.unravel_index(np.argmin(grid), grid.shape)

    def gap(st):
        return np.sum((p0 + st[0] * (p1 - p0) - q0 - st[1] * (q1 - q0)) ** 2)
    found = minimize(gap, [s[i], s[j]], bounds=[(0, 1), (0, 1)], method='L-BFGS-B', options={'ftol': 1e-15,
                                                                                           'gtol': 1e-12})
    return float(np.sqrt(min(found.fun, grid.min() ** 2)))


def test_segment_distance_matches_a_numerical_minimum_crossing_parallel_and_apart():
    rng = np.random.default_rng(0)
    cases = [rng.normal(size=(4, 3)) * 5 for _ in range(60)]
    cases.append(np.array([[0, 0, 0], [10, 0, 0], [5, -5, 1], [5, 5, 1]], float))      # cross at height 1
    cases.append(np.array([[0, 0, 0], [10, 0, 0], [0, 2, 0], [10, 2, 0]], float))      # parallel, 2 apart
    cases.append(np.array([[0, 0, 0], [10, 0, 0], [12, 0, 0], [20, 0, 0]], float))     # collinear, 2 apart
    p0, p1, q0, q1 = (np.array([c[k] for c in cases]) for k in range(4))
    ours = segment_distance(p0, p1, q0, q1)
    reference = np.array([brute_segment_distance(*c) for c in cases])
    np.testing.assert_allclose(ours, reference, atol=1e-6)
    np.testing.assert_allclose(ours[-3:], [1.0, 2.0, 2.0], atol=1e-12)


def test_the_mounts_are_mirror_images_and_the_right_antenna_turns_outward():
    m = np.diag([1.0, -1.0, 1.0])
    joints = np.random.default_rng(1).uniform(-1, 1, (20, 2))
    left_base, left_tip = HEAD_PAIR[0].shaft(joints)
    right_base, right_tip = HEAD_PAIR[1].shaft(joints)
    np.testing.assert_allclose(right_base, left_base @ m, atol=1e-12)
    np.testing.assert_allclose(right_tip, left_tip @ m, atol=1e-12)
    # positive alpha turns each antenna outward (left to +y, right to -y)
    assert HEAD_PAIR[0].shaft(np.array([[0.5, 0.0]]))[1][0, 1] > HEAD_PAIR[0].shaft(np.zeros((1, 2)))[1][0, 1]
    assert HEAD_PAIR[1].shaft(np.array([[0.5, 0.0]]))[1][0, 1] < HEAD_PAIR[1].shaft(np.zeros((1, 2)))[1][0, 1]
    # a point seen in an antenna's own frame is where its kinematics point
    model = HEAD_PAIR[1].antenna()
    point = np.array([[25.0, -3.0, 2.0]])
    own = HEAD_PAIR[1].own_frame(point)
    direction = model.direction(model.pointing_at(point - HEAD_PAIR[1].base))
    np.testing.assert_allclose(direction[0], (point - HEAD_PAIR[1].base)[0] / np.linalg.norm(point - HEAD_PAIR[1].base),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(own), np.linalg.norm(point - HEAD_PAIR[1].base), atol=1e-12)


def _dense_shaft_distance(joints) -> float:
    """The closest of points sampled densely along both shafts of a head (joints (2, 2)): not the
    world's closed form, and never below the true distance."""
    s = np.linspace(0, 1, 400)[:, None]
    (lb, lt), (rb, rt) = (HEAD_PAIR[k].shaft(joints[k:k + 1]) for k in (0, 1))
    return float(np.linalg.norm((lb + s * (lt - lb))[:, None] - (rb + s * (rt - rb))[None], axis=2).min())


def test_the_world_counts_crossings_from_shaft_distances_computed_another_way():
    scene = random_pair_scene('cube', np.random.default_rng([5, 1]))
    with PairWorld([scene], P3.dt) as world:
        sweep = np.array([[-1.2, 0.0], [0.0, 0.0]])           # the left antenna swings inward, across the right
        distances = []
        for _ in range(60):
            result = world.step(sweep)
            distances.append(result.shaft_distance[0])
            # another way: the closest of points sampled densely along both shafts
            assert abs(_dense_shaft_distance(result.joints) - result.shaft_distance[0]) < 38 / 400
        below = np.array(distances) < SHAFT_CLEARANCE
        entries = int(np.sum(below[1:] & ~below[:-1]) + below[0])
        assert entries >= 1 and world.crossings[0] == entries
        assert world.min_clearance[0] == pytest.approx(min(distances))


def test_shafts_that_are_obstacles_stop_each_other_and_both_feel_it_as_a_partner_contact():
    """shafts='obstacles': the left antenna swung inward across the right stops where its shaft
    would come within the clearance, as an object stops a shaft, and both antennae report a
    partner contact, never an object contact (no point, no normal). The shafts, sampled densely,
    never come closer; swung outward again, the left one moves off freely."""
    scene = random_pair_scene('cube', np.random.default_rng([5, 1]))
    inward, outward = np.array([[-1.2, 0.0], [0.0, 0.0]]), np.array([[1.2, 0.0], [0.0, 0.0]])
    with PairWorld([scene], P3.dt, shafts='obstacles') as world:
        previous, partner = world.state(), []
        for velocity in [inward] * 60 + [outward] * 5:
            result = world.step(velocity)
            assert _dense_shaft_distance(result.joints) >= SHAFT_CLEARANCE
            partner.append(bool(result.partner.any()))
            if result.partner.any():
                assert result.partner.all() and result.contact.all()       # both feel it
                assert np.isnan(result.point).all() and np.isnan(result.distance).all()
                np.testing.assert_array_equal(result.joints, previous)     # the move was undone
                assert np.isnan(world.control_normals(result)).all()
            previous = result.joints
        crossings, onsets = world.crossings[0], world.partner_contacts[0]
    assert any(partner[:60]) and not any(partner[-4:])                     # blocked inward, free outward
    assert crossings == 0 and onsets == np.sum(np.diff(np.array([False] + partner, int)) > 0) >= 1
    with PairWorld([scene], P3.dt) as world:                               # the default lets them pass
        for _ in range(60):
            result = world.step(inward)
        assert world.crossings[0] >= 1 and not result.partner.any()


def test_each_cpg_tells_its_partners_shaft_from_the_object_by_what_the_two_said_of_the_step_before():
    """shafts='obstacles', independent: every period the world stopped a shaft at its partner's (its
    own check, PairStep.partner) is a contact the CPG took for none, told from the two antennae's
    joints and commands of the step before (AntennaCoupling.partner_touches), so each antenna's
    180 degree forwards are exactly its contact events, and every event has a point on the object.
    An object contact the CPG may take for the partner (the partner was stopped by the object
    where the rule must guess) stays rare."""
    from contour_net.experiments.pair import pair_scenes
    scenes, _ = pair_scenes(1, 7)
    coordinator = PairCoordinator(PairParams(coordination='independent', shafts='obstacles'),
                                  start_controller(P3, [s.seen_by(side) for s in scenes for side in (0, 1)]))
    stopped, told = [], []
    with PairWorld(scenes, P3.dt, shafts='obstacles') as world:
        world_step, cpg_step = world.step, coordinator.step

        def step_world(velocity):
            result = world_step(velocity)
            stopped.append(result.partner.copy())
            return result

        def step_cpgs(*args, **kwargs):
            before = coordinator.partner_touches.copy()
            out = cpg_step(*args, **kwargs)
            told.append(coordinator.partner_touches > before)
            return out
        world.step, coordinator.step = step_world, step_cpgs
        run = run_closed_loop(coordinator, world, 1500)
    stopped, told = np.array(stopped[:-1]), np.array(told[1:])      # the world's step k is the CPG's k + 1
    assert stopped.sum() > 0 and np.array_equal(told & stopped, stopped)   # every partner stop told
    assert (told & ~stopped).sum() <= 0.02 * stopped.sum()        # 43 in 5356 on 15 heads
    for row in range(len(coordinator.phase_forwards)):
        steps, points, *_ = run.events.for_antenna(row)
        assert coordinator.phase_forwards[row] == len(steps) > 0
        assert np.isfinite(points).all()


def test_independent_pairs_on_shafts_that_block_each_other_give_the_recogniser_only_object_contacts():
    """Traced on a real head's world (shafts='obstacles'), independent antennae meet, and each CPG
    tells its partner's shaft by the geometry: no partner touch is a contact event, nor a sample.
    Every sample is a point on the object's surface (its distance to the placed mesh ~0, computed
    from the scene apart from the world), the scan's count is object contacts only, the shafts never
    cross, and the partner contacts are counted; on the default world the same scenes cross and
    count none."""
    from contour_net.experiments.pair import pair_scenes, trace_pairs
    scenes, _ = pair_scenes(1, 7)
    physical = trace_pairs(scenes, P3, PairParams(coordination='independent', shafts='obstacles'), steps=1500,
                           contacts=35)
    passing = trace_pairs(scenes, P3, PairParams(coordination='independent'), steps=1500, contacts=35)
    assert physical['crossings'].sum() == 0 and passing['crossings'].sum() > 0
    assert physical['partner_contacts'].sum() > 0 and passing['partner_contacts'].sum() == 0
    assert physical['partner_events'].sum() == 0                      # no partner touch taken for the object
    assert physical['partner_touches'].sum() >= 2 * physical['partner_contacts'].sum()  # both antennae tell each
    for row in range(2 * len(scenes)):
        k = physical['n_contacts'][row]
        assert k > 0 and np.isfinite(physical['samples'][row, :k]).all()
        mount = HEAD_PAIR[row % 2]                     # the points back from the antenna's frame to the head's
        own = physical['points'][row, :k] * (np.array([1.0, -1.0, 1.0]) if mount.mirror else 1.0)
        c, s_ = np.cos(mount.yaw), np.sin(mount.yaw)
        head = own @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]).T + np.asarray(mount.base)
        vertices, triangles = scenes[row // 2].mesh()
        gaps = _distance_to_triangles(head, vertices[triangles])
        assert gaps.max() < 0.05, (row, gaps.max())


def _distance_to_triangles(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest of the triangles (T, 3, 3): the plane's where its foot is
    inside a triangle, else the nearest edge's (plain geometry, not the world's ray tests)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    best = np.full(len(points), np.inf)
    for i, p in enumerate(points):
        height = np.einsum('tj,tj->t', p - a, normal)
        foot = p - height[:, None] * normal
        inside = np.ones(len(a), bool)
        for u, v in ((a, b), (b, c), (c, a)):
            inside &= np.einsum('tj,tj->t', np.cross(v - u, foot - u), normal) >= -1e-12
        edges = []
        for u, v in ((a, b), (b, c), (c, a)):
            t = np.clip(np.einsum('tj,tj->t', p - u, v - u) / np.einsum('tj,tj->t', v - u, v - u), 0.0, 1.0)
            edges.append(np.linalg.norm(p - (u + t[:, None] * (v - u)), axis=1))
        best[i] = np.min(np.where(inside, np.abs(height), np.min(edges, axis=0)))
    return best


def test_shafts_as_obstacles_are_refused_for_flexible_shafts_and_an_unknown_rule_is_named():
    from sim_bridge.bending_rod import RodStiffness
    scene = random_pair_scene('cube', np.random.default_rng([5, 1]))
    with pytest.raises(ValueError, match='rigid shafts'):
        PairWorld([scene], P3.dt, rod=RodStiffness(34.8, 0.38), shafts='obstacles')
    with pytest.raises(ValueError, match="shafts must be one of pass_through, obstacles, got 'solid'"):
        PairWorld([scene], P3.dt, shafts='solid')


def test_independent_first_antenna_equals_a_single_antenna_bit_for_bit():
    """The second antenna turned away never reaches the object: the first one's run is today's."""
    scenes = [random_pair_scene(shape, np.random.default_rng([3, k]), first=0)
              for k, shape in enumerate(('soccer_ball', 'cube', 'tetrahedron'))]
    scenes = [replace_joints(s, 1, (1.0, 1.0)) for s in scenes]            # outward and up, far from it
    starts = [s.seen_by(side) for s in scenes for side in (0, 1)]
    pair = PairCoordinator(PairParams(coordination='independent'), start_controller(P3, starts))
    with PairWorld(scenes, P3.dt) as world:
        paired = run_closed_loop(pair, world, 1200, record_path=True)
    single = start_controller(P3, [single_scene(s) for s in scenes])
    with AntennaWorld([single_scene(s) for s in scenes], P3.dt, HEAD_PAIR[0].antenna()) as world:
        alone = run_closed_loop(single, world, 1200, record_path=True)
    assert np.array_equal(paired.path[:, 0::2], alone.path)
    for h in range(3):
        mine = paired.events.for_antenna(2 * h)
        theirs = alone.events.for_antenna(h)
        assert np.array_equal(mine[0], theirs[0]) and np.array_equal(mine[2], theirs[2])   # steps, (x', y')
        assert np.array_equal(mine[3], theirs[3])                                          # distances
        np.testing.assert_array_equal(mine[1], theirs[1] + HEAD_PAIR[0].base)              # points, head frame
        assert len(paired.events.for_antenna(2 * h + 1)[0]) == 0
    assert len(alone.events.step) > 30


@pytest.mark.parametrize('shape, mode', [('cube', 'independent'), ('soccer_ball', 'attention_beside'),
                                         ('cube', 'attention'), ('soccer_ball', 'territory')])
def test_a_mirrored_scene_gives_mirrored_traces(shape, mode):
    scene = random_pair_scene(shape, np.random.default_rng([11, len(shape)]))
    runs = []
    for s in (scene, scene.mirrored()):
        starts = [s.seen_by(side) for side in (0, 1)]
        pair = PairCoordinator(PairParams(coordination=mode), start_controller(P3, starts))
        with PairWorld([s], P3.dt) as world:
            runs.append(run_closed_loop(pair, world, 600, record_path=True))
    original, mirrored = runs
    np.testing.assert_allclose(original.path[:, 0], mirrored.path[:, 1], atol=1e-7)
    np.testing.assert_allclose(original.path[:, 1], mirrored.path[:, 0], atol=1e-7)
    assert np.array_equal(original.contact[:, 0], mirrored.contact[:, 1]) and original.contact.any()


@pytest.mark.parametrize('mode', COORDINATION_MODES)
def test_one_forward_per_contact_event_per_antenna_in_every_mode(mode):
    scenes = [random_pair_scene(shape, np.random.default_rng([21, k])) for k, shape in
              enumerate(('soccer_ball', 'cube', 'tetrahedron', 'cube'))]
    starts = [s.seen_by(side) for s in scenes for side in (0, 1)]
    pair = PairCoordinator(PairParams(coordination=mode), start_controller(P3, starts))
    with PairWorld(scenes, P3.dt) as world:
        run = run_closed_loop(pair, world, 1500, record_path=False)
        crossings, clearance = world.crossings.copy(), world.min_clearance.copy()
    flags = count_rising_edges(run.contact[:-1])           # events counted from the contact flags alone
    events = np.bincount(np.asarray(run.events.antenna), minlength=8)
    assert np.array_equal(pair.phase_forwards, flags) and np.array_equal(events, flags) and flags.sum() > 20
    if mode != 'independent':
        assert crossings.sum() == 0 and clearance.min() >= SHAFT_CLEARANCE
        assert np.all(shaft_distance(world.state()) >= SHAFT_CLEARANCE)


@pytest.mark.parametrize('mode', [m for m in COORDINATION_MODES if m != 'independent'])
def test_two_antennae_that_only_hear_what_the_other_said_the_step_before_move_as_the_pair_coordinator(mode):
    """Two one-row controllers and couplings, as two cpg_nodes: each is told only the other's
    said state of the step before (no shared array), and the head moves exactly as the
    PairCoordinator's two rows move it; a coupling asked for a command before it is prepared
    refuses, saying why."""
    scene = random_pair_scene('cube', np.random.default_rng([5, 1]))
    starts = [scene.seen_by(side) for side in (0, 1)]
    pair = PairParams(coordination=mode)
    with PairWorld([scene], P3.dt) as world:
        together = run_closed_loop(PairCoordinator(pair, start_controller(P3, starts)), world, 700)
    with PairWorld([scene], P3.dt) as world:
        controllers = [start_controller(P3, [start]) for start in starts]
        couplings = [AntennaCoupling(pair, [side], P3.dt) for side in (0, 1)]
        said = [PartnerStates.unheard(1), PartnerStates.unheard(1)]
        joints, contact, points = world.state(), np.zeros(2, bool), np.full((2, 3), np.nan)
        path = [joints.copy()]
        for _ in range(700):
            velocity, heard_now = np.zeros((2, 2)), list(said)
            for side in (0, 1):
                out = controllers[side].respond(contact[side:side + 1], None)
                couplings[side].prepare(joints[side:side + 1], heard_now[1 - side])
                velocity[side], _ = couplings[side].command(out.velocity, out.sampling)
                said[side] = said_of_itself(joints[side:side + 1], velocity[side:side + 1], out.event,
                                            points[side:side + 1], said[side].touch)
                controllers[side].advance()
            result = world.step(velocity)
            joints, contact, points = result.joints.copy(), result.contact, result.point
            path.append(joints.copy())
    np.testing.assert_array_equal(np.array(path), together.path)
    assert together.contact.any(axis=0).all()                    # both antennae touched the object
    with pytest.raises(RuntimeError, match='before prepare'):
        couplings[0].command(np.zeros((1, 2)), np.zeros(1, bool))


def test_the_guard_reports_every_command_it_bends_or_holds_and_only_those():
    """Two shafts turned inward towards each other until they are between the floor and the guard:
    a command that closes in loses its approach (checked against the distance computed another way,
    segment to segment) and is reported; one that moves apart is sent as it is and is not."""
    pair = PairParams(coordination='attention', shaft_guard=2.0)
    for inward in np.linspace(0.0, 0.5, 501):
        joints = np.array([[-inward, 0.05], [-inward, -0.05]])       # each turned towards the other
        if shaft_distance(joints)[0] < 1.8:
            break
    before = shaft_distance(joints)[0]
    assert 1.5 < before < 2.0
    for velocity, bent in ((np.array([[-0.2, 0.0], [0.0, 0.0]]), True),       # left turns further in
                           (np.array([[0.2, 0.0], [0.0, 0.0]]), False)):      # left turns away
        coupling = AntennaCoupling(pair, [0, 1], P3.dt)
        said = PartnerStates(joints.copy(), np.zeros((2, 2)), np.full((2, 3), np.nan))
        coupling.prepare(joints, said.swapped())
        sent, guarded = coupling.command(velocity, np.ones(2, bool))        # sampling: no attention drift
        assert guarded.tolist() == [bent, False]
        moved = joints + P3.dt * sent
        (left_base, left_tip), (right_base, right_tip) = (HEAD_PAIR[side].shaft(moved[side:side + 1])
                                                          for side in (0, 1))
        after = brute_segment_distance(left_base[0], left_tip[0], right_base[0], right_tip[0])
        if bent:
            assert not np.array_equal(sent, velocity)
            assert after == pytest.approx(before, abs=2e-4)                   # slid along, not closer
        else:
            np.testing.assert_array_equal(sent, velocity)
            assert after > before


def test_the_pair_params_file_holds_the_declared_defaults_and_bad_values_are_refused(tmp_path):
    import os
    from contour_net.model.pair import PAIR_PARAMS
    from contour_net.model.params import ParamsFileError
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config', 'pair_3d.yaml')
    assert PairParams.from_file(path) == PairParams(**{spec.name: spec.default for spec in PAIR_PARAMS})
    bad = tmp_path / 'bad.yaml'
    bad.write_text('pair:\n  ros__parameters:\n    coordination: telepathy\n')
    with pytest.raises(ParamsFileError, match='bad.yaml.*coordination'):
        PairParams.from_file(bad)
    bad.write_text('pair:\n  ros__parameters:\n    shaft_guard: 0.5\n')
    with pytest.raises(ParamsFileError, match='shaft_guard'):
        PairParams.from_file(bad)


def test_the_shaft_distance_of_a_head_is_the_segment_distance_of_its_shafts():
    joints = np.random.default_rng(4).uniform(-1.0, 1.0, (400, 2))
    (lb, lt), (rb, rt) = HEAD_PAIR[0].shaft(joints[0::2]), HEAD_PAIR[1].shaft(joints[1::2])
    np.testing.assert_allclose(shaft_distance(joints), segment_distance(lb, lt, rb, rt), atol=1e-9)


def test_late_fusion_multiplies_the_informative_posteriors_only():
    from contour_net.recognition.fusion import fuse_posteriors
    left = np.array([[0.7, 0.2, 0.1], [0.5, 0.25, 0.25]])
    right = np.array([[0.6, 0.3, 0.1], [0.1, 0.8, 0.1]])
    fused = fuse_posteriors([left, right], [np.array([10, 12]), np.array([10, 2])], informative_from=5)
    product = left[0] * right[0]
    np.testing.assert_allclose(fused[0], product / product.sum())
    np.testing.assert_allclose(fused[1], left[1])                 # the right had 2 contacts: not yet evidence
    none = fuse_posteriors([left, right], [np.array([1, 1]), np.array([3, 0])], informative_from=5)
    np.testing.assert_allclose(none, [right[0], left[1]])          # none informative: the one with more contacts


def test_the_fusion_weight_fitted_on_two_antennae_that_say_the_same_is_one_half():
    # Two antennae reporting the same calibrated posterior carry one antenna's evidence: the product
    # must be p ** (2 w) = p, so the fitted weight is 1/2 (labels drawn from p: p is calibrated).
    from contour_net.recognition.fusion import fit_fusion_weight, fuse_posteriors
    rng = np.random.default_rng(5)
    logits = rng.normal(0.0, 2.5, (4000, 3))
    p = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    labels = np.array([rng.choice(3, p=row) for row in p])
    counts = np.full(len(p), 10)
    assert fit_fusion_weight([p, p], [counts, counts], labels) == pytest.approx(0.5, abs=0.05)
    np.testing.assert_allclose(fuse_posteriors([p, p], [counts, counts], weight=0.5), p, atol=1e-12)
    # independent antennae (each sees its own draw of the evidence): the weight stays near 1
    other_logits = logits + rng.normal(0.0, 2.5, logits.shape)
    q = np.exp(other_logits) / np.exp(other_logits).sum(axis=1, keepdims=True)
    truth = p * q / (p * q).sum(axis=1, keepdims=True)
    labels = np.array([rng.choice(3, p=row) for row in truth])
    assert fit_fusion_weight([p, q], [counts, counts], labels) == pytest.approx(1.0, abs=0.1)


def test_territory_walls_put_each_start_shaft_on_its_own_side_of_a_plane_through_the_head_centre():
    from contour_net.model.pair import TERRITORY_MARGIN, territory_walls
    scenes = [random_pair_scene(shape, np.random.default_rng([31, k])) for k, shape in
              enumerate(('soccer_ball', 'cube', 'tetrahedron') * 4)]
    joints = np.array([j for s in scenes for j in s.joints])
    normals, room = territory_walls(joints)
    assert np.all(room > TERRITORY_MARGIN) and np.allclose(normals[:, 2], 0.0)
    for side, sign in ((0, 1.0), (1, -1.0)):
        base, tip = HEAD_PAIR[side].shaft(joints[side::2])
        for t in np.linspace(0.0, 1.0, 11):              # points along the shaft, not only its ends
            signed = np.einsum('ij,ij->i', normals, base + t * (tip - base))
            assert np.all(sign * signed >= room - 1e-9)


def test_early_fusion_splits_a_pair_scan_by_antenna_and_saves_like_any_feature_kind():
    from sklearn.base import clone
    from contour_net.recognition.features import PairFeatures, features_from_dict, split_pair_scans
    from contour_net.recognition.scans import Dataset
    rng = np.random.default_rng(2)
    n, width = 12, 8
    antenna = rng.integers(0, 2, (n, width))
    counts = rng.integers(4, width + 1, n)
    real = np.arange(width)[None, :] < counts[:, None]
    antenna = np.where(real, antenna, -1)
    samples = rng.normal(size=(n, width, 3)) * real[..., None]
    steps = np.where(real, np.cumsum(rng.integers(1, 50, (n, width)), axis=1), -1)
    points = (rng.normal(size=(n, width, 3)) + [25, 0, 0]) * real[..., None]
    scans = Dataset(samples, counts, rng.integers(0, 3, n), ('soccer_ball', 'cube', 'tetrahedron'),
                    ('xdot', 'ydot', 'distance'), np.zeros(n, bool), np.ones(n), {'dims': 3}, steps, points, antenna)
    first, other = split_pair_scans(scans)
    for h in range(n):
        mine = antenna[h, :counts[h]] == antenna[h, 0]
        assert first.n_contacts[h] + other.n_contacts[h] == counts[h]
        np.testing.assert_array_equal(first.samples[h, :first.n_contacts[h]], samples[h, :counts[h]][mine])
        np.testing.assert_array_equal(other.event_steps[h, :other.n_contacts[h]], steps[h, :counts[h]][~mine])
    features = PairFeatures(quantiles=5).fit(scans)
    assert features.transform(scans).shape == (n, features.n_inputs)
    again = features_from_dict(features.to_dict())
    assert type(again) is PairFeatures and np.array_equal(again.transform(scans), features.transform(scans))
    assert not hasattr(clone(features), 'low_')


def test_the_pair_study_compares_one_antenna_with_the_pair_on_the_same_scenes():
    from contour_net.experiments.pair import pair_scenes, pair_study
    from contour_net.recognition.classifier import ShapeModel
    from contour_net.recognition.live import Recognizer
    from contour_net.recognition.models import model_path
    shipped = ShapeModel.load(model_path('default'))
    scenes, labels = pair_scenes(1, 7)
    result = pair_study(scenes, labels, P3, Recognizer(shipped, 35, 0.99, 10), {'single': shipped},
                        modes=('independent', 'attention'), steps=900)
    assert set(result['modes']) == {'single', 'independent', 'attention'}
    for name, row in result['modes'].items():
        assert {'accuracy', 'median_decision_s', 'p90_decision_s', 'crossings'} <= set(row), name
        assert 0 <= row['median_decision_s'] <= row['p90_decision_s'] <= 900 * P3.dt
    single, independent = result['modes']['single'], result['modes']['independent']
    assert single['median_vs_single'] == 1.0 and single['crossings'] == 0
    for name, row in result['modes'].items():
        assert row['median_earliest_s'] <= row['median_decision_s'], name
    # the pair counts the first antenna's contacts and the other's: it may decide no later than one antenna
    assert independent['median_earliest_s'] <= single['median_earliest_s']
    # the antenna that touches first runs alike alone and in an independent pair: the pair's contacts add to it
    assert independent['contacts_per_antenna'][0] == single['contacts_per_antenna'][0]
    assert result['modes']['attention']['crossings'] == 0
    assert len(result['curves']['time_s']) == len(result['curves']['single'])


def test_no_head_is_decided_before_its_count_reaches_the_rules_minimum():
    from contour_net.experiments.pair import _decide_along
    from contour_net.recognition.live import Recognizer
    rule = Recognizer(_ByScan(lambda n: 0.5), contacts=6, confidence_threshold=0.9, min_contacts=3)
    # three heads' event steps (-1: none): head 0 is sure from its first event, head 1 only at its
    # 5th, head 2 never and has 2 events only
    steps = np.array([[10, 20, 30, 40, 50], [5, 15, 25, 35, 45], [7, 9, -1, -1, -1]])
    totals = np.tile(np.arange(1, 6), (3, 1))
    sure = np.array([1.0, 0.0])
    unsure = np.array([0.6, 0.4])
    posteriors = np.stack([np.stack([sure] * 5), np.stack([unsure] * 4 + [sure]), np.stack([unsure] * 5)])
    out = _decide_along(steps, posteriors, totals, rule, np.zeros(3, dtype=np.int64), steps=100, dt=0.1)
    # allowed at the 3rd event (count 3): steps 30, 25 and never (the budget, 100)
    assert out['median_earliest_s'] == pytest.approx(3.0)
    np.testing.assert_allclose(out['decision_s'], [3.0, 4.5, 10.0])
    assert out['decided_share'] == pytest.approx(2 / 3)


class _ByScan:
    """A model whose posterior is fixed per scan length: p(x) for a scan of n contacts."""
    class_names = ('x', 'y')

    def __init__(self, p_of_n):
        self.p_of_n = p_of_n

    def probabilities(self, dataset):
        n = int(np.count_nonzero(dataset.samples[0].any(axis=1)))
        p = self.p_of_n(n)
        return np.array([[p, 1 - p]])


def _scan_of(n):
    from contour_net.recognition.live import ContactScan
    scan = ContactScan(3, 0.02, contacts=35)
    for k in range(n):
        scan.add_event([1.0, 0.5])
        scan.add_reading(k * 100_000_000, point=[1.0, 0.0, 0.0], distance=2.0 + k)
    return scan


def test_the_pair_recognizer_decides_on_the_fused_posterior_counting_both_antennae():
    from contour_net.recognition.fusion import PairRecognizer
    from contour_net.recognition.live import Recognizer
    model = _ByScan(lambda n: 0.9)
    rule = Recognizer(model, contacts=35, confidence_threshold=0.98, min_contacts=10)
    # 6 + 6 contacts: 12 >= min_contacts; with weight 1 the fused p(x) is 0.81 / (0.81 + 0.01)
    result = PairRecognizer(rule, weight=1.0).decide([_scan_of(6), _scan_of(6)])
    assert result.label == 'x' and result.confidence == pytest.approx(0.81 / 0.82)
    assert result.contacts == 12 and result.early and result.probabilities['y'] == pytest.approx(0.01 / 0.82)
    # weight 1/2: two antennae that say the same are one witness, 0.9 < 0.98: no decision yet
    assert PairRecognizer(rule, weight=0.5).decide([_scan_of(6), _scan_of(6)]) is None
    # 5 + 4 contacts: below min_contacts together
    assert PairRecognizer(rule, weight=1.0).decide([_scan_of(5), _scan_of(4)]) is None
    # 30 + 10: the whole scan (35) decides whatever the confidence
    whole = PairRecognizer(Recognizer(_ByScan(lambda n: 0.6), 35, 0.99, 10), weight=0.5).decide(
        [_scan_of(30), _scan_of(10)])
    assert whole.contacts == 35 and not whole.early and whole.confidence == pytest.approx(0.6)
    with pytest.raises(ValueError, match='weight'):
        PairRecognizer(rule, weight=0.0)
