"""The HCI 4D light-field benchmark's layout (Honauer, Johannsen, Kondermann and Goldluecke, ACCV 2016), for a
grid rig with a centre camera: ``input_Cam000.png …`` (row by row from the top left, each view rectified to
the centre view's image plane with the object plane at zero disparity — the plane + parallax warp), the
centre view's ``gt_disp_lowres.pfm`` and ``gt_depth_lowres.pfm``, and ``parameters.cfg``.

The benchmark's disparity, in pixels per camera step (its toolkit's ``depth2disp``):
``disparity = baseline · f / Z − baseline · f / focus_distance``, f the focal length in pixels, Z the z-depth.
A point of disparity d moves by −d pixels (along x) per camera step to the right, and by −d (along y) per
camera step down: nearer than the focus plane, d > 0.
"""

from __future__ import annotations

import configparser
import os

import numpy as np

from camarray.apps.pictures import write_png
from camarray.export.source import ExportSource
from common.errors import ConfigError
from common.pfm import write_pfm
from pipeline.aperture.refocus import warp_views
from pipeline.geometric import median_neighbour_distance

__all__ = ["write_hci", "grid_layout", "disparity_px"]

GRID_TOLERANCE = 0.25  #: cameras within this share of the spacing of a grid line sit on it
BASELINE_TOLERANCE = 0.05  #: the grid's steps (x and y) agree to this share: one baseline


def grid_layout(centres: dict[int, np.ndarray], reference: int) -> tuple[int, int, dict[int, int], float]:
    """The grid of cameras at ``centres`` (world, m; x right, y down): (rows, cols, each camera's HCI index
    row · cols + col from the top left, the baseline in m); a :class:`ConfigError` when the cameras are not a
    full grid with odd rows and columns, one spacing, and ``reference`` at its centre."""
    keys = sorted(centres)
    xy = np.array([centres[k][:2] for k in keys])
    spacing = median_neighbour_distance(xy)

    def lines(values: np.ndarray) -> np.ndarray:
        order = np.sort(values)
        starts = np.r_[True, np.diff(order) > GRID_TOLERANCE * spacing]
        return np.array([g.mean() for g in np.split(order, np.nonzero(starts)[0][1:])])

    cols, rows = lines(xy[:, 0]), lines(xy[:, 1])
    place = {k: (int(np.argmin(np.abs(rows - y))), int(np.argmin(np.abs(cols - x)))) for k, (x, y) in zip(keys, xy, strict=True)}
    steps = np.r_[np.diff(cols), np.diff(rows)]
    ok = (len(keys) > 1 and len(rows) * len(cols) == len(keys) and len(set(place.values())) == len(keys)
          and len(rows) % 2 == 1 and len(cols) % 2 == 1 and place[reference] == (len(rows) // 2, len(cols) // 2)
          and np.all(np.abs(steps - steps.mean()) <= BASELINE_TOLERANCE * steps.mean()))
    if not ok:
        raise ConfigError(f"the HCI light-field layout needs a full grid of cameras with odd rows and columns, one "
                          f"spacing and the reference at its centre; these {len(keys)} cameras make "
                          f"{len(rows)}x{len(cols)} lines; export a grid rig (--rig grid --grid 3x3, 5x5, …) or "
                          "use --format colmap or nerfstudio")
    return len(rows), len(cols), {k: r * len(cols) + c for k, (r, c) in place.items()}, float(steps.mean())


def disparity_px(depth_m: np.ndarray, baseline_m: float, focal_px: float, focus_m: float) -> np.ndarray:
    """The benchmark's disparity of z-depth ``depth_m``, px per camera step (NaN where the depth is not
    finite)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d = baseline_m * focal_px / np.asarray(depth_m, np.float64) - baseline_m * focal_px / focus_m
    return np.where(np.isfinite(depth_m) & (np.asarray(depth_m) > 0), d, np.nan).astype(np.float32)


def write_hci(src: ExportSource, out: str, depth: tuple[np.ndarray, float] | None) -> list[str]:
    """The HCI layout of ``src`` in ``out``, ``depth`` the centre view's ground truth (:meth:`ExportSource
    .reference_depth_m`); the files written, relative to ``out``."""
    if depth is None:
        raise ConfigError(f"{src.directory} has no ground truth: the HCI layout's gt_disp/gt_depth cannot be "
                          "written; export a capture rendered with its truth (camarray render, camarray run's naive)")
    rows, cols, index, baseline = grid_layout({k: c.center_m for k, c in src.cameras.items()}, src.reference)
    w, h = src.resolution
    views, valid = warp_views({k: src.images[k].astype(np.float32) for k in src.cameras}, src.homographies, (w, h))
    files = []
    for i, k in enumerate(sorted(src.cameras)):
        name = f"input_Cam{index[k]:03d}.png"
        write_png(os.path.join(out, name), np.clip(np.round(np.nan_to_num(views[i])), 0, 255).astype(np.uint8))
        files.append(name)
    z, _ = depth
    f = float(src.cameras[src.reference].K[0, 0])
    disparity = disparity_px(z, baseline, f, src.object_distance_m)
    write_pfm(os.path.join(out, "gt_disp_lowres.pfm"), disparity)
    write_pfm(os.path.join(out, "gt_depth_lowres.pfm"), np.where(np.isfinite(z), z, np.nan).astype(np.float32))
    finite = disparity[np.isfinite(disparity)]
    pitch_mm = src.pixel_pitch_m * 1e3
    cfg = configparser.ConfigParser()
    cfg["intrinsics"] = {"focal_length_mm": repr(f * pitch_mm), "image_resolution_x_px": str(w),
                         "image_resolution_y_px": str(h), "sensor_size_mm": repr(max(w, h) * pitch_mm),
                         "fstop": "0"}
    ref = src.cameras[src.reference]
    cfg["extrinsics"] = {"num_cams_x": str(cols), "num_cams_y": str(rows), "baseline_mm": repr(baseline * 1e3),
                         "focus_distance_m": repr(src.object_distance_m),
                         **{f"center_cam_{a}_m": repr(float(v)) for a, v in zip("xyz", ref.center_m, strict=True)}}
    cfg["meta"] = {"disp_min": repr(float(finite.min())) if finite.size else "nan",
                   "disp_max": repr(float(finite.max())) if finite.size else "nan", "depth_map_scale": "1.0",
                   "camarray_world": src.world, "camarray_views": "rectified to the centre view: "
                   + ("calibrated homographies" if not src.truth else "true homographies"),
                   "camarray_ground_truth": "truth: the centre view's z-depth and its disparity"}
    with open(os.path.join(out, "parameters.cfg"), "w") as fh:
        cfg.write(fh)
    return [*files, "gt_disp_lowres.pfm", "gt_depth_lowres.pfm", "parameters.cfg"]
