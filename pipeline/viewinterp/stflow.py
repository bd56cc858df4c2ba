"""Multibaseline spatiotemporal optical flow between the source views of a virtual view (SIG05 §5.2, eq. 3).

A virtual view at normalised (x, y, t) is made from K (normally the four of its enclosing tetrahedron,
:mod:`pipeline.viewinterp.interpolate`) captured views, already aligned to a common reference plane (plane + parallax).
A pixel p of the virtual view corresponds in source k to p + δ_k(p), with

    δ_k(p) = d(p)·o_k + (u(p), v(p))·τ_k(p)

o_k the source's spatial offset from the view (camera spacings, along the image axes), τ_k = t_k − t_v its time
offset (time steps; per pixel for a rolling shutter), d the parallax relative to the reference plane (px per
camera spacing) and (u, v) the image motion (px per time step). The paper: "we iteratively warp the nearest
four captured images toward the virtual view and minimize the weighted sum of pairwise robust data and
smoothness error terms ... we minimize the error between the four warped images themselves using the sum of
the pairwise robust intensity constancy error estimators. This produces a single flow map". It modified Black &
Anandan's robust estimator (1993, "A framework for the robust estimation of optical flow", ICCV).

The method here, per level of a Gaussian pyramid (coarse to fine, ``cv2.pyrDown``), per warp:

1. every source and its spatial gradient (five-point central difference) is warped to the view by the current
   θ = (d, u, v), and linearised: W_k(θ + δθ) ≈ W_k + ∇W_k·B_k·δθ, B_k = [[o_kx, τ_k, 0], [o_ky, 0, τ_k]];
2. the energy, the mean over the K(K−1)/2 pairs and the channels of Charbonnier ψ(r) = √(r² + ε²) of
   r_kl = (W_k − W_l) + (∇W_k·B_k − ∇W_l·B_l)·δθ, plus ``smoothness`` × Charbonnier of the 4-neighbour
   differences of each of d, u and v, is minimised by iteratively reweighted least squares; each reweighted
   system is solved by conjugate gradients with a per-pixel 3×3 block-Jacobi preconditioner, warm-started;
3. θ += δθ, and θ is median filtered (5×5; Sun, Roth & Black 2010, "Secrets of optical flow estimation").

Only differences between the sources' (o_k, τ_k) enter the data term: d and (u, v) are separable where the K
points (x_k, y_k, t_k) span 3-D and the image is textured; the smoothness term fills the rest. Occlusions are
not reasoned about (the robust data term merely discounts them), as in the paper; :func:`interpolate_view`
blends the warped sources with their barycentric weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import cv2
import numpy as np

__all__ = ["FlowParams", "Flow", "displacement", "warp", "spatiotemporal_flow", "interpolate_view"]

#: five-point central difference (correlation taps at x−2 … x+2), per px
_DERIV = np.array([[1.0, -8.0, 0.0, 8.0, -1.0]], np.float32) / 12
_COARSEST_PX = 24  #: automatic levels: halve while the shorter side stays at least this long
_DAMPING = 1e-4  #: Tikhonov weight on each warp's increment (conditions textureless, data-less regions)
_CG_TOL = 1e-4  #: conjugate gradients stop early when the preconditioned residual falls by this factor


@dataclass(frozen=True)
class FlowParams:
    """Settings of :func:`spatiotemporal_flow`. Intensities are in units of the sources' robust range (their
    common 0.5–99.5 percentile span is scaled to 1 internally), so the defaults hold for 0..1 or DN images.

    levels: pyramid levels; None: halve until the shorter side would fall below 24 px (240 px: 4 levels).
    warps: relinearisations per level.
    smoothness: weight of the smoothness term against the data term (whose Charbonnier terms are averaged
        over the pairs and channels). Total variation lowers the contrast of a region whose flow the data pin
        down weakly: 0.02 shrank a moving disc's (u, v) by 0.07–0.25 px per step (0.5–4 % noise) where the
        sources' time offsets lie close together, 0.01 by 0.01–0.09; 0.005 lets noise through (1.5–2× the
        error elsewhere at 2–4 % noise).
    data_eps: Charbonnier ε of the data term, robust-range units. Residuals above it (noise, occlusions)
        count linearly; a smaller ε also weakens the smoothness term's shrinkage (0.003 vs 0.01: ~2× less).
    smooth_eps: Charbonnier ε of the smoothness term, px per pixel: small, so that the term is total
        variation-like and keeps motion and depth edges sharp (0.001–0.003 erred least, 0.01–0.05 a little more).
    reweights: IRLS passes (weights recomputed, system re-solved) per warp; 1 pass left ~15 % more error at
        the disc's edge.
    cg_iterations: most conjugate-gradient iterations per IRLS pass (warm-started; it stops earlier when the
        preconditioned residual has fallen 10⁴-fold).
    median: median filter size applied to θ after every warp (3 or 5; 0 or 1: none).
    max_step: if set, each warp's update of d, u and v is clipped to ±max_step px.
    """

    levels: int | None = None
    warps: int = 3
    smoothness: float = 0.01
    data_eps: float = 0.003
    smooth_eps: float = 0.003
    reweights: int = 3
    cg_iterations: int = 30
    median: int = 5
    max_step: float | None = None

    def __post_init__(self):
        if self.levels is not None and (int(self.levels) != self.levels or self.levels < 1):
            raise ValueError(f"levels must be a positive integer or None, not {self.levels!r}")
        for name in ("warps", "reweights", "cg_iterations"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, not {getattr(self, name)!r}")
        if not (self.smoothness >= 0 and self.data_eps > 0 and self.smooth_eps > 0):
            raise ValueError("smoothness must be ≥ 0, data_eps and smooth_eps > 0")
        if self.median not in (0, 1, 3, 5):
            raise ValueError(f"median must be 0, 1, 3 or 5, not {self.median!r}")
        if self.max_step is not None and not self.max_step > 0:
            raise ValueError(f"max_step must be positive or None, not {self.max_step!r}")


@dataclass(frozen=True)
class Flow:
    """A virtual view's flow: ``d`` (H, W) parallax relative to the reference plane, px per camera spacing;
    ``u``, ``v`` (H, W) image motion along x and y, px per time step; all float32."""

    d: np.ndarray
    u: np.ndarray
    v: np.ndarray


def displacement(flow: Flow, offset: np.ndarray, tau: float | np.ndarray) -> np.ndarray:
    """δ_k = d·o_k + (u, v)·τ_k: (H, W, 2) float32, x then y, px, where the virtual view's pixels lie in the
    source at ``offset`` (2,) camera spacings and ``tau`` (scalar or (H, W)) time steps from the view."""
    o = np.asarray(offset, np.float32)
    t = np.asarray(tau, np.float32)
    return np.stack([flow.d * o[0] + flow.u * t, flow.d * o[1] + flow.v * t], axis=-1).astype(np.float32)


def warp(image: np.ndarray, disp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``image`` (H, W) or (H, W, C) sampled at p + ``disp`` (H, W, 2) px, x then y: bilinear (``cv2.remap``,
    float32 maps, positions quantised to 1/32 px), the border replicated. Returns (the warped image, float32,
    shaped like ``image``; valid (H, W) bool: the sample lies inside the image, within half a pixel of the
    outer pixel centres)."""
    image = np.asarray(image, np.float32)
    h, w = disp.shape[:2]
    if image.shape[:2] != (h, w):
        raise ValueError(f"image {image.shape} and displacement {disp.shape} must share (H, W)")
    map_x = (np.arange(w, dtype=np.float32) + disp[..., 0]).astype(np.float32)
    map_y = (np.arange(h, dtype=np.float32)[:, None] + disp[..., 1]).astype(np.float32)
    out = cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    valid = (map_x >= -0.5) & (map_x <= w - 0.5) & (map_y >= -0.5) & (map_y <= h - 0.5)
    return out.reshape(image.shape), valid


def spatiotemporal_flow(images: list[np.ndarray], offsets: np.ndarray, taus: list,
                        params: FlowParams | None = None, valid: list[np.ndarray] | None = None) -> Flow:
    """The single flow (d, u, v) of the virtual view that best aligns all its sources pairwise (module).

    images: K ≥ 2 aligned source images, (H, W, C) or (H, W), float (any scale). offsets: (K, 2) the sources'
    offsets (x_k − x_v, y_k − y_v) from the view, camera spacings. taus: K time offsets t_k − t_v, time steps,
    each a scalar or an (H, W) array (rolling shutter). valid: optional K (H, W) bool masks of where each source
    has data; a pair involving a source where it has none adds no data term there.
    """
    params = params or FlowParams()
    imgs, offs, tau_list, masks = _checked(images, offsets, taus, valid)
    H, W = imgs[0].shape[:2]
    scale = _robust_range(imgs, masks)
    n_levels = params.levels or 1 + max(0, int(np.floor(np.log2(min(H, W) / _COARSEST_PX))))
    pyramids = [_pyramid(im / scale, m, n_levels) for im, m in zip(imgs, masks, strict=True)]
    theta = None
    for lv in reversed(range(n_levels)):
        level = [pyr[lv] for pyr in pyramids]
        h, w = level[0][1].shape
        level_taus = [t if np.ndim(t) == 0 else cv2.resize(t, (w, h), interpolation=cv2.INTER_LINEAR)
                      for t in tau_list]
        if theta is None:
            theta = np.zeros((3, h, w), np.float32)
        else:
            theta = np.stack([2 * cv2.resize(c, (w, h), interpolation=cv2.INTER_LINEAR) for c in theta])
        for _ in range(params.warps):
            theta = _warp_step(level, offs, level_taus, theta, params)
    return Flow(*theta)


def interpolate_view(images: list[np.ndarray], offsets: np.ndarray, taus: list, weights: np.ndarray,
                     flow: Flow | None, valid: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The virtual view: each source warped by its δ_k (``flow`` None: not warped, the plain blend of the
    aligned sources) and blended with the barycentric ``weights`` (K,), renormalised per pixel over the sources
    with data there (inside the image and ``valid``). Returns (image (H, W, C) float32, or (H, W) for (H, W)
    sources, 0 where no source has data; weight (H, W) float32, the summed weight of the sources present)."""
    imgs, offs, tau_list, masks = _checked(images, offsets, taus, valid)
    wts = np.asarray(weights, np.float64)
    if wts.shape != (len(imgs),) or not (np.isfinite(wts).all() and (wts >= 0).all()):
        raise ValueError(f"weights must be {len(imgs)} finite values ≥ 0, not shape {wts.shape}")
    num = np.zeros(imgs[0].shape, np.float64)
    den = np.zeros(imgs[0].shape[:2], np.float64)
    for im, o, t, m, wk in zip(imgs, offs, tau_list, masks, wts, strict=True):
        if flow is not None:
            disp = displacement(flow, o, t)
            im, inside = warp(im, disp)
            m = inside & (warp(m.astype(np.float32), disp)[0] > 0.999)
        num += wk * m[..., None] * im
        den += wk * m
    image = np.where(den[..., None] > 0, num / np.maximum(den, 1e-300)[..., None], 0.0).astype(np.float32)
    return (image[..., 0] if np.ndim(images[0]) == 2 else image), den.astype(np.float32)


def _checked(images, offsets, taus, valid):
    """Images as (H, W, C) float32 (non-finite pixels zeroed), offsets (K, 2), taus scalars or (H, W) float32,
    masks (H, W) bool (false also where an image is not finite)."""
    K = len(images)
    if K < 2:
        raise ValueError(f"a virtual view needs at least two source images (normally its tetrahedron's four), "
                         f"not {K}")
    shape = np.shape(images[0])
    if len(shape) not in (2, 3) or any(np.shape(im) != shape for im in images):
        raise ValueError(f"the source images must share one (H, W) or (H, W, C) shape, not "
                         f"{[np.shape(im) for im in images]}")
    imgs = [np.asarray(im, np.float32).reshape(*shape[:2], -1) for im in images]
    offs = np.asarray(offsets, np.float64)
    if offs.shape != (K, 2):
        raise ValueError(f"offsets must be (K, 2) = ({K}, 2) camera spacings, not {offs.shape}")
    if len(taus) != K or any(np.ndim(t) != 0 and np.shape(t) != shape[:2] for t in taus):
        raise ValueError(f"taus must be {K} scalars or {shape[:2]} arrays, not {[np.shape(t) for t in taus]}")
    tau_list = [float(t) if np.ndim(t) == 0 else np.asarray(t, np.float32) for t in taus]
    if valid is None:
        masks = [np.ones(shape[:2], bool) for _ in range(K)]
    elif len(valid) != K or any(np.shape(m) != shape[:2] for m in valid):
        raise ValueError(f"valid must be {K} masks of shape {shape[:2]}")
    else:
        masks = [np.asarray(m, bool) for m in valid]
    finite = [np.isfinite(im).all(axis=2) for im in imgs]  # NaN or inf: no data
    masks = [m & f for m, f in zip(masks, finite, strict=True)]
    imgs = [im if f.all() else np.where(f[..., None], im, np.float32(0))
            for im, f in zip(imgs, finite, strict=True)]
    return imgs, offs, tau_list, masks


def _robust_range(imgs, masks) -> float:
    """The sources' common 0.5–99.5 percentile span (1 if flat): the data term's intensity unit."""
    values = np.concatenate([im[m].ravel() for im, m in zip(imgs, masks, strict=True)])
    if values.size == 0:
        return 1.0
    lo, hi = np.percentile(values, [0.5, 99.5])
    return float(hi - lo) if hi > lo else 1.0


def _pyramid(image, mask, n_levels):
    """Per level (fine first): (image and its x and y gradients stacked, (h, w, 3C); valid (h, w) float32).
    Masked-out pixels are filled by normalised convolution, and the mask shrunk by the derivative's reach."""
    m = mask.astype(np.float32)
    img = image * m[..., None]
    levels = []
    for lv in range(n_levels):
        if lv:
            down = cv2.pyrDown(img)
            img, m = down.reshape(*down.shape[:2], -1), cv2.pyrDown(m)
        filled = img / np.maximum(m, 1e-6)[..., None]
        gx = cv2.filter2D(filled, -1, _DERIV, borderType=cv2.BORDER_REPLICATE).reshape(filled.shape)
        gy = cv2.filter2D(filled, -1, _DERIV.T, borderType=cv2.BORDER_REPLICATE).reshape(filled.shape)
        ok = cv2.erode((m > 0.5).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(np.float32)
        levels.append((np.concatenate([filled, gx, gy], axis=2), ok))
    return levels


def _warp_step(level, offs, taus, theta, p: FlowParams):
    """One relinearisation of θ (3, h, w) = (d, u, v): warp, solve for the increment, update, median filter."""
    x = _increment(*_linearised(level, offs, taus, theta), theta, p)
    if p.max_step is not None:
        x = np.clip(x, -p.max_step, p.max_step)
    theta = (theta + x).astype(np.float32)
    if p.median > 1:
        theta = np.stack([cv2.medianBlur(np.ascontiguousarray(c), p.median) for c in theta])
    return theta


def _linearised(level, offs, taus, theta):
    """The pairwise residuals E (Q, h, w) of the sources warped by θ, Q = pairs × channels, their Jacobians
    G (3, Q, h, w) with respect to (d, u, v), and the pairs' data weights M (Q, h, w): 1/Q where both
    sources have data, else 0."""
    C = level[0][0].shape[2] // 3
    flow = Flow(*theta)
    W, J, ok = [], [], []
    for (stack, mask), o, t in zip(level, offs, taus, strict=True):
        disp = displacement(flow, o, t)
        ws, inside = warp(stack, disp)
        ok.append(inside & (warp(mask, disp)[0] > 0.999))
        ws = ws.transpose(2, 0, 1)  # (3C, h, w): the image, ∂/∂x, ∂/∂y
        gx, gy = ws[C:2 * C], ws[2 * C:]
        W.append(ws[:C])
        J.append(np.stack([gx * float(o[0]) + gy * float(o[1]), gx * t, gy * t]))  # ∇W_k·B_k, (3, C, h, w)
    pairs = list(combinations(range(len(W)), 2))
    E = np.concatenate([W[k] - W[n] for k, n in pairs])
    G = np.concatenate([J[k] - J[n] for k, n in pairs], axis=1)
    M = np.repeat(np.stack([ok[k] & ok[n] for k, n in pairs]), C, axis=0) / np.float32(len(E))
    return E, G, M


def _increment(E, G, M, theta, p: FlowParams):
    """δθ (3, h, w) minimising the linearised robust energy, by IRLS and block-Jacobi conjugate gradients."""
    x = np.zeros_like(theta)
    for _ in range(p.reweights):
        wd = M / np.sqrt((E + np.einsum("iqhw,ihw->qhw", G, x)) ** 2 + p.data_eps**2)  # Charbonnier ψ'(r)/r
        wG = [wd * g for g in G]
        data = [(wG[i] * G[j]).sum(0) for i, j in _UPPER]  # Σ_q w·G·Gᵀ, per pixel
        for i in _DIAGONAL:
            data[i] += _DAMPING
        rhs = np.stack([-(wg * E).sum(0) for wg in wG])
        th = theta + x
        sx = p.smoothness / np.sqrt((th[:, :, 1:] - th[:, :, :-1]) ** 2 + p.smooth_eps**2)
        sy = p.smoothness / np.sqrt((th[:, 1:] - th[:, :-1]) ** 2 + p.smooth_eps**2)
        degree = _degree(sx, sy)
        blocks = list(data)
        for c, i in enumerate(_DIAGONAL):
            blocks[i] = blocks[i] + degree[c]
        precond = _inverse3(blocks)

        def apply(z, data=data, sx=sx, sy=sy):
            return _blockmul(data, z) + _laplacian(z, sx, sy)

        x = _pcg(apply, rhs - _laplacian(theta, sx, sy), x, precond, p.cg_iterations)
    return x


#: the upper triangle of a symmetric 3×3 block, (row, column), in the order blocks are stored
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
_DIAGONAL = (0, 3, 5)  #: where the diagonal lies in :data:`_UPPER`


def _blockmul(S, z):
    """Per-pixel product of symmetric 3×3 blocks S (6 (h, w) arrays, :data:`_UPPER` order) and z (3, h, w)."""
    a, b, c, d, e, f = S
    return np.stack([a * z[0] + b * z[1] + c * z[2],
                     b * z[0] + d * z[1] + e * z[2],
                     c * z[0] + e * z[1] + f * z[2]])


def _inverse3(S):
    """Per-pixel inverse of symmetric positive definite 3×3 blocks (6 arrays, :data:`_UPPER` order)."""
    a, b, c, d, e, f = S
    co = [d * f - e * e, c * e - b * f, b * e - c * d, a * f - c * c, b * c - a * e, a * d - b * b]
    det = a * co[0] + b * co[1] + c * co[2]
    return [m / det for m in co]


def _degree(sx, sy):
    """The diagonal of :func:`_laplacian`: each pixel's summed edge weights, (3, h, w)."""
    out = np.zeros(sy.shape[:1] + sx.shape[1:2] + sy.shape[2:], sx.dtype)
    out[:, :, :-1] += sx
    out[:, :, 1:] += sx
    out[:, :-1] += sy
    out[:, 1:] += sy
    return out


def _laplacian(z, sx, sy):
    """The weighted 4-neighbour graph Laplacian of z (3, h, w), edge weights sx (3, h, w−1), sy (3, h−1, w)."""
    out = np.zeros_like(z)
    f = sx * (z[:, :, 1:] - z[:, :, :-1])
    out[:, :, :-1] -= f
    out[:, :, 1:] += f
    g = sy * (z[:, 1:] - z[:, :-1])
    out[:, :-1] -= g
    out[:, 1:] += g
    return out


def _pcg(apply, rhs, x, precond, iterations):
    """Preconditioned conjugate gradients for apply(x) = rhs from x; precond: per-pixel inverse blocks."""
    r = rhs - apply(x)
    z = _blockmul(precond, r)
    d = z
    rz = rz0 = float(np.vdot(r, z))
    for _ in range(iterations):
        if rz <= _CG_TOL**2 * rz0 or rz <= 0:
            break
        q = apply(d)
        step = rz / float(np.vdot(d, q))
        x = x + step * d
        r = r - step * q
        z = _blockmul(precond, r)
        rz, rz_prev = float(np.vdot(r, z)), rz
        d = z + (rz / rz_prev) * d
    return x
