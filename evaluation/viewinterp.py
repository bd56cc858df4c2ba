"""Scoring interpolated views against the truth at the virtual (x, y, t) (SIG05 §5.2, fig. 10).

The truth at a virtual view is rendered afresh (:func:`simulator.views.render_views`): a camera with the
reference camera's intrinsics and orientation, at the place on the rig's plane the host's view position
names, exposed as the rig's cameras are, at the view's instant. The host names a place by its offset from the
reference camera on the reference plane (plane + parallax metres); the evaluation maps it onto the true rig
by the least-squares affine map from every calibrated camera's measured offset to its true centre. The
rendered view is then aligned to the reference camera's pixels on the reference plane with the *true*
homography, as the host aligns its sources with its calibrated ones, and seen through the ideal camera (the
fitted colour map, :func:`evaluation.metrics.ideal_camera_dn`).

Scores, over the pixels that the truth and *every* method cover (:func:`common_mask`: one set of pixels, so
that the methods are compared on the same ones):

* **IE**, the RMS interpolation error, DN (Baker et al. 2011, the Middlebury benchmark), over pixels and
  channels;
* **NIE**, the normalised interpolation error: √(mean ‖I − T‖² / (‖∇T‖² + ε)), ε = 1 DN² (the same);
* **FLIP** (``flip-evaluator``, LDR), on the 8-bit values as display values;
* **flow endpoint error**: for each of the four sources, the estimated correspondence δ_k against the true one
  (the surface point the virtual pixel sees, carried by its object's motion to the instant that source's
  rolling shutter sees it, projected by the true camera, aligned by the true homography), px; over all pixels
  and over the moving subject's;
* **ghost IE** (:func:`ghost_ie`), the ghosting measure on the subject: the IE over the pixels within
  :data:`GHOST_REACH_OF_WIDTH` of the image width of the subject's true pixels at the view (its true ids), the
  subject's own pixels included. A ghost — a second, fainter copy of the subject where it was at another instant
  or seen from another camera — falls mostly *beside* the true silhouette, on the background, where the IE over
  the subject's own pixels never looks; this region holds both the silhouette and the ghosts' places.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import ConfigError
from evaluation.metrics import ideal_camera_dn
from simulator.ground_truth import carry_points, pixel_rays
from simulator.rig import Camera, Rig

__all__ = ["TruthAtView", "world_from_plane", "virtual_camera", "homography_to_reference", "truth_at_views",
           "interpolation_errors", "flip_ldr", "true_displacement", "common_mask", "ghost_region", "ghost_ie",
           "score_views", "NIE_EPS_DN2", "GHOST_REACH_OF_WIDTH", "EXPECTED_ORDER"]

#: SIG05 §5.2, fig. 10, best first: (c) flow, (b) "a weighted blend of four views" of the staggered array, which
#: "shows much less ghosting" than (a) "a cross-dissolve between two subsequent frames" of one 30 Hz camera
EXPECTED_ORDER = ("flow", "blend", "one-camera dissolve")
NIE_EPS_DN2 = 1.0  #: NIE's ε, DN² (Baker et al. 2011, §4.1: "ε = 1.0" for 8-bit images)
#: the ghosting measure's reach beyond the subject's true pixels, a share of the image width (16 px at 320×240).
#: Ours: SIG05 §5.2 names ghosting without measuring it. Chosen to hold a ghost one 30 Hz frame period away: the
#: ball at eq. 1's 2 m/s, 0.8 m before the 3 m plane, moves ≈ 15 px per frame at 320×240 (README, "View
#: interpolation"), and a dissolve's copies lie at most a frame period from the view's instant.
GHOST_REACH_OF_WIDTH = 0.05


@dataclass(frozen=True)
class TruthAtView:
    """The truth at one virtual view, on the reference camera's pixels: ``ideal`` (H, W, 3) DN, ``covered``
    (H, W) bool, ``ids`` (H, W), ``points_m`` (H, W, 3) the world point each pixel sees (NaN: nothing), the
    virtual ``camera`` and the view's ``time_s``."""

    ideal: np.ndarray
    covered: np.ndarray
    ids: np.ndarray
    points_m: np.ndarray
    camera: Camera
    time_s: float


def world_from_plane(positions_m: dict[int, np.ndarray], rig: Rig) -> np.ndarray:
    """(3, 3) affine map A: a camera's host-measured offset (x, y, m) ↦ its true centre A·(x, y, 1), least
    squares over the cameras measured."""
    cams = sorted(positions_m)
    X = np.array([[*positions_m[k], 1.0] for k in cams])
    Y = np.array([rig.cameras[k].center_m for k in cams])
    return np.linalg.lstsq(X, Y, rcond=None)[0].T


def virtual_camera(rig: Rig, A: np.ndarray, offset_m: np.ndarray) -> Camera:
    """A camera with the reference camera's K and R at the true place of host offset ``offset_m``."""
    ref = rig.cameras[rig.reference]
    return Camera(-1, (-1, -1), A @ np.r_[np.asarray(offset_m, float), 1.0], ref.R, ref.K)


def homography_to_reference(rig: Rig, camera: Camera, distance_m: float) -> np.ndarray:
    """The true homography from ``camera``'s pixels to the reference camera's on the plane z = distance_m."""
    H = rig.cameras[rig.reference].plane_matrix(distance_m) @ np.linalg.inv(camera.plane_matrix(distance_m))
    return H / H[2, 2]


def truth_at_views(scene, rig: Rig, cameras: list[Camera], times_s: list[float], resolution: tuple[int, int],
                   exposure_s: float, render, seed: int, colour_map: np.ndarray, plane_m: float,
                   progress=lambda it: it) -> list[TruthAtView]:
    """Render every virtual camera at its instant and align it to the reference pixels."""
    import cv2  # noqa: PLC0415

    from simulator.views import render_views  # noqa: PLC0415

    w, h = resolution
    out = []
    for camera, view in zip(cameras, render_views(scene, cameras, times_s, resolution, exposure_s, render, seed,
                                                   progress), strict=True):
        H = homography_to_reference(rig, camera, plane_m)
        rgb = cv2.warpPerspective(view.rgb, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=np.nan)
        covered = np.isfinite(rgb).all(-1)
        v, u = np.mgrid[0:h, 0:w] + 0.5  # each reference pixel in the virtual camera: its ray and depth
        src = np.linalg.inv(H) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        su, sv = src[0] / src[2], src[1] / src[2]
        iu = np.clip(np.floor(su).astype(int), 0, w - 1)
        iv = np.clip(np.floor(sv).astype(int), 0, h - 1)
        depth, ids = view.depth_m[iv, iu], view.ids[iv, iu]
        o, d = pixel_rays(camera, su, sv)
        pts = o + d * (depth / (d @ camera.R[2]))[:, None]
        pts[~np.isfinite(depth)] = np.nan
        ideal = ideal_camera_dn(colour_map, np.nan_to_num(rgb))
        out.append(TruthAtView(ideal.astype(np.float32), covered, np.where(covered, ids.reshape(h, w), 0),
                               pts.reshape(h, w, 3), camera, view.time_s))
    return out


def true_displacement(scene, truth: TruthAtView, source: Camera, H_true: np.ndarray, trigger_s: float,
                      row_time_s: float, exposure_s: float) -> np.ndarray:
    """(H, W, 2) px: where, in the source aligned by its true homography, each reference pixel's surface point
    is seen, less the pixel — at the instant the source's rolling shutter sees it (its row's mid-exposure,
    found by two fixed-point steps); NaN where the truth sees nothing or a deforming object."""
    h, w = truth.ids.shape
    pts, ids = truth.points_m.reshape(-1, 3), truth.ids.reshape(-1)
    row = np.full(len(ids), h / 2)
    for _ in range(3):
        t = np.round(trigger_s + (row - 0.5) * row_time_s + exposure_s / 2, 7)  # 0.1 µs groups
        seen = source.project(np.nan_to_num(carry_points(scene, np.nan_to_num(pts), ids, truth.time_s, t)))
        row = seen[:, 1]
    carried = carry_points(scene, np.nan_to_num(pts), ids, truth.time_s, t)
    bad = ~np.isfinite(carried).all(1) | ~np.isfinite(pts).all(1)
    x = np.c_[source.project(np.nan_to_num(carried)), np.ones(len(ids))] @ H_true.T
    aligned = x[:, :2] / x[:, 2:]
    v, u = np.mgrid[0:h, 0:w] + 0.5
    disp = aligned - np.c_[u.ravel(), v.ravel()]
    disp[bad] = np.nan
    return disp.reshape(h, w, 2)


def interpolation_errors(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict:
    """RMS interpolation error (DN) and normalised interpolation error over ``mask`` (Baker et al. 2011)."""
    diff2 = np.sum((np.asarray(estimate, float) - truth) ** 2, -1)
    gy, gx = np.gradient(np.asarray(truth, float), axis=(0, 1))
    grad2 = np.sum(gx**2 + gy**2, -1)
    return {"ie_dn": float(np.sqrt(np.mean(diff2[mask]) / 3)),
            "nie": float(np.sqrt(np.mean(diff2[mask] / (grad2[mask] + NIE_EPS_DN2))))}


def flip_ldr(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> float:
    """Mean LDR-FLIP over ``mask`` of the 8-bit values (as display values in [0, 1])."""
    import flip_evaluator  # noqa: PLC0415

    ref = np.clip(np.nan_to_num(truth) / 255.0, 0, 1).astype(np.float32)
    test = np.clip(np.nan_to_num(estimate) / 255.0, 0, 1).astype(np.float32)
    error, _, _ = flip_evaluator.evaluate(ref, test, "LDR", applyMagma=False)
    return float(np.mean(np.asarray(error)[mask]))


def common_mask(truth: TruthAtView, made: dict) -> np.ndarray:
    """(H, W) bool: the pixels that the truth and every method in ``made`` {name: Interpolated} cover — the only
    pixels scored and shown."""
    mask = np.asarray(truth.covered, bool).copy()
    for m in made.values():
        mask &= (m.weight > 0) & np.isfinite(m.image).all(-1)
    return mask


def ghost_region(subject: np.ndarray, reach_px: float) -> np.ndarray:
    """(H, W) bool: the pixels within ``reach_px`` (Euclidean, pixel centre to pixel centre) of a ``subject``
    pixel, the subject's included; none when there is no subject."""
    import cv2  # noqa: PLC0415

    subject = np.asarray(subject, bool)
    if subject.ndim != 2:
        raise ConfigError(f"the subject's mask must be (H, W), got shape {subject.shape}")
    if not reach_px >= 0:
        raise ConfigError(f"the ghost region's reach {reach_px!r} px must be ≥ 0")
    if not subject.any():
        return np.zeros_like(subject)
    away = cv2.distanceTransform((~subject).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return away <= reach_px


def ghost_ie(estimate: np.ndarray, truth: np.ndarray, subject: np.ndarray, mask: np.ndarray,
             reach_px: float | None = None) -> float:
    """The ghosting measure, DN: the RMS error (over pixels and channels, as IE) of ``estimate`` against
    ``truth`` (both (H, W, 3) DN) over :func:`ghost_region` of the true ``subject`` (H, W) within ``mask`` (H, W);
    ``reach_px`` defaults to :data:`GHOST_REACH_OF_WIDTH` of the width. 0 for a perfect copy; NaN when the region
    holds no scored pixel."""
    estimate, truth = np.asarray(estimate, float), np.asarray(truth, float)
    if estimate.shape != truth.shape or estimate.ndim != 3 or np.shape(subject) != truth.shape[:2] \
            or np.shape(mask) != truth.shape[:2]:
        raise ConfigError(f"ghost IE needs an estimate and a truth of one shape (H, W, 3) and (H, W) masks, got "
                         f"{estimate.shape}, {truth.shape}, {np.shape(subject)} and {np.shape(mask)}")
    reach = GHOST_REACH_OF_WIDTH * truth.shape[1] if reach_px is None else reach_px
    region = ghost_region(subject, reach) & np.asarray(mask, bool)
    if not region.any():
        return float("nan")
    return interpolation_errors(estimate, truth, region)["ie_dn"]


def score_views(capture_dir: str, views_host, views: list[tuple], made: list[dict], truths: list[TruthAtView]) -> dict:
    """Every method's mean scores over the ``views`` (x, y, t s): ``made[i]`` {method: Interpolated} and
    ``truths[i]`` its truth, each scored over the pixels all of them cover (:func:`common_mask`; ``covered`` is
    their share); the ghost IE (:func:`ghost_ie`); the flow's endpoint error against the true correspondences of
    its four sources (and, for the blend, that of zero flow); the orderings by IE and by ghost IE against
    :data:`EXPECTED_ORDER`, and the views each method wins."""
    import scenes  # noqa: PLC0415
    from evaluation.truth import load_config, load_rig  # noqa: PLC0415
    from simulator.capture import load_render  # noqa: PLC0415

    cfg, rig = load_config(capture_dir), load_rig(capture_dir)
    manifest = load_render(capture_dir)[0]
    true_frames = {(f["camera"], f["frame"]): f for f in manifest["frames"]}
    scene = scenes.make_scene(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    moving = [o.object_id for o in scene.objects if not o.is_static]
    plane = cfg.rig.object_distance_m
    rows: dict[str, list[dict]] = {}
    for by_method, truth in zip(made, truths, strict=True):
        subject = np.isin(truth.ids, moving)
        mask = common_mask(truth, by_method)
        true_disp = {}
        for name, m in by_method.items():
            image = np.nan_to_num(m.image)
            s = {**interpolation_errors(image, truth.ideal, mask),
                 "ie_subject_dn": interpolation_errors(image, truth.ideal, mask & subject)["ie_dn"]
                 if (mask & subject).any() else float("nan"),
                 "ghost_ie_dn": ghost_ie(image, truth.ideal, subject, mask),
                 "flip": flip_ldr(m.image, truth.ideal, mask), "covered": float(mask.mean())}
            if name in ("flow", "blend"):
                s.update(_endpoint_errors(scene, rig, plane, true_frames, views_host, truth, m, mask, subject,
                                          true_disp))
            rows.setdefault(name, []).append(s)
    methods = {name: {k: float(np.nanmean([r[k] for r in rs])) for k in rs[0]} for name, rs in rows.items()}
    return {"views": len(views), "resolution": list(cfg.rig.resolution), "methods": methods,
            "per_view": [{"view": list(v), **{name: rows[name][i] for name in rows}} for i, v in enumerate(views)],
            "ordering": _orderings(methods, rows)}


def _endpoint_errors(scene, rig: Rig, plane_m: float, true_frames: dict, views_host, truth: TruthAtView, m,
                     mask: np.ndarray, subject: np.ndarray, true_disp: dict) -> dict:
    """The mean endpoint error (px) of ``m``'s correspondences in its four sources against the true ones, over
    the scored pixels and the subject's; ``true_disp`` caches each source's true displacement for the view."""
    from pipeline.viewinterp.stflow import displacement  # noqa: PLC0415

    errs, errs_subject = [], []
    for i, o, tau in zip(m.sources, m.offsets, m.taus, strict=True):
        f = views_host.frames[i]
        if i not in true_disp:
            tf = true_frames[(f.camera, f.frame)]
            true_disp[i] = true_displacement(scene, truth, rig.cameras[f.camera],
                                             rig.homography_to_reference(f.camera, plane_m), tf["trigger_s"],
                                             tf["row_time_s"], tf["exposure_s"])
        est = displacement(m.flow, o, tau) if m.flow is not None else np.zeros_like(true_disp[i])
        err = np.linalg.norm(est - true_disp[i], axis=-1)
        ok = mask & np.isfinite(err)
        errs.append(err[ok])
        errs_subject.append(err[ok & subject])
    both = np.concatenate(errs_subject)
    return {"endpoint_error_px": float(np.mean(np.concatenate(errs))),
            "endpoint_error_subject_px": float(np.mean(both)) if both.size else float("nan")}


def _orderings(methods: dict, rows: dict) -> dict:
    """The methods ranked by mean IE and by mean ghost IE, whether :data:`EXPECTED_ORDER`'s three come in its
    order, and per pair the views the first wins (lower IE, subject IE, ghost IE); the pairs: the expected
    order's, and the flow and the blend against any further baseline (the synchronous dissolve)."""
    expected = [k for k in EXPECTED_ORDER if k in methods]
    pairs = [(a, b) for i, a in enumerate(expected) for b in expected[i + 1:]]
    pairs += [(a, b) for b in methods if b not in EXPECTED_ORDER for a in expected[:2]]
    out = {}
    for key, name in (("ie_dn", "by_ie"), ("ghost_ie_dn", "by_ghost_ie")):
        order = sorted(methods, key=lambda k: methods[k][key])
        out[name] = order
        out[f"{name}_as_expected"] = [k for k in order if k in EXPECTED_ORDER] == list(EXPECTED_ORDER)
    out["as_expected"] = out["by_ie_as_expected"]
    out["views_won"] = {key: {f"{a} < {b}": int(sum(ra[key] < rb[key] for ra, rb in zip(rows[a], rows[b], strict=True)))
                              for a, b in pairs} for key in ("ie_dn", "ie_subject_dn", "ghost_ie_dn")}
    return out
