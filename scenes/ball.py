"""A ball flying across the view in front of a brick wall: the subject of SIG05 §5.2's view interpolation
(fig. 10: "the ball appears sharp" once parallax and motion are separated).

The ball (id 1), of radius ``radius_m``, crosses the view from left to right at ``speed_m_s`` on the plane
``distance_m`` (as a thrown ball seen side on, its arc neglected over a few frames), ``height_m`` below the
axis, spinning about its vertical axis at ``spin_rev_per_s``; painted in six coloured gores so that its spin
shows. The brick wall (id 2) stands ``backdrop_distance_m`` away. Key, fill and wash lights as the balloon's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .backdrop import make_backdrop
from .base import Material, Scene, SceneObject, check_subject_distance
from .geometry import rigid_transform, rotation_about_axis, uv_sphere
from .lighting import subject_lights

__all__ = ["BallConfig", "make_ball", "ball_centre_m", "BALL_ID", "GORES"]

BALL_ID = 1
#: the gores' colours (linear reflectance): a beach ball's red, yellow, blue, white, green, orange
GORES = ((0.6, 0.05, 0.04), (0.7, 0.6, 0.05), (0.05, 0.12, 0.6), (0.8, 0.8, 0.8), (0.08, 0.45, 0.1),
         (0.75, 0.3, 0.03))
TEXTURE_SIZE = (64, 192)  #: the gores' texture, texels (rows, columns): nearest-sampled bands


@dataclass(frozen=True, kw_only=True)
class BallConfig:
    """``distance_m`` the ball's depth (required); ``start_x_m`` where it is at t = 0 (m, + right; 0: on the
    axis); its speed (m/s, + right), radius (m), height below the axis (m, + down) and spin (rev/s); the wall's
    depth (default 1.5 m behind the ball)."""

    distance_m: float
    radius_m: float = 0.12
    speed_m_s: float = 2.0
    start_x_m: float = 0.0
    height_m: float = 0.0
    spin_rev_per_s: float = 1.5
    backdrop_distance_m: float | None = None

    def __post_init__(self) -> None:
        if self.backdrop_distance_m is None:
            object.__setattr__(self, "backdrop_distance_m", self.distance_m + 1.5)
        check_subject_distance("ball", self.distance_m, self.backdrop_distance_m)
        if not self.radius_m > 0:
            raise ValueError(f"scene 'ball': radius_m {self.radius_m!r} must be positive")
        if self.distance_m + self.radius_m >= self.backdrop_distance_m:
            raise ValueError("scene 'ball': the ball must fly in front of the wall (distance_m + radius_m < "
                             "backdrop_distance_m)")


def ball_centre_m(cfg: BallConfig, t: float) -> np.ndarray:
    """The ball's centre at time ``t`` [s], world metres."""
    return np.array([cfg.start_x_m + cfg.speed_m_s * t, cfg.height_m, cfg.distance_m])


def _gores() -> np.ndarray:
    rows, cols = TEXTURE_SIZE
    band = (np.arange(cols) * len(GORES) // cols)
    return np.broadcast_to(np.array(GORES)[band][None], (rows, cols, 3)).copy()


def make_ball(cfg: BallConfig) -> Scene:
    """The spinning, flying ball (1) before the brick wall (2)."""
    mesh = uv_sphere(cfg.radius_m, 24, 48)

    def transform_at(t: float) -> np.ndarray:
        spin = rotation_about_axis((0.0, 1.0, 0.0), 2 * np.pi * cfg.spin_rev_per_s * t)
        return rigid_transform(spin, tuple(ball_centre_m(cfg, t)))

    ball = SceneObject("ball", BALL_ID, mesh.vertices, mesh.faces, Material("diffuse", texture=_gores()), uv=mesh.uv,
                       transform_at=transform_at,
                       max_speed_m_per_s=abs(cfg.speed_m_s) + 2 * np.pi * abs(cfg.spin_rev_per_s) * cfg.radius_m)
    wall = make_backdrop(cfg.backdrop_distance_m, object_id=2, name="wall")
    lights = subject_lights(tuple(ball_centre_m(cfg, 0.0)), cfg.backdrop_distance_m)
    return Scene("ball", [ball, wall], lights, distance_m=float(cfg.distance_m))
