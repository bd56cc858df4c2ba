"""A bursting balloon at the object plane, "shoulders" in front, brick backdrop.

The balloon's centre lies on the object plane z = ``distance_m`` that the caller
gives (see :func:`scenes.make_scene`), at ``center_xy_m`` across it; shoulders
and backdrop keep their own depths.

The skin is a UV sphere whose triangles own their vertices. A puncture at
``puncture_time_s`` starts a tear front that runs along the skin (great-circle
arc distance from the puncture point) at ``tear_speed_m_per_s``; every triangle
whose centroid lies inside the front is removed by collapsing its three
vertices onto its centroid (zero area: a ray can no longer hit it).

Speeds (justification of the default): crack speeds measured in bursting
rubber balloons are of order 100 m/s (cf. Moulinet & Adda-Bedia, "Popping
balloons: a case study of dynamical fragmentation", PRL 115, 184301, 2015),
while the torn skin then retracts at only tens of m/s. The default 200 m/s
removes the whole skin of a 0.12 m balloon (arc π·r ≈ 0.38 m) in ≈ 1.9 ms, as
the scene brief asks ("the whole skin gone in ~1–2 ms"). Fragment retraction is
not modelled.

The default puncture time, 25 ms, lets a one-frame-period capture (33.3 ms)
see the burst in the spatiotemporal volume: the balloon's rows (near the image
centre) are exposed ≈ 12 ms after each trigger, and the triggers span 0–33 ms.
Object ids: balloon 1, backdrop 2, shoulders 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .backdrop import make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import merge, uv_sphere
from .lighting import subject_lights

__all__ = [
    "BalloonConfig",
    "make_balloon",
    "tear_radius_m",
    "puncture_point",
    "skin_removed",
    "BALLOON_ID",
    "SHOULDERS_ID",
]

BALLOON_ID, SHOULDERS_ID = 1, 3
SHOULDER_RADII_M = (0.22, 0.12, 0.12)  # m; semi-axes (x, y, z) of each shoulder ellipsoid
SHOULDER_OFFSET_M = (0.30, 0.50)  # m; (|x|, y) of the shoulder centres at 2.2 m (bottom of view)
SHOULDER_REF_M = 2.2  # m; depth the offsets above are designed for


@dataclass(frozen=True, kw_only=True)
class BalloonConfig:
    """Balloon scene parameters (metres, seconds; colours linear sRGB), keyword-only.

    ``distance_m`` (required, no default) is the depth of the balloon's centre,
    m: the caller's object plane, in front of ``backdrop_distance_m``.
    ``center_xy_m`` is the centre's (x, y) on that plane, m; :attr:`center_m`
    joins the two.
    """

    radius_m: float = 0.12
    distance_m: float
    center_xy_m: tuple[float, float] = (0.0, 0.0)
    rgb: tuple[float, float, float] = (0.75, 0.05, 0.04)
    puncture_time_s: float = 0.025
    puncture_direction: tuple[float, float, float] = (0.0, -1.0, 0.0)  # top (y is down)
    tear_speed_m_per_s: float = 200.0
    shoulders: bool = True
    shoulders_distance_m: float = 2.2
    backdrop_distance_m: float = 4.5
    n_lat: int = 36
    n_lon: int = 72

    def __post_init__(self) -> None:
        check_subject_distance("balloon", self.distance_m, self.backdrop_distance_m)

    @property
    def center_m(self) -> tuple[float, float, float]:
        """World position of the balloon's centre, m: (x, y) = ``center_xy_m``, z = ``distance_m``."""
        x, y = self.center_xy_m
        return (x, y, self.distance_m)


def tear_radius_m(cfg: BalloonConfig, t: float) -> float:
    """Arc length [m] of skin torn away at time ``t`` [s]: max(0, v·(t − t_p))."""
    return max(0.0, cfg.tear_speed_m_per_s * (t - cfg.puncture_time_s))


def puncture_point(cfg: BalloonConfig) -> np.ndarray:
    """World position [m] of the puncture on the skin."""
    d = np.asarray(cfg.puncture_direction, float)
    return np.asarray(cfg.center_m, float) + cfg.radius_m * d / np.linalg.norm(d)


def _arc_from_puncture(cfg: BalloonConfig, points: np.ndarray) -> np.ndarray:
    """Great-circle arc distance [m] from the puncture point to ``points`` (radially projected)."""
    d = np.asarray(cfg.puncture_direction, float)
    d = d / np.linalg.norm(d)
    p = points - np.asarray(cfg.center_m, float)
    cos = (p @ d) / np.linalg.norm(p, axis=1)
    return cfg.radius_m * np.arccos(np.clip(cos, -1.0, 1.0))


def skin_removed(cfg: BalloonConfig, centroids: np.ndarray, t: float) -> np.ndarray:
    """(F,) bool: triangles (given by their rest centroids) torn away at ``t``."""
    return _arc_from_puncture(cfg, centroids) < tear_radius_m(cfg, t)


def _skin(cfg: BalloonConfig) -> SceneObject:
    mesh = uv_sphere(cfg.radius_m, cfg.n_lat, cfg.n_lon, cfg.center_m, unshared=True)
    rest = mesh.vertices
    tri = rest[mesh.faces]  # (F, 3, 3)
    centroids = tri.mean(1)

    def vertices_at(t: float) -> np.ndarray:
        gone = skin_removed(cfg, centroids, t)
        out = tri.copy()
        out[gone] = centroids[gone][:, None, :]
        return out.reshape(-1, 3)

    mat = Material("plastic", rgb=cfg.rgb)
    return SceneObject(
        "balloon", BALLOON_ID, rest, mesh.faces, mat, uv=mesh.uv,
        vertices_at=vertices_at, max_speed_m_per_s=cfg.tear_speed_m_per_s,
        # torn triangles collapse onto their centroids, inside the intact sphere (whose facets it circumscribes)
        bounding_sphere_m=(tuple(map(float, cfg.center_m)), float(cfg.radius_m) + 1e-3),  # + 1 mm: float32
    )


def _shoulders(cfg: BalloonConfig) -> SceneObject:
    """Two dark ellipsoids at the bottom of the view, in front of the object plane."""
    k = cfg.shoulders_distance_m / SHOULDER_REF_M
    parts = []
    for sign in (-1.0, 1.0):
        c = np.array([sign * SHOULDER_OFFSET_M[0] * k, SHOULDER_OFFSET_M[1] * k,
                      cfg.shoulders_distance_m])
        m = uv_sphere(1.0, 12, 24)
        parts.append(m._replace(vertices=m.vertices * np.multiply(SHOULDER_RADII_M, k) + c))
    mesh = merge(*parts)
    mat = Material("roughplastic", rgb=(0.06, 0.05, 0.05), roughness=0.5)
    return SceneObject("shoulders", SHOULDERS_ID, mesh.vertices, mesh.faces, mat, uv=mesh.uv)


def make_balloon(cfg: BalloonConfig) -> Scene:
    """Build the balloon :class:`~scenes.base.Scene` (balloon 1, backdrop 2, shoulders 3)."""
    objects = [_skin(cfg), make_backdrop(cfg.backdrop_distance_m)]
    if cfg.shoulders:
        objects.append(_shoulders(cfg))
    lights = subject_lights(cfg.center_m, cfg.backdrop_distance_m)
    return Scene("balloon", objects, lights, distance_m=float(cfg.distance_m))
