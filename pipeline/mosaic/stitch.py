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

__all__ = ["meter", "follow_exposures", "register", "match_views", "camera_matrix", "gauge_rotation", "exposures_seen", "tiling_gaps", "camera_irradiance", "clipped_share", "composite", "remove_veils", "blend", "check_overlap", "mosaic_camera", "Registration", "Mosaic", "FOUR_EXPOSURE_STEPS", "METER_TARGET_DN",
           "METHODS"]

METHODS = ("uniform", "metered", "four-exposure")
METER_TARGET_DN = 110.0  #: a metered camera's mean, DN: mid-range of the usable 16–240 (CVPR04 §3.4)
METER_ITERATIONS = 5  #: captures per camera to settle its exposure
#: video auto-exposure changes a camera's exposure only when the change brings its frame's mean at least this
#: many stops closer to the target (a third of a stop, the usual AE step): a mean that drifts by less — a
#: passing object, noise — keeps the exposure, so the mosaic's brightness does not flicker frame to frame; and
#: since a step must bring the mean *closer*, a short exposure (1 ↔ 2 steps is a whole stop) cannot oscillate
METER_DEADBAND_STOPS = 1.0 / 3.0
#: SIG05 §4.1, fig. 7: "one of four exposure times (0.20ms, 0.62ms, 1.4ms, and 3.07ms)": 1, 3, 7, 15 steps
FOUR_EXPOSURE_STEPS = ((1, 3), (7, 15))
SIFT_FEATURES = 2000  #: per camera
MATCH_CONFIDENCE = 0.3  #: BestOf2NearestMatcher's threshold (OpenCV's stitching default for SIFT)
MIN_FEATURES = 30  #: a camera with fewer keypoints (sky) is not matched
DESIGN_TOLERANCE_DEG = 0.6  #: a matched pair farther than this from the design's relative turn is a false match
#: (the cameras' orientation errors, σ 0.12° per axis, rarely put two neighbours 0.6° from their design)
PAIR_RESIDUAL_PX = 3.0  #: after the first adjustment, a pair whose matches still disagree by more is dropped
MAX_DEPARTURE_DEG = 1.0  #: a camera the adjustment turned farther than this from its design keeps its design
#: the focal lengths' prior: the lens's nominal one, within its tolerance (relative σ; the rig's lenses are drawn
#: with 0.3 %, simulator.config.RigConfig.focal_sigma_rel). A narrow view barely shows its own scale: every focal
#: length × (1 + ε) with every relative turn ÷ (1 + ε) explains the matches as well, so without it the scale drifts
FOCAL_TOLERANCE_REL = 0.003
#: ... and their mean held at the datasheet's (one batch of one lens model): the mosaic's angular scale. The
#: views' overlaps leave it almost free, and matches a few hundredths of a pixel off were enough to pull it 0.09 %
#: (1.4 px of ray error at the mount's edges, 96 cameras); this weight makes a 10⁻⁵ departure of the mean cost 1 px
BATCH_SCALE_PX = 1e5
MATCH_SIGMA_PX = 0.3  #: a matched keypoint's uncertainty, px: the weight of the priors against the matches
MAX_ITERATIONS = 100  #: the adjustment's iterations at most
CONVERGED_REL = 1e-10  #: it stops when an iteration lowers the cost by less than this share
FINITE_STEP = 1e-7  #: the Jacobian's finite-difference step, radians and relative focal length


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


def follow_exposures(method: str, steps: dict[int, int], frames: dict[int, np.ndarray]) -> dict[int, int]:
    """Video auto-exposure: each camera's exposure (205 µs steps) for the next frame, from this frame's 8-bit
    ``frames`` captured at ``steps``: one metering step per frame, taken only when it brings the mean at least
    :data:`METER_DEADBAND_STOPS` closer to the target (a clipped frame's exposure always halves). The
    four-exposure tiling keeps its designed exposures, so it cannot flicker."""
    if method not in METHODS:
        raise SensorError(f"unknown metering {method!r}; choose one of {', '.join(METHODS)}")
    if method == "four-exposure":
        return dict(steps)
    means = {k: float(v.mean()) for k, v in frames.items()}

    def step(k: int) -> int:
        wanted = _next_steps(steps[k], means[k])
        if means[k] >= 250:
            return wanted
        now = abs(np.log2(max(means[k], 1.0) / METER_TARGET_DN))
        then = abs(np.log2(max(means[k], 1.0) * wanted / steps[k] / METER_TARGET_DN))
        return wanted if now - then >= METER_DEADBAND_STOPS else steps[k]

    if method == "uniform":  # one exposure for all, the median camera's
        s = step(sorted(means, key=lambda k: means[k])[len(means) // 2])
        return {k: s for k in steps}
    return {k: step(k) for k in steps}


def _next_steps(steps: int, mean_dn: float) -> int:
    """Proportional metering: the exposure that would put the mean at the target (halved when clipped)."""
    wanted = steps / 2 if mean_dn >= 250 else steps * METER_TARGET_DN / max(mean_dn, 1.0)
    return int(np.clip(round(wanted), 1, EXPOSURE_MAX_STEPS))


@dataclass(frozen=True)
class Registration:
    """Every camera's world → camera rotation (the mosaic's gauge: the design's on average) and intrinsic
    matrix K (focal length and principal point, px); the matches that registered them. With the cameras'
    designed centres (``centres_m``, m) and a plane's depth (``plane_m``, m), views are related through that
    plane (parallax at its depth included); without them, by rotations alone (a scene at infinity)."""

    rotations: dict[int, np.ndarray]
    intrinsics: dict[int, np.ndarray]
    pairs: int
    matches: int
    adjusted: list[int]  #: the cameras the bundle adjustment placed (the others keep their design)
    centres_m: dict[int, np.ndarray] | None = None
    plane_m: float = float("inf")

    def to_mosaic(self, k: int, K: np.ndarray) -> np.ndarray:
        """3×3: camera ``k``'s pixels → the pixels of a camera ``K`` at the world's origin looking along +z,
        through the plane z = :attr:`plane_m` (a pixel's ray from the camera's centre meets it at
        c + (D − c_z)·d/d_z, which in homogeneous form is ((D − c_z)·I + c·e_zᵀ)·d)."""
        through = np.eye(3)
        if self.centres_m is not None and np.isfinite(self.plane_m):
            c = np.asarray(self.centres_m[k], float)
            through = (self.plane_m - c[2]) * np.eye(3) + np.outer(c, [0.0, 0.0, 1.0])
        return K @ through @ self.rotations[k].T @ np.linalg.inv(self.intrinsics[k])


def register(images: dict[int, np.ndarray], nominal: dict[int, np.ndarray], focal_px: float,
             resolution: tuple[int, int], centres_m: dict[int, np.ndarray] | None = None,
             plane_m: float = float("inf")) -> Registration:
    """Rotations and focal lengths of the cameras from their 8-bit grey frames (``images``), the mount's
    designed rotations (``nominal``, world → camera) and the lens's nominal focal length; matches only pairs
    whose designed views overlap. With the mount's designed camera centres (``centres_m``) and the depth of
    the plane the frames see (``plane_m``: a registration wall, or the object plane of a far scene), every
    match is a point of that plane (each camera's parallax at its depth is modelled, not absorbed into its
    rotation); otherwise the scene is taken to be at infinity. Cameras outside the largest connected set of confident matches (a view of
    featureless sky), or that the adjustment turned more than :data:`MAX_DEPARTURE_DEG` from their design,
    keep their designed rotation, in the adjusted cameras' gauge."""
    keys = sorted(images)
    w, h = resolution
    component, sub, pairwise = match_views(images, nominal, focal_px, resolution)
    centres = None if centres_m is None else [np.asarray(centres_m[keys[i]], float) for i in component]
    rotations_in, focal_in = _adjust([nominal[keys[i]] for i in component], focal_px, sub, pairwise, (w, h),
                                     centres, plane_m)
    adjusted = {keys[i]: R for i, R in zip(component, rotations_in, strict=True)}
    found = {keys[i]: camera_matrix(f, w, h) for i, f in zip(component, focal_in, strict=True)}
    gauge = gauge_rotation(list(adjusted.values()), [nominal[k] for k in adjusted])
    for k in list(adjusted):  # a wild solution (a weakly matched camera) is worse than the design
        turn = np.degrees(np.arccos(np.clip((np.trace((adjusted[k] @ gauge).T @ nominal[k]) - 1) / 2, -1, 1)))
        if turn > MAX_DEPARTURE_DEG or abs(found[k][0, 0] / focal_px - 1) > 0.05:
            del adjusted[k], found[k]
    if not adjusted:
        raise SensorError("the bundle adjustment placed no camera near its design: the matches are wrong")
    gauge = gauge_rotation(list(adjusted.values()), [nominal[k] for k in adjusted])
    rotations = {k: adjusted[k] @ gauge if k in adjusted else nominal[k] for k in keys}
    f_median = float(np.median([K[0, 0] for K in found.values()]))
    good = [m for m in pairwise if m.src_img_idx != m.dst_img_idx and m.confidence > 1.0]
    return Registration(rotations, {k: found.get(k, camera_matrix(f_median, w, h)) for k in keys}, len(good) // 2,
                        sum(int(np.sum(m.inliers_mask)) for m in good) // 2, sorted(adjusted),
                        None if centres_m is None else {k: np.asarray(centres_m[k], float) for k in keys}, plane_m)


def match_views(images: dict[int, np.ndarray], nominal: dict[int, np.ndarray], focal_px: float,
                resolution: tuple[int, int], min_features: int = MIN_FEATURES) -> tuple[list[int], list, list]:
    """SIFT features of every camera's 8-bit grey frame (``images``) and BestOf2Nearest matches between the
    cameras whose designed views overlap — of those with at least ``min_features`` keypoints (fewer: a view
    of featureless sky) — kept to the largest connected set of confident pairs. Returns that set (indices
    into the sorted cameras), its features and its pairwise matches."""
    import cv2  # noqa: PLC0415

    keys = sorted(images)
    mask = check_overlap({k: nominal[k] for k in keys}, focal_px, resolution)
    finder = cv2.SIFT_create(SIFT_FEATURES)
    features = [cv2.detail.computeImageFeatures2(finder, images[k]) for k in keys]
    textured = [i for i, f in enumerate(features) if len(f.getKeypoints()) >= min_features]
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
    return component, sub, pairwise


def _adjust(nominal: list[np.ndarray], focal_px: float, features, pairwise, resolution,
            centres: list[np.ndarray] | None = None, plane_m: float = float("inf")) -> tuple[list, list]:
    """Bundle adjustment of every camera's rotation and focal length on the matched features
    (:class:`_PlaneBundle`), started from the design, robust (Huber over 1 px); then again without the pairs
    the first pass could not reconcile to :data:`PAIR_RESIDUAL_PX` (false matches the design let through).
    (OpenCV's ray adjuster, given the same matches, false pairs included, left 96 cameras within a few pixels
    of their design.)"""
    from scipy.spatial.transform import Rotation  # noqa: PLC0415

    R0 = np.stack(nominal)
    n = len(nominal)
    finite = centres is not None and np.isfinite(plane_m)
    bundle = _PlaneBundle(R0, np.stack(centres) / plane_m if finite else np.zeros((n, 3)), focal_px,
                          *_matched_rays(features, pairwise, R0, focal_px, resolution))
    m = len(bundle.ci)
    everything = np.arange(m)
    params = _levenberg_marquardt(lambda x: bundle.residuals(x, everything), lambda x: bundle.jacobian(x, everything),
                                  np.zeros(4 * n))
    per_match = np.linalg.norm(bundle.residuals(params, everything)[: 2 * m].reshape(m, 2), axis=1)
    pair = bundle.ci * n + bundle.cj
    bad = {p for p in np.unique(pair) if np.median(per_match[pair == p]) > PAIR_RESIDUAL_PX}
    if bad:
        kept = np.flatnonzero(~np.isin(pair, list(bad)))
        params = _levenberg_marquardt(lambda x: bundle.residuals(x, kept), lambda x: bundle.jacobian(x, kept), params)
    omega, scale = params[: 3 * n].reshape(n, 3), 1 + params[3 * n:]
    return list(Rotation.from_rotvec(omega).as_matrix() @ R0), list(focal_px * scale)


def _matched_rays(features, pairwise, R0: np.ndarray, focal_px: float, resolution) -> tuple[np.ndarray, ...]:
    """The confident pairs' inlier matches: each one's two cameras (indices) and pixels (centred on the
    principal point, homogeneous). A pair whose matches sit more than :data:`DESIGN_TOLERANCE_DEG` from the
    design's relative turn matched something else (a repeated pattern) and is left out."""
    w, h = resolution
    K = camera_matrix(focal_px, w, h)
    ci, cj, xi, xj = [], [], [], []
    for m in pairwise:
        if not (0 <= m.src_img_idx < m.dst_img_idx and m.confidence > 1.0):
            continue
        kp_i, kp_j = features[m.src_img_idx].getKeypoints(), features[m.dst_img_idx].getKeypoints()
        pairs = [(kp_i[d.queryIdx].pt, kp_j[d.trainIdx].pt)
                 for d, ok in zip(m.getMatches(), np.ravel(m.inliers_mask), strict=True) if ok]
        a, b = (np.c_[np.array(p) + 0.5, np.ones(len(pairs))] for p in zip(*pairs, strict=True))
        q = a @ (K @ R0[m.dst_img_idx] @ R0[m.src_img_idx].T @ np.linalg.inv(K)).T  # the design's homography
        off = np.median(np.linalg.norm(q[:, :2] / q[:, 2:] - b[:, :2], axis=1))
        if off > focal_px * np.tan(np.radians(DESIGN_TOLERANCE_DEG)):
            continue
        ci += [m.src_img_idx] * len(pairs)
        cj += [m.dst_img_idx] * len(pairs)
        xi += [p[0] for p in pairs]
        xj += [p[1] for p in pairs]
    if not ci:
        raise SensorError("no confident matches between overlapping views: the scene needs texture there")
    centred = [np.c_[np.array(x) - [w / 2 - 0.5, h / 2 - 0.5], np.ones(len(ci))] for x in (xi, xj)]  # OpenCV: .0
    return np.array(ci), np.array(cj), *centred


@dataclass(frozen=True)
class _PlaneBundle:
    """The adjustment's model. Parameters: each camera's turn from its design (rotation vector, 3) then each
    one's relative focal-length change (1). A match's two rays, from the cameras' centres ``C`` (in units of
    the plane's depth; zero for a plane at infinity), must meet the plane at one point. Priors: the design (a
    100 px departure costs 1 px: it fixes the world's orientation, which the rays leave free), each lens within
    :data:`FOCAL_TOLERANCE_REL`, and the batch's mean focal length held (:data:`BATCH_SCALE_PX`)."""

    R0: np.ndarray
    C: np.ndarray
    focal_px: float
    ci: np.ndarray
    cj: np.ndarray
    xi: np.ndarray
    xj: np.ndarray

    @property
    def n(self) -> int:
        return len(self.R0)

    @property
    def priors(self) -> np.ndarray:
        return np.r_[np.full(3 * self.n, 0.01 * self.focal_px), np.full(self.n, MATCH_SIGMA_PX / FOCAL_TOLERANCE_REL)]

    def on_plane(self, params: np.ndarray, cams: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Where the pixels' rays meet the plane (x, y in units of its depth; at infinity: the rays' slopes)."""
        from scipy.spatial.transform import Rotation  # noqa: PLC0415

        n = self.n
        omega, scale = params[: 3 * n].reshape(n, 3), 1 + params[3 * n:]
        R = Rotation.from_rotvec(omega[cams]).as_matrix() @ self.R0[cams]  # a turn of the camera from its design
        d = x / np.c_[scale[cams] * self.focal_px, scale[cams] * self.focal_px, np.ones(len(cams))]
        d = np.einsum("mji,mj->mi", R, d)  # world = Rᵀ·camera
        c = self.C[cams]
        return c[:, :2] + (1 - c[:, 2:]) * d[:, :2] / d[:, 2:]

    def _pixels(self, params: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """The pairs' own pixel scale: the focal length × the mean of their two relative changes."""
        n = self.n
        return self.focal_px * (1 + 0.5 * (params[3 * n + self.ci[sel]] + params[3 * n + self.cj[sel]]))[:, None]

    def residuals(self, params: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """The matches ``sel``'s disagreements on the plane in the pair's own pixels (in the plane's units
        alone, a longer focal length shrinks every disagreement, and the adjustment bought a lower cost with a
        wrong scale, +6 % on six cameras), then the priors."""
        ci, cj = self.ci[sel], self.cj[sel]
        r = self._pixels(params, sel) * (self.on_plane(params, ci, self.xi[sel]) - self.on_plane(params, cj, self.xj[sel]))
        return np.concatenate([r.ravel(), self.priors * params, [BATCH_SCALE_PX * params[3 * self.n:].mean()]])

    def jacobian(self, params: np.ndarray, sel: np.ndarray):
        """Sparse (2 per match + 4n + 1) × 4n: each match's two rows depend on its two cameras' four parameters;
        by finite differences of all cameras' parameter p at once (a camera's rays depend on its own only),
        and the pixels' scale's own derivative."""
        from scipy.sparse import coo_matrix  # noqa: PLC0415

        n, k = self.n, len(sel)
        pixels = self._pixels(params, sel)
        sides = ((1, self.ci[sel], self.xi[sel]), (-1, self.cj[sel], self.xj[sel]))
        at = [self.on_plane(params, cams, x) for _, cams, x in sides]
        r_idx, c_idx, vals = [], [], []
        for p in range(4):
            step = np.zeros(4 * n)
            cols = (3 * np.arange(n) + p) if p < 3 else (3 * n + np.arange(n))
            step[cols] = FINITE_STEP
            for (sign, cams, x), base in zip(sides, at, strict=True):
                d = sign * pixels * (self.on_plane(params + step, cams, x) - base) / FINITE_STEP
                if p == 3:  # the pixels' own scale: half of each camera's
                    d = d + 0.5 * self.focal_px * (at[0] - at[1])
                r_idx.append(np.arange(2 * k))
                c_idx.append(np.repeat(cols[cams], 2))
                vals.append(d.ravel())
        r_idx += [2 * k + np.arange(4 * n), np.full(n, 2 * k + 4 * n)]
        c_idx += [np.arange(4 * n), 3 * n + np.arange(n)]
        vals += [self.priors, np.full(n, BATCH_SCALE_PX / n)]
        return coo_matrix((np.concatenate(vals), (np.concatenate(r_idx), np.concatenate(c_idx))),
                          shape=(2 * k + 4 * n + 1, 4 * n)).tocsr()


def _levenberg_marquardt(residuals, jacobian, x: np.ndarray) -> np.ndarray:
    """Robust (Huber over 1 px, by reweighting) Levenberg–Marquardt on a sparse Jacobian, its normal equations
    solved exactly (4 parameters per camera: a few hundred unknowns). scipy's least_squares with a sparse
    Jacobian (LSMR) crept along the narrow views' ill-conditioned directions without converging in 200
    iterations (1.2 px off on 36 cameras); its dense solver converged but took minutes on 96."""
    def cost(r):
        a = np.abs(r)
        return float(np.sum(np.where(a <= 1, 0.5 * r**2, a - 0.5)))

    r = residuals(x)
    current, damping = cost(r), 1e-3
    for _ in range(MAX_ITERATIONS):
        J = jacobian(x)
        weight = 1 / np.maximum(np.abs(r), 1)  # Huber's IRLS weights
        A = (J.T @ J.multiply(weight[:, None])).toarray()
        g = J.T @ (weight * r)
        while damping < 1e12:
            step = np.linalg.solve(A + damping * np.diag(np.diag(A)), -g)
            r_new = residuals(x + step)
            new = cost(r_new)
            if new < current:
                break
            damping *= 10
        else:
            return x
        x, r, gain, current = x + step, r_new, current - new, new
        damping = max(damping / 10, 1e-12)
        if gain < CONVERGED_REL * current:
            break
    return x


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


def gauge_rotation(estimated: list[np.ndarray], nominal: list[np.ndarray]) -> np.ndarray:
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
    for k in registration.rotations:
        q = corners @ registration.to_mosaic(k, camera_matrix(f, 0.0, 0.0)).T  # in a mosaic camera centred on the origin
        pts.append(q[:, :2] / q[:, 2:3])
    pts = np.concatenate(pts)
    lo, hi = pts.min(0), pts.max(0)
    half = np.maximum(-lo, hi)  # centred on the forward direction
    size = (int(np.ceil(2 * half[0])), int(np.ceil(2 * half[1])))
    return camera_matrix(f, *size), size


def camera_matrix(f: float, w: float, h: float) -> np.ndarray:
    """The pinhole K of focal length ``f`` (px) with its principal point at the centre of a ``w`` × ``h`` image."""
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
    Hk = registration.to_mosaic(k, K)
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


def exposures_seen(steps: dict[int, int], registration: Registration, K: np.ndarray, size: tuple[int, int],
                   resolution: tuple[int, int]) -> np.ndarray:
    """(H, W) int in the mosaic camera (K, size): how many distinct exposures (``steps``, per camera) the cameras
    whose frames cover each pixel were set to — 4 inside a four-exposure tiling's interior, fewer on its borders
    (SIG05 fig. 7a: "viewing those portions of the scene with fewer than four different exposures")."""
    import cv2  # noqa: PLC0415

    W, H = size
    seen = {s: np.zeros((H, W), bool) for s in set(steps.values())}
    for k, s in steps.items():
        place = _placement(registration, k, K, resolution, size) if k in registration.rotations else None
        if place is None:
            continue
        shift, roi, (x0, y0) = place
        footprint = cv2.warpPerspective(np.ones(resolution[::-1], np.uint8), shift, roi, flags=cv2.INTER_NEAREST,
                                        borderValue=0)
        seen[s][y0:y0 + roi[1], x0:x0 + roi[0]] |= footprint > 0
    return sum(v.astype(np.int32) for v in seen.values())


def tiling_gaps(seen: np.ndarray, exposures: int) -> float:
    """Of the four-exposure tiling's bounding box (the rows and columns from the first to the last pixel that
    :func:`exposures_seen` counts at all ``exposures``), the share seen at fewer: the rim's corners, and the
    gaps that the cameras' placement errors (aim, principal point) open between cameras of one exposure that
    the design has abut (at exactly 50 % overlap their edges meet); 0 when nothing is seen at all of them."""
    rows, cols = np.nonzero(seen >= exposures)
    if not len(rows):
        return 0.0
    box = seen[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
    return float((box < exposures).mean())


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
        Hk = registration.to_mosaic(k, estimate.K)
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
