"""Render a planned capture: the rig's camera frames and the reference ground truth.

Joins the pieces: the Mitsuba scene (:mod:`simulator.mitsuba_scene`), the pixel-list
sensor (:mod:`simulator.flat_sensor`) and the time-sliced integration of every
row's exposure (:mod:`simulator.timeslice`). Ground-truth frames are simply more
exposures — the reference camera with a global shutter — rendered in the same
passes as the camera frames.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from scenes.base import Scene
from simulator.timeslice import Exposure, choose_lattice, render_exposures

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
        if obj.is_static or obj.max_speed_m_per_s <= 0:
            continue
        if obj.transform_at is not None:
            T = np.asarray(obj.transform_at(0.0))
            v = obj.vertices @ T[:3, :3].T + T[:3, 3]
        else:
            v = obj.vertices_at(0.0)
        z_min = max(0.05, float(np.min(v[:, 2])))
        speed = max(speed, f_px * obj.max_speed_m_per_s / z_min)
    return speed


class CaptureRenderer:
    """Renders the frames of a :class:`simulator.capture.CapturePlan`."""

    def __init__(self, scene: Scene, plan, ground_truth: bool = True):
        from simulator.flat_sensor import PixelListRenderer  # noqa: PLC0415 — imports Mitsuba
        from simulator.mitsuba_scene import MitsubaScene  # noqa: PLC0415

        cfg = plan.cfg
        self.plan = plan
        self.backend = MitsubaScene(scene, cfg.render.max_depth, cfg.render.variant, cfg.render.integrator)
        centers, q = camera_tables(plan.rig.cameras)
        w, h = cfg.rig.resolution

        self.renderer_factory = lambda size: PixelListRenderer(self.backend.mi_scene, centers, q, size)
        spp = cfg.render.spp
        gt_spp = cfg.render.gt_spp or 4 * spp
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
                                               plan.gt_exposure_s, w, h, gt_spp, 10**9 + k))
        speed = max_image_speed_px_per_s(scene, plan.rig.cameras)
        self.lattice = choose_lattice(speed, cfg.render.max_motion_px, cfg.timing.exposure_s, spp)

    def run(self, seed: int, on_done, progress: bool = True) -> dict:
        """Render everything; return statistics (samples, wall time, lattice)."""
        bar = _progress_bar if progress else (lambda it: it)
        t0 = time.perf_counter()
        samples = render_exposures(self.renderer_factory, self.backend.set_time, self.exposures,
                                   self.lattice, seed, self.plan.cfg.render.batch_pixels, on_done, bar)
        wall = time.perf_counter() - t0
        return {"samples": samples, "wall_s": wall, "dt_s": self.lattice.dt_s,
                "spp_per_instant": self.lattice.spp_per_instant}


def _progress_bar(it):
    from tqdm import tqdm  # noqa: PLC0415

    return tqdm(it, desc="camarray render", unit="bin", file=sys.stderr, leave=False,
                mininterval=0.5, disable=None)
