"""``camarray refocus DIR``: synthetic aperture pictures from a capture's host-side frames (SIG05 §6).

DIR is a run (``camarray run``: its calibration and its ``naive`` capture) or a capture directory with a
``calibration.json`` (``camarray calibrate DIR``) and a host-side capture (``camarray capture DIR
--registers DIR/calibration.json``). One frame of every calibrated camera, colour-corrected, is warped onto
the focal plane (:mod:`pipeline.aperture.refocus`) and combined. Writes the picture (8-bit PNG), and beside it
``<name>.json`` (the plane, the cameras, the weights) and ``<name>.npy`` (float32 DN, NaN where no camera
sees); with ``--stack``, one picture per depth, ``focal_stack.mp4`` and a contact sheet ``focal_stack.png``.
"""

from __future__ import annotations

import os

import numpy as np

from camarray.apps.common import load_views
from camarray.apps.pictures import contact_sheet, u8, write_mp4, write_png
from common.errors import SensorError
from common.jsonio import write_json
from pipeline.aperture.refocus import FocalPlane, refocus

__all__ = ["refocus_to_files", "stack_depths"]


def stack_depths(near_m: float, far_m: float, count: int) -> np.ndarray:
    """``count`` depths from ``near_m`` to ``far_m`` evenly spaced in 1/Z (even steps of parallax)."""
    if count < 2 or not 0 < near_m < far_m:
        raise SensorError(f"--stack {near_m:g},{far_m:g},{count}: give NEAR,FAR,COUNT with 0 < NEAR < FAR and "
                          "COUNT ≥ 2, e.g. --stack 2,6,9")
    return 1.0 / np.linspace(1.0 / near_m, 1.0 / far_m, count)


def _write(out_png: str, image: np.ndarray, weight: np.ndarray, plane: FocalPlane, how: str, frame: int) -> dict:
    base, _ = os.path.splitext(out_png)
    os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
    write_png(out_png, u8(image))
    np.save(base + ".npy", image)
    record = {"kind": "camarray-refocus", "depth_m": plane.depth_m, "tilt_x_deg": plane.tilt_x_deg,
              "tilt_y_deg": plane.tilt_y_deg, "combine": how, "frame": frame,
              "weight_min": float(weight.min()), "weight_max": float(weight.max()),
              "picture": os.path.basename(out_png), "float_dn": os.path.basename(base + ".npy")}
    write_json(base + ".json", record)
    return record


def refocus_to_files(directory: str, out: str, plane: FocalPlane | None = None, stack: np.ndarray | None = None,
                     how: str = "mean", frame: int = 0, capture: str | None = None) -> list[dict]:
    """One picture focused on ``plane`` at ``out`` (a .png), or a focal stack at ``stack``'s depths into the
    directory ``out``."""
    views, cal, _ = load_views(directory, frame, capture)
    if stack is None:
        image, weight = refocus(views, cal, plane, how)
        return [_write(out, image, weight, plane, how, frame)]
    records, pictures = [], []
    for i, z in enumerate(stack):
        p = FocalPlane(float(z))
        image, weight = refocus(views, cal, p, how)
        records.append(_write(os.path.join(out, f"focus_{i:02d}_{z:.3f}m.png"), image, weight, p, how, frame))
        pictures.append(u8(image))
    write_mp4(os.path.join(out, "focal_stack.mp4"), pictures, fps=4.0)
    write_png(os.path.join(out, "focal_stack.png"),
              contact_sheet(pictures, [f"focused at {z:.2f} m" for z in stack], cols=4, pad=0))
    return records
