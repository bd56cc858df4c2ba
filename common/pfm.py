"""PFM (Portable Float Map) files: the format of the HCI 4D light-field benchmark's disparity and depth maps
(Honauer et al., ACCV 2016; the format: http://netpbm.sourceforge.net/doc/pfm.html).

A PFM file is a text header — ``Pf`` (one channel) or ``PF`` (three), ``width height``, and a scale whose sign
gives the byte order (negative: little-endian) — then float32 rows from the **bottom** of the image to the top.
"""

from __future__ import annotations

import numpy as np

from common.errors import InputError

__all__ = ["write_pfm", "read_pfm"]


def write_pfm(path: str, image: np.ndarray) -> None:
    """Write ``image`` ((H, W) or (H, W, 3), any real dtype: stored as little-endian float32) to ``path``."""
    data = np.asarray(image, dtype="<f4")
    if data.ndim not in (2, 3) or (data.ndim == 3 and data.shape[2] != 3):
        raise ValueError(f"a PFM holds an (H, W) or (H, W, 3) image, not {data.shape}")
    identifier = "PF" if data.ndim == 3 else "Pf"
    height, width = data.shape[:2]
    with open(path, "wb") as f:
        f.write(f"{identifier}\n{width} {height}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(data[::-1]).tobytes())


def read_pfm(path: str) -> np.ndarray:
    """The image in the PFM file ``path``, top row first, float32 ((H, W) or (H, W, 3)); an
    :class:`~common.errors.InputError` naming what is wrong for a file that is not a PFM."""
    with open(path, "rb") as f:
        header = []
        while len(header) < 3:  # three tokens-lines, skipping comment lines
            line = f.readline()
            if not line:
                raise InputError(f"{path} is not a PFM file: its header ends early")
            text = line.decode("ascii", "replace").strip()
            if text and not text.startswith("#"):
                header.append(text)
        body = f.read()
    identifier, size, scale_text = header
    if identifier not in ("Pf", "PF"):
        raise InputError(f"{path} is not a PFM file: it starts with {identifier[:20]!r}, not Pf or PF")
    try:
        width, height = (int(v) for v in size.split())
        scale = float(scale_text)
    except ValueError:
        raise InputError(f"{path}: the PFM header's size {size!r} or scale {scale_text!r} is not a number") from None
    channels = 3 if identifier == "PF" else 1
    count = width * height * channels
    if scale == 0 or len(body) < 4 * count:
        raise InputError(f"{path}: a {width}x{height} PFM needs {4 * count} bytes of data, it has {len(body)}")
    data = np.frombuffer(body[: 4 * count], dtype="<f4" if scale < 0 else ">f4").astype(np.float32)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return data.reshape(shape)[::-1] * np.float32(abs(scale))
