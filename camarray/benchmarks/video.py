"""``camarray bench video``: one second of 52-camera VGA fan video at 4 spp with ground truth, to disk.

What ``camarray render fan --duration 1`` does — 52 cameras × 30 frames, 1560 ground-truth frames at
1560 fps (4× the camera spp), depth and ids, every EXR written — in a temporary directory that is removed
afterwards. Reports the wall time (target ≤ 4 minutes), the samples traced, the static fractions and the
peak resident memory.
"""

from __future__ import annotations

import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from simulator.capture import render_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig

__all__ = ["run_video_benchmark"]

TARGET_S = 240.0  #: the issue's goal: 1 s of video with ground truth in ≤ 4 minutes


def run_video_benchmark(resolution=(640, 480), cameras: int | None = None, duration_s: float = 1.0) -> dict:
    cfg = CaptureConfig(scene="fan", duration_s=duration_s, rig=RigConfig(resolution=tuple(resolution), cameras=cameras),
                        render=RenderConfig(spp=4))
    out = tempfile.mkdtemp(prefix="camarray-bench-video-")
    try:
        t0 = time.perf_counter()
        manifest = render_capture(cfg, out, progress=False)
        wall = time.perf_counter() - t0
        written = sum(f.stat().st_size for f in Path(out).rglob("*.exr"))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    stats, reuse = manifest["_stats"], manifest["static_reuse"]
    fractions = [f for f in reuse["static_fraction_per_camera"] or [] if f is not None]
    return {
        "scene": "fan", "resolution": f"{resolution[0]}x{resolution[1]}", "duration_s": duration_s,
        "cameras": len({f["camera"] for f in manifest["frames"]}),
        "camera_frames": len(manifest["frames"]), "ground_truth_frames": len(manifest["ground_truth"]),
        "spp": 4, "ground_truth_spp": reuse["ground_truth_static_spp"] or 16,
        "wall_s": round(wall, 1), "render_s": round(stats["wall_s"], 1), "target_s": TARGET_S,
        "samples": stats["samples"], "exr_written_gb": round(written / 1e9, 2),
        "static_fraction_mean": round(float(np.mean(fractions)), 4) if fractions else None,
        "peak_memory_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9, 3),
    }
