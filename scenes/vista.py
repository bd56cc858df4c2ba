"""A far vista whose dynamic range no single exposure holds: the scene of SIG05 §4.1's mosaics (figs. 6–7:
"sunlit hills", "dark foreground trees", "the covered walkway").

Everything lies ``distance_m`` (≈ 120 m) ± 20 % from the array, so the 34 mm between the mosaic's cameras
gives under half a pixel of parallax (SIG05 §4.1):

* sunlit hills (id 1, a heightfield of grass and rock) rising to a ridge at ``distance_m``, behind a
  meadow (id 2) from 0.8 to 1.0 × ``distance_m``; their textures have detail down to 2.5 cm (under two of the
  telephoto cameras' pixels), so that overlapping views find features to match;
* a bright sky: the scene's ambient, a constant environment of radiance ``sky_level`` (blue), seen where no
  surface is and lighting every surface it can see;
* the sun: a 10 m square emitter 1 km away behind the array, up and to the left (0.6°, as the sun is),
  giving a white surface facing the array ``sun_level``;
* dark trees (id 3) in front of the hills, at 0.85 × ``distance_m``;
* a covered walkway (id 4): a deep gallery behind a parapet under a low roof, painted dark inside, which sees
  only a sliver of sky; a dim lamp under its roof (``shade_level``) keeps its inside from the exact black a
  one-bounce renderer would give it — the scene's deepest shade, about 14 stops below the sky;
* a radar dish (id 5) on a mast on the ridge, white;
* with ``vehicle``, a car (id 8) driving left to right along the meadow in front of the chart at
  ``vehicle_speed_m_s`` (parked at its start at 0), for the HDR video mosaic (the array records video); none
  by default, so that the stills' vista is as it was;
* a resolution chart (ids 6 and 7, as SIG05 §4.1 measured its cameras with "resolution chart measurements"):
  a grey board standing in the meadow with a black square tilted 5° on it, whose near-vertical edges give
  the mosaic's slanted-edge SFR (:func:`chart_square_corners`).

Ids: hills 1, meadow 2, trees 3, walkway 4, radar 5, chart board 6, chart square 7, car 8.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import (
    Mesh,
    box,
    cylinder,
    face_normals,
    grid_faces,
    merge,
    rectangle,
    rigid_transform,
    rotation_about_axis,
    transform_mesh,
    uv_sphere,
)
from .lighting import facing_light, light_for_white_level, white_level
from .textures import fractal_noise, scatter_spots

__all__ = ["VistaConfig", "make_vista", "chart_square_corners", "walkway_opening_corners", "radar_dish_corners", "HILLS_ID", "MEADOW_ID", "TREES_ID", "WALKWAY_ID",
           "RADAR_ID", "CHART_ID", "CHART_SQUARE_ID", "CAR_ID", "car_centre_m"]

HILLS_ID, MEADOW_ID, TREES_ID, WALKWAY_ID, RADAR_ID, CHART_ID, CHART_SQUARE_ID, CAR_ID = 1, 2, 3, 4, 5, 6, 7, 8
CAR_START = (-0.06, 0.81)  #: the car's (x, z) at t = 0 as fractions of distance_m: on the meadow, left of the
#: chart, in front of it (it passes below the board: its roof is 4.1° below the rig, the board's foot 2.7°)
CAR_SIZE_M = (4.5, 1.5, 1.8)  #: length, height, width (m): a saloon car
CAR_PAINT = (0.7, 0.08, 0.05)  #: its reflectance: red
CHART_PLACE = (-0.025, 0.82)  #: the chart's (x, z) as fractions of distance_m: left of the trees, in the meadow
CHART_BOARD_M = 0.02  #: the board's side as a fraction of distance_m (2.4 m at 120 m: 200 mosaic pixels)
CHART_SQUARE = 0.6  #: the black square's side, a fraction of the board's (115 mosaic pixels at 120 m)
CHART_TILT_DEG = 5.0  #: the square's tilt (ISO 12233's slanted edge)
CHART_LIFT = 1.6  #: the board stands on a post, its bottom edge this many of its sides above the ground (a
#: billboard near the middle of the mosaic's view, 2° below the horizon, where the central cameras see it)
CHART_POST = 0.05  #: the post's width, a fraction of the board's side
CHART_GREY, CHART_BLACK = 0.4, 0.04  #: reflectances: a grey board (sunlit below the sky's clipping) and black
SUN_DISTANCE_M = 1000.0  #: the sun emitter's distance, m (far: its light is nearly parallel)
SUN_SIZE_M = 10.0  #: its side, m: 0.57° seen from the scene, about the real sun's 0.53°
SUN_DIRECTION = (-0.35, -0.6, -0.72)  #: from the scene towards the sun: behind the array, up, to the left
TEXELS_PER_M = 40  #: 2.5 cm texels: 1.7 of the mosaic cameras' pixels at 120 m (8065 px focal length), so that
#: a telephoto view finds detail to match everywhere (grass, stones, leaves)
TEXTURE_SEED = 20050703  #: fixed: the vista is the same in every run


@dataclass(frozen=True, kw_only=True)
class VistaConfig:
    """``distance_m`` the ridge's depth (required, ≈ 120 m); ``sky_level`` the sky's radiance (linear; its
    blue channel, red and green lower); ``sun_level`` what the sun gives a white surface facing the array
    (linear radiance)."""

    distance_m: float
    sky_level: float = 1.0
    sun_level: float = 2.5
    ground_drop: float = 0.07  #: the meadow lies this fraction of distance_m below the rig
    shade_level: float = 1e-3  #: the walkway's lamp: what it gives a white surface at the gallery's back wall
    vehicle: bool = False  #: a car on the meadow
    vehicle_speed_m_s: float = 20.0  #: its speed, m/s, + to the right (72 km/h; 0: parked, a static vista)

    def __post_init__(self) -> None:
        check_subject_distance("vista", self.distance_m)
        if not (self.sky_level > 0 and self.sun_level > 0 and self.shade_level > 0 and 0 < self.ground_drop < 0.3
                and self.vehicle_speed_m_s >= 0):
            raise ValueError("scene 'vista': sky_level, sun_level and shade_level must be > 0, ground_drop in "
                             "(0, 0.3) and vehicle_speed_m_s ≥ 0")


@lru_cache(maxsize=4)
def _texture(kind: str, width_m: float, height_m: float, surface: int) -> np.ndarray:
    """Grass, rock, foliage or stone reflectance (H, W, 3), linear, read-only; ``surface`` tells the
    surfaces apart (each its own draws: a pattern repeated on two surfaces would be matched across them)."""
    rng = np.random.default_rng([TEXTURE_SEED, surface])
    shape = (max(8, round(height_m * TEXELS_PER_M)), max(8, round(width_m * TEXELS_PER_M)))
    n = fractal_noise(shape, rng)[..., None]
    if kind == "grass":
        base = np.array([0.06, 0.16, 0.03]) + n * np.array([0.22, 0.24, 0.07])
        rock = fractal_noise(shape, rng)[..., None] > 0.7
        img = np.where(rock, 0.2 + 0.45 * n, base)
    elif kind == "foliage":
        img = np.array([0.01, 0.03, 0.01]) + n * np.array([0.06, 0.12, 0.04])
    else:  # stone: the walkway's walls and roof
        img = (0.35 + 0.3 * n) * np.array([1.0, 0.95, 0.88])
    img = img * rng.uniform(0.85, 1.15, shape + (1,))
    if kind in ("grass", "foliage"):
        scatter_spots(img, rng, 0.08 if kind == "grass" else 0.12, TEXELS_PER_M)
    out = np.clip(img, 0.01, 0.95).astype(np.float32)
    out.setflags(write=False)
    return out


def _hills(cfg: VistaConfig, ground_y: float) -> SceneObject:
    """A heightfield from 0.87 to 1.13 × distance_m: low in front, rising to an uneven ridge."""
    d = cfg.distance_m
    nx, nz = 160, 40
    xs = np.linspace(-0.5 * d, 0.5 * d, nx + 1)
    zs = np.linspace(0.87 * d, 1.13 * d, nz + 1)
    X, Z = np.meshgrid(xs, zs)
    s = (Z - zs[0]) / (zs[-1] - zs[0])  # 0 in front, 1 at the back
    ridge = 0.0875 * d * (1 + 0.35 * np.sin(X / (0.11 * d)) + 0.25 * np.sin(X / (0.043 * d) + 1.3))
    height = ridge * np.sin(np.pi * np.clip(s * 1.15, 0, 1) / 2) ** 1.5
    verts = np.stack([X, ground_y - height, Z], -1).reshape(-1, 3)
    uv = np.stack([(X - xs[0]) / (xs[-1] - xs[0]), s], -1).reshape(-1, 2)
    faces = grid_faces(nx, nz)
    up = face_normals(verts, faces)[:, 1] > 0  # facing down (+y): flip to face the sky and the array
    faces[up] = faces[up][:, [0, 2, 1]]
    tex = _texture("grass", round(xs[-1] - xs[0], 1), round(zs[-1] - zs[0], 1), HILLS_ID)
    return SceneObject("hills", HILLS_ID, verts, faces, Material("diffuse", texture=tex), uv=uv)


def _flat_on_ground(width: float, depth: float, y: float, z_mid: float) -> Mesh:
    flat = rectangle(width, depth, (0.0, 0.0, 0.0))
    return transform_mesh(flat, rigid_transform(rotation_about_axis((1.0, 0.0, 0.0), -np.pi / 2), (0.0, y, z_mid)))


def _trees(cfg: VistaConfig, ground_y: float) -> SceneObject:
    """A row of dark trees: ellipsoid crowns on trunks, at 0.8–0.88 × distance_m."""
    d = cfg.distance_m
    rng = np.random.default_rng(TEXTURE_SEED + 3)
    parts = []
    n_trees = 9
    for i, x in enumerate(np.linspace(0.05 * d, 0.5 * d, n_trees) + rng.uniform(-0.015 * d, 0.015 * d, n_trees)):
        z = d * rng.uniform(0.8, 0.86)
        h = d * rng.uniform(0.06, 0.09)
        crown = uv_sphere(1.0, 10, 16)
        crown = crown._replace(vertices=crown.vertices * [0.35 * h, 0.5 * h, 0.35 * h] + [x, ground_y - 0.85 * h, z])
        trunk = cylinder(0.04 * h, 0.5 * h, 8, (x, ground_y - 0.25 * h, z), axis=(0.0, 1.0, 0.0))
        crown = crown._replace(uv=crown.uv * [1.0 / n_trees, 1.0] + [i / n_trees, 0.0])  # its own strip
        parts += [crown, trunk._replace(uv=np.zeros((len(trunk.vertices), 2)))]
    mesh = merge(*parts)
    tex = _texture("foliage", 9 * 20.0, 20.0, TREES_ID)  # one strip of leaves per crown
    return SceneObject("trees", TREES_ID, mesh.vertices, mesh.faces, Material("diffuse", texture=tex), uv=mesh.uv)


def _walkway(cfg: VistaConfig, ground_y: float) -> SceneObject:
    """A covered walkway at 0.9 × distance_m, left of centre: a deep gallery behind a parapet, under a low
    roof, its inside painted dark — it sees only a sliver of sky, the scene's deepest shade."""
    d = cfg.distance_m
    z, x0, x1, depth, height = _walkway_frame(cfg)
    length = x1 - x0
    xm = (x0 + x1) / 2
    t = 0.003 * d  # wall thickness
    front = z - depth / 2
    roof = box((length, t, depth + 2 * t), (xm, ground_y - height, z))
    back = box((length, height, t), (xm, ground_y - height / 2, z + depth / 2))
    floor = box((length, t, depth), (xm, ground_y - t / 2, z))
    parapet = box((length, 0.45 * height, t), (xm, ground_y - 0.225 * height, front))
    ends = [box((t, height, depth), (x, ground_y - height / 2, z)) for x in (x0, x1)]
    posts = [box((t, 0.55 * height, t), (x, ground_y - 0.725 * height, front)) for x in np.linspace(x0, x1, 12)]
    mesh = merge(roof, back, floor, parapet, *ends, *posts)
    return SceneObject("walkway", WALKWAY_ID, mesh.vertices, mesh.faces, Material("diffuse", rgb=(0.05, 0.045, 0.04)))


def _walkway_frame(cfg: VistaConfig) -> tuple[float, float, float, float, float]:
    """The walkway's depth z, its ends x0 < x1, its gallery's depth and height (m)."""
    d = cfg.distance_m
    return 0.9 * d, -0.42 * d, -0.12 * d, 0.07 * d, 0.03 * d


def walkway_opening_corners(cfg: VistaConfig) -> np.ndarray:
    """(4, 3) world corners of the walkway's opening as the array sees it — between the parapet's top and the
    roof, along its front — in order round it: the gallery's dark inside (fig. 7b's inset)."""
    z, x0, x1, depth, height = _walkway_frame(cfg)
    ground_y, front = cfg.ground_drop * cfg.distance_m, z - depth / 2
    top, bottom = ground_y - height, ground_y - 0.45 * height
    return np.array([[x0, top, front], [x1, top, front], [x1, bottom, front], [x0, bottom, front]])


def _radar_frame(cfg: VistaConfig) -> tuple[np.ndarray, float]:
    """The dish's centre (world, m) and radius (m)."""
    d = cfg.distance_m
    return np.array([0.2 * d, cfg.ground_drop * d - 0.16 * d, 1.08 * d]), 0.035 * d


def radar_dish_corners(cfg: VistaConfig) -> np.ndarray:
    """(4, 3) world corners of a square facing the array round the radar dish (fig. 6b's "radar dish")."""
    (x, y, z), r = _radar_frame(cfg)
    return np.array([[x - r, y - r, z], [x + r, y - r, z], [x + r, y + r, z], [x - r, y + r, z]])


def _walkway_lamp(cfg: VistaConfig, ground_y: float):
    """A strip light under the gallery's roof, behind the parapet, facing its back wall."""
    d = cfg.distance_m
    z, x0, x1, depth, height = _walkway_frame(cfg)
    centre = ((x0 + x1) / 2, ground_y - 0.85 * height, z - 0.4 * depth)
    back = ((x0 + x1) / 2, ground_y - 0.5 * height, z + depth / 2 - 0.003 * d)
    return light_for_white_level(centre, back, (0.8 * (x1 - x0), 0.2), cfg.shade_level)


def _radar(cfg: VistaConfig, ground_y: float) -> SceneObject:
    """A white dish on a mast on the ridge, right of centre, turned up toward the sky."""
    d = cfg.distance_m
    (x, top, z), r = _radar_frame(cfg)
    dish = uv_sphere(1.0, 12, 32)
    v = dish.vertices
    keep = v[:, 2] < -0.55  # the front cap of a sphere: a shallow bowl
    idx = np.flatnonzero(keep)
    remap = -np.ones(len(v), int)
    remap[idx] = np.arange(len(idx))
    faces = remap[dish.faces[np.all(keep[dish.faces], axis=1)]]
    bowl = Mesh(v[idx] * r, faces)
    m = rigid_transform(rotation_about_axis((1.0, 0.0, 0.0), np.deg2rad(35)), (x, top, z))
    bowl = transform_mesh(bowl, m)
    mast = cylinder(0.004 * d, 0.06 * d, 10, (x, top + 0.03 * d, z + 0.3 * r), axis=(0.0, 1.0, 0.0))
    mesh = merge(bowl, mast)
    return SceneObject("radar", RADAR_ID, mesh.vertices, mesh.faces, Material("diffuse", rgb=(0.8, 0.8, 0.78)))


def _chart_frame(cfg: VistaConfig) -> tuple[float, np.ndarray]:
    """The board's side (m) and its centre (world, m)."""
    d = cfg.distance_m
    side = CHART_BOARD_M * d
    x, z = CHART_PLACE
    return side, np.array([x * d, cfg.ground_drop * d - (CHART_LIFT + 0.5) * side, z * d])


def chart_square_corners(cfg: VistaConfig) -> np.ndarray:
    """(4, 3) world corners of the chart's black square (its face toward the array), in order round it."""
    side, centre = _chart_frame(cfg)
    half = CHART_SQUARE * side / 2
    t = np.deg2rad(CHART_TILT_DEG)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    xy = np.array([[-half, -half], [half, -half], [half, half], [-half, half]]) @ rot.T
    return np.c_[xy + centre[:2], np.full(4, centre[2] - CHART_IN_FRONT * side)]


CHART_IN_FRONT = 0.005  #: the square stands this fraction of the board's side in front of it


def _chart(cfg: VistaConfig) -> list[SceneObject]:
    """The grey board on its post and, just in front of it, the black square tilted by :data:`CHART_TILT_DEG`."""
    side, centre = _chart_frame(cfg)
    ground = cfg.ground_drop * cfg.distance_m
    lift = CHART_LIFT * side
    post = box((CHART_POST * side, lift, CHART_POST * side), (centre[0], ground - lift / 2, centre[2] + CHART_POST * side))
    board = merge(rectangle(side, side, tuple(centre))._replace(uv=None), post)
    turn = rotation_about_axis((0.0, 0.0, 1.0), np.deg2rad(CHART_TILT_DEG))
    square = transform_mesh(rectangle(CHART_SQUARE * side, CHART_SQUARE * side),
                            rigid_transform(turn, tuple(centre - [0.0, 0.0, CHART_IN_FRONT * side])))
    return [SceneObject("chart", CHART_ID, board.vertices, board.faces, Material("diffuse", rgb=(CHART_GREY,) * 3)),
            SceneObject("chart_square", CHART_SQUARE_ID, square.vertices, square.faces,
                        Material("diffuse", rgb=(CHART_BLACK,) * 3))]


def _two_sided(obj: SceneObject) -> SceneObject:
    """Mitsuba's diffuse is one-sided: give every triangle its reverse too (thin shells seen from inside)."""
    return SceneObject(obj.name, obj.object_id, obj.vertices, np.concatenate([obj.faces, obj.faces[:, [0, 2, 1]]]),
                       obj.material, uv=obj.uv)


def car_centre_m(cfg: VistaConfig, t: float) -> np.ndarray:
    """The car's centre at time ``t`` (s), world metres: on the meadow, driving along +x."""
    d = cfg.distance_m
    x, z = CAR_START
    return np.array([x * d + cfg.vehicle_speed_m_s * t, cfg.ground_drop * d - CAR_SIZE_M[1] / 2, z * d])


def _car(cfg: VistaConfig) -> SceneObject:
    """A red saloon (a body under a narrower cabin) driving to the right at ``vehicle_speed_m_s``."""
    length, height, width = CAR_SIZE_M
    body = box((length, 0.55 * height, width), (0.0, 0.225 * height, 0.0))
    cabin = box((0.55 * length, 0.45 * height, 0.9 * width), (-0.05 * length, -0.275 * height, 0.0))
    mesh = merge(body, cabin)
    if cfg.vehicle_speed_m_s == 0:  # parked: static geometry where it starts
        verts = mesh.vertices + car_centre_m(cfg, 0.0)
        return SceneObject("car", CAR_ID, verts, mesh.faces, Material("diffuse", rgb=CAR_PAINT))
    return SceneObject("car", CAR_ID, mesh.vertices, mesh.faces, Material("diffuse", rgb=CAR_PAINT),
                       transform_at=lambda t: rigid_transform(np.eye(3), tuple(car_centre_m(cfg, t))),
                       max_speed_m_per_s=cfg.vehicle_speed_m_s)


def make_vista(cfg: VistaConfig) -> Scene:
    """Hills (1), meadow (2), trees (3), walkway (4), radar (5), chart (6, 7) under a bright sky and the sun;
    the car (8) where it drives."""
    d = cfg.distance_m
    ground_y = cfg.ground_drop * d
    meadow = _flat_on_ground(1.0 * d, 0.2 * d, ground_y, 0.9 * d)  # in front of the hills' foot
    tex = _texture("grass", 1.0 * d, 0.2 * d, MEADOW_ID)
    objects = [_hills(cfg, ground_y),
               SceneObject("meadow", MEADOW_ID, meadow.vertices, meadow.faces, Material("diffuse", texture=tex),
                           uv=meadow.uv),
               _trees(cfg, ground_y), _two_sided(_walkway(cfg, ground_y)), _two_sided(_radar(cfg, ground_y)),
               *_chart(cfg)] + ([_car(cfg)] if cfg.vehicle else [])
    toward = np.asarray(SUN_DIRECTION) / np.linalg.norm(SUN_DIRECTION)
    target = (0.0, ground_y - 0.08 * d, d)
    centre = tuple(np.asarray(target) + SUN_DISTANCE_M * toward)
    unit = facing_light(centre, target, (SUN_SIZE_M, SUN_SIZE_M), 1.0)
    sun = facing_light(centre, target, (SUN_SIZE_M, SUN_SIZE_M), cfg.sun_level / white_level(unit, target))
    sky = cfg.sky_level * np.array([0.55, 0.7, 1.0])
    return Scene("vista", objects, [sun, _walkway_lamp(cfg, ground_y)], ambient=tuple(float(c) for c in sky),
                 distance_m=float(d))

