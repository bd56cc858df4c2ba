"""The paper's peer: OpenCV's stitching, the descendant of Autostitch (Brown & Lowe), with which SIG05 §4.1
stitched its mosaics — run on the same host frames as camarray's registration, after the same radiometric
linearisation, so the comparison is of registration alone.

* :func:`stitch_default` — ``cv2.Stitcher_create(cv2.Stitcher_PANORAMA)`` as a user would first try it, on
  8-bit frames.
* :func:`register_detail` — the ``cv2.detail`` pipeline configured as an expert would for this rig: SIFT,
  BestOf2Nearest matching restricted to the pairs whose designed views overlap, the homography-based first
  guess, then the cameras given the lens's known focal length and principal point and refined by
  ``BundleAdjusterRay`` (rotations and focal lengths), as :class:`~pipeline.mosaic.stitch.Registration`
  (OpenCV's model is rotation-only: no camera centres).

Host data only: frames, the mount's design, the lens's datasheet focal length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.mosaic.stitch import Registration, camera_matrix, gauge_rotation, match_views

__all__ = ["stitch_default", "register_detail", "DefaultStitch", "to_eight_bit"]

ADJUSTER_CONFIDENCE = 1.0  #: BundleAdjusterRay's pair-confidence threshold (OpenCV's stitching_detail default)


def to_eight_bit(light: dict[int, np.ndarray], stops: tuple[float, float]) -> dict[int, np.ndarray]:
    """Every camera's relative irradiance (H, W, 3) as 8-bit RGB through one log₂ mapping for all cameras:
    ``stops`` (lo, hi) of log₂ irradiance → 0 … 255. One mapping, not one per camera: OpenCV then sees the
    same brightness for the same radiance in every view (its exposure compensation has nothing to undo)."""
    lo, hi = stops
    return {k: np.clip((np.log2(np.maximum(E, 2.0**-30)) - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)
            for k, E in light.items()}


@dataclass(frozen=True)
class DefaultStitch:
    """What ``cv2.Stitcher`` (PANORAMA) returned: its status, the 8-bit panorama (None on failure, and why), the
    cameras it kept (indices into the frames given) and their estimated world → camera rotations and K."""

    status: int  #: cv2.Stitcher's status; −1 where it raised an error
    panorama: np.ndarray | None
    kept: list[int]
    rotations: dict[int, np.ndarray]
    intrinsics: dict[int, np.ndarray]
    failure: str = ""  #: why it returned no panorama


def stitch_default(images: dict[int, np.ndarray]) -> DefaultStitch:
    """``cv2.Stitcher_create(cv2.Stitcher_PANORAMA).stitch`` on the 8-bit RGB ``images``, every default kept.
    Its cameras are in its own work scale (OpenCV registers at 0.6 Mpx: full scale here) and world frame."""
    import cv2  # noqa: PLC0415

    keys = sorted(images)
    stitcher = cv2.Stitcher_create(cv2.Stitcher_PANORAMA)
    try:
        status, pano = stitcher.stitch([cv2.cvtColor(images[k], cv2.COLOR_RGB2BGR) for k in keys])
    except cv2.error as e:  # e.g. FLANN's assertion on a view of featureless sky: what a user would meet
        return DefaultStitch(-1, None, [], {}, {}, str(e).strip().splitlines()[-1])
    if status != cv2.Stitcher_OK:
        return DefaultStitch(int(status), None, [], {}, {}, f"status {int(status)}")
    kept = [keys[i] for i in np.ravel(stitcher.component())]
    rotations = {k: np.asarray(c.R, float).T for k, c in zip(kept, stitcher.cameras(), strict=True)}
    intrinsics = {k: np.asarray(c.K(), float) for k, c in zip(kept, stitcher.cameras(), strict=True)}
    return DefaultStitch(int(status), cv2.cvtColor(pano, cv2.COLOR_BGR2RGB), kept, rotations, intrinsics)


#: the expert's two configurations of OpenCV's bundle adjustment: the ray adjuster (rotations and focal lengths, as
#: stitching_detail's default) and the reprojection adjuster holding the lens's known focal length and principal
#: point (rotations only: the refinement mask empty)
ADJUSTERS = ("ray adjuster", "reprojection adjuster, known focal length")


def register_detail(images: dict[int, np.ndarray], nominal: dict[int, np.ndarray], focal_px: float,
                    resolution: tuple[int, int]) -> dict[str, Registration]:
    """The expert's ``cv2.detail`` registrations of the 8-bit grey ``images``, one per :data:`ADJUSTERS`:
    features and matches as :func:`pipeline.mosaic.stitch.register` makes them (:func:`~pipeline.mosaic.stitch.match_views`,
    every camera matched however few its keypoints), OpenCV's estimator and bundle
    adjusters instead of camarray's. Cameras outside the largest matched set keep their designed rotation, in
    the adjusted ones' gauge (the design's on average, as camarray's)."""
    import cv2  # noqa: PLC0415

    keys = sorted(images)
    w, h = resolution
    index, features, pairwise = match_views(images, nominal, focal_px, resolution, min_features=0)
    component = [keys[i] for i in index]
    good = [m for m in pairwise if m.src_img_idx < m.dst_img_idx and m.confidence > ADJUSTER_CONFIDENCE]
    counts = (len(good), sum(int(np.sum(m.inliers_mask)) for m in good))
    out = {}
    for name in ADJUSTERS:
        ok, cameras = cv2.detail_HomographyBasedEstimator().apply(features, pairwise, None)
        if not ok:
            raise SensorError("OpenCV's homography-based estimator failed on these matches")
        for cam in cameras:  # the expert's prior: the lens's known focal length and principal point
            cam.R = cam.R.astype(np.float32)
            cam.focal, cam.ppx, cam.ppy, cam.aspect = focal_px, w / 2, h / 2, 1.0
        if name == ADJUSTERS[0]:
            adjuster = cv2.detail_BundleAdjusterRay()
        else:
            adjuster = cv2.detail_BundleAdjusterReproj()
            adjuster.setRefinementMask(np.zeros((3, 3), np.uint8))  # nothing of K refined: rotations only
        adjuster.setConfThresh(ADJUSTER_CONFIDENCE)
        ok, cameras = adjuster.apply(features, pairwise, cameras)
        if not ok:
            raise SensorError(f"OpenCV's bundle adjustment ({name}) failed on these matches")
        found = {k: np.asarray(cameras[i].R, float).T for i, k in enumerate(component)}  # OpenCV's R: camera → world
        focal = {k: float(cameras[i].focal) for i, k in enumerate(component)}
        gauge = gauge_rotation(list(found.values()), [nominal[k] for k in found])
        rotations = {k: found[k] @ gauge if k in found else nominal[k] for k in keys}
        f_median = float(np.median(list(focal.values())))
        out[name] = Registration(rotations, {k: camera_matrix(focal.get(k, f_median), w, h) for k in keys}, *counts,
                                 sorted(found))
    return out
