"""``camarray depth DIR --out OUT [--method NAME=DIR …]`` (and ``camarray evaluate RUN --depth NAME=DIR``): the
reference view's depth from a calibrated capture or run — the plane-sweep baseline
(:mod:`pipeline.depth.planesweep`, host data only) and any user's maps — scored against the ground truth with
the HCI benchmark's metrics (:mod:`evaluation.depth`).

A user's method is a directory holding **one** of ``depth_m.npy`` (H, W) z-depth in metres, or
``disparity.pfm`` (H, W) disparity in the scores' convention (px per camera step, zero on the object plane;
``OUT/planesweep/`` holds the baseline's in both forms, as an example). Writes ``scores.json``, ``scores.md``
and ``depth.png`` (per method: truth | estimate | error, each with its colour bar).
"""

from __future__ import annotations

import os

import numpy as np

from camarray.apps.common import load_views, logger, markdown_table, provenance
from common.errors import ConfigError, SensorError
from common.jsonio import write_json
from common.pfm import read_pfm, write_pfm
from common.progress import progress_bar
from evaluation.depth import BADPIX_PX, disparity_px, regions, score_depth
from evaluation.truth import reference_depth
from pipeline.depth.planesweep import DEFAULT_SWEEP, SweepConfig, plane_sweep
from pipeline.geometric import median_neighbour_distance

__all__ = ["run_depth", "read_depth_method", "camera_step_m", "BASELINE"]

BASELINE = "planesweep"
_log = logger("depth")


def camera_step_m(positions_m: dict[int, np.ndarray]) -> float:
    """The array's camera step: the median distance from each camera to its nearest neighbour, m."""
    return median_neighbour_distance(np.array([np.asarray(p, float) for p in positions_m.values()]))


def read_depth_method(directory: str, resolution: tuple[int, int], label: str,
                      to_disparity) -> np.ndarray:
    """A user's method's disparity map (H, W) from ``directory`` (module docstring); a :class:`ConfigError`
    naming the problem for a directory without exactly one map, or one of the wrong shape."""
    names = [n for n in ("depth_m.npy", "disparity.pfm") if os.path.exists(os.path.join(directory, n))]
    if len(names) != 1:
        raise ConfigError(f"{label}: {directory} must hold one of depth_m.npy (z-depth, m) or disparity.pfm "
                          f"(px per camera step); it holds {' and '.join(names) or 'neither'}")
    path = os.path.join(directory, names[0])
    try:
        data = np.load(path) if names[0].endswith(".npy") else read_pfm(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{label}: {path} cannot be read ({exc})") from None
    w, h = resolution
    if np.shape(data) != (h, w):
        raise ConfigError(f"{label}: {path} is {'x'.join(map(str, np.shape(data)))}, the reference view is "
                          f"{h}x{w} (rows x columns); give one value per pixel")
    return to_disparity(data) if names[0].endswith(".npy") else np.asarray(data, np.float64)


def run_depth(directory: str, out: str, methods: dict[str, str] | None = None, frame: int = 0,
              sweep: SweepConfig = DEFAULT_SWEEP, progress: bool = True) -> dict:
    """Depth of ``directory``'s reference view at ``frame``: the baseline and ``methods`` ({name: dir}),
    scored; the scores written to ``out`` and returned."""
    methods = methods or {}
    if BASELINE in methods:
        raise ConfigError(f"--method {BASELINE}=… is the baseline's name; call yours something else")
    views, cal, host = load_views(directory, frame)
    if not cal.positions_m:
        raise SensorError(f"{directory}'s calibration has no plane + parallax positions; run camarray calibrate "
                          f"{directory} --new")
    w, h = host.resolution
    b, f, z0 = camera_step_m(cal.positions_m), host.focal_length_px, float(cal.object_distance_m)

    def to_disparity(depth_m):
        return disparity_px(depth_m, b, f, z0)

    user = {name: read_depth_method(d, (w, h), f"--method {name}={d}", to_disparity) for name, d in methods.items()}
    ref = host.frame(cal.reference, frame)
    truth = reference_depth(os.path.dirname(host.directory), ref.mid_exposure_s(h / 2))
    if truth is None:
        raise ConfigError(f"{directory} was rendered without ground truth: nothing to score depth against; use a "
                          "capture made by camarray render (or a run's naive capture)")
    _log(f"plane sweep: {sweep.planes} depths from {sweep.near * z0:g} to {sweep.far * z0:g} m over "
         f"{len(views)} cameras")
    depth, _ = plane_sweep(views, cal, sweep, progress=lambda it: progress_bar("camarray depth", "plane", it,
                                                                              enabled=progress))
    os.makedirs(os.path.join(out, BASELINE), exist_ok=True)
    np.save(os.path.join(out, BASELINE, "depth_m.npy"), depth)
    estimates = {BASELINE: to_disparity(depth), **user}
    write_pfm(os.path.join(out, BASELINE, "disparity.pfm"), estimates[BASELINE].astype(np.float32))
    true_d = to_disparity(truth[0])
    luma = views[cal.reference] @ np.array([0.299, 0.587, 0.114])
    masks = regions(true_d, luma)
    scores = {"kind": "camarray-depth-scores", "source": os.path.abspath(directory), "frame": frame,
              "ground_truth_time_s": truth[1], "camera_step_m": b, "focal_length_px": f, "object_distance_m": z0,
              "disparity": "b·f/Z − b·f/Z0, px per camera step (b: the camera step, f: the lens's nominal "
                           "focal length, Z0: the object plane)",
              "sweep": {"near_m": sweep.near * z0, "far_m": sweep.far * z0, "planes": sweep.planes,
                        "window_px": sweep.window},
              "methods": {name: score_depth(d, true_d, masks) for name, d in estimates.items()},
              "user_methods": {name: os.path.abspath(d) for name, d in methods.items()}}
    _write_table(out, scores)
    _write_picture(out, true_d, estimates)
    files = ["scores.md", "depth.png", f"{BASELINE}/depth_m.npy", f"{BASELINE}/disparity.pfm"]
    scores["provenance"] = provenance(os.path.dirname(host.directory), out, files, command="camarray depth",
                                      frame=frame, methods=sorted(estimates))
    write_json(os.path.join(out, "scores.json"), scores)  # last: a depth run without it is unfinished
    return scores


def _write_table(out: str, scores: dict) -> None:
    header = ["method", "region", "pixels", *(f"BadPix({t:g}) %" for t in BADPIX_PX), "MSE×100", "unknown %"]
    rows = [[name + (" †" if name in scores["user_methods"] else ""), region, str(r["pixels"]),
             *(f"{r[f'badpix_{t:g}']:.1f}" for t in BADPIX_PX), f"{r['mse_x100']:.3f}", f"{r['unknown_percent']:.1f}"]
            for name, m in scores["methods"].items() for region, r in m.items()]
    lines = [f"Depth of the reference view, scored as the HCI 4D light-field benchmark does: disparity "
             f"{scores['disparity']}; camera step {scores['camera_step_m'] * 1e3:.1f} mm, f "
             f"{scores['focal_length_px']:.1f} px, Z0 {scores['object_distance_m']:g} m.", "",
             *markdown_table(header, rows)]
    if scores["user_methods"]:
        lines += ["", "† your method"]
    with open(os.path.join(out, "scores.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def _write_picture(out: str, true_d: np.ndarray, estimates: dict[str, np.ndarray]) -> None:
    """``depth.png``: per method a row of truth | estimate | |error|, each with its colour bar."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    finite = true_d[np.isfinite(true_d)]
    lo, hi = (float(np.percentile(finite, 1)), float(np.percentile(finite, 99))) if finite.size else (-1.0, 1.0)
    fig, axes = plt.subplots(len(estimates), 3, figsize=(12, 3.2 * len(estimates)), squeeze=False)
    for row, (name, d) in zip(axes, estimates.items(), strict=True):
        panels = [(true_d, "truth", "viridis", (lo, hi)), (d, name, "viridis", (lo, hi)),
                  (np.abs(d - true_d), f"|{name} − truth|", "magma", (0.0, 0.5))]
        for ax, (image, title, cmap, (vmin, vmax)) in zip(row, panels, strict=True):
            shown = np.ma.masked_invalid(image)
            cm = plt.get_cmap(cmap).copy()
            cm.set_bad("#7f7f7f")  # unknown pixels: grey, said in the title
            im = ax.imshow(shown, cmap=cm, vmin=vmin, vmax=vmax)
            ax.set_title(f"{title} (grey: unknown)" if np.isnan(image).any() else title, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04).set_label("disparity, px per camera step", fontsize=8)
    fig.suptitle("reference view's disparity: b·f/Z − b·f/Z0 (zero on the object plane)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "depth.png"), dpi=90)
    plt.close(fig)
