"""COLMAP's text model (https://colmap.github.io/format.html): ``cameras.txt`` (one OPENCV camera per array
camera: fx fy cx cy k1 k2 p1 p2; COLMAP's pixel (0, 0) has its centre at (0.5, 0.5), as ours), ``images.txt``
(each image's world → camera rotation as a unit quaternion, w first, and translation), an empty
``points3D.txt``, and ``images/`` holding the frames. Read back with ``pycolmap.Reconstruction(DIR)``."""

from __future__ import annotations

import os

import numpy as np

from camarray.export.source import ExportSource

__all__ = ["write_colmap", "quaternion_wxyz"]


def quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w ≥ 0, of the rotation matrix ``R`` (Hamilton convention, COLMAP's)."""
    from scipy.spatial.transform import Rotation  # noqa: PLC0415

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return -q if w < 0 else q


def _g(v: float) -> str:
    return repr(float(v))  # shortest round-trip form: poses read back exactly


def write_colmap(src: ExportSource, out: str, image_name) -> list[str]:
    """The text model of ``src`` in ``out`` (images named by ``image_name(k)``, written by the caller); the
    files written, relative to ``out``. Camera and image ids are the array's camera index + 1."""
    w, h = src.resolution
    cams = [f"{k + 1} OPENCV {w} {h} " + " ".join(_g(v) for v in (c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2],
                                                                     c.k1, 0.0, 0.0, 0.0))
            for k, c in sorted(src.cameras.items())]
    images = []
    for k, c in sorted(src.cameras.items()):
        q, t = quaternion_wxyz(c.R), c.t
        images += [f"{k + 1} " + " ".join(_g(v) for v in (*q, *t)) + f" {k + 1} {image_name(k)}", ""]
    files = {"cameras.txt": ["# Camera list with one line of data per camera:",
                             "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
                             f"# Number of cameras: {len(cams)}", *cams],
             "images.txt": ["# Image list with two lines of data per image:",
                            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
                            "#   POINTS2D[] as (X, Y, POINT3D_ID)",
                            f"# Number of images: {len(src.cameras)}, mean observations per image: 0", *images],
             "points3D.txt": ["# 3D point list with one line of data per point:",
                              "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
                              "# Number of points: 0, mean track length: 0"]}
    for name, lines in files.items():
        with open(os.path.join(out, name), "w") as f:
            f.write("\n".join(lines) + "\n")
    return list(files)
