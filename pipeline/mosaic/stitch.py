"""High-resolution, high-dynamic-range video mosaics from splayed telephoto cameras (SIG05 §4.1, figs. 6–7).

1. **Metering** (:func:`meter`): every camera's exposure register so that its frame's mean sits mid-range
   (fig. 6b), or one exposure for all (fig. 6a: the median camera's), or the four-exposure tiling of fig. 7
   (:data:`FOUR_EXPOSURE_STEPS` in 2×2 tiles of the mount, so every scene point is seen at all four).
2. **Registration** (:func:`register`): SIFT features and BestOf2Nearest matching from OpenCV's stitching
   ``detail`` module (Brown & Lowe's Autostitch, as the paper) between cameras whose designed views overlap,
   then a bundle adjustment of every camera's rotation and focal length on the matched rays
   (:func:`_adjust`), started from the mount's design. The scene is ≈ 120 m away and the cameras 34 mm apart:
   rotations alone explain neighbouring views to < 0.5 px (SIG05 §4.1).
3. **Compositing**: each camera's relative irradiance (:mod:`pipeline.mosaic.hdr`), flat-fielded
   (:func:`camera_irradiance`), warped into one rectilinear mosaic (the rig's forward view, the cameras' focal
   length). First the confidence-weighted average (:func:`composite`); it is the scene estimate from which
   every camera's veiling glare, measured on the lens chart (:mod:`pipeline.mosaic.lens`), is taken out of its frame
   (:func:`remove_veils`: where a camera clipped, the others saw the light that veiled it); then the
   multi-band blend of the paper, on float log irradiance, weighted by the confidence (× the lens's measured
   sharpness) (:func:`blend`, :mod:`pipeline.mosaic.blend`).

Host data only: frames, registers, the mount's design, the radiometric calibration and the lens chart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.calibration.flatfield import expand_flat_field
from pipeline.calibration.radiometric import SATURATION_DN
from pipeline.mosaic.hdr import InverseResponse, confidence
from pipeline.mosaic.lens import remove_glare, undistort
from sensors.registers import EXPOSURE_MAX_STEPS

__all__ = ["meter", "register", "camera_irradiance", "clipped_share", "composite", "remove_veils", "blend", "check_overlap", "mosaic_camera", "Registration", "Mosaic", "FOUR_EXPOSURE_STEPS", "METER_TARGET_DN",
           "METHODS"]

METHODS = ("uniform", "metered", "four-exposure")
METER_TARGET_DN = 110.0  #: a metered camera's mean, DN: mid-range of the usable 16–240 (CVPR04 §3.4)
METER_ITERATIONS = 5  #: captures per camera to settle its exposure
#: SIG05 §4.1, fig. 7: "one of four exposure times (0.20ms, 0.62ms, 1.4ms, and 3.07ms)": 1, 3, 7, 15 steps
FOUR_EXPOSURE_STEPS = ((1, 3), (7, 15))
SIFT_FEATURES = 2000  #: per camera
MATCH_CONFIDENCE = 0.3  #: BestOf2NearestMatcher's threshold (OpenCV's stitching default for SIFT)
MIN_FEATURES = 30  #: a camera with fewer keypoints (sky) is not matched
DESIGN_TOLERANCE_DEG = 0.6  #: a matched pair farther than this from the design's relative turn is a false match
#: (the cameras' orientation errors, σ 0.12° per axis, rarely put two neighbours 0.6° from their design)
PAIR_RESIDUAL_PX = 3.0  #: after the first adjustment, a pair whose matches still disagree by more is dropped
MAX_DEPARTURE_DEG = 1.0  #: a camera the adjustment turned farther than this from its design keeps its design


def meter(host, method: str, holes: dict[int, tuple[int, int]]) -> dict[int, int]:
    """Each camera's exposure in 205 µs steps for ``method`` (one of :data:`METHODS`); sets the host's
    registers. ``holes``: each camera's (row, column) on the mount (the four-exposure tiling)."""
    if method not in METHODS:
        raise SensorError(f"unknown metering {method!r}; choose one of {', '.join(METHODS)}")
    cams = range(host.n_cameras)
    if method == "four-exposure":
        steps = {k: FOUR_EXPOSURE_STEPS[holes[k][0] % 2][holes[k][1] % 2] for k in cams}
    else:
        steps = {k: host.registers(k).exposure for k in cams}
        for _ in range(METER_ITERATIONS):
            means = {k: float(v.mean()) for k, v in host.capture_rgb().items()}
            if method == "uniform":  # one exposure for all: the median camera's metering
                k_med = sorted(cams, key=lambda k: means[k])[len(means) // 2]
                s = _next_steps(steps[k_med], means[k_med])
                steps = {k: s for k in cams}
            else:
                steps = {k: _next_steps(steps[k], means[k]) for k in cams}
            for k in cams:
                host.set_registers(k, host.registers(k).with_(exposure=steps[k]))
    for k in cams:
        host.set_registers(k, host.registers(k).with_(exposure=steps[k]))
    return steps


def _next_steps(steps: int, mean_dn: float) -> int:
    """Proportional metering: the exposure that would put the mean at the target (halved when clipped)."""
    wanted = steps / 2 if mean_dn >= 250 else steps * METER_TARGET_DN / max(mean_dn, 1.0)
    return int(np.clip(round(wanted), 1, EXPOSURE_MAX_STEPS))


@dataclass(frozen=True)
class Registration:
    """Every camera's world → camera rotation (the mosaic's gauge: the design's on average) and intrinsic
    matrix K (focal length and principal point, px); the matches that registered them."""

    rotations: dict[int, np.ndarray]
    intrinsics: dict[int, np.ndarray]
    pairs: int
    matches: int
    adjusted: list[int]  #: the cameras the bundle adjustment placed (the others keep their design)


def register(images: dict[int, np.ndarray], nominal: dict[int, np.ndarray], focal_px: float,
             resolution: tuple[int, int]) -> Registration:
    """Rotations and focal lengths of the cameras from their 8-bit grey frames (``images``), the mount's
    designed rotations (``nominal``, world → camera) and the lens's nominal focal length; matches only pairs
    whose designed views overlap. Cameras outside the largest connected set of confident matches (a view of
    featureless sky), or that the adjustment turned more than :data:`MAX_DEPARTURE_DEG` from their design,
    keep their designed rotation, in the adjusted cameras' gauge."""
    import cv2  # noqa: PLC0415

    keys = sorted(images)
    w, h = resolution
    mask = check_overlap({k: nominal[k] for k in keys}, focal_px, resolution)
    finder = cv2.SIFT_create(SIFT_FEATURES)
    features = [cv2.detail.computeImageFeatures2(finder, images[k]) for k in keys]
    textured = [i for i, f in enumerate(features) if len(f.getKeypoints()) >= MIN_FEATURES]
    sub = [features[i] for i in textured]
    for j, f in enumerate(sub):
        f.img_idx = j
    matcher = cv2.detail_BestOf2NearestMatcher(False, MATCH_CONFIDENCE)
    pairwise = matcher.apply2(sub, np.ascontiguousarray(mask[np.ix_(textured, textured)]))
    matcher.collectGarbage()
    component = [textured[j] for j in np.ravel(cv2.detail.leaveBiggestComponent(sub, pairwise, 1.0))]
    if len(component) < 2:
        raise SensorError("no two cameras' views could be matched: the scene needs texture where views overlap")
    # the component's cameras matched again among themselves: the matcher's results depend on the set it is
    # given (reusing the first pass's pairs gave 186 pairs for 185 and another solution), so this is the pass
    # the scores were made with
    sub = [features[i] for i in component]
    for j, f in enumerate(sub):
        f.img_idx = j
    pairwise = cv2.detail_BestOf2NearestMatcher(False, MATCH_CONFIDENCE).apply2(
        sub, np.ascontiguousarray(mask[np.ix_(component, component)]))
    rotations_in, focal_in = _adjust([nominal[keys[i]] for i in component], focal_px, sub, pairwise, (w, h))
    adjusted = {keys[i]: R for i, R in zip(component, rotations_in, strict=True)}
    found = {keys[i]: _K(f, w, h) for i, f in zip(component, focal_in, strict=True)}
    gauge = _procrustes(list(adjusted.values()), [nominal[k] for k in adjusted])
    for k in list(adjusted):  # a wild solution (a weakly matched camera) is worse than the design
        turn = np.degrees(np.arccos(np.clip((np.trace((adjusted[k] @ gauge).T @ nominal[k]) - 1) / 2, -1, 1)))
        if turn > MAX_DEPARTURE_DEG or abs(found[k][0, 0] / focal_px - 1) > 0.05:
            del adjusted[k], found[k]
    if not adjusted:
        raise SensorError("the bundle adjustment placed no camera near its design: the matches are wrong")
    gauge = _procrustes(list(adjusted.values()), [nominal[k] for k in adjusted])
    rotations = {k: adjusted[k] @ gauge if k in adjusted else nominal[k] for k in keys}
    f_median = float(np.median([K[0, 0] for K in found.values()]))
    good = [m for m in pairwise if m.src_img_idx != m.dst_img_idx and m.confidence > 1.0]
    return Registration(rotations, {k: found.get(k, _K(f_median, w, h)) for k in keys}, len(good) // 2,
                        sum(int(np.sum(m.inliers_mask)) for m in good) // 2, sorted(adjusted))


def _adjust(nominal: list[np.ndarray], focal_px: float, features, pairwise, resolution) -> tuple[list, list]:
    """Bundle adjustment of every camera's rotation and focal length on the rays of the matched features
    (robust: Huber over 1 px), started from the design and held to it by a weak prior (a 100 px departure
    costs 1 px: it fixes the world's orientation, which the rays alone leave free). Pairs whose matches sit
    more than :data:`DESIGN_TOLERANCE_DEG` from the design's relative turn are false (a repeated pattern) and
    left out. (OpenCV's ray adjuster, given the same matches, false pairs included, left 96 cameras within a
    few pixels of their design.)"""
    from scipy.optimize import least_squares  # noqa: PLC0415
    from scipy.spatial.transform import Rotation  # noqa: PLC0415

    w, h = resolution
    n = len(nominal)
    R0 = np.stack(nominal)
    K0i = np.linalg.inv(_K(focal_px, w, h))
    ci, cj, xi, xj = [], [], [], []
    for m in pairwise:
        if not (0 <= m.src_img_idx < m.dst_img_idx and m.confidence > 1.0):
            continue
        kp_i, kp_j = features[m.src_img_idx].getKeypoints(), features[m.dst_img_idx].getKeypoints()
        pairs = [(kp_i[d.queryIdx].pt, kp_j[d.trainIdx].pt)
                 for d, ok in zip(m.getMatches(), np.ravel(m.inliers_mask), strict=True) if ok]
        a, b = (np.c_[np.array(p) + 0.5, np.ones(len(pairs))] for p in zip(*pairs, strict=True))
        # the design's homography between the two views: a pair far from it matched something else (a
        # repeated pattern); its camera errors are a few tenths of a degree
        H = _K(focal_px, w, h) @ R0[m.dst_img_idx] @ R0[m.src_img_idx].T @ K0i
        q = a @ H.T
        off = np.median(np.linalg.norm(q[:, :2] / q[:, 2:] - b[:, :2], axis=1))
        if off > focal_px * np.tan(np.radians(DESIGN_TOLERANCE_DEG)):
            continue
        ci += [m.src_img_idx] * len(pairs)
        cj += [m.dst_img_idx] * len(pairs)
        xi += [p[0] for p in pairs]
        xj += [p[1] for p in pairs]
    if not ci:
        raise SensorError("no confident matches between overlapping views: the scene needs texture there")
    ci, cj = np.array(ci), np.array(cj)
    xi = np.c_[np.array(xi) - [w / 2 - 0.5, h / 2 - 0.5], np.ones(len(ci))]  # OpenCV keypoints: centres at .0
    xj = np.c_[np.array(xj) - [w / 2 - 0.5, h / 2 - 0.5], np.ones(len(ci))]

    def rays(params, cams, x):
        omega, scale = params[: 3 * n].reshape(n, 3), 1 + params[3 * n:]
        R = Rotation.from_rotvec(omega[cams]).as_matrix() @ R0[cams]  # a turn of the camera from its design
        d = x / np.c_[scale[cams] * focal_px, scale[cams] * focal_px, np.ones(len(cams))]
        d = np.einsum("mji,mj->mi", R, d)  # world = Rᵀ·camera
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def residuals(params):
        r = focal_px * (rays(params, ci, xi) - rays(params, cj, xj)).ravel()
        return np.concatenate([r, 0.01 * focal_px * params[: 3 * n]])

    m = len(ci)
    sparsity = _sparsity(ci, cj, n)
    fit = least_squares(residuals, np.zeros(4 * n), jac_sparsity=sparsity, loss="huber", f_scale=1.0,
                        x_scale="jac", max_nfev=200)
    # a second pass without the pairs the first could not reconcile (false matches the design let through)
    per_match = np.linalg.norm(residuals(fit.x)[: 3 * m].reshape(m, 3), axis=1)
    pair = ci * n + cj
    bad = {p for p in np.unique(pair) if np.median(per_match[pair == p]) > PAIR_RESIDUAL_PX}
    if bad:
        keep = ~np.isin(pair, list(bad))
        ci, cj, xi, xj = ci[keep], cj[keep], xi[keep], xj[keep]
        m = len(ci)
        sparsity = _sparsity(ci, cj, n)
        fit = least_squares(residuals, fit.x, jac_sparsity=sparsity, loss="huber", f_scale=1.0, x_scale="jac",
                            max_nfev=200)
    omega, scale = fit.x[: 3 * n].reshape(n, 3), 1 + fit.x[3 * n:]
    R = Rotation.from_rotvec(omega).as_matrix() @ R0
    return list(R), list(focal_px * scale)


def _sparsity(ci: np.ndarray, cj: np.ndarray, n: int):
    """Which parameters (3 rotation + 1 focal per camera) each residual (3 per match, then 3 per camera's
    prior) depends on."""
    from scipy.sparse import lil_matrix  # noqa: PLC0415

    m = len(ci)
    out = lil_matrix((3 * m + 3 * n, 4 * n), dtype=np.uint8)
    rows = np.arange(m)
    for cams in (ci, cj):
        for a in range(3):
            for b in range(3):
                out[3 * rows + a, 3 * cams + b] = 1
            out[3 * rows + a, 3 * n + cams] = 1
    for a in range(3 * n):
        out[3 * m + a, a] = 1
    return out


def check_overlap(nominal: dict[int, np.ndarray], focal_px: float, resolution: tuple[int, int]) -> np.ndarray:
    """The designed-overlap mask (:func:`_overlap_mask`) of the cameras in ``nominal`` (index order); refuses a
    design in which some camera shares its view with no other, naming them."""
    keys = sorted(nominal)
    mask = _overlap_mask([nominal[k] for k in keys], focal_px, resolution)
    lonely = [k for k, row in zip(keys, mask, strict=True) if not row.any()]
    if lonely:
        raise SensorError(f"cameras {lonely} share no view with any other (a mosaic needs overlapping views): "
                          "splay the rig less or add cameras between them")
    return mask


def _overlap_mask(rotations: list[np.ndarray], focal_px: float, resolution: tuple[int, int]) -> np.ndarray:
    """(N, N) uint8: 1 where two cameras' designed optical axes are closer than their diagonal field of view."""
    w, h = resolution
    diagonal = 2 * np.arctan(np.hypot(w, h) / 2 / focal_px)
    axes = np.array([R[2] for R in rotations])
    angle = np.arccos(np.clip(axes @ axes.T, -1, 1))
    mask = (angle < diagonal).astype(np.uint8)
    np.fill_diagonal(mask, 0)
    return mask


def _procrustes(estimated: list[np.ndarray], nominal: list[np.ndarray]) -> np.ndarray:
    """The rotation G minimising Σ‖R̂_k·G − R_k‖ (the bundle adjustment leaves the world's orientation free)."""
    m = sum(e.T @ n for e, n in zip(estimated, nominal, strict=True))
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclass(frozen=True)
class Mosaic:
    """The composite: ``irradiance`` (H, W, 3) float32 (NaN where no camera's pixel was usable), ``weight``
    (H, W) the summed confidence, ``coverage`` (H, W) how many cameras saw each pixel (usable or not), and
    the rectilinear camera it is in: ``K`` (world → mosaic pixels, looking along +z)."""

    irradiance: np.ndarray
    weight: np.ndarray
    coverage: np.ndarray
    K: np.ndarray


def mosaic_camera(registration: Registration, resolution: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """The mosaic's K and size: the cameras' median focal length, every camera's footprint inside."""
    w, h = resolution
    f = float(np.median([K[0, 0] for K in registration.intrinsics.values()]))
    corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], float)
    pts = []
    for k, R in registration.rotations.items():
        Ki = np.linalg.inv(registration.intrinsics[k])
        d = corners @ Ki.T @ R  # rays in the world (R world → camera: d_world = Rᵀ d_cam)
        pts.append(f * d[:, :2] / d[:, 2:3])
    pts = np.concatenate(pts)
    lo, hi = pts.min(0), pts.max(0)
    half = np.maximum(-lo, hi)  # centred on the forward direction
    size = (int(np.ceil(2 * half[0])), int(np.ceil(2 * half[1])))
    return _K(f, *size), size


def _K(f: float, w: float, h: float) -> np.ndarray:
    return np.array([[f, 0.0, w / 2], [0.0, f, h / 2], [0.0, 0.0, 1.0]])


def camera_irradiance(frames: dict[int, np.ndarray], exposures_s: dict[int, float],
                      responses: dict[int, InverseResponse], flats: dict[int, np.ndarray],
                      lenses: dict | None = None, focal_px: float | None = None) -> tuple[dict, dict]:
    """Each camera's (H, W, 3) relative irradiance, flat-fielded, and its (H, W) confidence; with its lens's
    measured radial distortion (``lenses``, :class:`pipeline.mosaic.lens.LensMeasurement`, and the nominal
    ``focal_px``), both undistorted into the pinhole camera that registration and compositing assume (the
    corners a pincushion pushed out of the frame get no confidence)."""
    E, w = {}, {}
    for k, rgb in frames.items():
        h, wd = rgb.shape[:2]
        E[k] = responses[k].irradiance(rgb, exposures_s[k]) / expand_flat_field(flats[k], (wd, h))[..., None]
        E[k], w[k] = _pinhole(E[k], confidence(rgb), lenses and lenses[k], focal_px)
    return E, w


def _pinhole(image: np.ndarray, weight: np.ndarray, lens, focal_px: float | None):
    """A camera's image and its weight undistorted by its ``lens``'s measured radial distortion into the pinhole
    camera (the weight 0 where the frame was left); unchanged without a lens or a focal length."""
    if not lens or focal_px is None:
        return image, weight
    k1 = lens.radial_k1
    return undistort(image, k1, focal_px), undistort(weight, k1, focal_px, fill=0.0)


def clipped_share(frames: dict[int, np.ndarray], registration: Registration, K: np.ndarray, size: tuple[int, int],
                  lenses: dict | None = None, focal_px: float | None = None) -> np.ndarray:
    """(H, W) float32 in the mosaic camera (K, size): the share of the cameras seeing each pixel whose pixel
    there clipped high (a channel at or above :data:`~pipeline.calibration.radiometric.SATURATION_DN`),
    undistorted as :func:`camera_irradiance` undistorts; NaN where no camera sees it. Where the mosaic measured
    nothing, it tells saturated (drawn white) from too dark (drawn black) and from unseen."""
    clipped, seen = {}, {}
    for k, rgb in frames.items():
        m = (np.asarray(rgb) >= SATURATION_DN).any(-1).astype(np.float32)
        m, seen[k] = _pinhole(m, np.ones(m.shape, np.float32), lenses and lenses[k], focal_px)
        clipped[k] = np.repeat(m[..., None], 3, -1)
    return composite(clipped, seen, registration, K, size).irradiance[..., 0]


def _placement(registration: Registration, k: int, K: np.ndarray, resolution: tuple[int, int],
               size: tuple[int, int]):
    """Camera ``k``'s footprint in the mosaic: (camera → footprint homography, footprint size, its corner), or
    None outside it."""
    import cv2  # noqa: PLC0415

    w, h = resolution
    W, H = size
    Hk = K @ registration.rotations[k].T @ np.linalg.inv(registration.intrinsics[k])
    corners = cv2.perspectiveTransform(np.array([[[0, 0]], [[w, 0]], [[0, h]], [[w, h]]], np.float64), Hk)[:, 0]
    x0, y0 = np.maximum(np.floor(corners.min(0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(corners.max(0)).astype(int), [W, H])
    if x1 <= x0 or y1 <= y0:
        return None
    return np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) @ Hk, (int(x1 - x0), int(y1 - y0)), (int(x0), int(y0))


def _warped(registration: Registration, K: np.ndarray, size: tuple[int, int], E: dict, w: dict):
    """Per camera in the mosaic: (its irradiance, confidence and seen mask warped into its footprint, the
    footprint's corner)."""
    import cv2  # noqa: PLC0415

    for k in sorted(E):
        if k not in registration.rotations:
            continue
        h, wd = E[k].shape[:2]
        place = _placement(registration, k, K, (wd, h), size)
        if place is None:
            continue
        shift, roi, corner = place
        # the irradiance's border replicated, not mixed with black (a footprint's rim would read dark); its
        # confidence falls to 0 there
        yield (k, cv2.warpPerspective(E[k], shift, roi, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE),
               cv2.warpPerspective(w[k], shift, roi, flags=cv2.INTER_LINEAR, borderValue=0),
               cv2.warpPerspective(np.ones((h, wd), np.uint8), shift, roi, flags=cv2.INTER_NEAREST, borderValue=0),
               corner)


def composite(E: dict[int, np.ndarray], w: dict[int, np.ndarray], registration: Registration, K: np.ndarray,
              size: tuple[int, int]) -> Mosaic:
    """The single-band mosaic: Σ w·E / Σ w over the cameras (``E`` their relative irradiance, ``w`` their
    confidence, :func:`camera_irradiance`) in the mosaic camera (K, size)."""
    W, H = size
    num = np.zeros((H, W, 3), np.float64)
    den = np.zeros((H, W), np.float64)
    cover = np.zeros((H, W), np.int32)
    for _, E_w, w_w, seen, (x0, y0) in _warped(registration, K, size, E, w):
        y1, x1 = y0 + E_w.shape[0], x0 + E_w.shape[1]
        num[y0:y1, x0:x1] += w_w[..., None] * E_w
        den[y0:y1, x0:x1] += w_w
        cover[y0:y1, x0:x1] += seen
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den[..., None] > 1e-6, num / den[..., None], np.nan).astype(np.float32)
    return Mosaic(out, den.astype(np.float32), cover, K)


def remove_veils(E: dict[int, np.ndarray], w: dict[int, np.ndarray], lenses: dict, registration: Registration,
                 estimate: Mosaic) -> dict[int, np.ndarray]:
    """Each camera's irradiance without its lens's veiling glare (:func:`pipeline.mosaic.lens.remove_glare`, its
    ``lenses[k]`` measured on the chart). The light that made the veil is the camera's own where it measured
    it, and elsewhere — where it clipped — the scene as the ``estimate`` mosaic has it from the other cameras."""
    import cv2  # noqa: PLC0415

    scene = np.nan_to_num(estimate.irradiance)
    out = {}
    for k, Ek in E.items():
        lens = lenses[k]
        if k not in registration.rotations or lens.glare_fraction <= 0:
            out[k] = Ek
            continue
        h, wd = Ek.shape[:2]
        Hk = estimate.K @ registration.rotations[k].T @ np.linalg.inv(registration.intrinsics[k])
        back = cv2.warpPerspective(scene, Hk, (wd, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0)
        own = (w[k] > 0)[..., None] | (back.max(-1, keepdims=True) <= 0)
        out[k] = remove_glare(Ek, np.where(own, Ek, np.maximum(back, Ek)), lens.glare_fraction, lens.glare_scale_px)
    return out


#: the mosaic's bands: 3 (seams spread over ~16 px). Measured on the vista: with 5 (pipeline.mosaic.blend's default,
#: ~64 px) the four-exposure mosaic's median error was 0.043 stops, with 3 0.033 (as the single-band average's),
#: and the uniform one's 0.021 against 0.019
MOSAIC_BANDS = 3
LOG_FLOOR = 1e-6  #: the blend works on log irradiance: values below this share of the frame's median are raised to it


def blend(E: dict[int, np.ndarray], w: dict[int, np.ndarray], registration: Registration, K: np.ndarray,
          size: tuple[int, int], priority: dict[int, float] | None = None, bands: int = MOSAIC_BANDS,
          winner_take_all: bool = False) -> Mosaic:
    """The multi-band mosaic (Burt & Adelson; Brown & Lowe 2007 §6, as Autostitch and SIG05 §4.1) on log
    irradiance (an HDR image's bands do not ring negative), its weights the paper's modification: each
    camera's confidence, × its ``priority`` (its lens's measured sharpness, relative). Every band is the
    weighted mean of the cameras' bands, the coarse ones with the weights blurred to their scale, so exposure
    and vignetting seams spread out instead of showing. ``winner_take_all``: Brown & Lowe's weights instead, 1
    for the camera of the highest weight at each pixel (on the vista it kept one camera's noise and its
    systematic error where four would average them: larger errors, no sharper edges). Where the single-band
    average measured nothing, NaN; its weight and coverage are kept."""
    from pipeline.mosaic.blend import MultiBandBlender  # noqa: PLC0415

    W, H = size
    gain = {k: np.float32(v) for k, v in (priority or {}).items()}  # float32 throughout: a winner must equal the best
    best = np.zeros((H, W), np.float32)
    for k, _, w_w, _, (x0, y0) in (_warped(registration, K, size, E, w) if winner_take_all else ()):
        view = best[y0:y0 + w_w.shape[0], x0:x0 + w_w.shape[1]]
        np.maximum(view, w_w * gain.get(k, np.float32(1)), out=view)
    average = composite(E, w, registration, K, size)
    blender = MultiBandBlender(size, bands)
    for k, E_w, w_w, seen, (x0, y0) in _warped(registration, K, size, E, w):
        g = w_w * gain.get(k, np.float32(1))
        window = (slice(y0, y0 + g.shape[0]), slice(x0, x0 + g.shape[1]))
        # where this camera clipped or saw too little its coarse bands would spread that: the average stands in;
        # where no camera measured anything, the blender fills from the nearest data (no made-up values)
        consensus = average.irradiance[window]
        usable = w_w > 0
        filled = np.where(usable[..., None], E_w, np.nan_to_num(consensus))
        known = (seen > 0) & (usable | ~np.isnan(consensus[..., 0]))
        floor = LOG_FLOOR * max(float(np.median(E[k])), 1e-12)
        weight = ((g > 0) & (g >= best[window])).astype(np.float32) if winner_take_all else g
        blender.feed(np.log(np.maximum(filled, floor)), weight, known, (x0, y0))
    out = np.exp(blender.result()).astype(np.float32)
    out[np.isnan(average.irradiance[..., 0])] = np.nan
    return Mosaic(out, average.weight, average.coverage, K)
