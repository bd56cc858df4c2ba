"""Flat-field calibration: each camera's vignetting (relative illumination), measured on a light box.

A uniform light box filling the view (scene ``flat``: a diffuser on a light panel, as a lab flat-fields a
camera) gives, per camera, the brightness each pixel reports of the same radiance. Averaged over a few
frames (temporal noise), less the black level (the offset registers), smoothed and normalised so that the
centre third averages 1 — where the colour calibration was fitted — it is the camera's **flat field**:
divide a frame's signal above black by it, and a pixel at the image's edge reports what one at its centre
would. It is stored on a coarse grid (:data:`FLAT_GRID`, bilinear between nodes: vignetting is smooth).
"""

from __future__ import annotations

import numpy as np

from pipeline.regions import centre_third

__all__ = ["measure_flat_fields", "flat_field", "expand_flat_field", "flatten", "FLAT_GRID", "FLAT_FRAMES"]

FLAT_GRID = (32, 24)  #: (columns, rows) of the stored flat field
FLAT_FRAMES = 4  #: light-box frames averaged per camera


def measure_flat_fields(box, registers: dict) -> dict[int, np.ndarray]:
    """The flat field of every camera of ``registers`` (camera → :class:`sensors.registers.Registers`: those
    calibrated) through the host ``box`` photographing the light box: :data:`FLAT_FRAMES` captures of those
    cameras with those registers, black from their offsets."""
    for k, r in registers.items():
        box.set_registers(k, r)
    takes = [box.capture_rgb(cameras=list(registers)) for _ in range(FLAT_FRAMES)]
    return {k: flat_field([t[k] for t in takes], np.asarray(r.offset, float)) for k, r in registers.items()}


def flat_field(frames: list[np.ndarray], black: np.ndarray) -> np.ndarray:
    """(rows, columns) of :data:`FLAT_GRID`: the relative illumination from (H, W, 3) frames of the light
    box and the (3,) black level; 1 on average over the centre third."""
    import cv2  # noqa: PLC0415

    signal = (np.mean([np.asarray(f, np.float64) for f in frames], 0) - black).mean(-1)
    h, w = signal.shape
    if (signal[centre_third((w, h))] <= 0).any():
        raise ValueError("the light box reads at or below black in the centre: raise its radiance or the exposure")
    grid = cv2.resize(signal.astype(np.float32), FLAT_GRID, interpolation=cv2.INTER_AREA)
    return grid / expand_flat_field(grid, (w, h))[centre_third((w, h))].mean()


def expand_flat_field(grid: np.ndarray, resolution: tuple[int, int]) -> np.ndarray:
    """(H, W) the flat field at every pixel of a ``(width, height)`` image, bilinear between the grid nodes
    (each node the mean of its block: the image's edges extrapolate its last half block flat)."""
    import cv2  # noqa: PLC0415

    return cv2.resize(np.asarray(grid, np.float32), tuple(resolution), interpolation=cv2.INTER_LINEAR)


def flatten(image: np.ndarray, black: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """The frame as an unvignetted camera would report it: its signal above ``black`` divided by the (H, W)
    ``flat`` field."""
    return (black + (np.asarray(image, np.float32) - black) / flat[..., None]).astype(np.float32)
