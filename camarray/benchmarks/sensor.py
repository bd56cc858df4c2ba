"""``camarray bench sensor``: the sensor model's cost against rendering the same frames.

Renders one frame of each of 8 cameras of the ``stanford-52`` rig (the fan,
640×480, 4 spp, rolling shutter with time slicing), then runs the full sensor
model (``ov8610``: noise on, raw stream — the 8-bit Bayer mosaic, no MPEG-2) on
the same frames, repeated to time it, in the same process. Reports frames/s of
each and the ratio sensor time / render time (target ≤ 0.2).
"""

from __future__ import annotations

import time

import numpy as np

import scenes
from sensors.camera import draw_sensor
from sensors.model import expose
from sensors.presets import DEFAULT_SENSOR, sensor_preset
from simulator.capture import check_capture_fits, plan_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig

__all__ = ["run_sensor_benchmark"]

CAMERAS = 8
SPP = 4
REPEATS = 5


def run_sensor_benchmark(resolution=(640, 480)) -> dict:
    from simulator.render import CaptureRenderer  # noqa: PLC0415 — imports Mitsuba

    cfg = CaptureConfig(scene="fan", rig=RigConfig(resolution=tuple(resolution), cameras=CAMERAS),
                        render=RenderConfig(spp=SPP))
    check_capture_fits(cfg)
    plan = plan_capture(cfg)
    plan.frames = [f for f in plan.frames if f.frame == 0]
    warm = CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan, ground_truth=False)
    warm.exposures = warm.exposures[:1]
    warm.run(1, lambda e, img: None, progress=False)  # compile kernels outside the timing
    images = {}
    renderer = CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan, ground_truth=False)
    stats = renderer.run(0, lambda e, img: images.__setitem__(e.camera, img), progress=False)
    render_s = stats["wall_s"] / len(images)

    preset = sensor_preset(DEFAULT_SENSOR)
    seqs = np.random.SeedSequence(0).spawn(len(plan.rig.cameras))
    cams = {k: draw_sensor(preset, plan.rig.cameras[k].K, tuple(resolution), np.random.default_rng(seqs[k]))
            for k in images}
    rng = np.random.default_rng(1)
    for k, img in images.items():  # warm caches (per-camera pixel weights)
        expose(cams[k], img, cams[k].factory_registers, rng)
    t0 = time.perf_counter()
    for _ in range(REPEATS):
        for k, img in images.items():
            expose(cams[k], img, cams[k].factory_registers, rng)
    sensor_s = (time.perf_counter() - t0) / (REPEATS * len(images))
    return {
        "resolution": f"{resolution[0]}x{resolution[1]}", "frames": len(images), "spp": SPP,
        "render_frames_per_s": round(1 / render_s, 2), "sensor_frames_per_s": round(1 / sensor_s, 1),
        "sensor_ms_per_frame": round(sensor_s * 1e3, 2), "render_ms_per_frame": round(render_s * 1e3, 1),
        "ratio_sensor_to_render": round(sensor_s / render_s, 4), "target_ratio": 0.2,
    }
