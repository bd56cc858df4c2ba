"""``camarray refocus DIR``: synthetic aperture pictures from a capture's host-side frames (SIG05 §6).

DIR is a run (``camarray run``: its calibration and its ``naive`` capture) or a capture directory with a
``calibration.json`` (``camarray calibrate DIR``) and a host-side capture (``camarray capture DIR
--registers DIR/calibration.json``). One frame of every calibrated camera, colour-corrected, is warped onto
the focal plane (:mod:`pipeline.aperture.refocus`) and combined. Writes the picture (8-bit PNG), and beside it
``<name>.json`` (the plane, the cameras, the weights) and ``<name>.npy`` (float32 DN, NaN where no camera
sees); with ``--stack``, one picture per depth, ``focal_stack.mp4`` and a contact sheet ``focal_stack.png``.
"""

from __future__ import annotations

import json
import os

import numpy as np

from camarray.apps.common import (
    host_capture_dir,
    ideal_colour_map,
    load_views,
    markdown_table,
    provenance,
)
from camarray.apps.pictures import contact_sheet, u8, write_mp4, write_png
from common.errors import SensorError
from common.jsonio import write_json
from pipeline.aperture.refocus import FocalPlane, refocus

__all__ = ["refocus_to_files", "stack_depths", "scored_focal_stack"]


def stack_depths(near_m: float, far_m: float, count: int) -> np.ndarray:
    """``count`` depths from ``near_m`` to ``far_m`` evenly spaced in 1/Z (even steps of parallax)."""
    if count < 2 or not 0 < near_m < far_m:
        raise SensorError(f"--stack {near_m:g},{far_m:g},{count}: give NEAR,FAR,COUNT with 0 < NEAR < FAR and "
                          "COUNT ≥ 2, e.g. --stack 2,6,9")
    return 1.0 / np.linspace(1.0 / near_m, 1.0 / far_m, count)


def _write(out_png: str, image: np.ndarray, weight: np.ndarray, plane: FocalPlane, how: str, frame: int,
           host_dir: str) -> dict:
    base, _ = os.path.splitext(out_png)
    os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
    write_png(out_png, u8(image))
    np.save(base + ".npy", image)
    record = {"kind": "camarray-refocus", "depth_m": plane.depth_m, "tilt_x_deg": plane.tilt_x_deg,
              "tilt_y_deg": plane.tilt_y_deg, "combine": how, "frame": frame,
              "weight_min": float(weight.min()), "weight_max": float(weight.max()),
              "picture": os.path.basename(out_png), "float_dn": os.path.basename(base + ".npy")}
    record["provenance"] = provenance(os.path.dirname(host_dir), os.path.dirname(os.path.abspath(out_png)),
                                      [record["picture"], record["float_dn"]], command="camarray refocus",
                                      host_capture=host_dir)
    write_json(base + ".json", record)
    return record


def refocus_to_files(directory: str, out: str, plane: FocalPlane | None = None, stack: np.ndarray | None = None,
                     how: str = "mean", frame: int = 0, capture: str | None = None) -> list[dict]:
    """One picture focused on ``plane`` at ``out`` (a .png), or a focal stack at ``stack``'s depths into the
    directory ``out``."""
    views, cal, host = load_views(directory, frame, capture)
    if stack is None:
        image, weight = refocus(views, cal, plane, how)
        return [_write(out, image, weight, plane, how, frame, host.directory)]
    records, pictures = [], []
    for i, z in enumerate(stack):
        p = FocalPlane(float(z))
        image, weight = refocus(views, cal, p, how)
        records.append(_write(os.path.join(out, f"focus_{i:02d}_{z:.3f}m.png"), image, weight, p, how, frame,
                              host.directory))
        pictures.append(u8(image))
    write_mp4(os.path.join(out, "focal_stack.mp4"), pictures, fps=4.0)
    write_png(os.path.join(out, "focal_stack.png"),
              contact_sheet(pictures, [f"focused at {z:.2f} m" for z in stack], cols=4, pad=0,
                            caption=f"A focal stack: {len(stack)} depths from {min(stack):.2f} to {max(stack):.2f} m, "
                                    f"even in 1/Z; each picture the {how} of the {len(views)} cameras' views of frame "
                                    f"{frame}, warped to that plane (synthetic aperture, SIG05 §6)."))
    return records


def scored_focal_stack(directory: str, out: str, depths, frame: int = 0) -> dict:
    """A focal stack of ``directory`` (a calibrated capture with ground truth) at ``depths`` m into ``out``
    (:func:`refocus_to_files`), scored against the reference camera's truth
    (:func:`evaluation.aperture.score_focal_stack`): ``scores.json`` (with its provenance, written last) and
    ``scores.md``."""
    from evaluation.aperture import score_focal_stack  # noqa: PLC0415 — the evaluation side, after the pipeline's
    from pipeline.calibration.file import load_calibration  # noqa: PLC0415
    from pipeline.streams import load_host_capture  # noqa: PLC0415

    records = refocus_to_files(directory, out, None, np.asarray(depths, float), "mean", frame)
    cal = load_calibration(os.path.join(directory, "calibration.json"))
    host = load_host_capture(host_capture_dir(directory, None))
    with open(os.path.join(directory, "calibration.json")) as f:
        colour_map = ideal_colour_map(directory, cal, json.load(f))
    pictures = {r["depth_m"]: np.load(os.path.join(out, r["float_dn"])) for r in records}
    instant = host.frame(cal.reference, frame).mid_exposure_s(host.resolution[1] / 2)
    scores = {"kind": "camarray-focal-stack-scores", "frame": frame,
              **score_focal_stack(os.path.dirname(host.directory), instant, colour_map, pictures)}
    def db(v) -> str:
        return "—" if v is None else f"{v:.2f}"

    rows = [[name, f"{m['in_focus_fraction']:.3f}", db(m["psnr_in_focus_db"]), db(m["psnr_same_pixels_elsewhere_db"])]
            for name, m in scores["methods"].items()]
    with open(os.path.join(out, "scores.md"), "w") as f:
        f.write("\n".join(["# Focal stack against the truth", "",
                            f"In focus: no camera sees the truth's point more than {scores['in_focus_px']:g} px from "
                            "the reference camera once focused there. *Elsewhere*: the same pixels in the stack's "
                            "other pictures (the mean of their PSNRs); a sharp slice beats it. —: no pixel in focus there.", "",
                            *markdown_table(["focus", "in focus (share)", "PSNR in focus dB",
                                             "same pixels elsewhere dB"], rows)]) + "\n")
    files = ["scores.md", "focal_stack.png", *(r["picture"] for r in records)]
    scores["provenance"] = provenance(os.path.dirname(host.directory), out, files, command="focal stack", frame=frame,
                                      depths_m=[r["depth_m"] for r in records])
    write_json(os.path.join(out, "scores.json"), scores)  # last: a stack without it is unfinished
    return scores
