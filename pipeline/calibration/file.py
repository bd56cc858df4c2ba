"""A saved calibration (``calibration.json`` from ``camarray calibrate``), ready to apply to later captures.

What a later reconstruction needs per camera: the registers to capture with, the homography to the
reference view, and the colour correction (LUT per channel, then a 3×3 matrix). Cameras whose status is
not ``ok`` are listed in :attr:`Calibration.excluded` and must not be used: those the calibration excluded
(``excluded: …``) and, in the calibration of a block of the rig (a quick look: ``only_cameras`` in the file),
those outside it (:data:`NOT_CALIBRATED`, with no registers, homography or colour).

**Flat fields, one switch.** :meth:`Calibration.correct` is how every pipeline that compares or averages
cameras (high-speed video, refocusing, seeing through foliage, the hybrid aperture, view interpolation, depth)
turns a camera's frame into calibrated DN: its colour correction, then its flat field divided out
(:mod:`pipeline.calibration.flatfield`: the vignetting, up to 40 % at the corners through the Sunex lens), so
that every camera reports the centre's brightness everywhere. On by default; ``camarray --no-flat-fields …``
(or ``CAMARRAY_FLAT_FIELDS=0`` in the environment, which a dataset's worker processes inherit) leaves the
vignetting in, to measure what the flat fields change. Every application's ``scores.json`` records which
(``provenance.flat_fields``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from common.errors import SensorError
from pipeline.calibration.flatfield import expand_flat_field, flatten

__all__ = ["Calibration", "load_calibration", "CALIBRATION_KIND", "NOT_CALIBRATED", "FLAT_FIELDS_ENV",
           "flat_fields_on"]

FLAT_FIELDS_ENV = "CAMARRAY_FLAT_FIELDS"  #: "0" leaves every camera's vignetting in (the module docstring)


def flat_fields_on() -> bool:
    """Whether calibrations are loaded to divide out their flat fields (the switch, module docstring)."""
    value = os.environ.get(FLAT_FIELDS_ENV, "1").strip().lower()
    if value not in ("0", "1", "off", "on", "false", "true"):
        raise SensorError(f"{FLAT_FIELDS_ENV}={value!r}: use 1 (divide out the flat fields, the default) or 0")
    return value in ("1", "on", "true")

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
    apply_flat_fields: bool = False  #: :meth:`correct` divides the flat fields out (load_calibration: the switch)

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

    def black_dn(self, camera: int) -> np.ndarray:
        """(3,) the colour-corrected DN of no light: the camera's offset registers (DN ≈ offset + gain·signal,
        :mod:`pipeline.calibration.radiometric`) through its colour correction."""
        offset = np.asarray(self.registers[camera]["offset"], float)
        return np.asarray(self.correct_colour(camera, offset[None, None]), float)[0, 0]

    def correct(self, camera: int, rgb: np.ndarray) -> np.ndarray:
        """A camera's 8-bit frame (H, W, 3) in calibrated float32 DN: colour-corrected, and with
        :attr:`apply_flat_fields` its flat field divided out of the signal above black."""
        image = self.correct_colour(camera, rgb).astype(np.float32)
        if not self.apply_flat_fields:
            return image
        h, w = image.shape[:2]
        return flatten(image, self.black_dn(camera), expand_flat_field(self.flat_fields[camera], (w, h)))


def load_calibration(path: str, flat_fields: bool | None = None) -> Calibration:
    """The calibration in ``path``, set to divide out its flat fields when ``flat_fields`` (default: the
    switch, :func:`flat_fields_on`); one made before flat fields is refused then."""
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
    apply = flat_fields_on() if flat_fields is None else flat_fields
    missing = [k for k, v in ok.items() if "flat_field" not in v]
    if apply and missing:
        raise SensorError(f"{path} has no flat field for camera {missing[0]} (made before flat fields); run camarray "
                          "calibrate again, or leave the vignetting in with camarray --no-flat-fields")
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
        apply_flat_fields=apply,
    )
