"""When each camera, frame and row sees the scene (CVPR04 §3.2, §4).

* n cameras at s frames/s give a high-speed rate h = n·s; the camera at position
  k of the firing order triggers at k/h (+ its phase offset + jitter), and its
  frame f at f/s + that.
* Electronic rolling shutter: row r of a frame is exposed over
  [trigger + r·row_time, trigger + r·row_time + exposure]. A global shutter is
  the same with row_time = 0.

Firing orders live in :mod:`simulator.layouts`. Each frame records both the trigger the host
*commanded* (``commanded_s``: frame/s + slot/h + its phase register) and the one that happened
(``trigger_s``: commanded + jitter); only the commanded one reaches the host side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simulator.config import TimingConfig
from simulator.constants import NATIVE_RESOLUTION
from simulator.layouts import FIRING_ORDERS, firing_order

__all__ = [
    "FIRING_ORDERS",
    "firing_order",
    "high_speed_rate_hz",
    "FrameTiming",
    "frame_timings",
    "row_interval_s",
    "rendered_row_time_s",
]


def high_speed_rate_hz(n_cameras: int, fps: float) -> float:
    """h = n·s, the interleaved frame rate (CVPR04 §3.2: 52 × 30 = 1560 fps)."""
    return n_cameras * fps


def rendered_row_time_s(cfg: TimingConfig, height: int) -> float:
    """Row time at a rendered height (rows binned so the readout span is kept); 0 for global shutter."""
    if cfg.shutter == "global":
        return 0.0
    return cfg.row_time_s * NATIVE_RESOLUTION[1] / height


@dataclass(frozen=True)
class FrameTiming:
    """One camera frame's timing, seconds from the capture's start."""

    camera: int
    frame: int
    slot: int  # position in the firing order
    trigger_s: float  # true trigger: commanded + jitter (simulator side only)
    row_time_s: float
    exposure_s: float
    commanded_s: float  # what the host scheduled: frame/s + slot/h + phase register

    def row_start_s(self, rows: np.ndarray | int) -> np.ndarray:
        return self.trigger_s + np.asarray(rows, float) * self.row_time_s


def row_interval_s(t: FrameTiming, row: int) -> tuple[float, float]:
    """Exposure interval [start, end) of one row."""
    start = t.trigger_s + row * t.row_time_s
    return start, start + t.exposure_s


def frame_timings(
    cfg: TimingConfig,
    order: list[int],
    height: int,
    duration_s: float,
    rng: np.random.Generator,
) -> list[FrameTiming]:
    """All frames scheduled in [0, duration_s) (frame/s + slot/h), sorted by trigger time.

    Jitter is uniform in ±``trigger_jitter_s`` per trigger, clipped so no trigger
    precedes t = 0. ``phase_offsets_s`` (per camera index, may be empty) shift
    each camera's triggers; a negative offset fires earlier.
    """
    n = len(order)
    h = high_speed_rate_hz(n, cfg.fps)
    phases = np.zeros(n)
    if cfg.phase_offsets_s:
        if len(cfg.phase_offsets_s) != n:
            raise ValueError(f"phase_offsets_s has {len(cfg.phase_offsets_s)} entries for {n} cameras")
        phases = np.asarray(cfg.phase_offsets_s, float)
    lead = max(0.0, -float(phases.min()))  # shift so the earliest trigger is not before 0
    rt = rendered_row_time_s(cfg, height)
    n_frames = int(np.ceil(duration_s * cfg.fps)) + 1
    out = []
    for slot, cam in enumerate(order):
        for f in range(n_frames):
            scheduled = f / cfg.fps + slot / h  # which frames exist does not depend on the phase registers
            nominal = lead + scheduled + phases[cam]
            jitter = rng.uniform(-cfg.trigger_jitter_s, cfg.trigger_jitter_s) if cfg.trigger_jitter_s else 0.0
            trigger = max(0.0, nominal + jitter)
            if scheduled < duration_s:
                out.append(FrameTiming(cam, f, slot, trigger, rt, cfg.exposure_s, nominal))
    out.sort(key=lambda t: (t.trigger_s, t.camera))
    return out
