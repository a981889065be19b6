"""The 3D antenna world against geometry computed by hand or another way."""
import dataclasses
import math

import numpy as np
import pytest

from contour_net.model.params import default_params
from contour_net.experiments.tracing import (antenna_world_for, count_rising_edges, run_batch, run_closed_loop,
                                             start_controller)
from contour_net.model.antenna import AntennaModel, antenna_direction
from sim_bridge.pybullet_scene import ShardedScenes
from contour_net.model.shapes import WORLD_SHAPES
from sim_bridge.shapes3d import base_mesh, random_rotation, truncated_icosahedron_vertices
from sim_bridge.world3d import AntennaWorld, random_scene

P3 = default_params(3)
L = AntennaModel().length


# -- kinematics ---------------------------------------------------------------------------------

@pytest.mark.parametrize('alpha,beta,tip', [
    (0.0, 0.0, (L, 0, 0)),
    (math.pi / 2, 0.0, (0, L, 0)),
    (-math.pi / 2, 0.0, (0, -L, 0)),
    (0.0, math.pi / 2, (0, 0, L)),
    (math.pi / 4, math.pi / 6, (L * math.sqrt(3) / 2 / math.sqrt(2), L * math.sqrt(3) / 2 / math.sqrt(2), L / 2)),
    (math.pi, -math.pi / 3, (-L / 2, 0, -L * math.sqrt(3) / 2)),
])
def test_tip_positions_computed_by_hand(alpha, beta, tip):
    model = AntennaModel()
    np.testing.assert_allclose(model.tip(np.zeros(3), np.array([[alpha, beta]]))[0], tip, atol=1e-12)


def test_head_rotation_turns_the_whole_antenna():
    yaw90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    model = AntennaModel(length=2.0, head_rotation=yaw90)
    np.testing.assert_allclose(model.tip(np.array([1.0, 1, 1]), np.zeros((1, 2)))[0], [1, 3, 1], atol=1e-12)


def test_jacobian_equals_finite_differences():
    model = AntennaModel(head_rotation=random_rotation(np.random.default_rng(3)))
    rng = np.random.default_rng(4)
    joints = rng.uniform(-1, 1, (20, 2))
    jac = model.tip_jacobian(joints)
    h = 1e-6
    for k in range(2):
        step = np.zeros(2)
        step[k] = h
        numeric = (model.tip(np.zeros(3), joints + step) - model.tip(np.zeros(3), joints - step)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], numeric, atol=1e-6)


def test_normal_in_joint_space_moves_the_antenna_along_the_normal():
    model = AntennaModel()
    rng = np.random.default_rng(5)
    joints = rng.uniform(-0.9, 0.9, (50, 2))
    normals = rng.normal(size=(50, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    dq = model.normal_in_joint_space(joints, normals)
    motion = np.einsum('nik,nk->ni', model.tip_jacobian(joints), dq)
    # The motion is the normal's part in the tip's tangent plane (orthogonal to the antenna).
    u = antenna_direction(joints[:, 0], joints[:, 1])
    tangential = normals - np.einsum('ij,ij->i', normals, u)[:, None] * u
    np.testing.assert_allclose(motion, tangential, atol=1e-9)


def test_joint_limits_are_enforced_by_the_world():
    scene = random_scene('cube', np.random.default_rng(0))
    with AntennaWorld([scene], dt=0.02) as world:
        for _ in range(400):
            world.step(np.array([[5.0, -5.0]]))
        assert np.all(np.abs(world.joints) <= world.antenna.joint_limit + 1e-15)


# -- meshes and ray contacts against analytic geometry ---------------------------------------

def test_soccer_ball_is_a_truncated_icosahedron():
    vertices = truncated_icosahedron_vertices()
    assert len(vertices) == 60
    radii = np.linalg.norm(vertices, axis=1)
    np.testing.assert_allclose(radii, radii[0])          # all on one sphere
    edges = np.linalg.norm(vertices[:, None] - vertices[None], axis=2)
    shortest = edges[edges > 1e-9].min()
    assert np.all(np.sum(np.isclose(edges, shortest), axis=1) == 3)   # 90 edges, degree 3


def sphere_mesh(radius, n_u=96, n_v=48):
    u = 2 * np.pi * np.arange(n_u) / n_u
    v = np.pi * np.arange(1, n_v) / n_v
    ring = np.stack([np.outer(np.sin(v), np.cos(u)), np.outer(np.sin(v), np.sin(u)),
                     np.outer(np.cos(v), np.ones_like(u))], axis=-1).reshape(-1, 3)
    vertices = radius * np.vstack([ring, [[0, 0, 1]], [[0, 0, -1]]])
    top, bottom = len(ring), len(ring) + 1
    tris = []
    for j in range(n_v - 2):
        for i in range(n_u):
            a, b = j * n_u + i, j * n_u + (i + 1) % n_u
            c, d = a + n_u, b + n_u
            tris += [(a, c, b), (b, c, d)]
    for i in range(n_u):
        tris.append((top, i, (i + 1) % n_u))
        base = (n_v - 2) * n_u
        tris.append((bottom, base + (i + 1) % n_u, base + i))
    return vertices, np.array(tris)


def test_ray_distance_and_normal_match_an_analytic_sphere():
    radius, centre = 4.0, np.array([25.0, 1.0, -2.0])
    vertices, triangles = sphere_mesh(radius)
    scenes = ShardedScenes(1, 100.0)
    scenes.add_mesh(0, vertices + centre, triangles)
    scenes.prepare()
    rng = np.random.default_rng(8)
    target = centre + rng.normal(size=(400, 3)) * 2.0
    direction = target / np.linalg.norm(target, axis=1, keepdims=True)
    hits = scenes.cast(np.zeros(400, int), np.zeros((400, 3)), 36 * direction)
    # analytic first intersection of the ray t * d with the sphere |p - c| = R
    b = direction @ centre
    disc = b ** 2 - (centre @ centre - radius ** 2)
    clear = disc > (0.05 * radius) ** 2          # not grazing the rim
    t = b - np.sqrt(np.where(disc > 0, disc, np.nan))
    assert clear.sum() > 200
    assert np.array_equal(hits.hit[clear], np.ones(clear.sum(), bool))
    # The mesh is inscribed: its surface lies within R (1 - cos(pi / 48)) of the sphere.
    sag = radius * (1 - math.cos(math.pi / 48))
    distance = hits.fraction * 36
    assert np.all(distance[clear] >= t[clear] - 1e-9)
    assert np.all(distance[clear] <= t[clear] + sag / 0.05 + 1e-9)
    assert np.median(distance[clear] - t[clear]) < 2 * sag
    expected_normal = (t[clear, None] * direction[clear] - centre) / radius
    angle = np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', hits.normal[clear], expected_normal), -1, 1)))
    assert angle.max() < 5.0     # facets 3.75 degrees wide
    scenes.close()


def test_ray_distance_and_normal_are_exact_on_a_box():
    vertices, triangles = base_mesh('cube')              # corners at +-1/sqrt(3)
    half = 2.0
    box = vertices * half * math.sqrt(3) + [20.0, 0.0, 0.0]
    scenes = ShardedScenes(1, 100.0)
    scenes.add_mesh(0, box, triangles)
    scenes.prepare()
    rng = np.random.default_rng(9)
    # rays from the origin towards the box's front face x = 18
    target = np.column_stack([np.full(300, 18.0), rng.uniform(-1.9, 1.9, (300, 2))])
    direction = target / np.linalg.norm(target, axis=1, keepdims=True)
    hits = scenes.cast(np.zeros(300, int), np.zeros((300, 3)), 36 * direction)
    assert hits.hit.all()
    np.testing.assert_allclose(hits.fraction * 36, np.linalg.norm(target, axis=1), atol=1e-9)
    np.testing.assert_allclose(hits.normal, np.tile([-1.0, 0, 0], (300, 1)), atol=1e-12)
    scenes.close()


def test_placed_copies_of_a_unit_cube_give_a_turned_boxs_exact_hits():
    """PlacedCopies casts each ray in its object's own frame against one unit mesh. Truth: the
    slab method on the turned, scaled, moved box, in numpy."""
    from sim_bridge.pybullet_scene import PlacedCopies
    rng = np.random.default_rng(12)
    rotations = [random_rotation(rng) for _ in range(3)]
    centres = np.array([[22.0, 1.0, -2.0], [27.0, -3.0, 4.0], [20.0, -12.0, 10.0]])
    sizes = np.array([3.5, 4.2, 5.0])                    # circumradius; half side = size / sqrt(3)
    objects = PlacedCopies(['cube', 'cube', 'tetrahedron'], sizes, rotations, centres, base_mesh)
    index = np.repeat([0, 1], 200)
    target = centres[index] + rng.uniform(-1.5, 1.5, (400, 3))
    ends = 38.0 * target / np.linalg.norm(target, axis=1, keepdims=True)
    hits = objects.cast(index, np.zeros((400, 3)), ends)
    half = sizes[index] / math.sqrt(3)
    rotation = np.array(rotations)[index]
    origin = np.einsum('rji,rj->ri', rotation, -centres[index])          # the head in the box's frame
    direction = np.einsum('rji,rj->ri', rotation, ends)
    with np.errstate(divide='ignore'):
        t1, t2 = (-half[:, None] - origin) / direction, (half[:, None] - origin) / direction
    t_in, t_out = np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)
    expected_hit = (t_in <= t_out) & (t_in >= 0) & (t_in <= 1)
    clear = np.abs(t_in - t_out) > 1e-6                               # not grazing an edge
    assert expected_hit[clear].sum() > 250
    assert np.array_equal(hits.hit[clear], expected_hit[clear])
    both = hits.hit & expected_hit
    np.testing.assert_allclose(hits.fraction[both], t_in[both], atol=1e-9)
    np.testing.assert_allclose(hits.point[both], ends[both] * t_in[both, None], atol=1e-7)
    face = np.argmax(np.minimum(t1, t2)[both], axis=1)                  # the slab entered last
    local_normal = np.zeros((both.sum(), 3))
    local_normal[np.arange(both.sum()), face] = -np.sign(direction[both][np.arange(both.sum()), face])
    np.testing.assert_allclose(hits.normal[both], np.einsum('rij,rj->ri', rotation[both], local_normal), atol=1e-9)
    # a ray for object 2 (the tetrahedron) does not see the cubes, though it runs through one
    through_cube = objects.cast(np.array([2]), np.zeros((1, 3)), [38.0 * centres[0] / np.linalg.norm(centres[0])])
    assert not through_cube.hit[0]
    assert objects.cast(np.array([2]), np.zeros((1, 3)), [38.0 * centres[2] / np.linalg.norm(centres[2])]).hit[0]


# -- no penetration, checked without PyBullet ----------------------------------------------------

def shaft_meets_convex(vertices, direction, length):
    """Cyrus-Beck clipping of the segment [0, length * d] against the hull's half-spaces."""
    from scipy.spatial import ConvexHull
    eq = ConvexHull(vertices).equations          # n . p + off <= 0 inside
    normal, offset = eq[:, :3], eq[:, 3]
    t_in, t_out = np.zeros(len(direction)), np.full(len(direction), length)
    for n, off in zip(normal, offset):
        denom = direction @ n
        with np.errstate(divide='ignore', invalid='ignore'):
            t = -off / denom
        entering = denom < 0
        t_in = np.where(entering, np.maximum(t_in, t), t_in)
        t_out = np.where(denom > 0, np.minimum(t_out, t), t_out)
        t_out = np.where((denom == 0) & (off > 0), -1.0, t_out)
    return t_in < t_out - 1e-9


def shaft_meets_torus(scene, direction, length, samples=4000):
    """Points along the shaft inside the (inscribed-mesh) torus solid, in its own frame."""
    rotation = np.array(scene.rotation)
    size = scene.radius
    tube = 0.35 * size
    centre_radius = size - tube
    t = np.linspace(0, length, samples)
    inside = np.zeros(len(direction), bool)
    for k in range(len(direction)):
        p = (t[:, None] * direction[k] - np.array(scene.position)) @ rotation
        ring = np.hypot(p[:, 0], p[:, 1]) - centre_radius
        # The mesh (32 x 16 facets) is inscribed in the true torus: its surface lies at most
        # tube (1 - cos(pi/16)) + size (1 - cos(pi/32)) inside it, 3.3 % of the tube radius.
        slack = tube * (1 - math.cos(math.pi / 16)) + size * (1 - math.cos(math.pi / 32))
        inside[k] = np.any(ring ** 2 + p[:, 2] ** 2 < (tube - slack) ** 2)
    return inside


@pytest.mark.parametrize('shape', WORLD_SHAPES[3])
def test_the_antenna_never_passes_through_an_object(shape):
    scenes = [random_scene(shape, np.random.default_rng([77, t])) for t in range(6)]
    controller = start_controller(P3, scenes)
    with AntennaWorld(scenes, dt=P3.dt) as world:
        run = run_closed_loop(controller, world, 5000)
        model = world.antenna
    assert run.contact.sum() > 6 * 35     # every antenna worked along its object
    for i, scene in enumerate(scenes):
        direction = model.direction(run.path[::5, i])
        if shape == 'torus':
            assert not shaft_meets_torus(scene, direction, model.length).any()
        else:
            assert not shaft_meets_convex(scene.mesh()[0], direction, model.length).any()


def test_silhouette_culling_changes_nothing():
    scenes = [random_scene(WORLD_SHAPES[3][t % 5], np.random.default_rng([5, t])) for t in range(20)]
    runs = []
    for cull in (True, False):
        controller = start_controller(P3, scenes)
        with AntennaWorld(scenes, dt=P3.dt) as world:
            if not cull:
                world.cull.may_hit = lambda index, direction: np.ones(len(index), bool)
            runs.append(run_closed_loop(controller, world, 3000))
    assert np.array_equal(runs[0].contact, runs[1].contact)
    assert np.array_equal(runs[0].path, runs[1].path)


# -- tracing ------------------------------------------------------------------------------------

STEP_BUDGET_3D = 6000   # 120 s of model time; docs/MODEL.md


@pytest.mark.parametrize('shape', WORLD_SHAPES[3])
def test_35_contacts_within_the_budget_in_95_percent_of_100_trials(shape):
    # an antenna leaves the run at its 35th contact, as a dataset's scan ends (what is asked is 35)
    scenes = [random_scene(shape, np.random.default_rng([2024, t])) for t in range(100)]
    run, forwards = run_batch(antenna_world_for, scenes, P3, STEP_BUDGET_3D, workers=2, enough_events=35)
    contacts = count_rising_edges(run.contact[:-1])
    assert np.array_equal(contacts, forwards)
    assert np.mean(contacts >= 35) >= 0.95, np.sort(contacts)[:10]


def test_a_batch_equals_single_runs_with_the_same_seeds():
    scenes = [random_scene(WORLD_SHAPES[3][t % 5], np.random.default_rng([31, t])) for t in range(5)]
    params = dataclasses.replace(P3, normal_phase=True)
    batch, _ = run_batch(antenna_world_for, scenes, params, 1500, workers=2, record_path=True)
    for i, scene in enumerate(scenes):
        single, _ = run_batch(antenna_world_for, [scene], params, 1500, record_path=True)
        assert np.array_equal(np.flatnonzero(single.contact[:, 0]), np.flatnonzero(batch.contact[:, i]))
        np.testing.assert_allclose(single.path[:, 0], batch.path[:, i], atol=1e-12)


def test_random_scenes_follow_section_3_3():
    rng = np.random.default_rng(0)
    scenes = [random_scene('cube', rng) for _ in range(200)]
    scale = np.array([s.scale for s in scenes])
    position = np.array([s.position for s in scenes])
    assert scale.min() >= 1.0 and scale.max() <= 1.5
    assert position[:, 0].min() >= 20 and position[:, 0].max() <= 30
    assert np.abs(position[:, 1:]).max() <= 5
    rotations = np.array([s.rotation for s in scenes])
    np.testing.assert_allclose(rotations @ rotations.transpose(0, 2, 1), np.tile(np.eye(3), (200, 1, 1)), atol=1e-12)
    # uniform rotations: the rotated x axis has mean ~0 in every direction
    assert np.abs(rotations[:, :, 0].mean(axis=0)).max() < 0.15
    assert random_scene('cube', np.random.default_rng(3)) == random_scene('cube', np.random.default_rng(3))


def test_bad_joint_velocity_never_moves_the_antenna():
    with AntennaWorld([random_scene('cube', np.random.default_rng(1))], dt=0.02) as world:
        before = world.joints.copy()
        for bad in (np.array([[np.nan, 0.0]]), np.array([[0.0, -np.inf]]), np.zeros((1, 3))):
            with pytest.raises(ValueError):
                world.step(bad)
        np.testing.assert_array_equal(world.joints, before)


@pytest.mark.parametrize('seed', [819, 860, 1719])
def test_every_sim_node_seed_has_a_clear_start(seed):
    # These seeds drew a near, large tetrahedron with no clear start on the side sim_node fixes
    # (sim_node refused to start); the scene is drawn again, still by section 3.3's rules.
    from sim_bridge.simulated_antenna import scene_for
    shape, scene = scene_for(3, 'random', seed)
    assert 20 <= scene.position[0] <= 30 and np.abs(scene.position[1:]).max() <= 5
    assert 1.0 <= scene.scale <= 1.5
    with AntennaWorld([scene], dt=0.02) as world:      # PyBullet's rays refuse a start inside the object
        assert not world.shaft_hits(np.zeros(1, int), world.joints).hit.any()
    assert scene_for(3, 'random', seed) == (shape, scene)
