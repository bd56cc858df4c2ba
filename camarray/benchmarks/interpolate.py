"""``camarray bench interpolate``: the multibaseline spatiotemporal flow's run time per virtual view (SIG05
§5.2) at 320×240, on real host frames.

A small ``camarray interpolate ball`` run (the 96-camera ``sig05-wide`` rig calibrated, a 3×3 block of it
captured with synchronous and tiled triggers) is made from nothing in a temporary directory; then every
scored view is interpolated again, each method timed on its own, and one flow call is profiled (the five
functions of :mod:`pipeline.viewinterp.stflow` it spends most time in, with their share).
"""

from __future__ import annotations

import cProfile
import pstats
import tempfile
import time

import numpy as np

__all__ = ["run_interpolate_benchmark"]

BLOCK = (3, 3)
VIEWS = 4


def run_interpolate_benchmark(resolution: tuple[int, int]) -> dict:
    from camarray.apps.viewinterp.run import load_host_views, run_interpolation  # noqa: PLC0415
    from simulator.config import CaptureConfig, RigConfig, TimingConfig  # noqa: PLC0415

    base = CaptureConfig(scene="ball", duration_s=0.1, rig=RigConfig(preset="sig05-wide", resolution=resolution),
                         timing=TimingConfig(trigger="synchronous"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        scores = run_interpolation("ball", tmp, base, BLOCK, VIEWS, video_frames=0, progress=False)
        whole = time.perf_counter() - t0
        tiled_images, tiled = load_host_views(tmp, "tiled")
        sync_images, sync = load_host_views(tmp, "synchronous")
        views = [tuple(v["view"]) for v in scores["per_view"]]
        times: dict[str, list[float]] = {"flow": [], "blend": [], "cross-dissolve": []}
        for v in views:
            for method, (images, host) in (("flow", (tiled_images, tiled)), ("blend", (tiled_images, tiled)),
                                           ("cross-dissolve", (sync_images, sync))):
                t = time.perf_counter()
                host.interpolate(images, v, method)
                times[method].append(time.perf_counter() - t)
        profiler = cProfile.Profile()
        profiler.enable()
        tiled.interpolate(tiled_images, views[0], "flow")
        profiler.disable()
    stats = pstats.Stats(profiler)
    total = max(stats.total_tt, 1e-12)
    own = sorted(((tt, f"{fn[2]} ({fn[0].rsplit('/', 1)[-1]}:{fn[1]})") for fn, (_, _, tt, _, _) in stats.stats.items()),
                 reverse=True)[:5]
    return {"resolution": list(resolution), "cameras_captured": BLOCK[0] * BLOCK[1], "views": len(views),
            "seconds_per_view": {m: {"mean": float(np.mean(t)), "min": float(np.min(t)), "max": float(np.max(t))}
                                 for m, t in times.items()},
            "profile_one_flow_view": {name: round(tt / total, 3) for tt, name in own},
            "flow_endpoint_error_subject_px": scores["methods"]["flow"]["endpoint_error_subject_px"],
            "run_from_nothing_s": whole, "run_stages_s": scores["timings_s"]}
