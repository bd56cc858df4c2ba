"""The host's high-speed reconstruction of a run, from host-side data only (CVPR04 §3.2, §4, §6).

Inputs: the host-side captures (:mod:`pipeline.streams`: streamed frames, commanded triggers, registers)
and the calibration (:mod:`pipeline.calibration.file`). Outputs, per method, a sequence of frames and the
instant each one stands for:

* ``naive`` — evenly staggered triggers, aligned frames interleaved in slot order;
* ``retimed`` — the capture whose trigger phases cancel each camera's vertical shift, interleaved;
* ``retimed_sliced`` — the retimed volume resampled along planes of constant time at the high-speed
  instants (k + ½)/h that every pixel of the centre third brackets;
* with overlapped low-light captures (``lowlight-k1``, ``lowlight-kK``): each sliced, and the long one also
  deconvolved (:mod:`pipeline.highspeed.deconvolve`) then sliced.

The frames stream: each capture's 8-bit frames are decoded once, and every output frame is computed and
written (:class:`FrameStore`: a memory-mapped ``frames/<method>/frames.npy``) one at a time. The interleaves warp
one frame at a time; the slicing runs the compiled kernel (:class:`pipeline.kernels.SliceKernel`), which
never builds the aligned float volume. Only the deconvolution needs a whole volume (it solves along time
at every pixel); it and ``kernel=False`` use the NumPy reference (:func:`pipeline.highspeed.volume.align`,
:func:`pipeline.highspeed.volume.slice_volume`).

``camarray reconstruct`` runs this alone; ``camarray run`` and ``camarray evaluate`` run the same function and
then score its output.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.calibration.file import Calibration
from pipeline.highspeed.deconvolve import deconvolve_volume
from pipeline.highspeed.volume import (
    Coverage,
    align,
    aligned_frames,
    frame_times_s,
    missing_frames,
    slice_volume,
    usable_frames,
)
from pipeline.regions import centre_third
from pipeline.streams import HostCapture, read_streamed_frames

__all__ = ["METHODS", "FRAMES_FILE", "TIMES_FILE", "FRAMES_KIND", "Sequence", "Reconstruction", "FrameStore",
           "slicing_instants", "reconstruct_run"]

METHODS = ("naive", "retimed", "retimed_sliced")
FRAMES_FILE = "frames.npy"  #: a method's frames, (T, H, W, 3) float32 DN, in its own directory
TIMES_FILE = "times.json"  #: beside it: ``{"times_s": [...]}``, the instant each frame stands for, s
FRAMES_KIND = "camarray-frames"


@dataclass(frozen=True)
class Sequence:
    """Reconstructed frames (J, H, W, 3) float32 DN (NaN where no camera saw; in memory, or memory-mapped
    from the :class:`FrameStore`) and the instant each stands for."""

    frames: np.ndarray
    times_s: np.ndarray


@dataclass
class Reconstruction:
    """Every method's sequence, the coverage of the captures they came from, and what did not arrive."""

    sequences: dict[str, Sequence]
    coverage: dict[str, Coverage]
    missing_frames: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    exposures_s: dict[str, float] = field(default_factory=dict)  #: the low-light captures' one exposure each, s
    deconvolution: dict[str, dict] = field(default_factory=dict)  #: per deconvolved method, the λ chosen and σ


class FrameStore:
    """Where output frames go as they are computed: with a ``directory``, one directory per method,
    ``<directory>/<method>/``, holding a memory-mapped float32 NumPy file :data:`FRAMES_FILE` (the host keeps
    no sequence in memory) and, once the sequence is known, its instants in :data:`TIMES_FILE`
    (:meth:`write_times`) — a self-contained copy of the method that ``camarray evaluate --method`` reads;
    without a ``directory``, arrays in memory."""

    def __init__(self, directory: str | None = None, on_frame: Callable[[str, int, np.ndarray], None] | None = None):
        self.directory = directory
        self.on_frame = on_frame  #: hears of every frame as it is computed (``camarray`` writes its PNG then)

    def path(self, name: str) -> str:
        return os.path.join(self.directory, name, FRAMES_FILE)

    def times_path(self, name: str) -> str:
        return os.path.join(self.directory, name, TIMES_FILE)

    def new(self, name: str, count: int, shape: tuple[int, ...]) -> np.ndarray:
        """An array to write ``count`` frames of ``shape`` into."""
        if self.directory is None:
            return np.empty((count, *shape), np.float32)
        os.makedirs(os.path.dirname(self.path(name)), exist_ok=True)
        return np.lib.format.open_memmap(self.path(name), mode="w+", dtype=np.float32, shape=(count, *shape))

    def write_times(self, name: str, times_s: np.ndarray) -> None:
        """``<directory>/<method>/times.json``: the instant of each frame of :data:`FRAMES_FILE`, seconds on
        the capture's clock (float64, written exactly), atomically."""
        if self.directory is None:
            return
        record = {"kind": FRAMES_KIND, "method": name, "frames": len(times_s), "frames_file": FRAMES_FILE,
                  "units": "frames: float32 DN (NaN: no camera saw); times_s: s from the capture's start",
                  "times_s": [float(t) for t in times_s]}
        tmp = self.times_path(name) + ".partial"
        with open(tmp, "w") as f:
            json.dump(record, f, indent=1)
            f.write("\n")
        os.replace(tmp, self.times_path(name))

    def put(self, name: str, frames: np.ndarray, i: int, frame: np.ndarray) -> None:
        frames[i] = frame
        if self.on_frame is not None:
            self.on_frame(name, i, frame)

    def finish(self, name: str, frames: np.ndarray) -> np.ndarray:
        """``frames`` written: flushed to disk and mapped again read-only, so that the pages written leave
        this process's memory until something reads them."""
        if self.directory is None:
            return frames
        frames.flush()
        del frames
        return np.load(self.path(name), mmap_mode="r")


def slicing_instants(coverage: Coverage, high_speed_hz: float) -> np.ndarray:
    """The high-speed instants (k + ½)/h — the middles of the frame times — that every pixel of the centre
    third brackets with samples of the capture."""
    h, w = coverage.t_min.shape
    centre = centre_third((w, h))
    t_min = np.nanmax(coverage.t_min[centre])
    t_max = np.nanmin(coverage.t_max[centre])
    k = np.arange(int(np.floor(t_min * high_speed_hz)) - 1, int(np.ceil(t_max * high_speed_hz)) + 1)
    instants = k / high_speed_hz + (1.0 / high_speed_hz) / 2
    return instants[(instants >= t_min) & (instants <= t_max)]


class _Capture:
    """One host-side capture, decoded once: its frames, and the arguments every alignment needs."""

    def __init__(self, capture: HostCapture, calibration: Calibration):
        self.frames = read_streamed_frames(capture)
        self.calibration = calibration
        self.timing = (capture.fps, capture.n_cameras, capture.row_time_s, capture.exposure_s)
        self.count = len(usable_frames(self.frames, calibration, capture.fps, capture.n_cameras))
        self.shape = (*self.frames[0][1].shape[:2], 3)
        self.missing = missing_frames(self.frames, sorted(calibration.homographies))

    def aligned(self, images: bool = True):
        return aligned_frames(self.frames, self.calibration, *self.timing, images=images)

    def interleave(self, store: FrameStore, name: str) -> tuple[Sequence, Coverage]:
        """The aligned frames in slot order, written to ``store`` one at a time."""
        out = store.new(name, self.count, self.shape)

        def written():
            for i, frame in enumerate(self.aligned()):
                store.put(name, out, i, frame.image)
                yield frame

        coverage = Coverage.of(written())
        return Sequence(store.finish(name, out), frame_times_s(coverage)), coverage

    def sliced(self, store: FrameStore, name: str, hz: float, coverage: Coverage | None, kernel: bool) -> Sequence:
        """Sliced at the instants every centre pixel brackets: by the compiled kernel, or the reference."""
        coverage = coverage or Coverage.of(self.aligned(images=False))
        instants = slicing_instants(coverage, hz)
        if not kernel:
            return _stored(store, name, slice_volume(align(self.frames, self.calibration, *self.timing), instants),
                           instants)
        from pipeline.kernels import SliceKernel  # noqa: PLC0415 — Dr.Jit only when it is used

        slicer = SliceKernel(self.frames, self.calibration, *self.timing)
        out = store.new(name, len(instants), self.shape)
        for j, t in enumerate(instants):
            store.put(name, out, j, slicer.frame(float(t)))
        return Sequence(store.finish(name, out), instants)


def _stored(store: FrameStore, name: str, frames: np.ndarray, times_s: np.ndarray) -> Sequence:
    out = store.new(name, len(frames), frames.shape[1:])
    for i, frame in enumerate(frames):
        store.put(name, out, i, frame)
    return Sequence(store.finish(name, out), times_s)


def reconstruct_run(captures: dict[str, HostCapture], calibration: Calibration,
                    log: Callable[[str], None] = lambda message: None, store: FrameStore | None = None,
                    kernel: bool = True) -> Reconstruction:
    """Reconstruct every method the captures allow: ``naive`` and ``retimed`` (required), and the
    overlapped low-light captures ``lowlight-k<N>`` when present; ``log`` hears of each long step. Frames go
    to ``store`` (default: in memory); ``kernel=False`` slices with the NumPy reference instead of the
    compiled kernel (the same frames to within 1e-3 DN, slower, and a whole float volume in memory). A
    ``store`` with a directory gets each method's instants too (:meth:`FrameStore.write_times`)."""
    store = store or FrameStore()
    out = Reconstruction({}, {})
    hz = captures["retimed"].n_cameras * captures["retimed"].fps
    how = "compiled kernel" if kernel else "NumPy reference"
    for name in ("naive", "retimed"):
        capture = _Capture(captures[name], calibration)
        out.missing_frames[name] = capture.missing  # (their cameras may each have their own exposure: a rig file's)
        log(f"{name}: aligning {capture.count} frames")
        out.sequences[name], out.coverage[name] = capture.interleave(store, name)
        if name == "retimed":
            log(f"retimed: slicing ({how})")
            out.sequences["retimed_sliced"] = capture.sliced(store, "retimed_sliced", hz, out.coverage[name], kernel)
    lowlight = sorted((n for n in captures if n.startswith("lowlight-k")), key=lambda n: int(n[len("lowlight-k"):]))
    for i, name in enumerate(lowlight):
        capture = _Capture(captures[name], calibration)
        out.missing_frames[name] = capture.missing
        out.exposures_s[name] = captures[name].exposure_s
        log(f"{name}: slicing ({how})")
        out.sequences[name] = capture.sliced(store, name, hz, None, kernel)
        if len(lowlight) > 1 and i == len(lowlight) - 1:  # the longest overlaps the most: deconvolve it
            volume = align(capture.frames, calibration, *capture.timing)
            deconvolved = deconvolve_volume(volume, hz, out.exposures_s[name],
                                            log=lambda message, n=name: log(f"deconvolving {n}: {message}"))
            del volume
            long = f"{name}_deconvolved"
            coverage = Coverage.of_volume(deconvolved.volume)
            out.exposures_s[long] = out.exposures_s[name]
            out.deconvolution[long] = deconvolved.summary()
            instants = slicing_instants(coverage, hz)
            out.sequences[long] = _stored(store, long, slice_volume(deconvolved.volume, instants), instants)
    for name, seq in out.sequences.items():
        store.write_times(name, seq.times_s)
    return out
