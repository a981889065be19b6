"""A PyBullet DIRECT world of static triangle meshes and batched ray casts against it.

Shared by the planar world and the 3D antenna world: one place that knows PyBullet's
rayTestBatch limits (16383 rays a call; single-threaded batches of a few hundred rays are
fastest on this machine, shared/DESIGN.md) and that concave bodies need
GEOM_FORCE_CONCAVE_TRIMESH.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet

MAX_RAYS_PER_CALL = 16383


@dataclass
class RayHits:
    """Results of a batch of rays (arrays over rays)."""

    hit: np.ndarray        # (R,) bool
    fraction: np.ndarray   # (R,) hit fraction along the ray, 1.0 where no hit
    point: np.ndarray      # (R, 3) hit point, NaN where no hit
    normal: np.ndarray     # (R, 3) unit normal facing the ray's start, NaN where no hit
    body: np.ndarray       # (R,) PyBullet body id, -1 where no hit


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
        """Build the broadphase once all bodies are in: ray tests are ~3x faster after it."""
        pybullet.performCollisionDetection(physicsClientId=self.client)

    def cast(self, starts: np.ndarray, ends: np.ndarray) -> RayHits:
        """Cast rays from ``starts`` to ``ends`` (both (R, 3)); first hit of each."""
        starts = np.asarray(starts, dtype=float)
        ends = np.asarray(ends, dtype=float)
        count = len(starts)
        fraction = np.ones(count)
        point = np.full((count, 3), np.nan)
        normal = np.full((count, 3), np.nan)
        body = np.full(count, -1, dtype=np.int64)
        for lo in range(0, count, self.ray_batch):
            hi = min(lo + self.ray_batch, count)
            results = pybullet.rayTestBatch(starts[lo:hi].tolist(), ends[lo:hi].tolist(),
                                            numThreads=1, physicsClientId=self.client)
            for i, (uid, _link, frac, pos, nrm) in enumerate(results, start=lo):
                if uid >= 0:
                    body[i] = uid
                    fraction[i] = frac
                    point[i] = pos
                    normal[i] = nrm
        hit = body >= 0
        if hit.any():
            # Triangle meshes are hit from both sides; make every normal face the ray start.
            direction = ends[hit] - starts[hit]
            flip = np.einsum('ij,ij->i', normal[hit], direction) > 0
            nrm = normal[hit]
            nrm[flip] *= -1
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            normal[hit] = nrm
        return RayHits(hit=hit, fraction=fraction, point=point, normal=normal, body=body)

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
