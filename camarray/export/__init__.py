"""``camarray export DIR --format colmap|nerfstudio|hci --out OUT``: a capture or a run, one frame of every
camera, in the formats the field's tools read — host-side by default (the calibrated cameras and streamed
frames, as a real array's user has them), or the rig's truth with ``--truth``.

* :mod:`camarray.export.colmap` — COLMAP's text model (read back by ``pycolmap`` in the tests);
* :mod:`camarray.export.nerfstudio` — ``transforms.json``, with the rolling shutter as our extension;
* :mod:`camarray.export.hci` — the HCI 4D light-field benchmark's layout, for grid rigs.

Every export ends with ``export.json`` (:func:`camarray.export.source.provenance`): where each file came
from and its SHA-256. An export without it is unfinished.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from camarray.apps.pictures import write_png
from camarray.export.colmap import write_colmap
from camarray.export.hci import grid_layout, write_hci
from camarray.export.nerfstudio import DEPTH_UNIT_M, write_nerfstudio
from camarray.export.source import ExportSource, provenance, read_source
from common.jsonio import write_json

__all__ = ["FORMATS", "export"]

FORMATS = ("colmap", "nerfstudio", "hci")
PROVENANCE_FILE = "export.json"


def _images(src: ExportSource, out: str) -> tuple[list[str], Callable[[int], str]]:
    """Every camera's frame as ``images/camNNN.png``: the files, and the name of camera k's."""
    os.makedirs(os.path.join(out, "images"), exist_ok=True)

    def name(k: int) -> str:
        return f"images/cam{k:03d}.png"

    for k in sorted(src.cameras):
        write_png(os.path.join(out, name(k)), src.images[k])
    return [name(k) for k in sorted(src.cameras)], name


def export(directory: str, fmt: str, out: str, truth: bool = False, frame: int = 0,
           capture: str | None = None) -> dict:
    """Export frame ``frame`` of ``directory`` (``capture``: which of its host-side captures) as ``fmt`` into
    ``out``; the provenance record written last."""
    src = read_source(directory, truth, frame, capture)
    depth = src.reference_depth_m()
    if fmt == "hci":  # refused before anything is written
        grid_layout({k: c.center_m for k, c in src.cameras.items()}, src.reference)
    os.makedirs(out, exist_ok=True)
    stale = os.path.join(out, PROVENANCE_FILE)
    if os.path.exists(stale):
        os.remove(stale)  # a rewrite in progress is unfinished
    if fmt == "hci":
        files = write_hci(src, out, depth)
    else:
        files, name = _images(src, out)
        depth_name = None
        if depth is not None:
            depth_name = f"depth/cam{src.reference:03d}.png"
            os.makedirs(os.path.join(out, "depth"), exist_ok=True)
            mm = np.where(np.isfinite(depth[0]), np.round(depth[0] / DEPTH_UNIT_M), 0)
            write_png(os.path.join(out, depth_name), np.clip(mm, 0, 65535).astype(np.uint16))
            files.append(depth_name)
        files += (write_colmap(src, out, name) if fmt == "colmap" else write_nerfstudio(src, out, name, depth_name))
    record = provenance(src, fmt, out, files)
    write_json(os.path.join(out, PROVENANCE_FILE), record)
    return record
