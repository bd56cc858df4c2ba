"""Render a planned capture: the rig's camera frames and the reference ground truth.

Joins the pieces: the Mitsuba scene (:mod:`simulator.mitsuba_scene`), the pixel-list
sensor (:mod:`simulator.flat_sensor`) and the time-sliced integration of every
row's exposure (:mod:`simulator.timeslice`). Ground-truth frames are simply more
exposures — the reference camera with a global shutter — rendered in the same
passes as the camera frames.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections import Counter

import numpy as np

from common.errors import ConfigError
from common.progress import progress_bar
from scenes.base import Scene
from simulator.light_sources import ALL_SOURCES, NEE_ONLY_BIT
from simulator.timeslice import Exposure, TimeLattice, choose_lattice, render_exposures

__all__ = ["CaptureRenderer", "camera_tables", "max_image_speed_px_per_s"]


def camera_tables(cameras) -> tuple[np.ndarray, np.ndarray]:
    """Per camera: centre (N, 3) and Q = Rᵀ K⁻¹ (N, 3, 3), the pixel → ray-direction map."""
    centers = np.array([c.center_m for c in cameras])
    q = np.array([c.R.T @ np.linalg.inv(c.K) for c in cameras])
    return centers, q


def max_image_speed_px_per_s(scene: Scene, cameras) -> float:
    """Upper bound on any image point's speed: f_px · v_max / z_min over moving objects."""
    speed = 0.0
    f_px = max(c.K[0, 0] for c in cameras)
    for obj in scene.objects:
        if obj.is_static:
            continue
        if not (math.isfinite(obj.max_speed_m_per_s) and obj.max_speed_m_per_s >= 0):
            raise ConfigError(f"object {obj.name!r} moves but declares no finite speed bound (max_speed_m_per_s = "
                              f"{obj.max_speed_m_per_s!r}); time slicing needs one: give the fastest speed of "
                              "any of its points, m/s")
        if obj.transform_at is not None:
            T = np.asarray(obj.transform_at(0.0))
            v = obj.vertices @ T[:3, :3].T + T[:3, 3]
        else:
            v = obj.vertices_at(0.0)
        z_min = max(0.05, float(np.min(v[:, 2])))
        speed = max(speed, f_px * obj.max_speed_m_per_s / z_min)
    return speed


class CaptureRenderer:
    """Renders the frames of a :class:`simulator.capture.CapturePlan`.

    With static-pixel reuse (``RenderConfig.static_reuse``), each camera's static pixels
    (:mod:`simulator.static_mask`) are rendered once and written into all its frames; the ground truth's are
    rendered once more, independently, at the truth's spp. Only the dynamic pixels are time-sliced. With
    static-light reuse (``RenderConfig.static_light_reuse``) the lighting-only dynamic pixels are rendered in
    two parts that add up: the light nothing moving can hide, once with the static pixels, and the rest,
    time-sliced (:func:`_rendered_once`, :func:`_time_sliced`).
    """

    def __init__(self, scene: Scene, plan, ground_truth: bool = True):
        from simulator.flat_sensor import PixelListRenderer  # noqa: PLC0415 — imports Mitsuba
        from simulator.mitsuba_scene import MitsubaScene  # noqa: PLC0415

        cfg = plan.cfg
        self.plan = plan
        self.scene = scene
        self.backend = MitsubaScene(scene, cfg.render.max_depth, cfg.render.variant, cfg.render.integrator)
        centers, q = camera_tables(plan.rig.cameras)
        w, h = cfg.rig.resolution

        self.renderer_factory = lambda size: PixelListRenderer(self.backend.mi_scene, centers, q, size)
        spp = cfg.render.spp
        self.gt_spp = cfg.render.gt_spp or 4 * spp
        self.exposures = []
        self.timing_of = {}
        for ft in plan.frames:
            key = f"cam{ft.camera:02d}_f{ft.frame:04d}"
            self.timing_of[key] = ft
            self.exposures.append(Exposure(key, ft.camera, ft.trigger_s, ft.row_time_s, ft.exposure_s,
                                           w, h, spp, ft.camera * 100_000 + ft.frame))
        if ground_truth:
            for k, t in enumerate(plan.gt_times_s):
                self.exposures.append(Exposure(f"gt_{k:04d}", plan.rig.reference, t, 0.0,
                                               plan.gt_exposure_s, w, h, self.gt_spp, 10**9 + k))
        speed = self.speed_px_per_s = max_image_speed_px_per_s(scene, plan.rig.cameras)
        self._camera_truth: dict = {}
        self.lattice = choose_lattice(speed, cfg.render.max_motion_px, cfg.timing.shortest_exposure_s, spp)
        self.reuse_note = _reuse_note(scene, cfg.render)
        self.masks: dict[int, np.ndarray] | None = None  #: per camera, once run: True where time-sliced
        self.frames_per_camera = Counter(ft.camera for ft in plan.frames)
        self.has_truth = ground_truth and bool(plan.gt_times_s)
        #: the capture's time span: from the first trigger to the end of the last row's exposure, s
        self.span_s = (min(e.trigger_s for e in self.exposures),
                       max(e.trigger_s + (e.height - 1) * e.row_time_s + e.exposure_s for e in self.exposures))

    def _static_spp(self, camera: int) -> int:
        render = self.plan.cfg.render
        if render.static_spp is not None:
            return render.static_spp
        return max(1, min(self.frames_per_camera[camera] * render.spp, max(render.spp, self.gt_spp)))

    def run(self, seed: int, on_done, progress: bool = True) -> dict:
        """Render everything; return statistics (samples, wall time, lattice, per-camera static fractions)."""
        bar = (lambda it: progress_bar("camarray render", "bin", it)) if progress else (lambda it: it)
        batch = self.plan.cfg.render.batch_pixels
        t0 = time.perf_counter()
        if self.reuse_note is not None:
            samples = render_exposures(self.renderer_factory, self.backend.set_time, self.exposures,
                                       self.lattice, seed, batch, on_done, bar)
            return self._stats(samples, t0, None, None)
        causes = self._dynamic_causes(bar)
        masks = self.masks = {cam: c["dynamic"] for cam, c in causes.items()}
        w, h = self.plan.cfg.rig.resolution
        ref = self.plan.rig.reference
        static: dict[str, np.ndarray] = {}
        once = {cam: _rendered_once(c) for cam, c in causes.items()}  # per camera: (pixels, their sources)
        static_exposures = [Exposure(f"static{cam:02d}", cam, 0.0, 0.0, 0.0, w, h, self._static_spp(cam),
                                     2 * 10**9 + cam, *once[cam])
                            for cam in masks if self.frames_per_camera[cam]]  # not truth-only
        if self.has_truth:
            static_exposures.append(Exposure("static_gt", ref, 0.0, 0.0, 0.0, w, h, self.gt_spp, 3 * 10**9,
                                             *once[ref]))

        def keep(e, values):
            static[e.key] = values

        # at the start of the span the mask was made for (every instant of it gives these pixels alike)
        samples = render_exposures(self.renderer_factory, self.backend.set_time, static_exposures,
                                   _STATIC, seed, batch, keep, static_time_s=self.span_s[0])
        images = {}
        for e in static_exposures:
            images[e.key] = np.zeros((h * w, 3), np.float32)
            images[e.key][e.pixels] = static.pop(e.key)
        sliced = {cam: _time_sliced(c) for cam, c in causes.items()}  # one list per camera, shared
        dynamic_exposures = [dataclasses.replace(e, pixels=sliced[e.camera][0], sources=sliced[e.camera][1])
                             for e in self.exposures]

        def compose(e, values):
            base = images["static_gt" if e.key.startswith("gt") else f"static{e.camera:02d}"]
            image = base.copy()
            if e.sources is None:
                image[e.pixels] = values
            else:  # the time-sliced light adds to the light rendered once (nothing at the visibility pixels)
                image[e.pixels] += values
            on_done(e, image.reshape(h, w, 3))

        samples += render_exposures(self.renderer_factory, self.backend.set_time, dynamic_exposures,
                                    self.lattice, seed, batch, compose, bar)
        n_cameras = len(self.plan.rig.cameras)
        fractions = [round(float(1 - masks[c].mean()), 6) if c in masks else None for c in range(n_cameras)]
        spp = [self._static_spp(c) if c in masks and self.frames_per_camera[c] else None for c in range(n_cameras)]
        stats = self._stats(samples, t0, fractions, spp)
        if self.plan.cfg.render.static_light_reuse:  # the key only where it is on: manifests stay as they were
            stats["static_reuse"]["lighting_only_fraction_per_camera"] = [
                round(float((causes[c]["dynamic"] & ~causes[c]["visibility"]).mean()), 6) if c in causes else None
                for c in range(n_cameras)]
        return stats

    @functools.cached_property
    def truth_tracer(self):
        """The reference camera's depth and ids at any instant (:class:`simulator.ground_truth.GroundTruthTracer`),
        retracing only its dynamic pixels; made at first use, which must follow the masks (during :meth:`run`)."""
        from simulator.ground_truth import GroundTruthTracer  # noqa: PLC0415

        ref = self.plan.rig.reference
        return GroundTruthTracer(self.backend, self.plan.rig.cameras[ref], self.plan.cfg.rig.resolution,
                                 None if self.masks is None else self.masks[ref])

    def camera_truth(self, camera: int):
        """Camera ``camera``'s frame-by-frame ground truth (:class:`simulator.ground_truth.CameraFrameTruth`), in
        row bands over which the fastest image point moves ≤ ``render.truth_band_motion_px``; made at first
        use (during :meth:`run`, after the masks)."""
        if camera not in self._camera_truth:
            from simulator.ground_truth import CameraFrameTruth  # noqa: PLC0415
            from simulator.timing import rendered_row_time_s  # noqa: PLC0415

            cfg = self.plan.cfg
            height = cfg.rig.resolution[1]
            row_motion = self.speed_px_per_s * rendered_row_time_s(cfg.timing, height)
            band = int(cfg.render.truth_band_motion_px // row_motion) if row_motion > 0 else height
            self._camera_truth[camera] = CameraFrameTruth(
                self.backend, self.scene, self.plan.rig.cameras[camera], cfg.rig.resolution, band,
                None if self.masks is None else self.masks[camera])
        return self._camera_truth[camera]

    def _dynamic_masks(self, bar) -> dict[int, np.ndarray]:
        """Per camera that renders anything: (H, W) bool, True where the pixel is time-sliced."""
        return {cam: c["dynamic"] for cam, c in self._dynamic_causes(bar).items()}

    def _dynamic_causes(self, bar) -> dict[int, dict[str, np.ndarray]]:
        """Per camera that renders anything: its ``dynamic`` mask (True where the pixel is time-sliced) and, with
        static-light reuse, why (:func:`simulator.static_mask.dynamic_causes`)."""
        from simulator.static_mask import dynamic_causes, dynamic_mask, swept_spheres  # noqa: PLC0415

        render = self.plan.cfg.render
        spheres = swept_spheres(self.scene, *self.span_s)
        self.backend.set_time(self.span_s[0])
        cameras = sorted({e.camera for e in self.exposures})
        args = (self.plan.cfg.rig.resolution, spheres, render.static_tolerance)
        if render.static_light_reuse:
            return {c: dynamic_causes(self.backend, self.plan.rig.cameras[c], *args) for c in cameras}
        return {c: {"dynamic": dynamic_mask(self.backend, self.plan.rig.cameras[c], *args)} for c in cameras}

    def _stats(self, samples, t0, fractions, static_spp) -> dict:
        return {"samples": samples, "wall_s": time.perf_counter() - t0, "dt_s": self.lattice.dt_s,
                "spp_per_instant": self.lattice.spp_per_instant,
                "static_reuse": {"enabled": self.reuse_note is None, "note": self.reuse_note,
                                 "tolerance_radiance": self.plan.cfg.render.static_tolerance,
                                 "static_fraction_per_camera": fractions, "static_spp_per_camera": static_spp,
                                 "ground_truth_static_spp": self.gt_spp if fractions else None}}


_STATIC = TimeLattice(None, 1)  #: render_exposures' lattice for pixels rendered once


def _rendered_once(causes: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray | None]:
    """A camera's pixels rendered once, and their light-source masks: the static pixels, every source (None);
    with static-light reuse, also the lighting-only ones, with the sources nothing moving can hide there."""
    if "hideable" not in causes:
        return np.flatnonzero(~causes["dynamic"]), None
    pixels = np.flatnonzero(~(causes["dynamic"] & causes["visibility"]))
    hideable = causes["hideable"].ravel()[pixels]
    lighting_only = causes["dynamic"].ravel()[pixels]
    return pixels, np.where(lighting_only, np.uint32(ALL_SOURCES) & ~hideable, np.uint32(ALL_SOURCES))


def _time_sliced(causes: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray | None]:
    """A camera's time-sliced pixels, and their light-source masks: every source (None); with static-light
    reuse, only the hideable ones at the lighting-only pixels, by their shadow rays alone where the BSDF allows
    (:data:`simulator.light_sources.NEE_ONLY_BIT`: the BSDF direction of the part rendered once counts only the
    other emitters), and every source where a moving object can cover the pixel."""
    pixels = np.flatnonzero(causes["dynamic"])
    if "hideable" not in causes:
        return pixels, None
    visible = causes["visibility"].ravel()[pixels]
    return pixels, np.where(visible, np.uint32(ALL_SOURCES), causes["hideable"].ravel()[pixels] | NEE_ONLY_BIT)


def _reuse_note(scene: Scene, render) -> str | None:
    """Why every pixel is time-sliced, or None when static pixels are reused."""
    if not render.static_reuse:
        return "static-pixel reuse turned off (static_reuse = false): every pixel is time-sliced"
    from simulator.static_mask import reuse_blocker  # noqa: PLC0415

    return reuse_blocker(scene, render.integrator if not render.variant.startswith("scalar") else "path")


def _progress_bar(it):
    return progress_bar("camarray render", "bin", it)
