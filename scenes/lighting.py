"""Area-light placement helpers, sized by the exposure they give.

Radiances are not typed by hand: each light is given the radiance that makes a
white (reflectance 1) Lambertian surface at a target point reflect a chosen
linear radiance ("white level"). Small-source approximation: a one-sided
emitter of radiance L and area A at distance d gives irradiance
E = L·A·cos θ_light·cos θ_surface / d², and a Lambertian surface of reflectance
ρ reflects ρ·E/π (exact for d ≫ light size; here d/size ≳ 4, error ≲ 2 %).
A constant ambient radiance L_a adds ρ·L_a (unoccluded hemisphere).
"""

from __future__ import annotations

import numpy as np

from .base import AreaLight

__all__ = [
    "facing_light",
    "white_level",
    "light_for_white_level",
    "uniform_lights",
    "subject_lights",
]

Vec3 = tuple[float, float, float]
FACING_ARRAY: Vec3 = (0.0, 0.0, -1.0)  # normal of a surface facing the array (z = 0)


def facing_light(center: Vec3, target: Vec3, size_m: tuple[float, float], radiance: float) -> AreaLight:
    """A grey area light at ``center`` whose front faces ``target``."""
    n = np.subtract(target, center)
    n = n / np.linalg.norm(n)
    return AreaLight(
        center=tuple(float(c) for c in center),
        normal=tuple(float(c) for c in n),
        size_m=size_m,
        radiance=(float(radiance),) * 3,
    )


def white_level(light: AreaLight, point: Vec3, normal: Vec3 = FACING_ARRAY) -> float:
    """Linear radiance reflected by a white Lambertian at ``point`` from ``light``.

    Uses the light's first (red) radiance channel; no occlusion.
    """
    d = np.subtract(light.center, point)
    dist2 = float(d @ d)
    w = d / np.sqrt(dist2)
    cos_s = max(0.0, float(w @ np.asarray(normal, float)))
    cos_l = max(0.0, float(-w @ np.asarray(light.normal, float)))
    area = light.size_m[0] * light.size_m[1]
    return light.radiance[0] * area * cos_l * cos_s / (np.pi * dist2)


def light_for_white_level(
    center: Vec3,
    target: Vec3,
    size_m: tuple[float, float],
    level: float,
    normal: Vec3 = FACING_ARRAY,
) -> AreaLight:
    """A light at ``center`` facing ``target`` that gives ``white_level == level`` there."""
    unit = facing_light(center, target, size_m, 1.0)
    return facing_light(center, target, size_m, level / white_level(unit, target, normal))


def uniform_lights(
    target: Vec3, level: float, offset_m: tuple[float, float] = (1.2, 0.9), standoff_m: float = 1.8
) -> list[AreaLight]:
    """Four equal lights at the corners of a rectangle in front of ``target``.

    They sit at ``target + (±offset_x, ±offset_y, −standoff)`` (outside the view
    of an array at z = 0 for targets at ≳ 3 m) and together give ``level`` at
    ``target``. The symmetric layout cancels first-order illumination
    gradients; ``tests/test_scenes.py`` checks the uniformity over the targets.
    """
    size = (0.4, 0.4)  # m; light panel size (soft shadows, still ≪ distance)
    tx, ty, tz = target
    centers = [(tx + sx * offset_m[0], ty + sy * offset_m[1], tz - standoff_m)
               for sx in (-1, 1) for sy in (-1, 1)]
    return [light_for_white_level(c, target, size, level / 4) for c in centers]


def subject_lights(
    subject: Vec3, backdrop_z_m: float, level: float = 0.6, wash_level: float = 0.3
) -> list[AreaLight]:
    """Key + fill lights on ``subject`` and two wash lights on the backdrop.

    Key and fill sit 2 m in front of ``subject``, ≥ 1 m off-axis; the washes
    sit at ±1.8 m, 1.4 m up, 0.1 m behind the subject plane, so they
    light the backdrop but not the subject's front (and stay out of the view of
    an array at z = 0 for the default depths). Key + fill give ``level`` at
    ``subject`` (fill = 1/4 of it); the washes together give ``wash_level`` at
    the backdrop centre behind ``subject``. Add the scene's ambient.
    """
    sx, sy, sz = subject
    back = (sx, sy, backdrop_z_m)
    zw = sz + 0.1  # just behind the subject plane: its front faces get no wash
    washes = [light_for_white_level((sx + dx, sy - 1.4, zw), back, (0.8, 0.8), wash_level / 2)
              for dx in (-1.8, 1.8)]
    fill = light_for_white_level((sx + 1.0, sy - 0.2, sz - 2.0), subject, (0.5, 0.5), level / 4)
    rest = level - sum(white_level(w, subject) for w in washes) - white_level(fill, subject)
    key = light_for_white_level((sx, sy - 1.0, sz - 2.0), subject, (0.6, 0.6), max(rest, 0.1))
    return [key, fill, *washes]
