"""Bayer mosaics and demosaicing.

CFA patterns are named top-left-first ('BGGR': row 0 = B G, row 1 = G R), the
convention of colour-demosaicing. Demosaicing methods (validated keys):
``'bilinear'`` and ``'malvar2004'`` (edge-aware, Malvar et al., ICASSP 2004) and
``'menon2007'`` (directional, Menon et al., IEEE TIP 2007), all from the
maintained colour-demosaicing package; results are float in the raw's DN.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["cfa_channels", "mosaic", "demosaic", "DEMOSAIC_METHODS"]

DEMOSAIC_METHODS = ("bilinear", "malvar2004", "menon2007")
_CFA_INDEX = {"R": 0, "G": 1, "B": 2}


def cfa_channels(cfa: str, height: int, width: int) -> np.ndarray:
    """(H, W) channel index (0 R, 1 G, 2 B) of each pixel; ``cfa`` is top-left-first, e.g. 'BGGR'."""
    if len(cfa) != 4 or set(cfa) - set("RGB"):
        raise ValueError(f"CFA pattern {cfa!r} must be four of R, G, B, top-left first (e.g. 'BGGR')")
    tile = np.array([[_CFA_INDEX[cfa[0]], _CFA_INDEX[cfa[1]]], [_CFA_INDEX[cfa[2]], _CFA_INDEX[cfa[3]]]])
    return np.tile(tile, (height // 2 + 1, width // 2 + 1))[:height, :width]


def mosaic(rgb: np.ndarray, cfa: str) -> np.ndarray:
    """(H, W) mosaic keeping, at each pixel, only its own CFA channel of ``rgb`` (H, W, 3)."""
    ch = cfa_channels(cfa, *rgb.shape[:2])
    return np.take_along_axis(rgb, ch[..., None], axis=2)[..., 0]


def _library():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns that matplotlib is missing
        import colour_demosaicing  # noqa: PLC0415

    return colour_demosaicing


def demosaic(raw: np.ndarray, cfa: str, method: str = "bilinear") -> np.ndarray:
    """(H, W, 3) float RGB from a Bayer mosaic."""
    lib = _library()
    functions = {
        "bilinear": lib.demosaicing_CFA_Bayer_bilinear,
        "malvar2004": lib.demosaicing_CFA_Bayer_Malvar2004,
        "menon2007": lib.demosaicing_CFA_Bayer_Menon2007,
    }
    if method not in functions:
        raise ValueError(f"unknown demosaicing method {method!r}; choose one of: {', '.join(functions)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(functions[method](raw.astype(np.float64), cfa), np.float64)
