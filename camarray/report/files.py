"""What ``camarray report`` reads from a directory: JSON files, pictures and videos, and links to them.

A block is ``(title, html)``: the page makes each one a section (or, for a directory of directories, a
sub-section). Links are relative to the report's own folder and URL-quoted, so the page works from
``file://`` wherever the report and the directory sit, as long as they move together.
"""

from __future__ import annotations

import os
import struct
from urllib.parse import quote

from camarray.report.html import esc, figure, video

__all__ = ["link", "png_size", "media", "picture_blocks", "video_block", "files_block",
           "CAPTIONS"]

#: What the pictures and videos that camarray writes show (file name → caption).
CAPTIONS = {
    "contact_sheet.png": "every camera's rendered frame in firing order (the naive interleave, rolling shutter "
                         "and parallax), then the ground truth, its z-depth and its object ids",
    "sensors_sheet.png": "the same frames as the uncalibrated cameras stream them (sensor model, MPEG-2, decoded "
                         "by the host)",
    "comparison.png": "ground truth | naive | retimed | retimed + sliced",
    "comparison.mp4": "ground truth | naive | retimed | retimed + sliced",
    "demo.mp4": "ground truth | rendered interleave | streamed interleave, one high-speed frame per video frame",
    "scores_per_frame.png": "PSNR and moving-object IoU of each method, frame by frame",
    "calibration_colour.png": "every camera's ColorChecker: factory registers | after step 1 | after step 2",
    "calibration_errors.png": "calibration errors per camera against the truth",
    "focal_stack.mp4": "the synthetic aperture's focal stack, near to far",
    "focal_stack.png": "the synthetic aperture's focal stack",
    "bullet_time.mp4": "bullet time: the virtual camera moves, time stands still",
    "time_dilation.mp4": "time dilation: virtual views between the cameras' instants",
    "mosaic.png": "the mosaic", "errors.png": "the mosaic's error against the truth, in stops",
    "preview.png": "the first host frame of every camera",
}
_GROUPS = (("Calibration", ("calibration",)), ("Contact sheets", ("sheet", "contact")),
           ("Comparisons", ("comparison",)), ("Plots", ("per_frame", "errors", "sampling", "plot")))


def link(path: str, base: str) -> str:
    """``path`` relative to the folder ``base`` (the report's), with ``/`` and URL quoting."""
    return quote(os.path.relpath(os.path.abspath(path), os.path.abspath(base)).replace(os.sep, "/"))


def png_size(path: str) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk; None for anything else."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


def media(d: str, exclude: set[str] = frozenset()) -> tuple[list[str], list[str]]:
    """The PNGs and the MP4s directly in ``d`` (sorted paths), less ``exclude`` (absolute paths)."""
    names = sorted(n for n in os.listdir(d) if os.path.isfile(os.path.join(d, n)))
    keep = [os.path.join(d, n) for n in names if os.path.abspath(os.path.join(d, n)) not in exclude]
    return ([p for p in keep if p.lower().endswith(".png")], [p for p in keep if p.lower().endswith(".mp4")])


def caption(path: str) -> str:
    """A picture's caption (HTML): its file name, what it shows, its size in pixels."""
    name = os.path.basename(path)
    what = CAPTIONS.get(name, os.path.splitext(name)[0].replace("_", " ").replace("-", " "))
    size = png_size(path)
    return f"<code>{esc(name)}</code> — {esc(what)}" + (f" · {size[0]}×{size[1]} px" if size else "")


def _group(name: str) -> str:
    return next((g for g, keys in _GROUPS if any(k in name.lower() for k in keys)), "Pictures")


def picture_blocks(pngs: list[str], base: str) -> list[tuple[str, str]]:
    """The pictures grouped by their file names (calibration, contact sheets, comparisons, plots, others);
    wide ones (≥ 1000 px or more than twice as wide as high) take a whole row."""
    blocks = []
    for group in [g for g, _ in _GROUPS] + ["Pictures"]:
        figs = []
        for p in (p for p in pngs if _group(os.path.basename(p)) == group):
            size = png_size(p)
            wide = bool(size and (size[0] >= 1000 or size[0] > 2.2 * size[1]))
            figs.append(figure(link(p, base), caption(p), size, wide))
        if figs:
            blocks.append((group if group != "Pictures" else "Other pictures",
                           f'<div class="gallery">{"".join(figs)}</div>'))
    return blocks


def video_block(mp4s: list[str], base: str) -> tuple[str, str] | None:
    """Every video side by side, each with its controls and caption."""
    if not mp4s:
        return None
    vids = "".join(video(link(p, base), caption(p)) for p in mp4s)
    return "Videos", f'<div class="gallery">{vids}</div>'


def files_block(d: str, base: str) -> tuple[str, str]:
    """Links to every file directly in ``d`` (the score tables' sources, the Markdown, the JSON)."""
    names = sorted(n for n in os.listdir(d) if os.path.isfile(os.path.join(d, n)) and not n.startswith("."))
    items = "".join(f'<li><a href="{esc(link(os.path.join(d, n), base))}">{esc(n)}</a></li>' for n in names)
    subdirs = sorted(n for n in os.listdir(d) if os.path.isdir(os.path.join(d, n)) and not n.startswith("."))
    more = f'<p class="note">Folders: {esc(", ".join(n + "/" for n in subdirs))}</p>' if subdirs else ""
    return "Files", f'<ul class="files">{items}</ul>{more}'
