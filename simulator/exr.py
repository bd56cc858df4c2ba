"""OpenEXR reading and writing (OpenEXR ≥ 3.2 Python API), with metadata in the header.

Images are float32 'R', 'G', 'B' channels; optional extra float32 channels
(e.g. 'Z' depth in metres) and uint32 channels (e.g. 'id'). Header attributes
carry scalar metadata (floats, ints, strings). Files are written to a temporary
name and renamed, so a half-written file never looks complete. Both codecs used are lossless and
deterministic: ZIP, and none, which a render uses unless asked for small files
(:data:`simulator.capture.EXR_COMPRESSION`: ZIP costs about 3× the write time).
"""

from __future__ import annotations

import contextlib
import errno
import os

import numpy as np
import OpenEXR

__all__ = ["write_exr", "read_exr"]


def write_exr(
    path: str,
    rgb: np.ndarray | None,
    extra: dict[str, np.ndarray] | None = None,
    attrs: dict[str, float | int | str] | None = None,
    compression: str = "zip",
) -> None:
    """Write ``rgb`` (H, W, 3; None: no colour channels) and ``extra`` (H, W) channels with header ``attrs``,
    ``compression`` ``"zip"`` or ``"none"``."""
    channels = {}
    if rgb is not None:
        rgb = np.asarray(rgb, np.float32)
        channels = {"R": rgb[..., 0].copy(), "G": rgb[..., 1].copy(), "B": rgb[..., 2].copy()}
    for name, arr in (extra or {}).items():
        arr = np.ascontiguousarray(arr)
        channels[name] = arr.astype(np.uint32 if arr.dtype.kind in "iu" else np.float32)
    codec = {"zip": OpenEXR.ZIP_COMPRESSION, "none": OpenEXR.NO_COMPRESSION}[compression]
    header = {"compression": codec, "type": OpenEXR.scanlineimage}
    for key, value in (attrs or {}).items():
        # a 1-element float64 array is stored as a double attribute (a bare float would be float32)
        header[key] = np.array([value], np.float64) if isinstance(value, float) else value
    tmp = path + ".partial"
    try:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)
    except RuntimeError as exc:  # OpenEXR reports a failed write as text: an OSError with its errno instead
        with contextlib.suppress(OSError):
            os.remove(tmp)  # the space it took is given back
        code = errno.ENOSPC if "No space left" in str(exc) else errno.EDQUOT if "quota" in str(exc) else errno.EIO
        raise OSError(code, os.strerror(code), path) from None
    os.replace(tmp, path)


def read_exr(path: str) -> tuple[np.ndarray | None, dict[str, np.ndarray], dict]:
    """Read an EXR written by :func:`write_exr`: ``(rgb (None where it has no colour), extra channels,
    header)``."""
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = {k: np.array(v.pixels) for k, v in f.channels().items()}
        header = {
            k: (float(v[0]) if isinstance(v, np.ndarray) and v.shape == (1,) else v)
            for k, v in f.header().items()
        }
    if "R" not in ch:
        return None, ch, header
    rgb = np.stack([ch.pop("R"), ch.pop("G"), ch.pop("B")], axis=-1).astype(np.float32)
    return rgb, ch, header
