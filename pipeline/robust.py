"""Per-pixel statistics over a stack of images with holes: the median of a synthetic aperture's views (SIG05
§6), a sequence's static background (scoring). One home, and a fast one.

:func:`nanmedian0` is ``np.nanmedian(x, axis=0)`` bit for bit (``tests/test_robust.py``), about 9× faster
on image stacks: NumPy's ``nanmedian`` takes a masked-array sort for short reduction axes (a few dozen
frames or views: always, here), where one plain sort (NaN sorts last) and two look-ups suffice.
"""

from __future__ import annotations

import numpy as np

__all__ = ["nanmedian0"]


def nanmedian0(x: np.ndarray) -> np.ndarray:
    """The median over axis 0 ignoring NaN (NaN where every value is NaN), as ``np.nanmedian(x, axis=0)``."""
    s = np.sort(x, axis=0)  # NaN last
    n = np.count_nonzero(~np.isnan(x), axis=0)
    lo, hi = np.maximum((n - 1) // 2, 0), np.maximum(n // 2, 0)
    a = np.take_along_axis(s, lo[None], axis=0)[0]
    b = np.take_along_axis(s, hi[None], axis=0)[0]
    return np.where(n > 0, (a + b) / 2, np.nan).astype(np.result_type(x.dtype, np.float32), copy=False)
