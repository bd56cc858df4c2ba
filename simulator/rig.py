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

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from simulator.config import RIG_PRESET_TABLE, CameraSpec, RigConfig, rig_config_from_dict, to_dict
from simulator.constants import NATIVE_RESOLUTION
from simulator.layouts import RIG_PRESETS, grid_holes
from simulator.optics import LensOptics

__all__ = ["Camera", "Rig", "build_rig", "camera_specs"]


@dataclass(frozen=True)
class Camera:
    """One camera's true geometry (ground truth: the pipeline never reads it).

    ``R`` rotates world to camera coordinates, ``center_m`` is the centre of
    projection in world metres, ``K`` the 3×3 intrinsic matrix in pixels.
    ``hole`` is the (row, col) of its hole in the mount; ``optics`` its lens's blur and glare
    (:mod:`simulator.optics`).
    """

    index: int
    hole: tuple[int, int]
    center_m: np.ndarray
    R: np.ndarray
    K: np.ndarray
    optics: LensOptics = LensOptics()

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
                    **({} if c.optics.ideal else {"optics": dataclasses.asdict(c.optics)}),
                }
                for c in self.cameras
            ],
        }


    @classmethod
    def from_json(cls, data: dict) -> Rig:
        """The inverse of :meth:`to_json` (``rig.json`` → :class:`Rig`)."""
        cams = tuple(Camera(int(c["index"]), (int(c["hole"][0]), int(c["hole"][1])), np.array(c["center_m"], float),
                            np.array(c["R"], float), np.array(c["K"], float), LensOptics(**c.get("optics", {})))
                     for c in data["cameras"])
        return cls(rig_config_from_dict(data["config"]), cams, int(data["reference"]))


def _rotation_xyz(angles_rad: np.ndarray) -> np.ndarray:
    """Small rotation from angles about the x, y and z axes (applied z·y·x)."""
    ax, ay, az = angles_rad
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _splay(spec: CameraSpec) -> np.ndarray:
    """The turn of a camera from its aim (base-camera → camera rotation): pan right by ``yaw_deg`` (about the
    vertical), then tilt down by ``pitch_deg`` (about its own, still level, x axis), then roll by ``roll_deg``
    (its x axis toward its y). A column of cameras that differ only in pitch is a fan of exactly those angles."""
    y, p, r = np.deg2rad([spec.yaw_deg, spec.pitch_deg, spec.roll_deg])
    z = np.array([np.sin(y) * np.cos(p), np.sin(p), np.cos(y) * np.cos(p)])
    x = np.array([np.cos(y), 0.0, -np.sin(y)])
    down = np.cross(z, x)
    return np.stack([np.cos(r) * x + np.sin(r) * down, -np.sin(r) * x + np.cos(r) * down, z])


def _look_at(position_m: np.ndarray, target_m: np.ndarray) -> np.ndarray:
    """World → camera rotation of a camera at ``position_m`` whose optical axis passes through ``target_m``,
    its x axis kept level (perpendicular to the world's y): the OpenCV camera frame."""
    z = target_m - position_m
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def _nearest_centre(points: np.ndarray, n: int) -> list[int]:
    """Indices of the ``n`` points nearest their centroid, in their order (ties: the earlier)."""
    d = np.linalg.norm(points - points.mean(0), axis=1)
    return sorted(np.argsort(d + 1e-9 * np.arange(len(points)), kind="stable")[:n])


def _layout(cfg: RigConfig) -> tuple[list[tuple[int, int]], list[CameraSpec], np.ndarray]:
    """Every camera's hole, spec and the points the reference is chosen by (nearest their centroid): a
    preset's holes on its grid spacing, centred on their centroid, or a rig file's cameras (hole (0, i));
    only the ``cameras`` nearest the centre."""
    if cfg.preset == "file":
        specs = list(cfg.specs)
        points = np.array([s.position_m for s in specs], float)[:, :2]
        keep = _nearest_centre(points, cfg.cameras) if cfg.cameras is not None else range(len(specs))
        return [(0, int(i)) for i in keep], [specs[i] for i in keep], points[list(keep)]
    preset = RIG_PRESET_TABLE[cfg.preset]
    holes = (grid_holes(*(preset.grid or (cfg.grid_rows, cfg.grid_cols))) if preset.holes == "grid"
             else RIG_PRESETS[preset.holes]())
    if cfg.cameras is not None:
        holes = [holes[i] for i in _nearest_centre(np.array(holes, float), cfg.cameras)]
    rc = np.array(holes, float)
    rc -= rc.mean(0)
    step = (0.0, 0.0)
    if preset.splay_overlap is not None:
        w, h = (n * cfg.pixel_pitch_m for n in NATIVE_RESOLUTION)  # the sensor, m: binning keeps the view
        step = tuple(2 * math.degrees(math.atan(side / 2 / cfg.default_lens.focal_length_m)) * (1 - preset.splay_overlap)
                     for side in (w, h))
    specs = [CameraSpec((c * cfg.spacing_m, r * cfg.spacing_m, 0.0), yaw_deg=c * step[0], pitch_deg=r * step[1])
             for r, c in rc]
    return [(int(r), int(c)) for r, c in holes], specs, rc


def camera_specs(cfg: RigConfig) -> list[CameraSpec]:
    """Each camera's spec, in camera index order."""
    return _layout(cfg)[1]


def _designed_rotation(cfg: RigConfig, spec: CameraSpec) -> np.ndarray:
    """World → camera rotation as the mount was designed: aimed (or straight), then splayed."""
    aim = cfg.aim_distance_m
    pos = np.array(spec.position_m, float)
    base = np.eye(3) if np.isinf(aim) else _look_at(pos, np.array([0.0, 0.0, aim]))
    return _splay(spec) @ base


def design_rotations(cfg: RigConfig) -> list[np.ndarray]:
    """Each camera's designed world → camera rotation (its aim and splay, without the manufacturing
    variation): what the host knows of where the cameras point."""
    return [_designed_rotation(cfg, spec) for spec in camera_specs(cfg)]


def _draw_optics(lens, cfg: RigConfig, rng: np.random.Generator) -> LensOptics:
    """One camera's lens quality: its model's, varied lens to lens (unless the rig has no variation)."""
    pitch = cfg.pixel_pitch_at_resolution_m
    blur, glare, radial = (rng.normal(0.0, 1.0, 3) if cfg.variation else np.zeros(3))
    return LensOptics(blur_sigma_px=float(max(lens.blur_sigma_m * (1 + lens.blur_sigma_rel * blur), 0.0) / pitch),
                      glare_fraction=float(np.clip(lens.glare_fraction * (1 + lens.glare_fraction_rel * glare), 0, 0.5)),
                      glare_scale_px=float(lens.glare_scale_m / pitch),
                      radial_k1=float(max(lens.radial_k1 * (1 + lens.radial_k1_rel * radial), 0.0)))


def build_rig(cfg: RigConfig, rng: np.random.Generator) -> Rig:
    """Place the cameras of ``cfg`` and draw their manufacturing variation from ``rng``.

    Each camera is aimed at the point ``(0, 0, cfg.aim_distance_m)`` of the rig's axis (straight forward when
    that is infinite), then turned by its spec's yaw, pitch and roll (a splay); its K comes from its lens.
    Without variation, a straight-forward rig has R = I for every camera and the principal point at the
    image centre, so the plane-induced homographies are pure translations; with it, each camera gets an
    orientation error (σ = ``orientation_sigma_deg`` about each axis), a focal length error (relative σ
    ``focal_sigma_rel``) and a principal-point offset (σ ``principal_point_sigma_px`` per axis), recorded in
    the rig.
    """
    holes, specs, points = _layout(cfg)
    w, h = cfg.resolution
    cams = []
    for i, (hole, spec) in enumerate(zip(holes, specs, strict=True)):
        pos = np.array(spec.position_m, float)
        f_px = (spec.lens or cfg.default_lens).focal_length_m / cfg.pixel_pitch_at_resolution_m
        designed = _designed_rotation(cfg, spec)
        if cfg.variation:
            angles = np.deg2rad(rng.normal(0.0, cfg.orientation_sigma_deg, 3))
            f = f_px * (1.0 + rng.normal(0.0, cfg.focal_sigma_rel))
            pp = rng.normal(0.0, cfg.principal_point_sigma_px, 2)
        else:
            angles, f, pp = np.zeros(3), f_px, np.zeros(2)
        K = np.array([[f, 0.0, w / 2 + pp[0]], [0.0, f, h / 2 + pp[1]], [0.0, 0.0, 1.0]])
        cams.append(Camera(i, hole, pos, _rotation_xyz(angles) @ designed, K))
    lenses = [spec.lens or cfg.default_lens for spec in specs]
    if not all(lens.ideal for lens in lenses):  # drawn after the geometry: rigs of ideal lenses draw as before
        cams = [dataclasses.replace(c, optics=_draw_optics(lens, cfg, rng)) for c, lens in zip(cams, lenses, strict=True)]
    reference = cfg.reference_camera if cfg.reference_camera is not None else int(_nearest_centre(points, 1)[0])
    return Rig(cfg, tuple(cams), reference)
