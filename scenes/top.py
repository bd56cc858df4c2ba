"""A spinning top on a counter before a brick wall: the harder subject for SIG05 §5.2's view interpolation.

Harder than the ball because its image motion is not one vector: the top spins fast about its own axis
(``spin_rev_per_s``; its painted sectors sweep past at up to 2π·r·spin), that axis leans ``tilt_deg`` from the
vertical and precesses about it (``precession_rev_per_s``), and its tip glides across the table
(``speed_m_s``) along a counter. Every point of it moves differently, its rim occludes the counter and the wall,
and the wall stays still behind it. The top (id 1) is a body of revolution: a tip, a wide painted body, a stem.
It spins on a tiled counter top (id 3) at the tip's height, 3 m long and 0.5 m deep, on a grey body (id 4) that
stands on a tiled floor (id 5) ``FLOOR_BELOW_M`` below the axis — below every camera of the SIG05 arrays, so that
none looks at a surface from behind; the wall (id 2) stands ``backdrop_distance_m`` away. Key, fill and wash
lights as the ball's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .backdrop import make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import (
    Mesh,
    box,
    grid_faces,
    rectangle,
    rigid_transform,
    rotation_about_axis,
    transform_mesh,
)
from .lighting import subject_lights

__all__ = ["TopConfig", "make_top", "top_pose", "top_centre_m", "table_height_m", "TOP_ID", "COUNTER_ID", "FLOOR_ID",
           "TOP_PROFILE"]

TOP_ID, COUNTER_ID, COUNTER_BODY_ID, FLOOR_ID = 1, 3, 4, 5
#: the top's profile, (radius, height above the tip) as fractions of its radius: tip, body, shoulder, stem
TOP_PROFILE = ((0.0, 0.0), (0.12, 0.15), (0.7, 0.55), (1.0, 0.85), (0.95, 1.0), (0.55, 1.1), (0.12, 1.15),
               (0.12, 1.6), (0.0, 1.62))
SECTORS = ((0.75, 0.08, 0.05), (0.85, 0.75, 0.1), (0.05, 0.15, 0.65), (0.85, 0.85, 0.85))  #: linear reflectance
RINGS = 3  #: the body's rings of alternating sector phase: a checker that shows the spin
TEXTURE_SIZE = (48, 192)  #: texels (rows along the profile, columns around)
COUNTER_SIZE_M = (3.0, 0.5)  #: the counter's length (along x) and depth (along z), m; centred under the top
FLOOR_BELOW_M = 1.2  #: the floor's depth below the axis, m (the SIG05 arrays reach 0.27 m below it)
FLOOR_FRONT_M = 0.2  #: the floor's front edge, m from the array
TILE_M, TILE_PX, TILE_SEED = 0.1, 16, 7  #: the tiles: size (m), texels per tile, their shades' seed


@dataclass(frozen=True, kw_only=True)
class TopConfig:
    """``distance_m`` the depth of the top's middle (required); radius (m); spin (rev/s, about its own axis);
    the axis's lean (°) and precession (rev/s) about the vertical through the tip; the glide (m/s, + right) of
    the top's middle from ``start_x_m`` at t = 0, on the rig's axis; the wall's depth (default 1.5 m behind).
    The counter's top lies where the tip touches it."""

    distance_m: float
    radius_m: float = 0.15
    spin_rev_per_s: float = 4.0
    tilt_deg: float = 15.0
    precession_rev_per_s: float = 1.0
    speed_m_s: float = 0.5
    start_x_m: float = 0.0
    backdrop_distance_m: float | None = None

    def __post_init__(self) -> None:
        if self.backdrop_distance_m is None:
            object.__setattr__(self, "backdrop_distance_m", self.distance_m + 1.5)
        check_subject_distance("top", self.distance_m, self.backdrop_distance_m)
        if not self.radius_m > 0:
            raise ValueError(f"scene 'top': radius_m {self.radius_m!r} must be positive")
        if not 0 <= self.tilt_deg < 60:
            raise ValueError(f"scene 'top': tilt_deg {self.tilt_deg!r} must be in [0, 60) (a top leaning further "
                             "falls over)")
        if self.distance_m + 2 * self.radius_m >= self.backdrop_distance_m:
            raise ValueError("scene 'top': the top must spin in front of the wall (distance_m + 2·radius_m < "
                             "backdrop_distance_m)")


def top_centre_m(cfg: TopConfig, t: float) -> np.ndarray:
    """The middle of the top's axis (half its height above the tip) at time ``t`` [s], world metres."""
    return np.array([cfg.start_x_m + cfg.speed_m_s * t, 0.0, cfg.distance_m])


def table_height_m(cfg: TopConfig) -> float:
    """The counter top's y (world, down): the tip's, below the top's middle by half its height × cos(lean), m."""
    return float(_half_height_m(cfg) * np.cos(np.radians(cfg.tilt_deg)))


def _half_height_m(cfg: TopConfig) -> float:
    return TOP_PROFILE[-1][1] * cfg.radius_m / 2


def top_pose(cfg: TopConfig, t: float) -> np.ndarray:
    """(4, 4) object-to-world matrix at ``t``: spin about the body axis (object −y, up), the lean, the
    precession of the leaning axis about the vertical, then the glide."""
    up = (0.0, -1.0, 0.0)
    spin = rotation_about_axis(up, 2 * np.pi * cfg.spin_rev_per_s * t)
    lean = rotation_about_axis((0.0, 0.0, 1.0), np.radians(cfg.tilt_deg))
    precess = rotation_about_axis(up, 2 * np.pi * cfg.precession_rev_per_s * t)
    rotation = precess @ lean @ spin
    tip = top_centre_m(cfg, t) - rotation @ [0.0, -_half_height_m(cfg), 0.0]
    return rigid_transform(rotation, tuple(tip))


def _lathe(radius_m: float, segments: int = 48) -> Mesh:
    """The profile revolved about object −y (the tip at the origin), outward; uv = (angle, along the profile)."""
    prof = np.array(TOP_PROFILE) * radius_m
    n_v, n_u = len(prof) - 1, segments
    u = np.linspace(0.0, 1.0, n_u + 1)
    th = 2 * np.pi * u
    r, h = prof[:, 0][:, None], prof[:, 1][:, None]
    verts = np.stack([r * np.cos(th), -h * np.ones_like(th), r * np.sin(th)], -1).reshape(-1, 3)
    length = np.r_[0, np.cumsum(np.hypot(*np.diff(prof, axis=0).T))]
    uv = np.stack(np.meshgrid(u, 1 - length / length[-1]), -1).reshape(-1, 2)
    faces = grid_faces(n_u, n_v)
    v0 = verts[faces]  # orient outward: the normal points away from the axis (or up/down on the flats)
    normal = np.cross(v0[:, 1] - v0[:, 0], v0[:, 2] - v0[:, 0])
    radial = v0.mean(1) * [1, 0, 1]
    flip = np.einsum("ij,ij->i", normal, radial) < 0
    faces[flip] = faces[flip][:, ::-1]
    keep = np.linalg.norm(normal, axis=1) > 1e-12 * radius_m**2  # the tip's and stem's collapsed rings
    return Mesh(verts, faces[keep], uv)


def _paint() -> np.ndarray:
    """Sectors around, their phase alternating ring by ring: a chequer on the body."""
    rows, cols = TEXTURE_SIZE
    sector = np.arange(cols) * 2 * len(SECTORS) // cols
    ring = np.arange(rows) * RINGS // rows
    idx = (sector[None, :] + 2 * ring[:, None]) % len(SECTORS)
    return np.array(SECTORS)[idx]


def _tiles(width_m: float, depth_m: float) -> np.ndarray:
    """Grey tiles of ``TILE_M`` with dark grout, each a little lighter or darker than the next (seeded): texture
    for the flow to hold on to."""
    px = TILE_PX / TILE_M  # texels per metre
    rows, cols = int(depth_m * px), int(width_m * px)
    tile = np.random.default_rng(TILE_SEED).uniform(0.8, 1.2, (rows // TILE_PX + 1, cols // TILE_PX + 1))
    shade = tile.repeat(TILE_PX, 0).repeat(TILE_PX, 1)[:rows, :cols]
    grout = (np.arange(rows)[:, None] % TILE_PX < 2) | (np.arange(cols)[None, :] % TILE_PX < 2)
    grey = np.where(grout, 0.08, 0.35 * shade)
    return np.repeat(grey[..., None], 3, -1) * [1.0, 0.95, 0.88]


def make_top(cfg: TopConfig) -> Scene:
    """The spinning, precessing, gliding top (1) on the counter (3, 4) before the brick wall (2), over the floor
    (5)."""
    mesh = _lathe(cfg.radius_m)
    top = SceneObject("top", TOP_ID, mesh.vertices, mesh.faces, Material("diffuse", texture=_paint()),
                      uv=mesh.uv, transform_at=lambda t: top_pose(cfg, t),
                      max_speed_m_per_s=abs(cfg.speed_m_s) + 2 * np.pi * (
                          abs(cfg.spin_rev_per_s) + abs(cfg.precession_rev_per_s)) * 1.7 * cfg.radius_m)
    y = table_height_m(cfg)
    length, deep = COUNTER_SIZE_M
    counter = _tiled_floor("counter", COUNTER_ID, length, deep, (0.0, y, cfg.distance_m))
    body = box((length, FLOOR_BELOW_M - y - 0.002, deep), (0.0, (FLOOR_BELOW_M + y + 0.002) / 2, cfg.distance_m))
    counter_body = SceneObject("counter_body", COUNTER_BODY_ID, body.vertices, body.faces,
                               Material("diffuse", rgb=(0.3, 0.22, 0.15)))
    depth = cfg.backdrop_distance_m - FLOOR_FRONT_M
    floor = _tiled_floor("floor", FLOOR_ID, 4.0 * depth, depth, (0.0, FLOOR_BELOW_M, FLOOR_FRONT_M + depth / 2))
    wall = make_backdrop(cfg.backdrop_distance_m, object_id=2, name="wall")
    lights = subject_lights(tuple(top_centre_m(cfg, 0.0)), cfg.backdrop_distance_m)
    return Scene("top", [top, wall, counter, counter_body, floor], lights, distance_m=float(cfg.distance_m))


def _tiled_floor(name: str, object_id: int, width_m: float, depth_m: float, centre) -> SceneObject:
    """A horizontal tiled rectangle facing up (−y), ``width_m`` along x, ``depth_m`` along z."""
    flat = rectangle(width_m, depth_m, (0.0, 0.0, 0.0))  # facing −z: turned to face up
    mesh = transform_mesh(flat, rigid_transform(rotation_about_axis((1.0, 0.0, 0.0), -np.pi / 2), tuple(centre)))
    return SceneObject(name, object_id, mesh.vertices, mesh.faces, Material("diffuse", texture=_tiles(width_m, depth_m)),
                       uv=mesh.uv)
