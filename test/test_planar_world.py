"""The planar world against geometry computed another way.

The oracle below intersects segments with polygon edges by solving the 2x2 line system
directly, and matplotlib's Path decides inside/outside; neither shares code with the
PyBullet ray casts under test.
"""
import dataclasses

import numpy as np
import pytest
from matplotlib.path import Path

from contour_net.model.params import default_params
from contour_net.experiments.tracing import run_closed_loop, start_controller, trace_planar_shape
from contour_net.model.controller import ContourNetController
from sim_bridge.planar_world import PlanarWorld, contour_distance, random_planar_start
from contour_net.model.shapes import WORLD_SHAPES  # noqa: E402
from sim_bridge.shapes2d import Contour, base_shape, place, rough_surface

P2 = default_params(2)


def oracle_first_hit(p, q, a, b):
    """Smallest t in [0, 1] where segment p->q crosses any edge a_i->b_i; inf if none."""
    d = q - p
    e = b - a
    denom = d[0] * e[:, 1] - d[1] * e[:, 0]
    w = a - p
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / denom
        u = (w[:, 0] * d[1] - w[:, 1] * d[0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return t[ok].min() if ok.any() else np.inf, (u[ok], t[ok])


def scenes_for_oracle(rng):
    contours = [Contour(place(base_shape(s), rng.uniform(1, 2), rng.uniform(0, 6.3)))
                for s in WORLD_SHAPES[2]]
    contours.append(Contour(place(rough_surface(2.0, rng), 0.2, 0.0, (-1, 0)), closed=False))
    return contours


def test_ray_contacts_equal_the_exact_segment_polygon_oracle():
    rng = np.random.default_rng(11)
    contours = scenes_for_oracle(rng)
    per_scene = 1200
    with PlanarWorld([[c] for c in contours], np.zeros((len(contours), 2)), dt=0.02) as world:
        compared = hits = 0
        for i, contour in enumerate(contours):
            a, b = contour.segments()
            starts = rng.uniform(-1.2, 1.2, (per_scene, 2))
            ends = starts + rng.normal(0, 0.4, (per_scene, 2))
            hit, fraction, point, _ = world.cast(np.full(per_scene, i), starts, ends)
            for k in range(per_scene):
                t, (u, _) = oracle_first_hit(starts[k], ends[k], a, b)
                # Skip the ill-conditioned: grazing a vertex or an end point on the contour.
                if np.any(np.minimum(u, 1 - u) < 1e-6) or (np.isfinite(t) and min(t, 1 - t) < 1e-9):
                    continue
                compared += 1
                assert hit[k] == np.isfinite(t), (i, k, starts[k], ends[k])
                if hit[k]:
                    hits += 1
                    assert fraction[k] == pytest.approx(t, abs=1e-9)
                    np.testing.assert_allclose(point[k], starts[k] + t * (ends[k] - starts[k]), atol=1e-9)
    assert compared > 0.99 * len(contours) * per_scene
    assert hits > 700


@pytest.mark.parametrize('normal_phase', [False, True])
def test_the_probe_never_ends_a_step_inside_a_shape(normal_phase):
    params = dataclasses.replace(P2, normal_phase=normal_phase)
    rng = np.random.default_rng(5)
    starts = [random_planar_start(WORLD_SHAPES[2][i % 4], rng) for i in range(12)]
    controller = start_controller(params, starts)
    with PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=params.dt) as world:
        run = run_closed_loop(controller, world, 6000)
    assert run.contact.sum() > 12 * 60   # the probes really did work along the surfaces
    for i, start in enumerate(starts):
        path = run.path[:, i]
        poly = Path(np.vstack([start.contour.points, start.contour.points[:1]]), closed=True)
        assert not poly.contains_points(path, radius=0.0).any()
        # and never on the surface itself (it rests a margin off the face it hit)
        a, b = start.contour.segments()
        e = b - a
        t = np.clip(np.einsum('pij,ij->pi', path[:, None] - a, e) / np.einsum('ij,ij->i', e, e), 0, 1)
        dist = np.linalg.norm(a + t[..., None] * e - path[:, None], axis=2).min(axis=1)
        assert dist.min() > 0.0


def test_a_probe_pushing_into_a_wall_stays_put_and_keeps_contact():
    wall = Contour(np.array([[0.0, -1.0], [0.0, 1.0]]), closed=False)
    with PlanarWorld([[wall]], [[-0.05, 0.0]], dt=0.02) as world:
        first = world.step(np.array([[5.0, 0.0]]))     # 0.1 units: crosses at x = 0
        assert first.contact[0]
        assert first.point[0] == pytest.approx([0.0, 0.0])
        assert first.position[0][0] == pytest.approx(-world.margin)
        np.testing.assert_allclose(first.normal[0], [-1.0, 0.0], atol=1e-12)
        again = world.step(np.array([[5.0, 0.0]]))
        assert again.contact[0]
        assert again.position[0][0] == pytest.approx(-world.margin)
        away = world.step(np.array([[-5.0, 0.0]]))
        assert not away.contact[0]


def test_subsampled_normal_matches_the_ray_normal_on_flat_parts():
    rng = np.random.default_rng(2)
    contours = [Contour(place(base_shape(s), 1.5, rng.uniform(0, 6.3))) for s in ('triangle', 'square', 'star')]
    centres, truth, index = [], [], []
    for i, contour in enumerate(contours):
        a, b = contour.segments()
        for k in range(len(a)):
            edge = b[k] - a[k]
            length = np.linalg.norm(edge)
            for f in np.linspace(0.3, 0.7, 3):
                if f * length < 0.08 or (1 - f) * length < 0.08:
                    continue
                outward = np.array([edge[1], -edge[0]]) / length
                centres.append(a[k] + f * edge + 1e-4 * outward)
                truth.append(outward)
                index.append(i)
    with PlanarWorld([[c] for c in contours], np.zeros((3, 2)), dt=0.02) as world:
        estimate = world.estimate_normals(np.array(index), np.array(centres))
        inward = np.array(centres) - 0.01 * np.array(truth)
        _, _, _, ray_normal = world.cast(np.array(index), np.array(centres) + 0.01 * np.array(truth), inward)
    angle_est = np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', estimate, truth), -1, 1)))
    angle_ray = np.degrees(np.arccos(np.clip(np.einsum('ij,ij->i', ray_normal, truth), -1, 1)))
    assert len(truth) > 30
    assert angle_ray.max() < 1e-6
    # 72 rays, 5 degrees apart: the half-circle resultant is within half a step of the normal.
    assert angle_est.max() < 2.6


def test_the_same_seed_gives_the_same_trace_and_another_seed_another():
    a = trace_planar_shape('star', P2, seed=4, steps=1500)
    b = trace_planar_shape('star', P2, seed=4, steps=1500)
    c = trace_planar_shape('star', P2, seed=5, steps=1500)
    assert np.array_equal(a[2].path, b[2].path)
    assert np.array_equal(a[2].contact, b[2].contact)
    assert not np.array_equal(a[2].path, c[2].path)


def test_batch_of_traces_equals_single_traces():
    rng = np.random.default_rng(9)
    starts = [random_planar_start(WORLD_SHAPES[2][i % 4], rng) for i in range(6)]
    controller = start_controller(P2, starts)
    with PlanarWorld([[s.contour] for s in starts], [s.probe for s in starts], dt=P2.dt) as world:
        batch = run_closed_loop(controller, world, 1500)
    for i, start in enumerate(starts):
        single_controller = start_controller(P2, [start])
        with PlanarWorld([[start.contour]], [start.probe], dt=P2.dt) as world:
            single = run_closed_loop(single_controller, world, 1500)
        np.testing.assert_allclose(single.path[:, 0], batch.path[:, i], atol=1e-12)
        assert np.array_equal(single.contact[:, 0], batch.contact[:, i])


def test_bad_velocity_never_moves_the_probe():
    with PlanarWorld([[Contour(base_shape('square'))]], [[2.0, 0.0]], dt=0.02) as world:
        for bad in (np.array([[np.nan, 0.0]]), np.array([[np.inf, 0.0]]), np.zeros((2, 2))):
            with pytest.raises(ValueError):
                world.step(bad)
        np.testing.assert_array_equal(world.position, [[2.0, 0.0]])


def rough_sweep_world(slots, rng_seed=5):
    """Rough surfaces of the robustness sweep's kind, probes started above their right end."""
    rng = np.random.default_rng(rng_seed)
    surfaces = [rough_surface(level, rng) for level in np.linspace(0.5, 10.0, len(slots))]
    right = np.array([s[np.argmax(s[:, 0])] for s in surfaces])
    world = PlanarWorld([[Contour(s, closed=False)] for s in surfaces], right + [0.0, 0.3], dt=P2.dt, slots=slots)
    return world, surfaces


def test_the_surface_clearance_is_the_exact_distance_to_the_nearest_segment():
    """SurfaceClearance.distance against contour_distance (a separate point-to-segment formula),
    at random points near and far from twelve rough surfaces."""
    world, surfaces = rough_sweep_world(np.arange(12))
    rng = np.random.default_rng(9)
    with world:
        for i, surface in enumerate(surfaces):
            starts, ends = Contour(surface, closed=False).segments()
            points = surface[rng.integers(0, len(surface), 40)] + rng.normal(0, [[0.01], [0.3]][i % 2], (40, 2))
            got = world.clearance.distance(np.full(40, i), points)
            want = [contour_distance(starts, ends, p) for p in points]
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_skipping_the_rays_the_clearance_rules_out_changes_no_step():
    """The same closed-loop run with every moving probe ray-tested each step, and with the rays
    SurfaceClearance rules out skipped: identical paths and contacts, bit for bit (a skipped ray
    is one PyBullet finds no hit for), and most rays were skipped."""
    runs, rays = [], []
    for cull in (False, True):
        world, _ = rough_sweep_world(np.arange(0, 24, 2))
        cast = world.cast
        counted = [0]

        def counting_cast(index, starts, ends):
            counted[0] += len(index)
            return cast(index, starts, ends)
        world.cast = counting_cast
        if not cull:
            world.clearance.may_reach = lambda moving, position, length: moving.nonzero()[0]
        with world:
            controller = ContourNetController(P2, n=world.n, phase=np.pi)
            runs.append(run_closed_loop(controller, world, 3000))
        rays.append(counted[0])
    assert np.array_equal(runs[0].path, runs[1].path)
    assert np.array_equal(runs[0].contact, runs[1].contact)
    assert runs[0].contact.any()
    assert rays[1] < 0.3 * rays[0], rays
