"""nerfstudio's ``transforms.json`` (https://docs.nerf.studio/quickstart/data_conventions.html): per frame its
``file_path``, its camera-to-world ``transform_matrix`` in nerfstudio's (OpenGL's) camera axes — x right, y up,
looking down −z — and, since every camera of an array has its own lens, its own ``fl_x`` ``fl_y`` ``cx`` ``cy``
``k1`` ``k2`` ``p1`` ``p2`` (pixels, pixel (0, 0)'s centre at (0.5, 0.5)), ``w``, ``h``; the reference view's
ground-truth depth (16-bit PNG, mm: nerfstudio's default ``depth_unit_scale_factor`` of 1e-3) as its
``depth_file_path``; and ``time`` in [0, 1] over the frames exported (D-NeRF's convention).

**Our extension** (nerfstudio has no rolling shutter): each frame's ``camarray`` entry gives the trigger
``trigger_s``, the row time ``row_time_s`` and the exposure ``exposure_s`` (s from the capture's start): row r
is exposed over [trigger_s + r·row_time_s, trigger_s + r·row_time_s + exposure_s).
"""

from __future__ import annotations

import os

import numpy as np

from camarray.export.source import ExportSource
from common.jsonio import write_json

__all__ = ["write_nerfstudio", "OPENCV_TO_OPENGL", "DEPTH_UNIT_M"]

OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])  #: camera axes: OpenCV (y down, z forward) → OpenGL
DEPTH_UNIT_M = 1e-3  #: one step of the 16-bit depth PNG, m (nerfstudio's default depth_unit_scale_factor)


def camera_to_world_opengl(R: np.ndarray, center_m: np.ndarray) -> np.ndarray:
    """nerfstudio's 4×4 ``transform_matrix`` of a camera with world → camera rotation ``R`` (OpenCV axes)."""
    c2w = np.eye(4)
    c2w[:3, :3], c2w[:3, 3] = R.T, center_m
    return c2w @ OPENCV_TO_OPENGL


def write_nerfstudio(src: ExportSource, out: str, image_name, depth_name: str | None) -> list[str]:
    """``transforms.json`` of ``src`` in ``out`` (images named by ``image_name(k)``; ``depth_name``: the
    reference view's depth PNG, written by the caller, or None); the files written, relative to ``out``."""
    w, h = src.resolution
    triggers = {k: f.trigger_s for k, f in src.timing.items()}
    lo, hi = min(triggers.values()), max(triggers.values())
    frames = []
    for k, c in sorted(src.cameras.items()):
        f = src.timing[k]
        frame = {"file_path": image_name(k), "transform_matrix": camera_to_world_opengl(c.R, c.center_m).tolist(),
                 "fl_x": c.K[0, 0], "fl_y": c.K[1, 1], "cx": c.K[0, 2], "cy": c.K[1, 2], "w": w, "h": h,
                 "k1": c.k1, "k2": 0.0, "p1": 0.0, "p2": 0.0,
                 "time": (f.trigger_s - lo) / (hi - lo) if hi > lo else 0.0,
                 "camarray": {"camera": k, "trigger_s": f.trigger_s, "row_time_s": f.row_time_s,
                              "exposure_s": f.exposure_s}}
        if k == src.reference and depth_name:
            frame["depth_file_path"] = depth_name
        frames.append(frame)
    write_json(os.path.join(out, "transforms.json"), {
        "camera_model": "OPENCV", "frames": frames,
        "camarray": {"world": src.world, "reference": src.reference, "depth_unit_m": DEPTH_UNIT_M,
                     "depth": "truth: the reference view's z-depth" if depth_name else None,
                     "rolling_shutter": "row r of a frame is exposed over [trigger_s + r·row_time_s, "
                                        "trigger_s + r·row_time_s + exposure_s), s"}})
    return ["transforms.json"]
