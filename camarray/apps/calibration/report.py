"""Pictures of a calibration: every camera's ColorChecker before/after colour matching, per-camera errors."""

from __future__ import annotations

import os

import numpy as np

from camarray.apps.pictures import contact_sheet, write_png
from pipeline.calibration.file import NOT_CALIBRATED

__all__ = ["write_report"]


def _thumb(rgb8: np.ndarray, width: int = 160) -> np.ndarray:
    import cv2  # noqa: PLC0415

    h, w = rgb8.shape[:2]
    return cv2.resize(rgb8, (width, round(h * width / w)), interpolation=cv2.INTER_AREA)


def write_report(directory: str, result: dict, scores: dict, host, cal, config) -> None:
    """``calibration_colour.png`` (rows of cameras: factory registers | after step 1 | after step 2)
    and ``calibration_errors.png`` (per camera: homography error vs truth, ΔE00 before/after): the cameras
    calibrated (``host``'s)."""
    factory = {k: host.registers(k) for k in host.captured}
    before = host.capture_rgb()
    for k, r in config.registers.items():
        host.set_registers(k, r)
    step1 = host.capture_rgb()
    for k, r in factory.items():
        host.set_registers(k, r)
    tiles, labels = [], []
    for k in host.captured:
        img = step1[k].reshape(-1, 3).astype(float)
        corrected = cal.apply(k, img).reshape(step1[k].shape)
        step2 = np.clip(np.round(corrected), 0, 255).astype(np.uint8)
        tiles += [_thumb(before[k]), _thumb(step1[k]), _thumb(step2)]
        status = result["cameras"][str(k)]["status"]
        labels += [f"cam {k} factory", "step 1 registers", "step 2 LUT+CCM" + ("" if status == "ok" else " EXCL")]
    write_png(os.path.join(directory, "calibration_colour.png"), contact_sheet(tiles, labels, cols=6))
    _plot(directory, result, scores)


def _plot(directory: str, result: dict, scores: dict) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    c = result["cameras"]
    cams = sorted((k for k in c if c[k]["status"] != NOT_CALIBRATED), key=int)
    x = np.arange(len(cams))
    fig, (a, b) = plt.subplots(2, 1, figsize=(12, 6), sharex=True)
    truth = scores["cameras"]
    a.bar(x - 0.2, [truth.get(k, {}).get("true_homography_error_rms_px", np.nan) for k in cams], 0.4,
          label="homography vs truth, RMS (centre third)")
    a.bar(x + 0.2, [c[k].get("reprojection_rms_px", np.nan) for k in cams], 0.4, label="reprojection RMS vs corners")
    a.axhline(0.1, color="k", lw=0.8, ls="--", label="target 0.1 px")
    a.set_ylabel("px")
    a.legend(fontsize=8)
    for name, off in (("before", -0.27), ("after_step1", 0.0), ("after_step2", 0.27)):
        b.bar(x + off, [c[k].get(f"delta_e00_{name}_mean", np.nan) for k in cams], 0.27, label=f"ΔE00 mean, {name}")
    b.axhline(1.0, color="k", lw=0.8, ls="--", label="target mean 1.0")
    b.set_ylabel("ΔE00 vs mean camera")
    b.set_xlabel("camera")
    b.set_xticks(x, cams, fontsize=6)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(directory, "calibration_errors.png"), dpi=110)
    plt.close(fig)
