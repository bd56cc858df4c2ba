"""Exact ground-truth geometry: z-depth and object ids from pixel-centre rays.

Mitsuba's ``aov`` integrator gives distance along the ray (not z) and internal
shape ids that become fractional at edges with several samples per pixel
(``docs/notes/mitsuba.md``), so ground truth is traced directly: one ray per
pixel centre (u + ½, v + ½), intersected with ``scene.ray_intersect``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["pixel_rays", "pixel_centre_rays", "trace_depth_and_ids", "motion_vectors", "GroundTruthTracer",
           "CameraFrameTruth", "carry_points"]


def pixel_rays(camera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origins (N, 3) and unit directions (N, 3) of the rays through continuous pixel positions (u, v)."""
    pix = np.stack([np.ravel(u), np.ravel(v), np.ones(np.size(u))], axis=1).astype(float)
    d = pix @ (camera.R.T @ np.linalg.inv(camera.K)).T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(camera.center_m, d.shape), d


def pixel_centre_rays(camera, resolution: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Origins (N, 3) and unit directions (N, 3) of the rays through every pixel centre, row-major."""
    w, h = resolution
    v, u = np.mgrid[0:h, 0:w]
    return pixel_rays(camera, u + 0.5, v + 0.5)


class GroundTruthTracer:
    """Depth and ids of one camera at any instant, tracing only the pixels that can change.

    ``dynamic`` (H, W) bool, or None for all pixels: the pixels whose centre ray may meet a moving object
    (:mod:`simulator.static_mask`); every other pixel's first hit is a static object at every instant, so
    its depth and id are traced once (at the first call) and kept."""

    def __init__(self, backend, camera, resolution: tuple[int, int], dynamic=None):
        self.backend, self.camera, self.resolution = backend, camera, resolution
        self.rays = pixel_centre_rays(camera, resolution)
        self.dynamic = None if dynamic is None else np.flatnonzero(dynamic)
        self.static: tuple[np.ndarray, np.ndarray] | None = None

    def __call__(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) z-depth in metres (inf where nothing is hit) and (H, W) uint32 object ids (0 = none)."""
        w, h = self.resolution
        if self.dynamic is None or self.static is None:
            z, ids = trace_depth_and_ids(self.backend, self.camera, self.resolution, time_s, self.rays)
            if self.dynamic is not None:
                self.static = (z.copy(), ids.copy())
            return z, ids
        if len(self.dynamic) == 0:
            return self.static[0].copy(), self.static[1].copy()
        o, d = self.rays
        z_dyn, ids_dyn = _trace(self.backend, self.camera, o[self.dynamic], d[self.dynamic], time_s)
        z, ids = self.static[0].copy().reshape(-1), self.static[1].copy().reshape(-1)
        z[self.dynamic], ids[self.dynamic] = z_dyn, ids_dyn
        return z.reshape(h, w), ids.reshape(h, w)


def trace_depth_and_ids(backend, camera, resolution: tuple[int, int], time_s: float, rays=None):
    """(H, W) z-depth in metres (inf where nothing is hit) and (H, W) uint32 object ids (0 = none);
    ``rays``: :func:`pixel_centre_rays` of this camera, when the caller keeps them."""
    import drjit as dr  # noqa: PLC0415 — Mitsuba is loaded by the backend

    mi = backend.mi
    w, h = resolution
    o, d = rays if rays is not None else pixel_centre_rays(camera, resolution)
    if not dr.is_jit_v(mi.Float):
        backend.set_time(time_s)
        return _trace_scalar(backend, camera, o, d, (h, w))
    z, ids = _trace(backend, camera, o, d, time_s)
    return z.reshape(h, w), ids.reshape(h, w)


def _trace(backend, camera, o, d, time_s):
    """Depth and ids of the rays (o, d) at ``time_s`` (JIT variants), flat."""
    import drjit as dr  # noqa: PLC0415 — Mitsuba is loaded by the backend

    mi = backend.mi
    backend.set_time(time_s)
    ray = mi.Ray3f(mi.Point3f(*[mi.Float(o[:, k].astype(np.float32)) for k in range(3)]),
                   mi.Vector3f(*[mi.Float(d[:, k].astype(np.float32)) for k in range(3)]))
    si = backend.mi_scene.ray_intersect(ray)
    valid = np.asarray(si.is_valid(), bool)
    p = np.stack([np.asarray(si.p.x), np.asarray(si.p.y), np.asarray(si.p.z)], axis=1)
    z = (p - camera.center_m) @ camera.R[2]
    z = np.where(valid, z, np.inf).astype(np.float32)
    ptr = np.asarray(dr.reinterpret_array(mi.UInt32, si.shape)).astype(np.int64)
    ids = np.where(valid, backend.object_ids(ptr), 0).astype(np.uint32)
    return z, ids


def _trace_scalar(backend, camera, o, d, shape):
    """The same, one ray at a time (``scalar_rgb`` fallback)."""
    mi = backend.mi
    names = {obj.name: obj.object_id for obj in backend.scene.objects}
    z = np.full(len(d), np.inf, np.float32)
    ids = np.zeros(len(d), np.uint32)
    for i in range(len(d)):
        si = backend.mi_scene.ray_intersect(mi.Ray3f(mi.Point3f(*o[i]), mi.Vector3f(*d[i])))
        if si.is_valid():
            z[i] = (np.array([si.p.x, si.p.y, si.p.z]) - camera.center_m) @ camera.R[2]
            ids[i] = names.get(si.shape.id(), 0)
    return z.reshape(shape), ids.reshape(shape)


def motion_vectors(scene, camera, depth: np.ndarray, ids: np.ndarray, time_s: float, to_s: float,
                   row0: int = 0) -> np.ndarray:
    """(H, W, 2) float32 image-space motion (px, x then y) of the surface each pixel centre sees at ``time_s``
    (its ``depth`` z and object ``ids``, as :class:`GroundTruthTracer` gives them), carried to ``to_s``: where
    that point of its object will be (or was) in this camera. Static objects give 0; a rigidly moving one
    carries the point by M(to)·M(t)⁻¹; pixels that hit nothing, or an object that deforms (``vertices_at``:
    its points are not tracked), give NaN. The camera does not move. ``depth`` and ``ids`` may be a band of
    rows of the image, starting at row ``row0``."""
    h, w = depth.shape
    v, u = np.mgrid[row0:row0 + h, 0:w] + 0.5
    o, d = pixel_rays(camera, u, v)
    along = d @ camera.R[2]  # z per unit of ray length
    p = o + d * (depth.reshape(-1) / along)[:, None]  # the surface points, world
    q = carry_points(scene, p, ids.reshape(-1), time_s, to_s)
    flow = np.full((h * w, 2), np.nan, np.float32)
    known = np.isfinite(q).all(1)
    flow[known] = camera.project(q[known]) - camera.project(p[known])  # exactly 0 where nothing moves
    return flow.reshape(h, w, 2)


def carry_points(scene, points_m: np.ndarray, ids: np.ndarray, time_s, to_s) -> np.ndarray:
    """(N, 3) where the surface points ``points_m`` (world, m) of objects ``ids`` at ``time_s`` are (or were)
    at ``to_s``; either instant a scalar or one per point (s). Static objects' points stay; points of nothing
    (id 0) or of an object that deforms (its points are not tracked) give NaN."""
    p = np.asarray(points_m, float)
    ids = np.asarray(ids).reshape(-1)
    t_from = np.broadcast_to(np.asarray(time_s, float), ids.shape)
    t_to = np.broadcast_to(np.asarray(to_s, float), ids.shape)
    out = np.full(p.shape, np.nan)
    for obj in scene.objects:
        sel = ids == obj.object_id
        if not sel.any() or obj.vertices_at is not None:
            continue
        if obj.transform_at is None:
            out[sel] = p[sel]
            continue
        pairs, groups = np.unique(np.c_[t_from[sel], t_to[sel]], axis=0, return_inverse=True)
        idx = np.flatnonzero(sel)
        for g, (a, b) in enumerate(pairs):  # one rigid carry per pair of instants
            carry = obj.transform_at(b) @ np.linalg.inv(obj.transform_at(a))
            rows = idx[groups.ravel() == g]
            out[rows] = p[rows] @ carry[:3, :3].T + carry[:3, 3]
    return out


class CameraFrameTruth:
    """A rolling-shutter camera's ground truth, frame by frame: each row's z-depth and object ids at that
    row's own mid-exposure, and its motion vectors to another instant.

    Rows are traced in bands of ``rows_per_band`` at the band's middle row's instant (choose it so that the
    scene moves less than a fraction of a pixel across a band). ``dynamic`` (H, W) bool or None, as for
    :class:`GroundTruthTracer`: pixels outside it are traced once and kept. Holds only that cache, not the
    rays, so that one per camera of a large rig stays small."""

    def __init__(self, backend, scene, camera, resolution: tuple[int, int], rows_per_band: int, dynamic=None):
        self.backend, self.scene, self.camera, self.resolution = backend, scene, camera, resolution
        self.rows_per_band = max(1, int(rows_per_band))
        self.dynamic = dynamic
        self.static: tuple[np.ndarray, np.ndarray] | None = None

    def frame(self, trigger_s: float, row_time_s: float, exposure_s: float, to_s=None, period_s: float = 0.0):
        """(H, W) depth (m), (H, W) uint32 ids and (H, W, 2) motion (px) of a frame triggered at ``trigger_s``
        whose row r is exposed from trigger + r·row_time for ``exposure_s``; each row's motion carries it to
        ``to_s`` or, when that is None, to ``period_s`` after its own instant (the next frame's same row)."""
        w, h = self.resolution
        z = np.empty((h, w), np.float32)
        ids = np.empty((h, w), np.uint32)
        flow = np.empty((h, w, 2), np.float32)
        for r0 in range(0, h, self.rows_per_band):
            r1 = min(h, r0 + self.rows_per_band)
            t = trigger_s + row_time_s * (r0 + r1 - 1) / 2 + exposure_s / 2
            z[r0:r1], ids[r0:r1] = self._rows(t, r0, r1)
            flow[r0:r1] = motion_vectors(self.scene, self.camera, z[r0:r1], ids[r0:r1], t,
                                         t + period_s if to_s is None else to_s, row0=r0)
        return z, ids, flow

    def _rows(self, time_s: float, r0: int, r1: int) -> tuple[np.ndarray, np.ndarray]:
        w, h = self.resolution
        if self.static is None and self.dynamic is not None:  # the first band: trace every pixel once
            self.static = trace_depth_and_ids(self.backend, self.camera, self.resolution, time_s)
        if self.static is None:
            v, u = np.mgrid[r0:r1, 0:w] + 0.5
            return _trace_rays(self.backend, self.camera, pixel_rays(self.camera, u, v), time_s, (r1 - r0, w))
        z, ids = self.static[0][r0:r1].copy(), self.static[1][r0:r1].copy()
        rows, cols = np.nonzero(self.dynamic[r0:r1])
        if len(rows):
            o, d = pixel_rays(self.camera, cols + 0.5, rows + r0 + 0.5)
            z[rows, cols], ids[rows, cols] = _trace_rays(self.backend, self.camera, (o, d), time_s, (len(rows),))
        return z, ids


def _trace_rays(backend, camera, rays, time_s: float, shape) -> tuple[np.ndarray, np.ndarray]:
    """Depth and ids of ``rays`` at ``time_s``, shaped ``shape`` (any variant)."""
    import drjit as dr  # noqa: PLC0415 — Mitsuba is loaded by the backend

    o, d = rays
    if not dr.is_jit_v(backend.mi.Float):
        backend.set_time(time_s)
        return _trace_scalar(backend, camera, np.broadcast_to(o, d.shape), d, shape)
    z, ids = _trace(backend, camera, np.broadcast_to(o, d.shape), d, time_s)
    return z.reshape(shape), ids.reshape(shape)
