"""A deep, dim room with a spinning fan in the middle and a statue: the scene of hybrid aperture photography
(SIG05 §6.2, fig. 12: "photographing a spinning fan in the middle of a deep room").

* The fan of :mod:`scenes.fan` (id 1) on the object plane z = ``distance_m``, on a static stand (id 8), is the
  fast subject: a long exposure smears its blades into a disc.
* A stone statue (body and head, id 5) on a pedestal (id 6) nearer the array, off to the left, at
  ``statue_distance_m``; a tiled floor (id 7) receding to a brick back wall (id 2) at ``back_distance_m``:
  detail at every depth, so that a synthetic aperture focused on the fan blurs (and, sampled by a few
  cameras, aliases) everything else.
* Dim light: the lights give a white surface ``light_level`` (linear radiance) at the fan and the back wall
  (a third of it at the statue, which is pale and near its lamp) — a sixtieth of the calibration targets'
  (:data:`scenes.targets.TARGET_WHITE_LEVEL`, 0.6), so that a long exposure is needed to fill the sensor's
  range and one short exposure is dark and noisy.

Ids: fan 1, back wall 2, statue 5, pedestal 6, floor 7, stand 8.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .backdrop import cover_size_m, make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .fan import FanConfig, fan_object
from .geometry import (
    box,
    cylinder,
    merge,
    rectangle,
    rigid_transform,
    rotation_about_axis,
    transform_mesh,
    uv_sphere,
)
from .lighting import light_for_white_level

__all__ = ["RoomConfig", "make_room", "fan_disc", "STATUE_ID", "PEDESTAL_ID", "FLOOR_ID", "STAND_ID"]

STATUE_ID, PEDESTAL_ID, FLOOR_ID, STAND_ID = 5, 6, 7, 8
TILE_M = 0.30  #: floor tile size, m (a common 30 cm ceramic tile)
GROUT_M = 0.012  #: grout joint, m
FLOOR_TEXELS_PER_M = 128  #: 7.8 mm texels: a 320-px camera pixel covers 6.1 mm at 1.5 m, 15 mm at 7.5 m
STONE_TEXELS = 256  #: the statue's texture, texels around its body
TEXTURE_SEED = 20050802  #: fixed: the room is the same in every run


@dataclass(frozen=True, kw_only=True)
class RoomConfig:
    """``distance_m`` the fan's plane (required); the statue's and the back wall's depths [m]; the floor's
    height below the axis (world y is down) [m]; ``light_level`` the white level at the subjects (linear
    radiance); the fan's speed [rev/s]."""

    distance_m: float
    statue_distance_m: float = 1.8
    back_distance_m: float = 7.5
    floor_y_m: float = 0.5
    light_level: float = 0.01
    ambient: float = 0.002
    rev_per_s: float = 20.0

    def __post_init__(self) -> None:
        check_subject_distance("room", self.distance_m, self.back_distance_m)
        if not 0 < self.statue_distance_m < self.distance_m:
            raise ValueError(f"scene 'room': statue_distance_m {self.statue_distance_m!r} must lie between the "
                             f"array and the fan (0 < statue < {self.distance_m:g} m)")
        if self.light_level <= 0 or self.ambient < 0 or self.floor_y_m <= 0.2:
            raise ValueError("scene 'room': light_level must be > 0, ambient ≥ 0 and floor_y_m > 0.2 m (below "
                             "the fan)")


@lru_cache(maxsize=2)
def _floor_texture(width_m: float, depth_m: float) -> np.ndarray:
    """Grey-beige tiles with a light grout and a fine grain: a periodic pattern that aliases when sampled
    sparsely."""
    rng = np.random.default_rng(TEXTURE_SEED)
    w, h = round(width_m * FLOOR_TEXELS_PER_M), round(depth_m * FLOOR_TEXELS_PER_M)
    x = (np.arange(w) + 0.5)[None, :] / FLOOR_TEXELS_PER_M
    y = (np.arange(h) + 0.5)[:, None] / FLOOR_TEXELS_PER_M
    col, row = np.floor(x / TILE_M).astype(int), np.floor(y / TILE_M).astype(int)
    grout = ((x % TILE_M) < GROUT_M) | ((y % TILE_M) < GROUT_M)
    shade = rng.uniform(0.7, 1.2, (row.max() + 1, col.max() + 1))
    tile = np.where((row + col) % 2 == 0, 0.45, 0.25)[..., None] * np.array([1.0, 0.92, 0.8])
    img = tile * shade[row, col][..., None] * rng.uniform(0.9, 1.1, (h, w, 1))
    img[grout] = 0.7
    out = np.clip(img, 0.02, 0.9).astype(np.float32)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=1)
def _stone_texture() -> np.ndarray:
    """Pale marble: smooth grey tones, dark veins and a fine grain."""
    rng = np.random.default_rng(TEXTURE_SEED + 1)
    n = STONE_TEXELS
    u, v = np.meshgrid(np.linspace(0, 1, 2 * n), np.linspace(0, 1, n))
    waves = sum(np.sin(2 * np.pi * (a * u + b * v) + p) / (a + b)
                for a, b, p in zip(rng.integers(2, 12, 6), rng.integers(1, 8, 6), rng.uniform(0, 6.3, 6), strict=True))
    veins = np.exp(-((np.sin(8 * np.pi * u + 3 * waves)) ** 2) / 0.02)
    grey = 0.75 - 0.35 * veins + 0.08 * waves / 3
    img = grey[..., None] * np.array([1.0, 0.97, 0.93]) * rng.uniform(0.88, 1.12, (n, 2 * n, 1))
    out = np.clip(img, 0.05, 0.9).astype(np.float32)
    out.setflags(write=False)
    return out


def _statue(cfg: RoomConfig) -> list[SceneObject]:
    """A bust: an ellipsoid body and a head, marble, on a box pedestal down to the floor."""
    z, x = cfg.statue_distance_m, -0.16 * cfg.statue_distance_m
    body = uv_sphere(1.0, 16, 32)
    body = body._replace(vertices=body.vertices * [0.09, 0.13, 0.07] + [x, 0.08, z])
    head = uv_sphere(0.06, 12, 24, (x, -0.11, z))
    stone = Material("roughplastic", rgb=(0.7, 0.7, 0.68), texture=_stone_texture(), roughness=0.5)
    bust = merge(body, head)
    top = 0.08 + 0.13
    pedestal = box((0.22, cfg.floor_y_m - top, 0.2), (x, (top + cfg.floor_y_m) / 2, z))
    return [SceneObject("statue", STATUE_ID, bust.vertices, bust.faces, stone, uv=bust.uv),
            SceneObject("pedestal", PEDESTAL_ID, pedestal.vertices, pedestal.faces,
                        Material("diffuse", rgb=(0.3, 0.28, 0.26)))]


def _floor(cfg: RoomConfig) -> SceneObject:
    """Tiles from just in front of the array to the back wall, as wide as the back wall."""
    width = cover_size_m(cfg.back_distance_m)[0]
    near = 0.5
    depth = cfg.back_distance_m - near
    flat = rectangle(width, depth, (0.0, 0.0, 0.0))  # in z = 0, facing −z; turned to face up (−y)
    m = rigid_transform(rotation_about_axis((1.0, 0.0, 0.0), -np.pi / 2), (0.0, cfg.floor_y_m, near + depth / 2))
    mesh = transform_mesh(flat, m)
    tex = _floor_texture(round(width, 3), round(depth, 3))
    return SceneObject("floor", FLOOR_ID, mesh.vertices, mesh.faces, Material("diffuse", texture=tex), uv=mesh.uv)


def _fan_config(cfg: RoomConfig) -> FanConfig:
    return FanConfig(distance_m=cfg.distance_m, rev_per_s=cfg.rev_per_s)


def fan_disc(cfg: RoomConfig) -> tuple[tuple[float, float, float], float]:
    """The disc the fan's blades sweep: its centre (m, facing the array) and radius (m)."""
    return (0.0, 0.0, cfg.distance_m), _fan_config(cfg).blade_radius_m


def make_room(cfg: RoomConfig) -> Scene:
    """The fan (1) on its stand (8), the statue (5) on its pedestal (6), the floor (7), the back wall (2)."""
    fan = fan_object(_fan_config(cfg))
    pole = cylinder(0.012, cfg.floor_y_m, 12, (0.0, cfg.floor_y_m / 2, cfg.distance_m + 0.05), axis=(0.0, 1.0, 0.0))
    stand = SceneObject("stand", STAND_ID, pole.vertices, pole.faces, Material("roughplastic", rgb=(0.5, 0.5, 0.52)))
    objects = [fan, make_backdrop(cfg.back_distance_m), *_statue(cfg), _floor(cfg), stand]
    fan_at, statue_at = (0.0, 0.0, cfg.distance_m), (-0.16 * cfg.statue_distance_m, 0.0, cfg.statue_distance_m)
    back = (0.0, 0.0, cfg.back_distance_m)
    level = cfg.light_level
    lights = [light_for_white_level((0.3, -1.0, cfg.distance_m - 1.5), fan_at, (0.4, 0.4), level),
              light_for_white_level((statue_at[0] + 0.6, -0.8, statue_at[2] - 1.0), statue_at, (0.3, 0.3), level / 3),
              *(light_for_white_level((sx * 1.8, -1.2, cfg.distance_m + 0.5), back, (0.6, 0.6), level / 2) for sx in (-1, 1))]
    return Scene("room", objects, lights, ambient=(cfg.ambient,) * 3, distance_m=float(cfg.distance_m))
