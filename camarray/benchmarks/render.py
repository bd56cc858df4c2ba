"""``camarray bench render``: the simulator's rendering against plain Mitsuba.

Two measurements of the fan through the 52-camera ``stanford-52`` rig at 640×480 and 4 spp, both without
ground truth or file output, and plain ``mi.render`` in the same process:

* **per sample** — the time-sliced renderer alone (static-pixel reuse off), one frame period (33.3 ms):
  rolling shutter, motion blur by time slicing. Against it, plain ``mi.render`` of the **same number of
  samples** of the same scene held static (t = 0) through Mitsuba's own ``perspective`` sensor at the same
  resolution and spp. Ratio of the throughputs, target ≥ 0.8.
* **effective** — what a user gets: ``frames`` frames per camera (default 6) with static-pixel reuse on,
  camera pixel-frames delivered per second, against plain ``mi.render`` rendering every frame of every
  camera at the same spp (the plain throughput measured above, per pixel-frame). Target ≥ 3.
* **effective, static-light reuse** — the same with ``static_light_reuse`` on (issue 28, item 2): at the
  dynamic pixels no moving object can cover, only the hideable emitters' light is time-sliced. Its ratio to
  plain Mitsuba, and its speed-up over static-pixel reuse alone.

Also the process's peak resident memory (target < 4 GB), per camera the fraction of pixels rendered as
static, and why the reference camera's dynamic pixels are dynamic (:func:`simulator.static_mask.dynamic_causes`):
a moving object can cover them (*visibility*), or only hide some light from their static hits (*lighting
only*, with how many emitters it can hide there) — what static-light reuse saves.
"""

from __future__ import annotations

import math
import resource
import time

import numpy as np

import scenes
from simulator.capture import check_capture_fits, plan_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig
from simulator.constants import FRAME_RATE_HZ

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


def _renderer(cfg: CaptureConfig, frames: int):
    from simulator.render import CaptureRenderer  # noqa: PLC0415 — imports Mitsuba

    check_capture_fits(cfg)
    plan = plan_capture(cfg)
    plan.frames = [f for f in plan.frames if f.frame < frames]
    return CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan, ground_truth=False)


def _fan_config(resolution, cameras, frames: int, reuse: bool, light_reuse: bool = False) -> CaptureConfig:
    return CaptureConfig(scene="fan", duration_s=frames / FRAME_RATE_HZ,
                         rig=RigConfig(resolution=tuple(resolution), cameras=cameras),
                         render=RenderConfig(spp=SPP, static_reuse=reuse, static_light_reuse=light_reuse))


def _effective(resolution, cameras, frames: int, plain_pixel_frames_per_s: float, light_reuse: bool):
    """The reused render of ``frames`` frames per camera: (its figures, the renderer)."""
    reused = _renderer(_fan_config(resolution, cameras, frames, reuse=True, light_reuse=light_reuse), frames)
    delivered = len(reused.exposures) * resolution[0] * resolution[1]
    stats = reused.run(reused.plan.cfg.seed, lambda e, img: None, progress=False)
    fractions = stats["static_reuse"]["static_fraction_per_camera"]
    return {
        "frames_per_camera": frames, "camera_frames": len(reused.exposures),
        "wall_s": round(stats["wall_s"], 3), "samples": stats["samples"],
        "pixel_frames_per_s": round(delivered / stats["wall_s"]),
        "plain_mitsuba_pixel_frames_per_s": round(plain_pixel_frames_per_s),
        "ratio": round(delivered / stats["wall_s"] / plain_pixel_frames_per_s, 3), "target_ratio": 3.0,
        "static_fraction_mean": round(float(np.mean(fractions)), 4),
        "static_fraction_min": round(float(np.min(fractions)), 4),
    }, reused


def run_render_benchmark(resolution=(640, 480), cameras: int | None = None, frames: int = 6) -> dict:
    """Run the benchmark; return its figures as a dict."""
    sliced = _renderer(_fan_config(resolution, cameras, 1, reuse=False), 1)
    # warm-up: the same render once, untimed, so that compiling the kernels of every call size is not timed
    # (as plain Mitsuba's first call is not); the timed renderer then only records its frozen calls again
    warm = _renderer(_fan_config(resolution, cameras, 1, reuse=False), 1)
    warm.run(1, lambda e, img: None, progress=False)
    stats = sliced.run(sliced.plan.cfg.seed, lambda e, img: None, progress=False)
    ours = stats["samples"] / stats["wall_s"]
    plain_s, plain_samples = _plain_mitsuba(sliced.backend, sliced.plan.rig.cameras[sliced.plan.rig.reference],
                                            resolution, stats["samples"])
    plain = plain_samples / plain_s
    n_sliced, n_cameras, variant = len(sliced.exposures), len(sliced.plan.rig.cameras), sliced.backend.variant
    del sliced, warm

    effective, reused = _effective(resolution, cameras, frames, plain / SPP, light_reuse=False)
    causes = _dynamic_causes(reused)
    del reused
    light, _ = _effective(resolution, cameras, frames, plain / SPP, light_reuse=True)
    light["ratio_to_static_pixel_reuse_alone"] = round(effective["wall_s"] / light["wall_s"], 3)
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
    return {
        "scene": "fan", "cameras": n_cameras,
        "resolution": f"{resolution[0]}x{resolution[1]}", "spp": SPP, "variant": variant,
        "per_sample": {
            "camera_frames": n_sliced, "time_bin_s": stats["dt_s"],
            "wall_s": round(stats["wall_s"], 3), "samples": stats["samples"],
            "samples_per_s": round(ours), "plain_mitsuba_samples_per_s": round(plain),
            "ratio": round(ours / plain, 3), "target_ratio": 0.8,
        },
        "effective": effective,
        "effective_static_light_reuse": light,
        "dynamic_causes_reference_camera": causes,
        "peak_memory_gb": round(peak_gb, 3), "target_peak_memory_gb": 4.0,
    }


def _dynamic_causes(renderer) -> dict:
    """The reference camera's dynamic pixels by cause, at the capture's start (the masks' instant)."""
    from simulator.static_mask import dynamic_causes, swept_spheres  # noqa: PLC0415 — imports Mitsuba

    ref = renderer.plan.rig.reference
    renderer.backend.set_time(renderer.span_s[0])
    causes = dynamic_causes(renderer.backend, renderer.plan.rig.cameras[ref], renderer.plan.cfg.rig.resolution,
                            swept_spheres(renderer.scene, *renderer.span_s), renderer.plan.cfg.render.static_tolerance)
    dynamic = causes["dynamic"]
    lighting = dynamic & ~causes["visibility"]
    counts = np.bincount(causes["hideable_sources"][lighting], minlength=len(renderer.scene.lights) + 2)
    return {"dynamic_fraction": round(float(dynamic.mean()), 4),
            "visibility_fraction": round(float((dynamic & causes["visibility"]).mean()), 4),
            "lighting_only_fraction": round(float(lighting.mean()), 4),
            "lighting_only_share_of_dynamic": round(float(lighting.sum() / max(1, dynamic.sum())), 4),
            "emitters": len(renderer.scene.lights) + (1 if max(renderer.scene.ambient) > 0 else 0),
            "hideable_emitters_mean_lighting_only": round(float(causes["hideable_sources"][lighting].mean()), 3)
            if lighting.any() else None,
            "lighting_only_pixels_by_hideable_emitters": counts.tolist()}
