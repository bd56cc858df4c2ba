"""``camarray demo``: ``camarray run fan`` on a reduced default (320×240, two frame periods), as pictures.

Calibrates the default 52-camera array, captures the fan with even and with retimed triggers, reconstructs
naive / retimed / retimed + sliced 1560 fps video and scores it against ground truth. Writes to
``results/demo/`` (by default): ``scores.md`` and ``scores.json``, ``comparison.png`` and ``comparison.mp4``
(ground truth | naive | retimed | retimed + sliced), ``scores_per_frame.png`` (PSNR and IoU per frame), and

* ``contact_sheet.png`` — every camera's frame in firing order (the naive
  1560 fps interleave), then ground truth, its depth and its object ids;
* ``sensors_sheet.png`` — the same frames as the uncalibrated OV8610-class
  cameras stream them (sensor model, MPEG-2 at the paper's 4 Mb/s scaled to the frame size, decoded by the host):
  each camera its own colour, brightness, noise and vignetting;
* ``demo.mp4`` — ground truth | naive interleave of the renders | naive
  interleave of the camera streams, one high-speed frame per video frame;
* ``summary.json`` — what was rendered, with the seed and the render statistics.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sys

import numpy as np

from camarray.apps.highspeed.run import read_run_record, run_highspeed
from camarray.apps.pictures import (
    colour_bar,
    contact_sheet,
    false_colour,
    to_srgb8,
    write_mp4,
    write_png,
)
from camarray.apps.presets import app_preset
from common.jsonio import write_json
from evaluation.truth import camera_radiance, load_ground_truth
from pipeline.streams import load_host_capture, read_streamed_frames
from sensors.presets import DEFAULT_SENSOR

__all__ = ["run_demo"]


def _thumbnail(rgb8: np.ndarray, width: int = 200) -> np.ndarray:
    """Downscale (area filter) so that the committed contact sheet stays small."""
    import cv2  # noqa: PLC0415

    h, w = rgb8.shape[:2]
    if w <= width:
        return rgb8
    return cv2.resize(rgb8, (width, round(h * width / w)), interpolation=cv2.INTER_AREA)


def run_demo(out: str, run_dir: str, resolution: tuple[int, int], spp: int, seed: int) -> dict:
    """Run the demo chain and write its pictures; return the summary."""
    demo = app_preset("demo").capture
    cfg = dataclasses.replace(demo, seed=seed, rig=dataclasses.replace(demo.rig, resolution=tuple(resolution)),
                              render=dataclasses.replace(demo.render, spp=spp))
    print(f"camarray demo: camarray run fan through {cfg.rig.preset} at {resolution[0]}x{resolution[1]}, "
          f"{spp} spp, two frame periods", file=sys.stderr)
    scores = run_highspeed(cfg.scene, run_dir, cfg, DEFAULT_SENSOR, seed)
    os.makedirs(out, exist_ok=True)
    for name in ("scores.md", "scores.json", "comparison.png", "comparison.mp4", "scores_per_frame.png"):
        shutil.copy(os.path.join(run_dir, name), os.path.join(out, name))
    capture_dir = os.path.join(run_dir, "naive")
    sensor_dir = os.path.join(run_dir, read_run_record(run_dir)["captures"]["naive"])
    host_capture = load_host_capture(sensor_dir)
    sensed = host_capture.manifest
    streamed = [(e, rgb) for e, rgb in read_streamed_frames(host_capture) if e["frame"] == 0]
    first = [e for e, _ in streamed]  # frame 0 of every camera, in firing order

    cams = [to_srgb8(camera_radiance(capture_dir, e["camera"], 0)) for e in first]
    thumbs = [_thumbnail(c) for c in cams]
    labels = [f"k={e['slot']} cam {e['camera']}" for e in first]
    gt = load_ground_truth(capture_dir)
    gt_rgb = [to_srgb8(g) for g in gt.rgb[: len(first)]]
    z, ids = gt.depth_m[0], gt.ids[0]
    finite = z[np.isfinite(z)]
    near, far = float(finite.min()), float(finite.max())
    top = max(1, int(ids.max()))
    extra = [gt_rgb[0], false_colour(z, near, far), false_colour(ids.astype(float), 0, top)]
    sheet = contact_sheet(thumbs + [_thumbnail(x) for x in extra],
                          labels + ["ground truth t=0", "depth t=0 (scale below)", "object id t=0"], cols=8,
                          caption=f"Frame 0 of each of the {len(first)} cameras as rendered, in firing order k (its "
                                  "trigger slot), then the reference view's ground truth at t = 0.")
    names = sorted((int(k), v) for k, v in (gt.manifest.get("object_ids") or {}).items())
    bar = colour_bar(sheet.shape[1], near, far, "depth t=0, m (the reference view's ground truth)",
                     swatches=tuple((tuple(int(c) for c in false_colour(np.array([[float(k)]]), 0, top)[0, 0]), v)
                                    for k, v in names))
    write_png(os.path.join(out, "contact_sheet.png"), np.concatenate([sheet, bar], 0))
    write_png(os.path.join(out, "sensors_sheet.png"),
              contact_sheet([_thumbnail(rgb) for _, rgb in streamed], labels, cols=8,
                            caption=f"Frame 0 of each of the {len(streamed)} cameras as the sensors delivered it "
                                    "(Bayer, response, noise, vignetting; uncalibrated), in firing order k."))

    n = min(len(cams), len(gt_rgb), len(streamed))
    video = [np.concatenate([gt_rgb[k], cams[k], streamed[k][1]], axis=1) for k in range(n)]
    write_mp4(os.path.join(out, "demo.mp4"), video, fps=15)

    summary = {
        "scene": "fan", "rig": cfg.rig.preset, "cameras": len(first),
        "resolution": list(resolution), "spp": spp, "seed": seed,
        "high_speed_hz": gt.manifest["high_speed_hz"], "camera_frames": len(first),
        "ground_truth_frames": len(gt_rgb), "time_lattice_s": gt.manifest["time_lattice_s"],
        "sensor": DEFAULT_SENSOR, "stream": "mpeg2", "bitrate_bps": sensed["bitrate_bps"],
        "compression_ratio": round(sensed["compression_ratio"], 2),
        "mpeg2_psnr_db_mean": round(sensed["mpeg2_psnr_db_mean"], 2),
        "scores": {m: {k: round(v, 3) for k, v in d.items() if isinstance(v, float)}
                   for m, d in scores["methods"].items()},
        "files": ["contact_sheet.png", "sensors_sheet.png", "demo.mp4", "scores.md", "scores.json",
                  "comparison.png", "comparison.mp4", "scores_per_frame.png"], "run": run_dir,
    }
    write_json(os.path.join(out, "summary.json"), summary)
    with open(os.path.join(out, "scores.md")) as f:
        print(f.read(), end="")
    print(f"camarray demo: wrote {', '.join(summary['files'])} to {out}/", file=sys.stderr)
    return summary
