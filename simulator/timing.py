"""When each camera, frame and row sees the scene (CVPR04 §3.2, §4).

* n cameras at s frames/s give a high-speed rate h = n·s; the camera at position
  k of the firing order triggers at k/h (+ its phase offset + its board's skew +
  jitter), and its frame f at f/s + that.
* Trigger error (CVPR04 §3.1: frequency-locked, "accurate to within 200ns across
  the entire array"): each board has a fixed skew, drawn once per capture, and
  each trigger a much smaller jitter; any two boards differ by at most
  ``TimingConfig.board_skew_max_s`` (:class:`simulator.config.TimingConfig`).
* Electronic rolling shutter: row r of a frame is exposed over
  [trigger + r·row_time, trigger + r·row_time + exposure]. A global shutter is
  the same with row_time = 0.

Firing orders live in :mod:`simulator.layouts`. Each frame records both the trigger the host
*commanded* (``commanded_s``: frame/s + slot/h + its phase register) and the one that happened
(``trigger_s``: commanded + board skew + jitter); only the commanded one reaches the host side.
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
    "board_skews_s",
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
    trigger_s: float  # true trigger: commanded + board skew + jitter (simulator side only)
    row_time_s: float
    exposure_s: float
    commanded_s: float  # what the host scheduled: frame/s + slot/h + phase register
    board_skew_s: float = 0.0  # this camera board's fixed skew (simulator side only)

    def row_start_s(self, rows: np.ndarray | int) -> np.ndarray:
        return self.trigger_s + np.asarray(rows, float) * self.row_time_s


def row_interval_s(t: FrameTiming, row: int) -> tuple[float, float]:
    """Exposure interval [start, end) of one row."""
    start = t.trigger_s + row * t.row_time_s
    return start, start + t.exposure_s


def board_skews_s(cfg: TimingConfig, n_cameras: int, rng: np.random.Generator) -> np.ndarray:
    """Each board's fixed trigger skew, per camera index: uniform in ±``cfg.board_skew_half_width_s``
    (``board_skew_max_s``/2 less the jitter, so skew + jitter of any two boards differ by at most
    ``board_skew_max_s``). Nothing is drawn when that width is 0."""
    a = cfg.board_skew_half_width_s
    return rng.uniform(-a, a, n_cameras) if a > 0 else np.zeros(n_cameras)


def frame_timings(
    cfg: TimingConfig,
    order: list[int],
    height: int,
    duration_s: float,
    rng: np.random.Generator,
    skews_s: np.ndarray | None = None,
) -> list[FrameTiming]:
    """All frames scheduled in [0, duration_s) (frame/s + slot/h), sorted by trigger time.

    A trigger fires at its commanded instant + its board's fixed skew (``skews_s`` per camera index;
    ``None``: drawn first from ``rng`` by :func:`board_skews_s`) + a jitter uniform in ±``trigger_jitter_s``
    drawn per trigger, clipped so no trigger precedes t = 0 (the clip only moves an early trigger towards
    its commanded instant, so the skew bound still holds). ``phase_offsets_s`` (per camera index, may be
    empty) shift each camera's triggers; a negative offset fires earlier.
    """
    n = len(order)
    if skews_s is None:
        skews_s = board_skews_s(cfg, n, rng)
    if len(skews_s) != n:
        raise ValueError(f"{len(skews_s)} board skews for {n} cameras")
    h = high_speed_rate_hz(n, cfg.fps)
    timing = cfg.camera_timing(n)  # each camera's exposure and phase, the earliest phase at 0
    rt = rendered_row_time_s(cfg, height)
    n_frames = int(np.ceil(duration_s * cfg.fps)) + 1
    out = []
    for slot, cam in enumerate(order):
        skew = float(skews_s[cam])
        for f in range(n_frames):
            stagger = slot / h if cfg.trigger == "staggered" else 0.0
            scheduled = f / cfg.fps + stagger  # which frames exist does not depend on the phase registers
            nominal = scheduled + timing[cam].phase_s
            jitter = rng.uniform(-cfg.trigger_jitter_s, cfg.trigger_jitter_s) if cfg.trigger_jitter_s else 0.0
            trigger = max(0.0, nominal + skew + jitter)
            if scheduled < duration_s:
                out.append(FrameTiming(cam, f, slot, trigger, rt, timing[cam].exposure_s, nominal, skew))
    out.sort(key=lambda t: (t.trigger_s, t.camera))
    return out
