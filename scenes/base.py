"""Renderer-agnostic scene description: what the world is at time t.

A scene is a fixed list of :class:`SceneObject` (the topology never changes: a
renderer builds it once) plus light sources. Each object moves either

* **rigidly** — ``transform_at(t)`` returns a 4×4 object-to-world matrix (cheap
  to update: the renderer moves an instance), or
* **by deformation** — ``vertices_at(t)`` returns new vertex positions for the
  same faces (the renderer rewrites the mesh; keep such meshes small).

Conventions (one place, checked by ``tests/test_scenes.py``):

* World frame = rig frame, metres: **x right, y down, z forward** (the OpenCV
  camera convention). The camera mount lies in the plane z = 0 and looks toward
  +z; the object plane is z = ``distance_m``, a depth every scene takes from its
  caller (no scene has a default one) and puts its subject on.
* Colours are linear-sRGB reflectances in [0, 1] and linear-sRGB radiances
  (Mitsuba's RGB units).
* Time is seconds from the capture's start (float).

Scenes know nothing of cameras, sensors or Mitsuba.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

__all__ = [
    "Material",
    "SceneObject",
    "AreaLight",
    "Scene",
    "IDENTITY",
    "check_subject_distance",
]

IDENTITY = np.eye(4)


@dataclass(frozen=True)
class Material:
    """Surface appearance.

    Parameters
    ----------
    kind
        ``'diffuse'`` (Lambertian), ``'plastic'`` (diffuse base under a smooth
        dielectric coat: sharp specular highlights) or ``'roughplastic'``
        (GGX-rough coat with ``roughness`` α) or ``'translucent'`` (a thin leaf: Lambertian reflection
        ``rgb`` on the side of the light and Lambertian transmission ``transmittance`` through it).
    rgb
        Linear-sRGB diffuse reflectance, each in [0, 1].
    texture
        Optional (H, W, 3) linear-sRGB reflectance image, [0, 1]; replaces
        ``rgb``. Mapped by the object's ``uv`` (u right, v down, (0, 0) at the
        image's top-left corner).
    nearest
        Sample ``texture`` with nearest-neighbour filtering (crisp calibration
        targets) rather than bilinear.
    roughness
        GGX α for ``'roughplastic'``, dimensionless, (0, 1].
    """

    kind: Literal["diffuse", "plastic", "roughplastic", "translucent"] = "diffuse"
    rgb: tuple[float, float, float] = (0.5, 0.5, 0.5)
    texture: np.ndarray | None = field(default=None, compare=False, repr=False)
    nearest: bool = False
    roughness: float = 0.1
    transmittance: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class SceneObject:
    """One triangle mesh with a fixed topology.

    Parameters
    ----------
    name
        Unique, ``[a-z0-9_]+``.
    object_id
        Integer ≥ 1 written into the ground-truth id channel (0 = nothing hit).
    vertices
        (V, 3) float64 object-space positions, metres.
    faces
        (F, 3) int vertex indices, counter-clockwise seen from the front.
    material
        Its :class:`Material`.
    uv
        Optional (V, 2) texture coordinates in [0, 1].
    transform_at
        For rigid motion: ``t -> (4, 4)`` object-to-world matrix. ``None`` with
        ``vertices_at`` also ``None`` means static at the identity.
    vertices_at
        For deformation: ``t -> (V, 3)`` world positions of the same vertices.
    max_speed_m_per_s
        Upper bound on the speed of any point of this object, m/s (0 if
        static). Renderers use it to choose how finely to sample time, and to
        bound the object's sweep between samples of its motion.
    bounding_sphere_m
        Optional ``(centre (x, y, z), radius)``, m: a sphere that holds the
        object at every instant, where the scene knows one tighter than its
        sampled sweep (e.g. a skin that only collapses inward).
    """

    name: str
    object_id: int
    vertices: np.ndarray
    faces: np.ndarray
    material: Material
    uv: np.ndarray | None = None
    transform_at: Callable[[float], np.ndarray] | None = None
    vertices_at: Callable[[float], np.ndarray] | None = None
    max_speed_m_per_s: float = 0.0
    bounding_sphere_m: tuple[tuple[float, float, float], float] | None = None

    @property
    def is_static(self) -> bool:
        return self.transform_at is None and self.vertices_at is None


@dataclass(frozen=True)
class AreaLight:
    """A one-sided rectangular emitter facing ``normal``.

    ``center`` and ``normal`` in world metres; ``size_m`` (width, height);
    ``radiance`` linear-sRGB emitted radiance (Mitsuba units, W·sr⁻¹·m⁻²-like).
    """

    center: tuple[float, float, float]
    normal: tuple[float, float, float]
    size_m: tuple[float, float]
    radiance: tuple[float, float, float]


@dataclass
class Scene:
    """A time-parameterised scene.

    Parameters
    ----------
    name
        The scene's registry name.
    objects
        Its :class:`SceneObject` list (fixed topology).
    lights
        Area emitters.
    ambient
        Constant environment radiance, linear sRGB, so that no surface is black.
    distance_m
        Keyword-only, required: depth z of the object plane the subject sits
        on, m (the depth the scene was built for).
    """

    name: str
    objects: list[SceneObject]
    lights: list[AreaLight]
    ambient: tuple[float, float, float] = (0.05, 0.05, 0.05)
    distance_m: float = field(kw_only=True)

    @property
    def is_static(self) -> bool:
        return all(o.is_static for o in self.objects)

    @property
    def max_speed_m_per_s(self) -> float:
        return max((o.max_speed_m_per_s for o in self.objects), default=0.0)

    def object_names(self) -> dict[int, str]:
        """Ground-truth id → object name (0 is background / nothing)."""
        return {0: "none", **{o.object_id: o.name for o in self.objects}}


def check_subject_distance(scene: str, distance_m: float, backdrop_distance_m: float | None = None) -> None:
    """Refuse a subject that the array could not see.

    Parameters
    ----------
    scene
        Scene name, for the message.
    distance_m
        Subject (object-plane) depth, m; must be finite and > 0 (in front of the
        array).
    backdrop_distance_m
        Depth of the scene's backdrop, m, if it has one: the subject must lie in
        front of it.

    Raises
    ------
    ValueError
        Naming the fix.
    """
    try:
        in_front = math.isfinite(distance_m) and distance_m > 0
    except TypeError:  # e.g. a string from a CLI override
        in_front = False
    if not in_front:
        raise ValueError(f"scene {scene!r}: object distance {distance_m!r} m must be a positive "
                         "number of metres")
    if backdrop_distance_m is None:
        return
    try:
        hidden = not distance_m < backdrop_distance_m
    except TypeError:
        raise ValueError(f"scene {scene!r}: backdrop distance {backdrop_distance_m!r} m must be a number "
                         "of metres") from None
    if hidden:
        raise ValueError(f"scene {scene!r}: the subject at {distance_m:g} m would be hidden by the backdrop at "
                         f"{backdrop_distance_m:g} m; use a nearer object distance or set backdrop_distance_m "
                         "farther")
