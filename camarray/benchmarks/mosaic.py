"""``camarray bench mosaic``: the 96-camera HDR mosaic of the vista on this machine, from nothing (SIG05 §4.1).

The vista is static, so the capture costs one render per camera (checked: the manifest's frames), as do the
light box, the lens chart and the registration wall; the rest is host work — the light-box and lens calibration,
registration on the wall (SIFT, matching, bundle adjustment), metering three ways, compositing (five mosaics: three meterings, two ablations) —
and, for scoring only, the truth through the virtual wide camera; the comparison with OpenCV's stitching is
left out (``camarray mosaic`` runs it). Everything is timed in one run, into a temporary directory.
"""

from __future__ import annotations

import os
import tempfile

from common.errors import ConfigError
from common.jsonio import read_json
from simulator.config import CaptureConfig, RenderConfig, RigConfig

__all__ = ["run_mosaic_benchmark"]


def run_mosaic_benchmark(resolution=(640, 480), cameras: int | None = None) -> dict:
    from camarray.apps.mosaic.run import run_mosaic  # noqa: PLC0415

    cfg = CaptureConfig(scene="vista", rig=RigConfig(preset="sig05-mosaic", object_distance_m=120.0,
                                                     resolution=tuple(resolution), cameras=cameras),
                        render=RenderConfig(spp=4))
    with tempfile.TemporaryDirectory(prefix="camarray-bench-mosaic-") as out:
        scores = run_mosaic(out, cfg, progress=False, compare=False)  # the pipeline alone: no peers
        manifest = read_json(os.path.join(out, "capture", "manifest.json"), ConfigError, "no capture manifest")
    frames = len(manifest["frames"])
    n = cfg.rig.camera_count
    s = scores["seconds"]
    return {"cameras": n, "resolution": list(resolution), "spp": cfg.render.spp, "renders_per_camera": frames / n,
            "mosaic_size": scores["mosaic_size"], "seconds": s,
            "render_s_per_camera": s["render_s"] / n,
            "pipeline_s": s["calibration_s"] + s["metering_s"] + s["registration_s"] + s["compositing_s"],
            "median_abs_error_stops_metered": scores["methods"]["metered"]["log2_error_median_abs_stops"]}
