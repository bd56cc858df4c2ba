"""Small numpy triangle-mesh builders and rigid transforms.

Conventions (those of :mod:`scenes.base`): metres, world x right, y down, z
forward. A face ``(i, j, k)`` has the right-hand-rule normal
``(v_j − v_i) × (v_k − v_i)`` pointing to its *front*; "counter-clockwise seen
from the front". Flat builders (:func:`rectangle`, :func:`disk`) face −z, i.e.
toward a camera array at z = 0; closed builders face outward. Texture
coordinates: u right, v down, (0, 0) at the top-left as seen from z < 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "Mesh", "grid_faces", "rectangle", "disk", "uv_sphere", "box", "cylinder", "merge", "unshare",
    "transform_mesh", "orient_outward", "rigid_transform", "rotation_about_axis",
    "rotation_between", "transform_points", "face_normals", "triangle_areas",
]


class Mesh(NamedTuple):
    """Triangle mesh: (V, 3) float64 ``vertices`` [m], (F, 3) int64 ``faces``,
    optional (V, 2) float64 ``uv`` in [0, 1]."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None


def grid_faces(n_u: int, n_v: int) -> np.ndarray:
    """Faces of a (n_v + 1) × (n_u + 1) vertex grid, index ``i·(n_u+1) + j``.

    With j along +x and i along +y the triangles face −z.
    """
    i, j = np.meshgrid(np.arange(n_v), np.arange(n_u), indexing="ij")
    a = (i * (n_u + 1) + j).ravel()
    b, c = a + 1, a + n_u + 1
    d = c + 1
    return np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)]).astype(np.int64)


def rectangle(
    width_m: float,
    height_m: float,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    segments: tuple[int, int] = (1, 1),
) -> Mesh:
    """Axis-aligned rectangle in the plane z = ``center[2]``, facing −z.

    ``uv = ((x − x_min)/width, (y − y_min)/height)``: u right, v down, (0, 0) at
    the top-left corner as seen from the array. ``segments`` = (n_x, n_y).
    """
    n_u, n_v = segments
    u, v = np.meshgrid(np.linspace(0, 1, n_u + 1), np.linspace(0, 1, n_v + 1))
    uv = np.stack([u.ravel(), v.ravel()], 1)
    cx, cy, cz = center
    verts = np.stack(
        [cx + (uv[:, 0] - 0.5) * width_m, cy + (uv[:, 1] - 0.5) * height_m, np.full(len(uv), cz)],
        1,
    )
    return Mesh(verts, grid_faces(n_u, n_v), uv)


def disk(
    radius_m: float, segments: int = 32, center: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> Mesh:
    """Disk in the plane z = ``center[2]`` facing −z, ``segments`` triangles."""
    th = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([np.cos(th), np.sin(th)], 1)
    uv = np.vstack([[0.5, 0.5], 0.5 + 0.5 * ring])
    verts = np.column_stack([(uv - 0.5) * 2 * radius_m, np.zeros(segments + 1)]) + center
    k = np.arange(segments)
    faces = np.stack([np.zeros(segments, np.int64), 1 + (k + 1) % segments, 1 + k], 1)
    return Mesh(verts, faces.astype(np.int64), uv)


def uv_sphere(
    radius_m: float,
    n_lat: int = 16,
    n_lon: int = 32,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    unshared: bool = False,
) -> Mesh:
    """Latitude–longitude sphere, poles on the y axis (top pole at −y), outward.

    ``2·n_lon·(n_lat − 1)`` triangles (no degenerate pole triangles). ``uv =
    (azimuth/2π, polar angle/π)``. With ``unshared`` every triangle owns its
    three vertices (so it can be removed independently).
    """
    th = np.linspace(0, np.pi, n_lat + 1)[:, None]
    ph = np.linspace(0, 2 * np.pi, n_lon + 1)[None, :]
    x = np.sin(th) * np.cos(ph)
    y = -np.cos(th) * np.ones_like(ph)
    z = np.sin(th) * np.sin(ph)
    verts = radius_m * np.stack([x.ravel(), y.ravel(), z.ravel()], 1) + center
    uv = np.stack(np.broadcast_arrays(ph / (2 * np.pi), th / np.pi), -1).reshape(-1, 2)
    faces = grid_faces(n_lon, n_lat)
    half = n_lat * n_lon
    row = np.tile(np.repeat(np.arange(n_lat), n_lon), 2)
    keep = np.ones(len(faces), bool)
    keep[:half] = row[:half] != 0  # (a, c, b) degenerate on the top pole row
    keep[half:] = row[half:] != n_lat - 1  # (b, c, d) degenerate on the bottom row
    mesh = Mesh(verts, faces[keep], uv)
    return unshare(mesh) if unshared else mesh


def box(
    size_m: tuple[float, float, float], center: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> Mesh:
    """Axis-aligned box, 12 outward triangles, 4 own vertices per side."""
    h = np.asarray(size_m, float) / 2
    quads = []
    for ax in range(3):
        for s in (-1.0, 1.0):
            o = [a for a in range(3) if a != ax]
            q = np.zeros((4, 3))
            q[:, ax] = s * h[ax]
            q[:, o[0]] = np.array([-1, 1, 1, -1]) * h[o[0]]
            q[:, o[1]] = np.array([-1, -1, 1, 1]) * h[o[1]]
            quads.append(q)
    verts = np.concatenate(quads) + center
    base = 4 * np.arange(6)[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]]).astype(np.int64)
    return orient_outward(Mesh(verts, faces), center)


def cylinder(
    radius_m: float,
    length_m: float,
    segments: int = 24,
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0),
    caps: bool = True,
) -> Mesh:
    """Closed (``caps``) or open cylinder along ``axis`` through ``center``, outward."""
    th = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius_m * np.cos(th), radius_m * np.sin(th)], 1)
    z0, z1 = -length_m / 2, length_m / 2
    verts = [np.column_stack([ring, np.full(segments, z0)]),
             np.column_stack([ring, np.full(segments, z1)])]
    k = np.arange(segments)
    k1 = (k + 1) % segments
    faces = [np.stack([k, k1, segments + k], 1), np.stack([k1, segments + k1, segments + k], 1)]
    if caps:
        verts.append([[0.0, 0.0, z0], [0.0, 0.0, z1]])
        c0, c1 = 2 * segments, 2 * segments + 1
        faces += [np.stack([np.full(segments, c0), k, k1], 1),
                  np.stack([np.full(segments, c1), segments + k, segments + k1], 1)]
    mesh = orient_outward(Mesh(np.concatenate(verts), np.concatenate(faces).astype(np.int64)))
    m = rigid_transform(rotation_between((0.0, 0.0, 1.0), axis), center)
    return transform_mesh(mesh, m)


def merge(*meshes: Mesh) -> Mesh:
    """Concatenate meshes (uv kept only if every mesh has one)."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)])
    uv = None
    if all(m.uv is not None for m in meshes):
        uv = np.concatenate([m.uv for m in meshes])
    return Mesh(np.concatenate([m.vertices for m in meshes]), faces, uv)


def unshare(mesh: Mesh) -> Mesh:
    """Give every triangle its own three vertices (faces become ``arange``)."""
    f = mesh.faces.ravel()
    uv = None if mesh.uv is None else mesh.uv[f]
    return Mesh(mesh.vertices[f], np.arange(f.size, dtype=np.int64).reshape(-1, 3), uv)


def transform_mesh(mesh: Mesh, matrix: np.ndarray) -> Mesh:
    """Apply a 4×4 rigid transform to the vertices (faces and uv unchanged)."""
    return mesh._replace(vertices=transform_points(matrix, mesh.vertices))


def orient_outward(mesh: Mesh, center: tuple[float, float, float] | None = None) -> Mesh:
    """Flip faces whose normal points toward ``center`` (vertex mean if None).

    Correct for convex meshes (star-shaped about ``center``).
    """
    c = mesh.vertices.mean(0) if center is None else np.asarray(center, float)
    tri = mesh.vertices[mesh.faces]
    flip = np.einsum("ij,ij->i", face_normals(mesh.vertices, mesh.faces), tri.mean(1) - c) < 0
    faces = mesh.faces.copy()
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return mesh._replace(faces=faces)


def rigid_transform(rotation: np.ndarray, translation: tuple[float, float, float]) -> np.ndarray:
    """4×4 homogeneous matrix ``x ↦ R·x + t`` (``t`` in metres)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def rotation_about_axis(axis: tuple[float, float, float], angle_rad: float) -> np.ndarray:
    """3×3 right-handed rotation by ``angle_rad`` about ``axis`` (Rodrigues).

    In the world frame (y down) a positive angle about +z turns +x toward +y:
    clockwise as seen from the array.
    """
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * kx + (1 - np.cos(angle_rad)) * kx @ kx


def rotation_between(a: tuple[float, float, float], b: tuple[float, float, float]) -> np.ndarray:
    """A 3×3 rotation taking direction ``a`` to direction ``b``."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    c = np.cross(a, b)
    s, d = np.linalg.norm(c), float(a @ b)
    if s < 1e-12:
        if d > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return rotation_about_axis(perp, np.pi)
    return rotation_about_axis(c, np.arctan2(s, d))


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4×4 transform to (N, 3) points."""
    return np.asarray(points, float) @ matrix[:3, :3].T + matrix[:3, 3]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unnormalised right-hand-rule face normals (length = 2 × area)."""
    t = vertices[faces]
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) triangle areas, m²."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces), axis=1)
