"""The host's high-speed reconstruction of a run, from host-side data only (CVPR04 §3.2, §4, §6).

Inputs: the host-side captures (:mod:`pipeline.streams`: streamed frames, commanded triggers, registers)
and the calibration (:mod:`pipeline.calibration_file`). Outputs, per method, a sequence of frames and the
instant each one stands for:

* ``naive`` — evenly staggered triggers, aligned frames interleaved in slot order;
* ``retimed`` — the capture whose trigger phases cancel each camera's vertical shift, interleaved;
* ``retimed_sliced`` — the retimed volume resampled along planes of constant time at the high-speed
  instants (k + ½)/h that every pixel of the centre third brackets;
* with overlapped low-light captures (``lowlight-k1``, ``lowlight-kK``): each sliced, and the long one also
  deconvolved (:mod:`pipeline.deconvolve`) then sliced.

``camarray reconstruct`` runs this alone; ``camarray run`` and ``camarray evaluate`` run the same function and
then score its output.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.calibration_file import Calibration
from pipeline.deconvolve import deconvolve_volume
from pipeline.highspeed import (
    AlignedVolume,
    align,
    frame_times_s,
    interleave,
    missing_frames,
    slice_volume,
)
from pipeline.regions import centre_third
from pipeline.streams import HostCapture, read_streamed_frames

__all__ = ["METHODS", "Sequence", "Reconstruction", "slicing_instants", "reconstruct_run"]

METHODS = ("naive", "retimed", "retimed_sliced")


@dataclass(frozen=True)
class Sequence:
    """Reconstructed frames (J, H, W, 3) float DN (NaN where no camera saw) and the instant each stands for."""

    frames: np.ndarray
    times_s: np.ndarray


@dataclass
class Reconstruction:
    """Every method's sequence, the aligned volumes they came from, and what did not arrive."""

    sequences: dict[str, Sequence]
    volumes: dict[str, AlignedVolume]
    missing_frames: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    exposures_s: dict[str, float] = field(default_factory=dict)
    deconvolution: dict[str, dict] = field(default_factory=dict)  #: per deconvolved method, the λ chosen and σ


def slicing_instants(volume: AlignedVolume, high_speed_hz: float) -> np.ndarray:
    """The high-speed instants (k + ½)/h — the middles of the frame times — that every pixel of the centre
    third brackets with samples of ``volume``."""
    _, h, w = volume.times_s.shape
    centre = centre_third((w, h))
    t_min = np.nanmax(np.min(volume.times_s, axis=0)[centre])
    t_max = np.nanmin(np.max(volume.times_s, axis=0)[centre])
    k = np.arange(int(np.floor(t_min * high_speed_hz)) - 1, int(np.ceil(t_max * high_speed_hz)) + 1)
    instants = k / high_speed_hz + (1.0 / high_speed_hz) / 2
    return instants[(instants >= t_min) & (instants <= t_max)]


def _aligned(capture: HostCapture, calibration: Calibration) -> tuple[AlignedVolume, list]:
    frames = read_streamed_frames(capture)
    volume = align(frames, calibration, capture.fps, capture.n_cameras, capture.row_time_s, capture.exposure_s)
    return volume, missing_frames(frames, sorted(calibration.homographies))


def _sliced(volume: AlignedVolume, high_speed_hz: float) -> Sequence:
    instants = slicing_instants(volume, high_speed_hz)
    return Sequence(slice_volume(volume, instants), instants)


def reconstruct_run(captures: dict[str, HostCapture], calibration: Calibration,
                    log: Callable[[str], None] = lambda message: None) -> Reconstruction:
    """Reconstruct every method the captures allow: ``naive`` and ``retimed`` (required), and the
    overlapped low-light captures ``lowlight-k<N>`` when present; ``log`` hears of each long step."""
    out = Reconstruction({}, {})
    for name in ("naive", "retimed"):
        volume, out.missing_frames[name] = _aligned(captures[name], calibration)
        out.volumes[name] = volume
        out.sequences[name] = Sequence(interleave(volume), frame_times_s(volume))
        out.exposures_s[name] = captures[name].exposure_s
    hz = captures["retimed"].n_cameras * captures["retimed"].fps
    out.sequences["retimed_sliced"] = _sliced(out.volumes["retimed"], hz)
    lowlight = sorted((n for n in captures if n.startswith("lowlight-k")), key=lambda n: int(n[len("lowlight-k"):]))
    for name in lowlight:
        volume, out.missing_frames[name] = _aligned(captures[name], calibration)
        out.volumes[name] = volume
        out.exposures_s[name] = captures[name].exposure_s
        out.sequences[name] = _sliced(volume, hz)
    if len(lowlight) > 1:  # the longest exposure overlaps the most: deconvolve it with its known boxes
        long = lowlight[-1]
        deconvolved = deconvolve_volume(out.volumes[long], hz, out.exposures_s[long],
                                        log=lambda message: log(f"deconvolving {long}: {message}"))
        name = f"{long}_deconvolved"
        out.volumes[name] = deconvolved.volume
        out.exposures_s[name] = out.exposures_s[long]
        out.deconvolution[name] = deconvolved.summary()
        out.sequences[name] = _sliced(deconvolved.volume, hz)
    return out
