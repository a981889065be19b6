"""A PyBullet DIRECT world of static triangle meshes and batched ray casts against it.

Shared by the planar world and the 3D antenna world: one place that knows PyBullet's
rayTestBatch limits (16383 rays a call; single-threaded batches of a few hundred rays are
fastest on this machine, docs/BENCHMARKS.md) and that concave bodies need
GEOM_FORCE_CONCAVE_TRIMESH.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet

from contour_net.model.resources import ClosesOnExit

MAX_RAYS_PER_CALL = 16383


@dataclass
class RayHits:
    """Results of a batch of rays (arrays over rays)."""

    hit: np.ndarray        # (R,) bool
    fraction: np.ndarray   # (R,) hit fraction along the ray, 1.0 where no hit
    point: np.ndarray      # (R, 3) hit point, NaN where no hit
    normal: np.ndarray     # (R, 3) unit normal facing the ray's start, NaN where no hit
    body: np.ndarray       # (R,) PyBullet body id, -1 where no hit

    @classmethod
    def empty(cls, count: int) -> 'RayHits':
        fraction, point, body = np.empty(count), np.empty((count, 3)), np.empty(count, dtype=np.int64)
        fraction.fill(1.0)          # fill, not np.full: a batch of a few rays is mostly call overhead
        point.fill(np.nan)
        body.fill(-1)
        return cls(hit=np.zeros(count, bool), fraction=fraction, point=point, normal=point.copy(), body=body)

    def take(self, rows: np.ndarray) -> 'RayHits':
        return RayHits(hit=self.hit[rows], fraction=self.fraction[rows], point=self.point[rows],
                       normal=self.normal[rows], body=self.body[rows])

    @classmethod
    def gathered(cls, count: int, found: list, offsets: np.ndarray | None = None) -> 'RayHits':
        """The hits of ``count`` rays from ``found`` [(row, PyBullet's result, start, end), ...]:
        every hit normal turned to face its ray's start (triangle meshes are hit from both
        sides) and, with ``offsets``, every hit point moved back by its ray's offset.

        Per hit in plain floats: a batch has few hits, and numpy's cost per call on arrays of
        a few rows is most of a small batch's time. The arithmetic is numpy's (the dot product
        and the norm summed x, y, z in order; IEEE sqrt and division)."""
        out = cls.empty(count)
        if not found:
            return out
        rows, bodies, fractions, points, normals = [], [], [], [], []
        for row, (body, _link, fraction, point, (nx, ny, nz)), start, end in found:
            if nx * (end[0] - start[0]) + ny * (end[1] - start[1]) + nz * (end[2] - start[2]) > 0:
                nx, ny, nz = -nx, -ny, -nz
            length = math.sqrt(nx * nx + ny * ny + nz * nz) or math.nan     # (a degenerate face: no normal)
            rows.append(row)
            bodies.append(body)
            fractions.append(fraction)
            points.append(point)
            normals.append((nx / length, ny / length, nz / length))
        out.hit[rows] = True
        out.body[rows] = bodies
        out.fraction[rows] = fractions
        out.point[rows] = points if offsets is None else np.array(points) - offsets[rows]
        out.normal[rows] = normals
        return out


class BulletScene:
    """Static meshes in their own PyBullet DIRECT client."""

    def __init__(self, ray_batch: int = 256):
        if not 1 <= ray_batch <= MAX_RAYS_PER_CALL:
            raise ValueError(f'ray_batch must be in [1, {MAX_RAYS_PER_CALL}], got {ray_batch}')
        self.ray_batch = int(ray_batch)
        self.client = pybullet.connect(pybullet.DIRECT)
        if self.client < 0:
            raise RuntimeError('PyBullet: could not open a DIRECT physics client')

    def add_mesh(self, vertices: np.ndarray, triangles: np.ndarray, position=(0.0, 0.0, 0.0),
                 orientation=(0.0, 0.0, 0.0, 1.0)) -> int:
        """Add a static concave triangle mesh; returns its body id."""
        vertices = np.asarray(vertices, dtype=float)
        triangles = np.asarray(triangles, dtype=np.int64)
        shape = pybullet.createCollisionShape(
            pybullet.GEOM_MESH, vertices=vertices.tolist(), indices=triangles.ravel().tolist(),
            flags=pybullet.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=self.client)
        if shape < 0:
            raise RuntimeError('PyBullet refused a mesh collision shape')
        return pybullet.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                        basePosition=list(position),
                                        baseOrientation=list(orientation),
                                        physicsClientId=self.client)

    def prepare(self) -> None:
        """Build the broadphase once all bodies are in: ray tests are much faster after it."""
        pybullet.performCollisionDetection(physicsClientId=self.client)

    def cast(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Cast rays from ``starts`` to ``ends`` (both (R, 3)); first hit of each."""
        starts = np.asarray(starts, dtype=float)
        ends = np.asarray(ends, dtype=float)
        found: list = []
        self.collect_hits(starts, ends, 0, found)
        return RayHits.gathered(len(starts), found)

    def hit_flags(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(R,) whether each ray hits anything: ``cast(...).hit`` without the rest."""
        results = pybullet.rayTestBatch(np.asarray(starts, float).tolist(), np.asarray(ends, float).tolist(),
                                        numThreads=1, physicsClientId=self.client)
        return np.fromiter((r[0] >= 0 for r in results), dtype=bool, count=len(results))

    def collect_hits(self, starts: np.ndarray, ends: np.ndarray, row0: int, found: list) -> None:
        """Cast rays and append (row0 + i, PyBullet's result, start, end) for each ray i that hits."""
        count = len(starts)
        for lo in range(0, count, self.ray_batch):
            hi = min(lo + self.ray_batch, count)
            batch_starts, batch_ends = starts[lo:hi].tolist(), ends[lo:hi].tolist()
            results = pybullet.rayTestBatch(batch_starts, batch_ends, numThreads=1, physicsClientId=self.client)
            found.extend((row0 + lo + i, r, batch_starts[i], batch_ends[i])
                         for i, r in enumerate(results) if r[0] >= 0)

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                pybullet.disconnect(physicsClientId=self.client)
            except pybullet.error:
                pass
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class ShardedScenes:
    """N independent scenes, each with its own local frame, sharded over PyBullet clients.

    Scene i lives in client i // per_client at a world offset ``spacing`` apart from its
    neighbours along ``axis``; callers use local coordinates only. PyBullet's ray cost grows
    with the number of bodies in a client (docs/BENCHMARKS.md, "measured facts"), so many
    small clients beat one big one where rays are many; where they are few, a call per
    client is the larger cost.
    """

    def __init__(self, n: int, spacing: float, per_client: int = 64, ray_batch: int = 256, slots=None,
                 axis: int = 0):
        """slots: where each scene sits in its client (default 0..n-1); a part of a bigger
        batch passes the scenes' indices in it, so every scene has the world coordinates,
        and so the rounding, it has in the whole batch."""
        if n < 1:
            raise ValueError(f'need at least one scene, got {n}')
        self.n = int(n)
        slots = np.arange(self.n) if slots is None else np.asarray(slots, dtype=np.int64).reshape(self.n)
        spot = slots % per_client
        # Scenes fill clients in their order, the next client where a spot would repeat, so no
        # client has two on one spot and rays in scene order run client by client (for the
        # default slots: scene i in client i // per_client).
        self.shard = np.empty(self.n, dtype=np.int64)
        client, taken = 0, set()
        for i, place in enumerate(spot.tolist()):
            if place in taken:
                client, taken = client + 1, set()
            taken.add(place)
            self.shard[i] = client
        self.offsets = np.zeros((self.n, 3))
        self.offsets[:, axis] = spacing * spot
        self.clients = [BulletScene(ray_batch=ray_batch) for _ in range(client + 1)]

    def add_mesh(self, scene: int, vertices: np.ndarray, triangles: np.ndarray) -> int:
        """Add a static mesh given in scene-local coordinates."""
        return self.clients[self.shard[scene]].add_mesh(vertices, triangles,
                                                        position=tuple(self.offsets[scene]))

    def prepare(self) -> None:
        for client in self.clients:
            client.prepare()

    def cast(self, index: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Rays in the local frames of scenes ``index`` (R,); hit points come back local."""
        index = np.asarray(index)
        if len(index) == 0:
            return RayHits.empty(0)
        shard = self.shard[index]
        order = None
        if len(self.clients) > 1 and np.count_nonzero(shard[1:] < shard[:-1]):    # rays in scene order are not
            order = np.argsort(shard, kind='stable')        # one run of rays per client
            index, shard = index[order], shard[order]
            starts, ends = np.asarray(starts, float)[order], np.asarray(ends, float)[order]
        one_client = len(self.clients) == 1 or shard[0] == shard[-1]
        offsets = self.offsets[index]
        world_starts = np.asarray(starts, float) + offsets
        world_ends = np.asarray(ends, float) + offsets
        found: list = []
        if one_client:
            self.clients[int(shard[0])].collect_hits(world_starts, world_ends, 0, found)
        else:
            bounds = np.searchsorted(shard, np.arange(len(self.clients) + 1)).tolist()
            for client, lo, hi in zip(self.clients, bounds[:-1], bounds[1:]):
                if hi > lo:
                    client.collect_hits(world_starts[lo:hi], world_ends[lo:hi], lo, found)
        out = RayHits.gathered(len(index), found, offsets)
        if order is not None:
            out = out.take(np.argsort(order))
        return out

    def close(self) -> None:
        for client in self.clients:
            client.close()


class UnitMeshes:
    """One PyBullet DIRECT client per unit mesh, the mesh alone at the client's origin; made on
    first use and kept for the life of the process (shared by every ``PlacedCopies`` in it)."""

    _per_process: dict = {}

    def __init__(self, make_mesh, ray_batch: int):
        self.make_mesh, self.ray_batch = make_mesh, ray_batch
        self.clients: dict = {}

    @classmethod
    def shared(cls, make_mesh, ray_batch: int = 256) -> 'UnitMeshes':
        """The process's meshes made by ``make_mesh(name) -> (vertices, triangles)``; a forked
        child makes its own (a PyBullet client belongs to the process that opened it)."""
        key = (os.getpid(), make_mesh, ray_batch)
        if key not in cls._per_process:
            cls._per_process[key] = cls(make_mesh, ray_batch)
        return cls._per_process[key]

    def client(self, name: str) -> BulletScene:
        if name not in self.clients:
            scene = BulletScene(ray_batch=self.ray_batch)
            scene.add_mesh(*self.make_mesh(name))
            scene.prepare()
            self.clients[name] = scene
        return self.clients[name]


class PlacedCopies:
    """N objects, each a copy of a unit mesh placed by a uniform scale, a rotation and a
    position; a ray for object i is cast in that object's own frame against its unit mesh.

    Why not one PyBullet body per object: every body costs a collision shape and a broadphase
    entry to set up, and rays get dearer as a client fills (docs/BENCHMARKS.md: about 1 us a
    ray against a lone unit mesh, 5-6 us in a client of 256 placed meshes). A similarity
    maps the ray and the mesh alike, so the hit fraction along the ray is the same in either
    frame; points and normals are mapped back.
    """

    def __init__(self, kinds: Sequence[str], scale, rotation, position, make_mesh, ray_batch: int = 256):
        self.n = len(kinds)
        if self.n < 1:
            raise ValueError('need at least one object')
        self.names = sorted(set(kinds))
        self.kind = np.array([self.names.index(k) for k in kinds], dtype=np.int64)
        self.scale = np.asarray(scale, dtype=float).reshape(self.n)
        self.rotation = np.asarray(rotation, dtype=float).reshape(self.n, 3, 3)
        self.position = np.asarray(position, dtype=float).reshape(self.n, 3)
        if not (np.all(np.isfinite(self.scale)) and np.all(self.scale > 0)):
            raise ValueError('every scale must be finite and > 0')
        meshes = UnitMeshes.shared(make_mesh, ray_batch)
        self.clients = [meshes.client(name) for name in self.names]

    def to_local(self, index: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Points (R, 3) in the objects' unit frames: R^T (p - position) / scale."""
        return np.einsum('rji,rj->ri', self.rotation[index], points - self.position[index]) / self.scale[index, None]

    def meets(self, i: int, start, end) -> bool:
        """Whether one ray meets object i (the hit flag of ``cast`` alone: placing a start
        tries thousands of single rays)."""
        index = np.array([i])
        local = self.to_local(np.repeat(index, 2), np.array([start, end], dtype=float))
        return bool(self.clients[self.kind[i]].hit_flags(local[:1], local[1:])[0])

    def cast(self, index: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Rays (R,) against objects ``index``; hits come back in the frame the rays were given in."""
        index = np.asarray(index, dtype=np.int64)
        local_starts = self.to_local(index, np.asarray(starts, float))
        local_ends = self.to_local(index, np.asarray(ends, float))
        kind = self.kind[index]
        found: list = []
        if len(self.clients) == 1:
            self.clients[0].collect_hits(local_starts, local_ends, 0, found)
            out = RayHits.gathered(len(index), found)
        else:
            order = np.argsort(kind, kind='stable')
            bounds = np.searchsorted(kind[order], np.arange(len(self.clients) + 1))
            for k, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
                if hi > lo:
                    self.clients[k].collect_hits(local_starts[order[lo:hi]], local_ends[order[lo:hi]], lo, found)
            rows = np.empty(len(index), dtype=np.int64)
            rows[order] = np.arange(len(index))
            out = RayHits.gathered(len(index), found).take(rows)
        if out.hit.any():
            hit = np.flatnonzero(out.hit)
            rot = self.rotation[index[hit]]
            out.point[hit] = self.position[index[hit]] + self.scale[index[hit], None] * np.einsum(
                'rij,rj->ri', rot, out.point[hit])
            out.normal[hit] = np.einsum('rij,rj->ri', rot, out.normal[hit])
        return out

    def close(self) -> None:
        """Nothing of its own to release: the unit meshes are the process's (``UnitMeshes``)."""


class OwnsScenes(ClosesOnExit):
    """A world that owns its objects (``ShardedScenes`` or ``PlacedCopies``) as ``self.scenes``.

    ``keep(rows)`` goes on with antennas ``rows`` only (their scenes stay loaded, unused): the
    batched engine drops antennas that are done, so later steps cost only the live ones. A
    world names what it holds per antenna: arrays (``PER_ANTENNA``), lists
    (``PER_ANTENNA_LISTS``) and parts with a ``keep`` of their own (``PER_ANTENNA_PARTS``).
    """

    scenes: 'ShardedScenes | PlacedCopies'
    PER_ANTENNA: tuple = ()
    PER_ANTENNA_LISTS: tuple = ()
    PER_ANTENNA_PARTS: tuple = ()

    def keep(self, rows) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        for name in self.PER_ANTENNA:
            setattr(self, name, getattr(self, name)[rows])
        for name in self.PER_ANTENNA_LISTS:
            setattr(self, name, [getattr(self, name)[i] for i in rows])
        for name in self.PER_ANTENNA_PARTS:
            getattr(self, name).keep(rows)
        self.n = len(rows)

    def close(self) -> None:
        self.scenes.close()
