"""The camera rig: where each camera sits, where it looks, and its true intrinsics.

Physical model (Wilburn et al., CVPR 2004, §3.1 — "the paper" below):

* cameras are mounted on a laser-cut acrylic sheet with a 12×12 grid of holes at
  33 mm pitch (layouts: :mod:`simulator.layouts`), each board held by three spring-loaded screws that fine-tune its
  orientation;
* the 52-camera high-speed layout is an 8×8 block with three holes left empty at
  each corner (52 cameras, 251 mm maximum separation);
* the cameras are aimed "straight forward so their sensor planes are as parallel
  as possible" (§4), at a common object plane;
* lenses: 6 mm focal length on 6.2 µm pixels, 640×480 (OV8610-class sensor).

Conventions (also in the README's "Conventions" and ``tests/test_rig_timing.py``):

* world frame = rig frame, metres, x right, y down, z forward; the mount is the
  plane z = 0;
* camera frame = OpenCV: x right, y down, z along the optical axis;
* pixel (0, 0) covers [0, 1)×[0, 1); its centre is (0.5, 0.5); the intrinsic
  matrix K maps camera coordinates to these continuous pixel coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simulator.config import RigConfig, rig_config_from_dict, to_dict
from simulator.layouts import RIG_PRESETS, grid_holes

__all__ = ["Camera", "Rig", "build_rig"]


@dataclass(frozen=True)
class Camera:
    """One camera's true geometry (ground truth: the pipeline never reads it).

    ``R`` rotates world to camera coordinates, ``center_m`` is the centre of
    projection in world metres, ``K`` the 3×3 intrinsic matrix in pixels.
    ``hole`` is the (row, col) of its hole in the mount.
    """

    index: int
    hole: tuple[int, int]
    center_m: np.ndarray
    R: np.ndarray
    K: np.ndarray

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) → continuous pixel coordinates (N, 2)."""
        cam = (np.asarray(points_m, float) - self.center_m) @ self.R.T
        uvw = cam @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def plane_matrix(self, distance_m: float) -> np.ndarray:
        """3×3 map from object-plane coordinates (x, y, 1) at z = distance_m to pixels."""
        A = np.diag([1.0, 1.0, distance_m])
        return self.K @ self.R @ (A - np.outer(self.center_m, [0.0, 0.0, 1.0]))


@dataclass(frozen=True)
class Rig:
    """A planar array of cameras with one reference camera."""

    config: RigConfig
    cameras: tuple[Camera, ...]
    reference: int

    @property
    def positions_m(self) -> np.ndarray:
        return np.array([c.center_m for c in self.cameras])

    def homography_to_reference(self, camera: int, distance_m: float | None = None) -> np.ndarray:
        """True homography mapping ``camera``'s pixels to the reference camera's, for
        points on the object plane z = ``distance_m`` (default: the rig's). Normalised
        so that H[2, 2] = 1."""
        d = self.config.object_distance_m if distance_m is None else distance_m
        ref = self.cameras[self.reference]
        H = ref.plane_matrix(d) @ np.linalg.inv(self.cameras[camera].plane_matrix(d))
        return H / H[2, 2]

    def to_json(self) -> dict:
        """``rig.json``: the config, the reference and every camera's true geometry (simulator side only)."""
        return {
            "config": to_dict(self.config),
            "reference": self.reference,
            "cameras": [
                {
                    "index": c.index,
                    "hole": list(c.hole),
                    "center_m": c.center_m.tolist(),
                    "R": c.R.tolist(),
                    "K": c.K.tolist(),
                }
                for c in self.cameras
            ],
        }


    @classmethod
    def from_json(cls, data: dict) -> Rig:
        """The inverse of :meth:`to_json` (``rig.json`` → :class:`Rig`)."""
        cams = tuple(Camera(int(c["index"]), (int(c["hole"][0]), int(c["hole"][1])), np.array(c["center_m"], float),
                            np.array(c["R"], float), np.array(c["K"], float)) for c in data["cameras"])
        return cls(rig_config_from_dict(data["config"]), cams, int(data["reference"]))


def _rotation_xyz(angles_rad: np.ndarray) -> np.ndarray:
    """Small rotation from angles about the x, y and z axes (applied z·y·x)."""
    ax, ay, az = angles_rad
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _holes(cfg: RigConfig) -> list[tuple[int, int]]:
    if cfg.preset == "grid":
        holes = grid_holes(cfg.grid_rows, cfg.grid_cols)
    else:
        holes = RIG_PRESETS[cfg.preset]()
    if cfg.cameras is not None:
        holes = _central_subset(holes, cfg.cameras)
    return holes


def _central_subset(holes: list[tuple[int, int]], n: int) -> list[tuple[int, int]]:
    """The ``n`` holes nearest the layout's centroid, kept in row-major order."""
    pts = np.array(holes, float)
    d = np.linalg.norm(pts - pts.mean(0), axis=1)
    keep = sorted(np.argsort(d + 1e-9 * np.arange(len(holes)), kind="stable")[:n])
    return [holes[i] for i in keep]


def build_rig(cfg: RigConfig, rng: np.random.Generator) -> Rig:
    """Place the cameras of ``cfg`` and draw their manufacturing variation from ``rng``.

    Cameras are centred on the mount's layout centroid. Without variation every
    camera has the same K (principal point at the image centre) and R = I, so the
    plane-induced homographies are pure translations; with it, each camera gets an
    orientation error (σ = ``orientation_sigma_deg`` about each axis), a focal
    length error (relative σ ``focal_sigma_rel``) and a principal-point offset
    (σ ``principal_point_sigma_px`` per axis), recorded in the rig.
    """
    holes = _holes(cfg)
    rc = np.array(holes, float)
    centre = rc.mean(0)
    pitch = cfg.pitch_m
    w, h = cfg.resolution
    f_px = cfg.focal_length_m / cfg.pixel_pitch_at_resolution_m
    cams = []
    for i, (r, c) in enumerate(holes):
        pos = np.array([(c - centre[1]) * pitch, (r - centre[0]) * pitch, 0.0])
        if cfg.variation:
            angles = np.deg2rad(rng.normal(0.0, cfg.orientation_sigma_deg, 3))
            f = f_px * (1.0 + rng.normal(0.0, cfg.focal_sigma_rel))
            pp = rng.normal(0.0, cfg.principal_point_sigma_px, 2)
        else:
            angles, f, pp = np.zeros(3), f_px, np.zeros(2)
        K = np.array([[f, 0.0, w / 2 + pp[0]], [0.0, f, h / 2 + pp[1]], [0.0, 0.0, 1.0]])
        cams.append(Camera(i, (int(r), int(c)), pos, _rotation_xyz(angles), K))
    d = np.linalg.norm(rc - centre, axis=1)
    reference = int(np.argmin(d + 1e-9 * np.arange(len(holes))))
    return Rig(cfg, tuple(cams), reference)
