"""Which pixels can see anything move: the dynamic mask behind static-pixel reuse.

A pixel is **static** when no light path the integrator traces from it can be changed by the scene's motion
by more than a tolerance ε (radiance units), at any instant of the capture. Static pixels have the same
mean radiance over every interval, so the renderer renders them once per camera and writes the result into
every frame (:mod:`simulator.render`); only the dynamic ones are time-sliced.

The mask comes from the scene's motion, never from rendered pixels:

1. **Swept bounds.** Each moving object's vertices are sampled over the capture's whole time span at steps
   short enough that its declared speed bound (``SceneObject.max_speed_m_per_s``) moves no point more than
   ``SWEEP_STEP_M``; each sample's bounding sphere, grown by that step, and the union of them all bound the
   object at every instant (rigorous given the speed bound). Nearby spheres are merged into enclosing ones.
   An object that declares a sphere holding it at every instant (``SceneObject.bounding_sphere_m``) uses
   that instead.
2. **Primary rays.** Per pixel, rays through its four corners and its centre are traced in the scene at the
   capture's start. A pixel is dynamic when any of those rays passes through a swept sphere before its hit
   (or forever, when it hits nothing), each sphere grown by the angle of half a pixel's diagonal (no ray of
   the pixel is farther than that from one of the five), so that even a sweep smaller than a pixel is found.
   Their hit points are then static surface points.
3. **Secondary paths** of ``camarray_direct`` (:mod:`simulator.integrator`: one shadow ray to every emitter,
   one BSDF direction; nothing else). At a static point x, a moving object can only *remove* light: it is not
   emissive, and a BSDF ray that hits it adds nothing (one bounce). Through a swept sphere of solid angle
   Ω_s (seen from x) it can hide at most
   * of an area light of radiance L_e and solid angle Ω_e (its bounding sphere, seen from x), when the two
     cones overlap: ΔL ≤ f·L_e·min(Ω_s, Ω_e);
   * of the ambient (radiance L_a, every direction), when the sphere is above x's horizon: ΔL ≤ f·L_a·Ω_s;

   with f = ρ_max/π for a Lambertian surface of maximum reflectance ρ_max and f·Ω → 1 (energy conservation:
   ∫ f cos ≤ 1) for every other BSDF. An object is in one of its spheres at any instant, so what it can hide
   is the largest of its spheres' sums over the sources; the objects' add up. Every pixel value lies between
   the unoccluded radiance and that much below it, so no two instants (and no static render and exposure)
   differ by more: a pixel is dynamic when this bound exceeds ε.
   ε = 0 is the strictly conservative mask: then every surface that merely sees a moving object's sweep
   above its horizon is dynamic (in the fan scene that is the whole backdrop and floor, through the
   ambient). A moving object's own shadows from the area lights are orders of magnitude above ε and are
   always dynamic.
4. The mask is dilated by one pixel. The secondary bound is evaluated at the five hit points of each pixel
   only: a static surface feature thinner than their spacing whose light a moving object can hide, but that
   none of the five rays of its pixel or of its neighbours hits, would be missed — the one place where the
   mask is conservative up to sub-pixel features rather than rigorously.

Where the motion cannot be bounded — a moving object with no finite positive speed bound — or the paths are
not these (Mitsuba's ``path`` integrator traces interreflections), there is no mask: :func:`reuse_blocker`
names the reason, and the renderer time-slices every pixel. Lights and cameras never move in camarray's
scene model (:mod:`scenes.base`), so no case for them arises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.base import Scene, SceneObject
from simulator.ground_truth import pixel_rays
from simulator.light_sources import MAX_EMITTERS

__all__ = ["SweptSpheres", "swept_spheres", "reuse_blocker", "dynamic_mask", "dynamic_causes", "SWEEP_STEP_M"]

SWEEP_STEP_M = 0.005  #: m; the farthest any point moves between two samples of the sweep (it grows each sphere)
MERGE_SLACK_M = 0.02  #: m; consecutive samples share a sphere while it is at most this much larger than each
MAX_SWEEP_SAMPLES = 2_000  #: per object; beyond it the step grows (and with it the spheres)
DILATE_PX = 1  #: pixels the mask grows by


@dataclass(frozen=True)
class SweptSpheres:
    """Spheres whose union holds every moving object at every instant of [t0, t1]: centres (K, 3) m, radii
    (K,) m, and ``owner`` (K,): which moving object each belongs to. At any one instant an object lies in
    one of its spheres."""

    centres_m: np.ndarray
    radii_m: np.ndarray
    owner: np.ndarray


def reuse_blocker(scene: Scene, integrator: str) -> str | None:
    """Why static-pixel reuse cannot be used for this scene and integrator, or None when it can."""
    if integrator != "direct":
        return (f"integrator {integrator!r} traces interreflections, whose paths the mask does not bound; "
                "every pixel is time-sliced")
    for obj in scene.objects:
        bounded = obj.bounding_sphere_m is not None or (
            math.isfinite(obj.max_speed_m_per_s) and obj.max_speed_m_per_s >= 0)
        if not obj.is_static and not bounded:
            return (f"object {obj.name!r} moves but declares neither a finite speed bound (max_speed_m_per_s = "
                    f"{obj.max_speed_m_per_s!r}) nor a bounding sphere, so its sweep cannot be bounded; every "
                    "pixel is time-sliced")
    return None


def _world_vertices(obj: SceneObject, t: float) -> np.ndarray:
    if obj.transform_at is not None:
        m = np.asarray(obj.transform_at(t), float)
        return obj.vertices @ m[:3, :3].T + m[:3, 3]
    return np.asarray(obj.vertices_at(t), float)


def _enclosing(c1, r1, c2, r2) -> tuple[np.ndarray, float]:
    """The smallest sphere holding two spheres."""
    d = float(np.linalg.norm(c2 - c1))
    if d + r2 <= r1:
        return c1, r1
    if d + r1 <= r2:
        return c2, r2
    r = (d + r1 + r2) / 2
    return c1 + (c2 - c1) * ((r - r1) / d), r


def swept_spheres(scene: Scene, t0_s: float, t1_s: float) -> SweptSpheres:
    """Bounding spheres of every moving object over [t0, t1] s (none for a static scene)."""
    centres, radii, owner = [], [], []
    for index, obj in enumerate(scene.objects):
        if obj.is_static:
            continue
        spheres = ([(np.asarray(obj.bounding_sphere_m[0], float), float(obj.bounding_sphere_m[1]))]
                   if obj.bounding_sphere_m is not None else _sampled_sweep(obj, t0_s, t1_s))
        centres += [c for c, _ in spheres]
        radii += [r for _, r in spheres]
        owner += [index] * len(spheres)
    return SweptSpheres(np.reshape(np.array(centres, float), (-1, 3)), np.array(radii, float),
                        np.array(owner, int))


def _sampled_sweep(obj: SceneObject, t0_s: float, t1_s: float) -> list[tuple[np.ndarray, float]]:
    """One object's sweep: sample spheres grown by the speed bound, consecutive ones merged."""
    span = max(t1_s - t0_s, 0.0)
    n = min(MAX_SWEEP_SAMPLES, max(2, math.ceil(obj.max_speed_m_per_s * span / SWEEP_STEP_M) + 1))
    grow = obj.max_speed_m_per_s * span / (n - 1) / 2  # no point is farther than this from a sample
    out = []
    current, largest = None, 0.0  # the group's enclosing sphere, and the largest sample sphere in it
    for t in np.linspace(t0_s, t1_s, n):
        v = _world_vertices(obj, float(t))
        c = (v.min(0) + v.max(0)) / 2
        r = float(np.sqrt(((v - c) ** 2).sum(1).max())) + grow
        merged = None if current is None else _enclosing(*current, c, r)
        if merged is not None and merged[1] <= max(largest, r) + MERGE_SLACK_M:
            current, largest = merged, max(largest, r)
            continue
        if current is not None:
            out.append(current)
        current, largest = (c, r), r
    out.append(current)
    return out


def _solid_angle(dr, sin_half, inside):
    """Solid angle (sr) of a cone of half-angle β from sin β: 2π·(1 − cos β); 4π where the point is inside."""
    return dr.select(inside, 4 * math.pi, 2 * math.pi * (1 - dr.safe_sqrt(1 - dr.square(sin_half))))


def _hidden_radiance_bound(dr, mi, x, n, f_bound, energy_bound, spheres: SweptSpheres, sources):
    """Per point (Dr.Jit arrays): the most radiance the moving objects can hide of ``sources`` ((centre,
    radius, L), radius = inf for the ambient) at any instant — so the most a pixel's radiance can differ
    between two instants — and, second, the same of each source alone (a list). An object lies in one of its
    spheres at a time: its bound is the largest over its spheres; the objects' bounds add. ``f_bound`` ρ/π of
    a Lambertian point; ``energy_bound`` True where the BSDF is not Lambertian (then f·Ω is bounded by 1).
    Cone overlap θ ≤ α + β is tested on cosines."""
    worst: dict[int, object] = {}  # per moving object: the most its spheres can hide, over its spheres
    worst_of: dict[int, list] = {}  # the same, per source
    for c, r, obj in zip(spheres.centres_m, spheres.radii_m.tolist(), spheres.owner.tolist(), strict=True):
        v = mi.Vector3f(*map(float, c)) - x
        d = dr.norm(v)
        inside = d <= r
        sin_b = dr.minimum(r / dr.maximum(d, 1e-12), 1.0)
        cos_b = dr.safe_sqrt(1 - dr.square(sin_b))
        omega_s = _solid_angle(dr, sin_b, inside)
        above = dr.dot(v, n) > -r  # some of the sphere is above the point's horizon
        hidden, of_source = mi.Float(0.0), []
        for centre, radius, radiance in sources:
            if math.isinf(radius):  # the ambient: every direction
                hit, omega = above, omega_s
            else:
                vl = mi.Vector3f(*map(float, centre)) - x
                dl = dr.norm(vl)
                sin_a = dr.minimum(radius / dr.maximum(dl, 1e-12), 1.0)
                cos_a = dr.safe_sqrt(1 - dr.square(sin_a))
                cos_t = dr.dot(v, vl) / dr.maximum(d * dl, 1e-12)
                overlap = cos_t >= cos_a * cos_b - sin_a * sin_b  # θ ≤ α + β (both ≤ π/2)
                hit = above & (overlap | (dl <= radius)) & (d - r <= dl + radius) | inside  # in the light's
                # bounding sphere, the light may lie in any direction
                omega = dr.minimum(omega_s, _solid_angle(dr, sin_a, dl <= radius))
            bound = dr.select(energy_bound, 1.0, f_bound * omega) * radiance
            of_source.append(dr.select(hit, bound, 0.0))
            hidden += of_source[-1]
        worst[obj] = dr.maximum(worst[obj], hidden) if obj in worst else hidden
        worst_of[obj] = [dr.maximum(a, b) for a, b in zip(worst_of[obj], of_source, strict=True)] \
            if obj in worst_of else of_source
    per_source = [sum((w[k] for w in worst_of.values()), mi.Float(0.0)) for k in range(len(sources))]
    return sum(worst.values(), mi.Float(0.0)), per_source


def _segment_touches(dr, mi, o, d, length, spheres: SweptSpheres, spread_rad: float):
    """Rays o + s·d, 0 ≤ s ≤ length (inf: no hit), of which a ray within ``spread_rad`` of it passes through a
    sphere (Dr.Jit mask): each sphere is grown by s·spread at the distance s of the closest approach."""
    out = mi.Bool(False)
    for c, r in zip(spheres.centres_m, spheres.radii_m.tolist(), strict=True):
        cv = mi.Point3f(*map(float, c))
        s = dr.clip(dr.dot(cv - o, d), 0.0, length)
        grown = r + dr.norm(cv - o) * spread_rad
        out |= dr.squared_norm(o + d * s - cv) <= dr.square(grown)
    return out


def _reflectance_bounds(scene: Scene) -> dict[int, tuple[float, bool]]:
    """Object id → (ρ_max/π, whether the BSDF needs the energy bound)."""
    out = {}
    for obj in scene.objects:
        m = obj.material
        rho = float(np.max(m.texture)) if m.texture is not None else max(m.rgb)
        out[obj.object_id] = (min(rho, 1.0) / np.pi, m.kind != "diffuse")
    return out


def _sources(scene: Scene) -> list[tuple[np.ndarray, float, float]]:
    """Every emitter as (bounding-sphere centre, radius, max radiance); the ambient has radius inf."""
    out = [(np.asarray(li.center, float), math.hypot(*li.size_m) / 2, max(li.radiance)) for li in scene.lights]
    if max(scene.ambient) > 0:
        out.append((np.zeros(3), math.inf, max(scene.ambient)))
    return out


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    import cv2  # noqa: PLC0415

    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def dynamic_mask(backend, camera, resolution: tuple[int, int], spheres: SweptSpheres,
                 tolerance: float) -> np.ndarray:
    """(H, W) bool: True where the pixel must be time-sliced. ``backend`` is a
    :class:`simulator.mitsuba_scene.MitsubaScene` (a JIT variant); ``tolerance`` ε in radiance units."""
    w, h = resolution
    if len(spheres.radii_m) == 0:
        return np.zeros((h, w), bool)
    rays = _PixelRays(backend, camera, resolution)
    dyn = rays.visibility(spheres) | rays.valid & (rays.hidden(spheres, _sources(backend.scene))[0] > tolerance)
    return rays.pixels(dyn)


def dynamic_causes(backend, camera, resolution: tuple[int, int], spheres: SweptSpheres,
                   tolerance: float) -> dict[str, np.ndarray]:
    """Why each pixel of :func:`dynamic_mask` is dynamic (issue 28, item 2), from one trace of its rays:

    * ``dynamic`` (H, W) bool: :func:`dynamic_mask` itself;
    * ``visibility`` (H, W) bool: a moving object can cover the pixel's footprint;
    * ``hideable`` (H, W) uint32: the emitters whose light a moving object can hide at the pixel's hits, as
      bits 1 << k of ``backend.mi_scene.emitters()[k]``: at each ray, all but the sources of smallest bound
      whose bounds sum to at most ε — so that the light of the others together changes by at most ε (the
      mask's own guarantee) — and at a pixel, those of any of its rays (and, dilated, its neighbours');
    * ``hideable_sources`` (H, W) int: how many.

    A dynamic pixel that is not ``visibility`` is dynamic through lighting only: its primary hit is static,
    and only its ``hideable`` emitters' light changes (:attr:`simulator.config.RenderConfig.static_light_reuse`
    renders the rest once)."""
    w, h = resolution
    if len(spheres.radii_m) == 0:
        return {"dynamic": np.zeros((h, w), bool), "visibility": np.zeros((h, w), bool),
                "hideable": np.zeros((h, w), np.uint32), "hideable_sources": np.zeros((h, w), int)}
    rays = _PixelRays(backend, camera, resolution)
    sources = _sources(backend.scene)
    visible = rays.visibility(spheres)
    total, per_source = rays.hidden(spheres, sources)
    flags = [visible, visible | rays.valid & (total > tolerance)]
    rays.dr.eval(*flags, *per_source)  # one kernel for the mask and every source's bound
    visibility, dynamic = (rays.pixels(f) for f in flags)
    bounds = np.stack([np.asarray(b, np.float64) for b in per_source], -1)  # (rays, sources)
    order = np.argsort(bounds, axis=1, kind="stable")
    kept_below = np.cumsum(np.take_along_axis(bounds, order, 1), axis=1) <= tolerance  # smallest first
    can = np.empty_like(kept_below)
    np.put_along_axis(can, order, ~kept_below, 1)
    can &= np.asarray(rays.valid, bool)[:, None]
    hideable, count = np.zeros((h, w), np.uint32), np.zeros((h, w), int)
    for k, bit in enumerate(_source_bits(backend)):
        pixel_can = rays.pixels(can[:, k])
        hideable |= np.where(pixel_can, np.uint32(bit), np.uint32(0))
        count += pixel_can
    return {"dynamic": dynamic, "visibility": visibility, "hideable": hideable,
            "hideable_sources": count}


def _source_bits(backend) -> list[int]:
    """For each of :func:`_sources`'s emitters, its bit 1 << k in Mitsuba's ``scene.emitters()`` order: the
    ambient is the environment emitter, each area light the emitter whose rectangle is centred on it."""
    emitters = list(backend.mi_scene.emitters())
    centres = {k: np.array(e.get_shape().bbox().center(), float) for k, e in enumerate(emitters)
               if not e.is_environment()}
    bits = []
    for light in backend.scene.lights:
        k = min(centres, key=lambda k: float(np.linalg.norm(centres[k] - np.asarray(light.center, float))))
        bits.append(1 << k)
    if max(backend.scene.ambient) > 0:
        bits.append(1 << next(k for k, e in enumerate(emitters) if e.is_environment()))
    if len(set(bits)) != len(bits) or len(emitters) > MAX_EMITTERS:
        raise ValueError("the scene's emitters could not be matched one to one with its lights and ambient")
    return bits


class _PixelRays:
    """Each pixel's five rays (four corners, centre) traced once in the scene as it stands, their hits, and the
    reflectance bounds there: what :func:`dynamic_mask` and :func:`dynamic_causes` test."""

    def __init__(self, backend, camera, resolution: tuple[int, int]):
        import drjit as dr  # noqa: PLC0415 — Mitsuba is loaded by the backend

        self.dr, self.mi = dr, mi = dr, backend.mi
        self.w, self.h = w, h = resolution
        corner_v, corner_u = np.mgrid[0 : h + 1, 0 : w + 1]
        centre_v, centre_u = np.mgrid[0:h, 0:w] + 0.5
        _, dirs = pixel_rays(camera, np.concatenate([corner_u.ravel(), centre_u.ravel()]),
                             np.concatenate([corner_v.ravel(), centre_v.ravel()]))
        self.o = mi.Point3f(*map(float, camera.center_m))
        self.d = mi.Vector3f(*[mi.Float(dirs[:, k].astype(np.float32)) for k in range(3)])
        self.si = si = backend.mi_scene.ray_intersect(mi.Ray3f(self.o, self.d))
        self.valid = si.is_valid()
        # every ray of a pixel lies within half a pixel (its edge midpoints) of one of its five rays
        self.spread = 0.5 * math.sqrt(2) / float(min(camera.K[0, 0], camera.K[1, 1]))
        self.n = dr.select(dr.dot(si.n, self.d) > 0, -si.n, si.n)  # face the camera
        ptr = dr.reinterpret_array(mi.UInt32, si.shape)
        self.f, self.energy = mi.Float(0.0), mi.Bool(False)
        bounds = _reflectance_bounds(backend.scene)
        for p, oid in zip(*backend.shape_object_ids, strict=True):
            fb, eb = bounds[int(oid)]
            self.f = dr.select(ptr == int(p), fb, self.f)
            self.energy = dr.select(ptr == int(p), eb, self.energy)

    def visibility(self, spheres: SweptSpheres):
        """Per ray: a moving object's sweep lies before its hit (or anywhere along it, when it hits nothing)."""
        dr = self.dr
        return _segment_touches(dr, self.mi, self.o, self.d, dr.select(self.valid, self.si.t, dr.inf), spheres,
                                self.spread)

    def hidden(self, spheres: SweptSpheres, sources):
        """Per ray: the most radiance of ``sources`` the moving objects can hide at its hit, and of each alone."""
        return _hidden_radiance_bound(self.dr, self.mi, self.si.p, self.n, self.f, self.energy, spheres, sources)

    def pixels(self, per_ray) -> np.ndarray:
        """(H, W): a pixel is flagged where any of its five rays is, then dilated by :data:`DILATE_PX`."""
        flags = np.asarray(per_ray, bool)
        w, h = self.w, self.h
        corners = flags[: (h + 1) * (w + 1)].reshape(h + 1, w + 1)
        pixel = flags[(h + 1) * (w + 1):].reshape(h, w)
        pixel = pixel | corners[:-1, :-1] | corners[:-1, 1:] | corners[1:, :-1] | corners[1:, 1:]
        return _dilate(pixel, DILATE_PX)
