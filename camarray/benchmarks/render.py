"""``camarray bench render``: the simulator's rendering against plain Mitsuba.

Renders the fan through the 52-camera ``stanford-52`` rig at 640×480 for one
frame period (33.3 ms) at 4 spp — rolling shutter, motion blur by time slicing,
no ground truth, no file output — then, in the same process, a plain
``mi.render`` of the **same number of samples** of the same scene held static
(t = 0) through Mitsuba's own ``perspective`` sensor at the same resolution.
Reports wall time, samples/s, the ratio of the two throughputs (target ≥ 0.8)
and the process's peak resident memory (target < 4 GB).
"""

from __future__ import annotations

import math
import resource
import time

import numpy as np

import scenes
from simulator.capture import check_capture_fits, plan_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig

__all__ = ["run_render_benchmark"]

SPP = 4  #: samples per pixel the issue's benchmark prescribes


def _plain_mitsuba(backend, camera, resolution, samples: int) -> tuple[float, int]:
    """Wall time of plain ``mi.render`` calls (perspective sensor) totalling ≥ ``samples``."""
    mi = backend.mi
    w, h = resolution
    fov = math.degrees(2 * math.atan(w / 2 / camera.K[0, 0]))
    sensor = mi.load_dict({
        "type": "perspective", "fov": fov, "fov_axis": "x",
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[0, 0, 1], up=[0, -1, 0]),
        "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}},
    })
    backend.set_time(0.0)
    np.asarray(mi.render(backend.mi_scene, sensor=sensor, spp=SPP, seed=10**6))  # compile once
    calls = max(1, round(samples / (w * h * SPP)))
    t0 = time.perf_counter()
    for k in range(calls):
        np.asarray(mi.render(backend.mi_scene, sensor=sensor, spp=SPP, seed=k))
    return time.perf_counter() - t0, calls * w * h * SPP


def run_render_benchmark(resolution=(640, 480), cameras: int | None = None) -> dict:
    """Run the benchmark; return its figures as a dict."""
    from simulator.render import CaptureRenderer  # noqa: PLC0415 — imports Mitsuba

    cfg = CaptureConfig(scene="fan", rig=RigConfig(resolution=tuple(resolution), cameras=cameras),
                        render=RenderConfig(spp=SPP))
    check_capture_fits(cfg)
    plan = plan_capture(cfg)
    plan.frames = [f for f in plan.frames if f.frame == 0]  # one frame period: one frame per camera
    renderer = CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan, ground_truth=False)
    # warm-up: compile the kernels on a short piece so that compilation is not timed
    warm = CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan, ground_truth=False)
    warm.exposures = warm.exposures[:2]
    warm.run(1, lambda e, img: None, progress=False)
    stats = renderer.run(cfg.seed, lambda e, img: None, progress=False)
    ours = stats["samples"] / stats["wall_s"]
    plain_s, plain_samples = _plain_mitsuba(renderer.backend, plan.rig.cameras[plan.rig.reference],
                                            resolution, stats["samples"])
    plain = plain_samples / plain_s
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
    return {
        "scene": "fan", "cameras": len(plan.rig.cameras), "resolution": f"{resolution[0]}x{resolution[1]}",
        "spp": SPP, "camera_frames": len(plan.frames), "time_bin_s": stats["dt_s"],
        "wall_s": round(stats["wall_s"], 3), "samples": stats["samples"],
        "samples_per_s": round(ours), "plain_mitsuba_samples_per_s": round(plain),
        "ratio": round(ours / plain, 3), "target_ratio": 0.8,
        "peak_memory_gb": round(peak_gb, 3), "target_peak_memory_gb": 4.0,
        "variant": renderer.backend.variant,
    }
