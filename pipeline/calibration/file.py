"""A saved calibration (``calibration.json`` from ``camarray calibrate``), ready to apply to later captures.

What a later reconstruction needs per camera: the registers to capture with, the homography to the
reference view, and the colour correction (LUT per channel, then a 3×3 matrix). Cameras whose status is
not ``ok`` are listed in :attr:`Calibration.excluded` and must not be used: those the calibration excluded
(``excluded: …``) and, in the calibration of a block of the rig (a quick look: ``only_cameras`` in the file),
those outside it (:data:`NOT_CALIBRATED`, with no registers, homography or colour).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from common.errors import SensorError

__all__ = ["Calibration", "load_calibration", "CALIBRATION_KIND", "NOT_CALIBRATED"]

CALIBRATION_KIND = "camarray-calibration"
NOT_CALIBRATED = "not calibrated: outside the block"  #: the status of a camera a block's calibration left out


@dataclass(frozen=True)
class Calibration:
    reference: int
    homographies: dict[int, np.ndarray]  #: camera → reference pixels (camarray convention)
    registers: dict[int, dict]  #: per camera, as ``camarray capture --registers`` takes them
    luts: dict[int, np.ndarray]  #: (3, 256) per camera
    ccms: dict[int, np.ndarray]  #: (3, 3) per camera; corrected = lut(values) @ ccm.T
    excluded: dict[int, str]
    positions_m: dict[int, np.ndarray] = field(default_factory=dict)  #: plane + parallax (x, y) offset from the reference, m
    plane_from_reference: np.ndarray | None = None  #: reference pixels → reference-plane units (board squares)
    plane_unit_m: float | None = None  #: one reference-plane unit, m
    object_distance_m: float | None = None  #: the reference plane's distance, m
    flat_fields: dict[int, np.ndarray] = field(default_factory=dict)  #: per camera, :mod:`pipeline.calibration.flatfield`'s grid

    def register_overrides(self, phases_s: dict[int, float] | None = None) -> dict[str, dict]:
        """Registers for the next capture, as ``camarray capture --registers`` takes them: each camera's
        calibrated gains and offsets, plus a trigger phase when ``phases_s`` gives one."""
        return {str(k): {"gain": r["gain"], "offset": r["offset"],
                         **({"phase_s": phases_s[k]} if phases_s is not None else {})}
                for k, r in self.registers.items()}

    def correct_colour(self, camera: int, rgb: np.ndarray) -> np.ndarray:
        """Apply the camera's LUTs then its CCM to 8-bit RGB values (..., 3); float DN out."""
        import cv2  # noqa: PLC0415

        v = np.clip(np.asarray(rgb), 0, 255).astype(np.uint8)
        table = np.ascontiguousarray(np.asarray(self.luts[camera], np.float64).T[None])  # (1, 256, 3)
        after = cv2.LUT(v.reshape(-1, 1, 3), table).reshape(v.shape)  # per-channel table lookup, exact
        return after @ self.ccms[camera].T


def load_calibration(path: str) -> Calibration:
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, ValueError):
        raise SensorError(f"{path} is not a readable calibration; run camarray calibrate") from None
    if data.get("kind") != CALIBRATION_KIND:
        raise SensorError(f"{path} is not a camarray calibration (kind {data.get('kind')!r})")
    cams = {int(k): v for k, v in data["cameras"].items()}
    pp = data.get("summary", {}).get("plane_parallax") or {}
    ok = {k: v for k, v in cams.items() if v["status"] == "ok"}
    return Calibration(
        reference=int(data["reference"]),
        homographies={k: np.array(v["homography"]) for k, v in ok.items()},
        registers={k: v["registers"] for k, v in cams.items() if "registers" in v},
        luts={k: np.array(v["lut"]) for k, v in ok.items()},
        ccms={k: np.array(v["ccm"]) for k, v in ok.items()},
        excluded={k: v["status"] for k, v in cams.items() if v["status"] != "ok"},
        positions_m={k: np.array(v["position_m"]) for k, v in ok.items() if "position_m" in v},
        plane_from_reference=np.array(pp["plane_from_reference_px"]) if "plane_from_reference_px" in pp else None,
        plane_unit_m=pp.get("square_m"), object_distance_m=data.get("object_distance_m"),
        flat_fields={k: np.array(v["flat_field"]) for k, v in ok.items() if "flat_field" in v},
    )
