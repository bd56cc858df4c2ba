"""Your own method, scored: the reconstruction directory a user's method is read from, the checks it must
pass, and which of its frames are scored against which ground-truth frames.

The directory (``camarray reconstruct`` writes every built-in method in this form, ``frames/<method>/``,
so that ``cp -r OUT/frames/naive DIR`` is a valid one)::

    DIR/times.json    {"times_s": [t0, t1, ...]}: the instant each frame stands for, seconds on the capture's
                      clock (from its start: the first trigger is at 0), strictly increasing; a bare JSON list
                      of numbers is read too; other keys are ignored
    DIR/frames.npy    (T, H, W, 3) floating point (float16/32/64), DN on the calibrated cameras' scale (as the
                      built-in methods: 0–255), NaN where the method has no estimate; H×W the run's resolution
    — or, where there is no frames.npy —
    DIR/frame_0000.exr, frame_0001.exr, ...   float RGB, DN (numbered from 0, none missing)
    DIR/frame_0000.png, frame_0001.png, ...   8-bit RGB, DN (what the built-ins' PNGs hold: rounded, clipped)

The first of these present is read (``frames.npy``, then EXR, then PNG); frames are scored as float32, the
built-in methods' precision. The frames must be in the reference camera's view (the view the ground truth
and the built-in methods are in).

Which frames are scored (:func:`match_method`): every method is scored over the same span of time. A user's
method is scored against the ground-truth frames the naive interleave is scored against: for each, the frame
whose instant is nearest it on the 1/h grid — the rule the interleaves are matched by — and within half a
high-speed frame time. The naive frames, copied, are scored exactly as naive; a method at the slicing instants
(k + ½)/h over the same ground-truth frames as the interleaves (``retimed_sliced`` itself is scored at all of
its instants inside the common span, which can add a frame at either end).
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from common.errors import ConfigError
from pipeline.highspeed.reconstruct import FRAMES_FILE, METHODS, TIMES_FILE
from pipeline.streams import HostCapture
from simulator.capture import load_render
from simulator.exr import read_exr

__all__ = ["RESERVED_NAMES", "FRAME_PATTERN", "check_method_name", "read_method_dir", "check_method",
           "capture_span_s", "check_near_truth", "match_method"]

RESERVED_NAMES = (*METHODS, "ground_truth", "tack_row_col_px")  #: built-in methods and score-table rows
FRAME_PATTERN = re.compile(r"frame_(\d{4,})\.(exr|png)")  #: one frame of a directory without frames.npy
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
SPAN_TOLERANCE_S = 1e-6  #: instants this close outside the capture's span are inside it, s


def check_method_name(name: str, taken=()) -> None:
    """Refuse a method name that is no plain identifier (letters, digits, ``_``; not starting with a digit),
    that is a built-in method's (:data:`RESERVED_NAMES`) or that is in ``taken``."""
    if not _NAME.fullmatch(name):
        raise ConfigError(f"--method {name!r}: the name must be a plain identifier (letters, digits and _, not "
                          "starting with a digit), e.g. --method mine=DIR")
    if name in RESERVED_NAMES:
        raise ConfigError(f"--method {name}: {name} is a built-in method's name; call yours something else, "
                          f"e.g. --method my_{name}=DIR")
    if name in taken:
        raise ConfigError(f"--method {name}: given twice; give each method its own name")


def _times(directory: str, label: str) -> np.ndarray:
    path = os.path.join(directory, TIMES_FILE)
    if not os.path.exists(path):
        raise ConfigError(f"{label}: {path} is missing; write the instant of each frame there, "
                          '{"times_s": [...]} in seconds on the capture\'s clock')
    try:
        with open(path) as f:
            record = json.load(f)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{label}: {path} is unreadable ({exc}); it must be JSON, "
                          '{"times_s": [...]}') from None
    times = record.get("times_s") if isinstance(record, dict) else record
    if not isinstance(times, list) or not all(isinstance(t, int | float) and not isinstance(t, bool)
                                              for t in times):
        raise ConfigError(f"{label}: {path} must hold \"times_s\", a list of numbers (seconds on the capture's "
                          "clock)")
    return np.array(times, np.float64)


def _frame_files(directory: str, label: str) -> tuple[str, list[str]]:
    """The numbered EXR (preferred) or PNG frames of ``directory``, in order."""
    found: dict[str, dict[int, str]] = {"exr": {}, "png": {}}
    for entry in os.listdir(directory):
        m = FRAME_PATTERN.fullmatch(entry)
        if m:
            found[m.group(2)][int(m.group(1))] = entry
    for ext in ("exr", "png"):
        if found[ext]:
            numbers = sorted(found[ext])
            if numbers != list(range(len(numbers))):
                gap = next(i for i, n in enumerate(numbers) if n != i)
                raise ConfigError(f"{label}: frame_{gap:04d}.{ext} is missing (frames are numbered from "
                                  f"frame_0000.{ext}, none left out)")
            return ext, [os.path.join(directory, found[ext][n]) for n in numbers]
    raise ConfigError(f"{label}: {directory} holds no frames: write {FRAMES_FILE} ((T, H, W, 3) float DN) or "
                      "frame_0000.exr / frame_0000.png, ...")


def _read_image(path: str, ext: str, label: str) -> np.ndarray:
    if ext == "exr":
        try:
            rgb = read_exr(path)[0]
        except Exception as exc:  # noqa: BLE001 — OpenEXR raises several kinds; each is an unreadable file
            raise ConfigError(f"{label}: {path} is unreadable as EXR ({exc})") from None
        if rgb is None:
            raise ConfigError(f"{label}: {path} has no R, G, B channels")
        return rgb
    import cv2  # noqa: PLC0415

    try:
        with open(path, "rb") as f:
            data = np.frombuffer(f.read(), np.uint8)
    except OSError as exc:
        raise ConfigError(f"{label}: {path} is unreadable ({exc.strerror or exc})") from None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None  # (imread warns on stderr)
    if image is None:
        raise ConfigError(f"{label}: {path} is unreadable as PNG")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ConfigError(f"{label}: {path} must be an 8-bit RGB PNG (it is {image.dtype}, "
                          f"{image.shape[2] if image.ndim == 3 else 1} channel(s)); write float frames to "
                          f"{FRAMES_FILE} or EXR")
    return image[..., ::-1].astype(np.float32)  # OpenCV reads BGR


def read_method_dir(directory: str, label: str) -> tuple[np.ndarray, np.ndarray, str]:
    """``(frames, times_s, source)`` of a reconstruction directory (the format above), unchecked but for
    readability: ``frames`` as stored (``frames.npy`` memory-mapped), ``source`` the file(s) read. ``label``
    begins every error message (e.g. ``--method mine=DIR``)."""
    if not os.path.isdir(directory):
        what = "is not a directory" if os.path.exists(directory) else "does not exist"
        raise ConfigError(f"{label}: {directory} {what}; give a directory holding {TIMES_FILE} and {FRAMES_FILE} "
                          "(e.g. a copy of a reconstruction's frames/naive)")
    times = _times(directory, label)
    npy = os.path.join(directory, FRAMES_FILE)
    if os.path.exists(npy):
        try:
            frames = np.load(npy, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError):
            raise ConfigError(f"{label}: {npy} is not a readable NumPy array of numbers; write it with "
                              "numpy.save(path, frames.astype(numpy.float32))") from None
        return frames, times, npy
    ext, paths = _frame_files(directory, label)
    return np.stack([_read_image(p, ext, label) for p in paths]), times, os.path.join(directory, f"frame_NNNN.{ext}")


def check_method(frames, times_s, resolution: tuple[int, int], span_s: tuple[float, float], label: str,
                 source: str = "frames") -> tuple[np.ndarray, np.ndarray]:
    """``(frames, times_s)`` as scored — (T, H, W, 3) float32 and (T,) float64 — or a :class:`ConfigError`
    naming what is wrong: not floating point, not (T, H, W, 3) at the run's ``resolution`` (W, H), infinite
    values, a count that does not match the instants, instants not finite, not increasing, or outside
    ``span_s`` (the capture's, :func:`capture_span_s`)."""
    w, h = resolution
    frames = np.asarray(frames) if not isinstance(frames, np.ndarray) else frames
    times = np.asarray(times_s)
    if frames.dtype.kind != "f":
        raise ConfigError(f"{label}: {source} is {frames.dtype}; frames must be floating point DN (float32, as "
                          "camarray reconstruct writes), e.g. frames.astype(numpy.float32)")
    if frames.ndim != 4 or frames.shape[1:] != (h, w, 3):
        raise ConfigError(f"{label}: {source} has shape {tuple(frames.shape)}; this run's frames are (T, {h}, {w}, 3) "
                          f"(frames, rows, columns, RGB at {w}x{h}, the reference camera's view)")
    if len(frames) == 0:
        raise ConfigError(f"{label}: {source} holds no frames")
    if times.dtype.kind not in "fiu" or times.ndim != 1:
        raise ConfigError(f"{label}: the instants must be a list of numbers, one per frame (seconds)")
    if len(times) != len(frames):
        raise ConfigError(f"{label}: {len(frames)} frames but {len(times)} instants in {TIMES_FILE}; give one "
                          "instant per frame")
    times = times.astype(np.float64)
    if not np.isfinite(times).all():
        raise ConfigError(f"{label}: the instants must be finite numbers (seconds on the capture's clock)")
    if len(times) > 1 and not (np.diff(times) > 0).all():
        raise ConfigError(f"{label}: the instants must be strictly increasing (one frame per instant, in time order)")
    lo, hi = span_s
    if times[0] < lo - SPAN_TOLERANCE_S or times[-1] > hi + SPAN_TOLERANCE_S:
        bad = times[0] if times[0] < lo - SPAN_TOLERANCE_S else times[-1]
        raise ConfigError(f"{label}: the instant {bad:.6f} s is outside the capture ({lo:.6f}–{hi:.6f} s from its "
                          "start); times are seconds on the capture's clock, not frame numbers or milliseconds")
    if np.isinf(frames).any():
        raise ConfigError(f"{label}: {source} has infinite values; use NaN where the method has no estimate")
    return (frames if frames.dtype == np.float32 else frames.astype(np.float32)), times


def capture_span_s(captures: dict[str, HostCapture]) -> tuple[float, float]:
    """The capture's clock span the run's captures cover, s: from its start (0, or an earlier trigger) to the
    end of the last row's exposure of the last frame, over every host-side capture (host data: commanded
    triggers, row time and exposure)."""
    start, end = 0.0, 0.0
    for capture in captures.values():
        rows = capture.resolution[1]
        for f in capture.frames:
            start = min(start, f.trigger_s)
            end = max(end, f.trigger_s + rows * f.row_time_s + f.exposure_s)
    return start, end


def check_near_truth(times_s: np.ndarray, truth_dir: str, label: str) -> None:
    """Refuse, before any work, instants none of which is within half a high-speed frame time of a
    ground-truth instant of the run (``truth_dir``: its capture with ground truth): nothing could be scored."""
    manifest = load_render(truth_dir)[0]
    hz = float(manifest["high_speed_hz"])
    gt = np.array([g["time_s"] + g["exposure_s"] / 2 for g in manifest["ground_truth"]])
    if not len(gt) or not (np.min(np.abs(np.asarray(times_s)[:, None] - gt[None]), axis=1) <= 0.5 / hz + 1e-9).any():
        raise ConfigError(f"{label}: none of its {len(times_s)} instants is within half a frame time "
                          f"({0.5e3 / hz:.3f} ms) of a ground-truth instant ({gt.min():.6f}–{gt.max():.6f} s): "
                          "nothing to score it against; times are seconds on the capture's clock")


def match_method(times_s: np.ndarray, gt_times: np.ndarray, hz: float, reference: list[int]) -> tuple[list[int], list[int]]:
    """(frame indices, ground-truth indices) of a user's frames that are scored, in the order of
    ``reference``: the ground-truth frames the naive interleave is scored against
    (:func:`evaluation.highspeed.scores.matched`). Each frame goes to the ground-truth frame nearest its instant on
    the 1/h grid (as the interleaves' do) when it is within half a frame time 1/(2h) of it; for each
    reference frame, the nearest such frame is scored; a reference frame no frame is near is left out."""
    times = np.asarray(times_s, np.float64)
    j_of = np.clip(np.round((times - gt_times[0]) * hz), 0, len(gt_times) - 1).astype(int)
    near = np.abs(times - gt_times[j_of]) <= 0.5 / hz + 1e-9
    frames, truth = [], []
    for j in dict.fromkeys(reference):  # in order, once each
        candidates = np.nonzero(near & (j_of == j))[0]
        if len(candidates):
            frames.append(int(candidates[np.argmin(np.abs(times[candidates] - gt_times[j]))]))
            truth.append(int(j))
    return frames, truth
