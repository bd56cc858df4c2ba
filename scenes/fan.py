"""A spinning desk fan at the object plane, a brick backdrop and a foreground post.

The fan (blades + hub, one rigid object) turns about the z axis through
(0, 0, ``distance_m``), the object plane the caller gives (see
:func:`scenes.make_scene`); backdrop and foreground post keep their own depths.
Motion law: ``angle(t) = 2π·rev_per_s·t + phase_rad``; a positive angle turns
+x toward +y (world y is down), i.e. clockwise as seen from the array.
Object ids: fan 1, backdrop 2, foreground 3, guard 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .backdrop import BACKDROP_ID, make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import (
    Mesh,
    box,
    cylinder,
    face_normals,
    grid_faces,
    merge,
    rigid_transform,
    rotation_about_axis,
)
from .lighting import subject_lights

__all__ = ["FanConfig", "make_fan", "fan_object", "blade_angle_rad", "FAN_ID", "FOREGROUND_ID", "GUARD_ID"]

FAN_ID, FOREGROUND_ID, GUARD_ID = 1, 3, 4

# Blade shape (typical 30–40 cm desk fan): chord grows root → tip, pitch falls.
ROOT_CHORD_M, TIP_CHORD_M = 0.04, 0.10  # m, chord length along the rotation direction
ROOT_PITCH_RAD, TIP_PITCH_RAD = np.deg2rad(35.0), np.deg2rad(15.0)  # blade twist
BLADE_SEGMENTS = (2, 8)  # (chord, radial) quads per blade: 32 triangles
HUB_LENGTH_M = 0.04  # m, hub depth along the axis, centred on the blade plane
HUB_SEGMENTS = 20  # around the hub: 80 triangles
GUARD_BAR_M = 0.006  # m, guard wire thickness
FOREGROUND_REF_M = 2.2  # m; the post's placement below is designed for this depth


@dataclass(frozen=True, kw_only=True)
class FanConfig:
    """Fan scene parameters (metres, seconds, radians; colours linear sRGB), keyword-only.

    ``distance_m`` (required, no default) is the depth of the hub and blade
    plane, m: the caller's object plane, in front of ``backdrop_distance_m``.
    """

    rev_per_s: float = 20.0
    blades: int = 5
    blade_radius_m: float = 0.18
    hub_radius_m: float = 0.035
    distance_m: float
    guard: bool = False
    backdrop_distance_m: float = 4.5
    foreground_distance_m: float = 2.2
    phase_rad: float = 0.0
    blade_rgb: tuple[float, float, float] = (0.15, 0.35, 0.75)
    blade_roughness: float = 0.15
    hub_rgb: tuple[float, float, float] = (0.8, 0.8, 0.8)

    def __post_init__(self) -> None:
        check_subject_distance("fan", self.distance_m, self.backdrop_distance_m)


def blade_angle_rad(cfg: FanConfig, t: float) -> float:
    """Fan rotation angle at time ``t`` [s]: 2π·rev_per_s·t + phase_rad [rad]."""
    return 2 * np.pi * cfg.rev_per_s * t + cfg.phase_rad


def _blade(cfg: FanConfig, k: int) -> Mesh:
    """Blade ``k`` in fan coordinates (centre at the origin, axis z), facing −z.

    Chord offsets are laid along arcs so no point lies beyond ``blade_radius_m``
    from the axis (keeps the speed bound exact).
    """
    n_c, n_r = BLADE_SEGMENTS
    s = np.linspace(0, 1, n_r + 1)[:, None]
    r0 = 0.8 * cfg.hub_radius_m  # start inside the hub: no gap
    r = r0 + s * (cfg.blade_radius_m - r0)
    chord = ROOT_CHORD_M + (TIP_CHORD_M - ROOT_CHORD_M) * s
    pitch = ROOT_PITCH_RAD + (TIP_PITCH_RAD - ROOT_PITCH_RAD) * s
    q = np.linspace(-0.5, 0.5, n_c + 1)[None, :] * chord
    phi = 2 * np.pi * k / cfg.blades + q * np.cos(pitch) / r
    verts = np.stack([r * np.cos(phi), r * np.sin(phi), q * np.sin(pitch)], -1).reshape(-1, 3)
    faces = grid_faces(n_c, n_r)
    back = face_normals(verts, faces)[:, 2] > 0
    faces[back] = faces[back][:, [0, 2, 1]]
    return Mesh(verts, faces)


def fan_object(cfg: FanConfig) -> SceneObject:
    """The fan itself (blades + hub, id 1), turning about its axis at (0, 0, ``distance_m``)."""
    hub = cylinder(cfg.hub_radius_m, HUB_LENGTH_M, HUB_SEGMENTS)
    blades = merge(*(_blade(cfg, k) for k in range(cfg.blades)))
    mesh = merge(blades, hub._replace(uv=None))
    mat = Material("roughplastic", rgb=cfg.blade_rgb, roughness=cfg.blade_roughness)
    centre = (0.0, 0.0, cfg.distance_m)

    def transform_at(t: float) -> np.ndarray:
        return rigid_transform(rotation_about_axis((0, 0, 1), blade_angle_rad(cfg, t)), centre)

    return SceneObject(
        "fan", FAN_ID, mesh.vertices, mesh.faces, mat,
        transform_at=transform_at,
        max_speed_m_per_s=2 * np.pi * abs(cfg.rev_per_s) * cfg.blade_radius_m,
    )


def _foreground(cfg: FanConfig) -> SceneObject:
    """A vertical post (vase-like cylinder) low and to the right, clear of the fan."""
    k = cfg.foreground_distance_m / FOREGROUND_REF_M
    mesh = cylinder(0.05 * k, 0.5 * k, 24, center=(0.42 * k, 0.35 * k, cfg.foreground_distance_m),
                    axis=(0.0, 1.0, 0.0))
    mat = Material("roughplastic", rgb=(0.2, 0.55, 0.3), roughness=0.3)
    return SceneObject("foreground", FOREGROUND_ID, mesh.vertices, mesh.faces, mat)


def _guard(cfg: FanConfig) -> SceneObject:
    """Static guard: a rim around the blades and four bars across the front."""
    r = cfg.blade_radius_m + 0.015
    z = cfg.distance_m
    parts = [cylinder(r, 0.05, 48, center=(0.0, 0.0, z), caps=False)]
    for a in np.arange(4) * np.pi / 4:
        bar = box((2 * r, GUARD_BAR_M, GUARD_BAR_M))
        m = rigid_transform(rotation_about_axis((0, 0, 1), a), (0.0, 0.0, z - 0.04))
        parts.append(bar._replace(vertices=bar.vertices @ m[:3, :3].T + m[:3, 3]))
    mesh = merge(*(p._replace(uv=None) for p in parts))
    mat = Material("roughplastic", rgb=(0.6, 0.6, 0.62), roughness=0.2)
    return SceneObject("guard", GUARD_ID, mesh.vertices, mesh.faces, mat)


def make_fan(cfg: FanConfig) -> Scene:
    """Build the fan :class:`~scenes.base.Scene` (fan id 1, backdrop 2, post 3, guard 4)."""
    objects = [fan_object(cfg), make_backdrop(cfg.backdrop_distance_m), _foreground(cfg)]
    assert objects[1].object_id == BACKDROP_ID
    if cfg.guard:
        objects.append(_guard(cfg))
    lights = subject_lights((0.0, 0.0, cfg.distance_m), cfg.backdrop_distance_m)
    return Scene("fan", objects, lights, distance_m=cfg.distance_m)
