"""People and a toy behind a layer of leaves: the scene of matted synthetic aperture photography (SIG05 §6.1,
fig. 11: "filming people through foliage").

* A stuffed-toy-sized ball on the axis at the object plane z = ``distance_m`` (id 1, the scene's subject)
  and two people either side — simple rigid figures, a box torso and a sphere head (ids 4, 5) — sway a
  little (a few cm side to side, under 1 Hz): the moving subjects that a camera's temporal variance finds.
* A layer of leaves at ``leaves_distance_m``, nearer than the subjects: ``n_leaves`` small quads at random
  positions and orientations, drawn from ``seed``, dense enough to hide much of the subjects from any one
  camera (id 3). They are translucent (``camarray_translucent``: Lambertian reflection and transmission,
  so the lights behind them make them glow) and sway slightly in the wind: each turns about its own axis
  through its centre by up to ``leaf_sway_deg`` at its own rate around ``leaf_sway_hz`` — a leaf's edge
  moves about a millimetre, a third of a pixel at 320×240. ``leaves = false`` removes them: the
  occluder-free ground truth.
* A brick backdrop behind (id 2), two lights between the leaves and the people (so the leaves cast no
  shadow on them), off to the sides.

Not modelled: light transmitted through a leaf onto what lies behind it (the direct integrator has one
bounce; the lights sit behind the leaves anyway), leaves that flutter more than the people move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .backdrop import make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import box, merge, rigid_transform, rotation_about_axis, uv_sphere
from .lighting import light_for_white_level

__all__ = ["FoliageConfig", "make_foliage", "SUBJECT_IDS", "LEAVES_ID"]

STRIPE_M = 0.03  #: width of the stripes on the figures, m
SUBJECT_IDS, LEAVES_ID = (1, 4, 5), 3  # the toy and the two people; the backdrop is 2 (scenes.backdrop)


@dataclass(frozen=True, kw_only=True)
class FoliageConfig:
    """``distance_m`` the people's plane (required); ``leaves_distance_m`` the leaves' [m]; ``n_leaves``
    quads of side ``leaf_m`` over ``leaves_extent_m`` (width, height) [m]; sway amplitude [m] and frequency
    [Hz]; ``seed`` draws the leaves."""

    distance_m: float
    leaves: bool = True
    leaves_distance_m: float = 1.8
    leaves_extent_m: tuple[float, float] = (1.6, 1.2)
    n_leaves: int = 700
    leaf_m: float = 0.05
    sway_m: float = 0.04
    sway_hz: float = 0.7
    leaf_sway_deg: float = 2.0
    leaf_sway_hz: float = 1.0
    leaf_rgb: tuple[float, float, float] = (0.12, 0.32, 0.08)
    leaf_transmittance: tuple[float, float, float] = (0.05, 0.2, 0.03)
    backdrop_distance_m: float = 4.5
    seed: int = 0

    def __post_init__(self) -> None:
        check_subject_distance("foliage", self.distance_m, self.backdrop_distance_m)
        if not 0 < self.leaves_distance_m < self.distance_m:
            raise ValueError(f"scene 'foliage': leaves_distance_m {self.leaves_distance_m!r} must lie between the "
                             f"array and the people (0 < leaves < {self.distance_m:g} m)")
        if self.n_leaves < 0 or self.leaf_m <= 0:
            raise ValueError("scene 'foliage': n_leaves must be ≥ 0 and leaf_m > 0")
        if self.leaf_sway_deg < 0 or self.leaf_sway_hz < 0:
            raise ValueError("scene 'foliage': leaf_sway_deg and leaf_sway_hz must be ≥ 0 (0: still leaves)")


def _swaying(name: str, object_id: int, mesh, rgb, phase: float, cfg: FoliageConfig) -> SceneObject:
    """A rigid figure swaying about its rest position: side to side, and a quarter as much up and down at
    twice the rate, in its own phase."""
    rest = mesh.vertices
    omega = 2 * math.pi * cfg.sway_hz

    def vertices_at(t: float) -> np.ndarray:
        out = rest.copy()
        out[:, 0] += cfg.sway_m * math.sin(omega * t + phase)
        out[:, 1] += 0.25 * cfg.sway_m * math.sin(2 * omega * t + phase)
        return out

    speed = cfg.sway_m * omega * math.hypot(1.0, 0.5) * 1.01  # the largest point speed (+1 %)
    # striped clothes, mapped from the front: motion changes every pixel of a figure, not only its outline
    # (a uniform figure varies in time only at its edges, and its matte would be an outline)
    lo, hi = rest[:, :2].min(0), rest[:, :2].max(0)
    uv = (rest[:, :2] - lo) / (hi - lo)
    stripes = int(round((hi - lo)[0] / STRIPE_M))
    tex = np.repeat(np.where(np.arange(stripes) % 2 == 0, 1.0, 0.35)[None, :, None] * np.asarray(rgb), 4, 0)
    mat = Material("roughplastic", rgb=rgb, texture=tex.astype(np.float32), nearest=True, roughness=0.6)
    return SceneObject(name, object_id, rest, mesh.faces, mat, uv=uv, vertices_at=vertices_at,
                       max_speed_m_per_s=speed)


def _subjects(cfg: FoliageConfig) -> list[SceneObject]:
    """A toy ball on the axis and two people (a box torso, a sphere head) either side, each swaying in its
    own phase."""
    z = cfg.distance_m
    a = merge(box((0.34, 0.52, 0.2), (-0.33, 0.12, z)), uv_sphere(0.1, 12, 24, (-0.33, -0.26, z)))
    b = merge(box((0.3, 0.48, 0.2), (0.32, 0.15, z + 0.1)), uv_sphere(0.095, 12, 24, (0.32, -0.2, z + 0.1)))
    toy = uv_sphere(0.09, 12, 24, (0.0, 0.0, z))  # on the axis, at the object plane: the scene's subject
    return [_swaying("toy", SUBJECT_IDS[0], toy, (0.8, 0.12, 0.15), 3.7, cfg),
            _swaying("person_a", SUBJECT_IDS[1], a, (0.1, 0.25, 0.75), 0.0, cfg),
            _swaying("person_b", SUBJECT_IDS[2], b, (0.85, 0.7, 0.1), 1.9, cfg)]


def _leaves(cfg: FoliageConfig) -> SceneObject:
    rng = np.random.default_rng(cfg.seed)
    w, h = cfg.leaves_extent_m
    s = cfg.leaf_m / 2
    quad = np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0], [-s, s, 0]], float)
    verts, faces, centres = [], [], []
    for i in range(cfg.n_leaves):
        R = rotation_about_axis(tuple(rng.normal(size=3)), rng.uniform(-0.9, 0.9))
        R = R @ rotation_about_axis((0.0, 0.0, 1.0), rng.uniform(0, math.pi))
        centre = (rng.uniform(-w / 2, w / 2), rng.uniform(-h / 2, h / 2),
                  cfg.leaves_distance_m + rng.uniform(-0.05, 0.05))
        M = rigid_transform(R, centre)
        verts.append(quad @ M[:3, :3].T + M[:3, 3])
        faces.append(np.array([[0, 2, 1], [0, 3, 2]]) + 4 * i)  # facing the array (−z)
        centres.append(centre)
    mat = Material("translucent", rgb=cfg.leaf_rgb, transmittance=cfg.leaf_transmittance)
    rest, faces = np.concatenate(verts), np.concatenate(faces)
    if cfg.leaf_sway_deg == 0 or cfg.leaf_sway_hz == 0:
        return SceneObject("leaves", LEAVES_ID, rest, faces, mat)
    # the wind: each leaf turns about its own (random) axis through its centre, in its own rhythm; drawn
    # after the leaves, so the still layout does not depend on the sway
    axes = rng.normal(size=(cfg.n_leaves, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    amplitude = np.deg2rad(cfg.leaf_sway_deg) * rng.uniform(0.5, 1.0, cfg.n_leaves)
    omega = 2 * math.pi * cfg.leaf_sway_hz * rng.uniform(0.6, 1.4, cfg.n_leaves)
    phase = rng.uniform(0, 2 * math.pi, cfg.n_leaves)
    c = np.repeat(np.asarray(centres), 4, 0)
    k, arm = np.repeat(axes, 4, 0), rest - c

    def vertices_at(t: float) -> np.ndarray:
        a = np.repeat(amplitude * np.sin(omega * t + phase), 4)[:, None]
        # Rodrigues: arm·cos a + (k × arm)·sin a + k (k·arm)(1 − cos a)
        turned = (arm * np.cos(a) + np.cross(k, arm) * np.sin(a)
                  + k * np.einsum("ij,ij->i", k, arm)[:, None] * (1 - np.cos(a)))
        return c + turned

    speed = float((amplitude * omega).max()) * s * math.sqrt(2) * 1.01  # a corner's largest speed (+1 %)
    return SceneObject("leaves", LEAVES_ID, rest, faces, mat, vertices_at=vertices_at, max_speed_m_per_s=speed)


def make_foliage(cfg: FoliageConfig) -> Scene:
    """A toy (1) and people (4, 5) behind leaves (3), the backdrop (2)."""
    objects = [*_subjects(cfg), make_backdrop(cfg.backdrop_distance_m)]
    if cfg.leaves and cfg.n_leaves:
        objects.append(_leaves(cfg))
    subject = (0.0, 0.0, cfg.distance_m)
    z = 0.5 * (cfg.leaves_distance_m + cfg.distance_m)  # between the leaves and the people
    lights = [light_for_white_level((sx * 1.4, -0.9, z), subject, (0.6, 0.6), 0.3) for sx in (-1, 1)]
    lights.append(light_for_white_level((0.0, -1.2, cfg.distance_m + 0.3), (0.0, 0.0, cfg.backdrop_distance_m),
                                        (0.8, 0.8), 0.3))
    return Scene("foliage", objects, lights, ambient=(0.08, 0.08, 0.08), distance_m=float(cfg.distance_m))
