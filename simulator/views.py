"""Ground truth at cameras that are not in the rig: what a virtual camera at any position would have seen at
any instant (the truth that SIG05 §5.2's interpolated views are scored against).

Each view is one global-shutter exposure of ``exposure_s`` centred on its instant, rendered exactly as the
capture's ground-truth frames are (:mod:`simulator.timeslice`, the same back end), with its z-depth and object
ids traced at the instant (:mod:`simulator.ground_truth`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.base import Scene
from simulator.config import RenderConfig
from simulator.render import camera_tables, max_image_speed_px_per_s
from simulator.timeslice import Exposure, choose_lattice, render_exposures

__all__ = ["TruthView", "render_views"]


@dataclass(frozen=True)
class TruthView:
    """One rendered view: ``rgb`` (H, W, 3) mean radiance over the exposure, ``depth_m`` (H, W) z-depth (inf:
    nothing hit) and ``ids`` (H, W) object ids at ``time_s``, the exposure's middle."""

    rgb: np.ndarray
    depth_m: np.ndarray
    ids: np.ndarray
    time_s: float


def render_views(scene: Scene, cameras: list, times_s: list[float], resolution: tuple[int, int],
                 exposure_s: float, render: RenderConfig, seed: int, progress=lambda it: it) -> list[TruthView]:
    """Render camera ``cameras[i]`` (:class:`simulator.rig.Camera`, any pose) at ``times_s[i]`` [s]: a global
    shutter open for ``exposure_s`` centred on that instant, at ``render.gt_spp`` (default 4 × spp) samples
    per pixel; in the order given."""
    from simulator.flat_sensor import PixelListRenderer  # noqa: PLC0415 — imports Mitsuba
    from simulator.ground_truth import trace_depth_and_ids  # noqa: PLC0415
    from simulator.mitsuba_scene import MitsubaScene  # noqa: PLC0415

    if len(cameras) != len(times_s):
        raise ValueError(f"{len(cameras)} cameras for {len(times_s)} instants: give one instant per camera")
    backend = MitsubaScene(scene, render.max_depth, render.variant, render.integrator)
    centers, q = camera_tables(cameras)
    w, h = resolution
    spp = render.gt_spp or 4 * render.spp
    exposures = [Exposure(f"view_{i:04d}", i, t - exposure_s / 2, 0.0, exposure_s, w, h, spp, 4 * 10**9 + i)
                 for i, t in enumerate(times_s)]
    lattice = choose_lattice(max_image_speed_px_per_s(scene, cameras), render.max_motion_px, exposure_s, spp)
    images: dict[int, np.ndarray] = {}

    def keep(e, values):
        images[e.camera] = values

    render_exposures(lambda size: PixelListRenderer(backend.mi_scene, centers, q, size), backend.set_time,
                     exposures, lattice, seed, render.batch_pixels, keep, progress)
    views = []
    for i, (camera, t) in enumerate(zip(cameras, times_s, strict=True)):
        depth, ids = trace_depth_and_ids(backend, camera, resolution, t)
        views.append(TruthView(images[i], depth, ids, float(t)))
    return views
