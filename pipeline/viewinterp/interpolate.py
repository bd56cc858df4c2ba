"""Which captured views a virtual view at (x, y, t) is made from (SIG05 §5.2): "a three-dimensional Delaunay
triangulation of the camera sampling points ... the views from the tetrahedron which encloses the desired
(x, y, t) view", blended "using their barycentric weights in the tetrahedron".

Samples and views are in the normalised space of :mod:`pipeline.viewinterp.sampling` (camera spacings, time steps). A
view outside the samples' convex hull has no enclosing tetrahedron: it is refused (extrapolating in space or
time is not what the paper does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ViewSampler", "SourceViews", "ArrayViews", "SourceFrame", "Interpolated", "METHODS"]


@dataclass(frozen=True)
class SourceViews:
    """The four samples (indices into the sampler's samples) of the tetrahedron holding a view, and the view's
    barycentric weights in it (≥ 0, summing to 1)."""

    indices: np.ndarray
    weights: np.ndarray


class ViewSampler:
    """The Delaunay tetrahedralisation of (N, 3) normalised (x, y, t) samples (scipy.spatial / Qhull)."""

    def __init__(self, samples: np.ndarray):
        from scipy.spatial import Delaunay  # noqa: PLC0415

        self.samples = np.asarray(samples, float)
        if self.samples.ndim != 2 or self.samples.shape[1] != 3 or len(self.samples) < 4:
            raise ValueError("view interpolation needs at least four (x, y, t) samples")
        self._tri = Delaunay(self.samples)
        self._lo, self._hi = self.samples.min(0), self.samples.max(0)

    def sources(self, view: tuple[float, float, float]) -> SourceViews:
        """The enclosing tetrahedron's views and weights; refuses a view outside the samples' hull."""
        q = np.asarray(view, float)
        simplex = int(self._tri.find_simplex(q[None])[0])
        if simplex < 0:
            (x0, y0, t0), (x1, y1, t1) = self._lo, self._hi
            raise ValueError(f"the virtual view (x, y, t) = ({q[0]:g}, {q[1]:g}, {q[2]:g}) lies outside the captured "
                             f"views' convex hull (x {x0:g}…{x1:g}, y {y0:g}…{y1:g} camera spacings, t {t0:g}…{t1:g} "
                             "time steps); choose one inside it")
        T = self._tri.transform[simplex]
        b = T[:3] @ (q - T[3])
        weights = np.clip(np.r_[b, 1.0 - b.sum()], 0.0, None)
        return SourceViews(self._tri.simplices[simplex].copy(), weights / weights.sum())


# --- the host's view interpolation: captured frames → a virtual view at (x, y, t) --------------------------------

METHODS = ("flow", "blend", "cross-dissolve")  #: SIG05 fig. 10 (c), (b), (a)


@dataclass(frozen=True)
class SourceFrame:
    """One captured frame as the host knows it: its camera, index, commanded trigger (s), row time (s) and
    exposure (s)."""

    camera: int
    frame: int
    trigger_s: float
    row_time_s: float
    exposure_s: float

    def time_of_row_s(self, row: np.ndarray | float) -> np.ndarray | float:
        """The middle of the exposure of (continuous) pixel row ``row`` (pixel centres at r + ½)."""
        return self.trigger_s + (np.asarray(row) - 0.5) * self.row_time_s + self.exposure_s / 2


@dataclass(frozen=True)
class Interpolated:
    """A virtual view: ``image`` (H, W, 3) float DN (NaN where no source sees), ``weight`` (H, W) the summed
    weight of the sources present, the ``sources`` used (their index into :attr:`ArrayViews.frames`), their
    ``weights``, the ``flow`` (:class:`pipeline.viewinterp.stflow.Flow`, for ``"flow"`` only), and each source's
    ``offsets`` (K, 2) from the view (camera spacings) and ``taus`` (K arrays (H, W): its pixels' instants less
    the view's, in Δt)."""

    image: np.ndarray
    weight: np.ndarray
    sources: tuple[int, ...]
    weights: np.ndarray
    flow: object | None = None
    offsets: np.ndarray | None = None
    taus: list | None = None


class ArrayViews:
    """The captured views of a calibrated planar array as samples in normalised (x, y, t) (SIG05 §5.1–5.2).

    Positions come from plane + parallax (``cal.positions_m``, the offset from the reference camera on the
    reference plane) turned into the reference image's axes and measured in camera spacings
    (``spacing_m``, the mount's design); times are each frame's middle row's mid-exposure in units of
    ``time_step_s`` (eq. 1's Δt). Every source is aligned to the reference camera's pixels on the reference
    plane (its calibrated homography); there a point at relative depth ``dd`` = 1 − Z0/Z seen by a virtual
    camera at normalised (x, y) appears, in the source at (x_k, y_k), displaced by ``dd``·s·spacing·(x_k − x,
    y_k − y) px (``s`` the reference pixels per plane metre): parallax proportional to the offset, as the flow
    model assumes.

    Host data only: the calibration, the frames' commanded timing.
    """

    def __init__(self, cal, frames: list[SourceFrame], resolution: tuple[int, int], spacing_m: float,
                 time_step_s: float):
        from pipeline.geometric import apply_homography  # noqa: PLC0415

        if not cal.positions_m or cal.plane_from_reference is None or not cal.plane_unit_m:
            raise ValueError("view interpolation needs plane + parallax positions in the calibration; calibrate "
                             "with the near checkerboard (camarray calibrate)")
        self.cal, self.resolution, self.spacing_m, self.time_step_s = cal, resolution, spacing_m, time_step_s
        self.frames = [f for f in frames if f.camera in cal.positions_m and f.camera in cal.homographies]
        if len(self.frames) < 4:
            raise ValueError(f"view interpolation needs at least four calibrated frames, got {len(self.frames)}")
        w, h = resolution
        c = np.array([[w / 2, h / 2]])
        G = cal.plane_from_reference  # reference pixels → plane units; its inverse's Jacobian at the centre
        q0 = apply_homography(G, c)[0]
        G_inv = np.linalg.inv(G)
        eps = 1e-3
        J = np.stack([(apply_homography(G_inv, (q0 + eps * e)[None])[0] - apply_homography(G_inv, (q0 - eps * e)[None])[0])
                      / (2 * eps * cal.plane_unit_m) for e in np.eye(2)], 1)  # reference px per plane metre
        self.px_per_m = float(np.sqrt(abs(np.linalg.det(J))))
        self._to_axes = J / self.px_per_m  # plane metres → image axes (a rotation, nearly: a similarity's)
        self.positions = {k: self._to_axes @ np.asarray(p, float) / spacing_m for k, p in cal.positions_m.items()}
        self.samples = np.array([[*self.positions[f.camera], self.sample_time_s(f) / time_step_s]
                                 for f in self.frames])
        self.sampler = ViewSampler(self.samples)

    @property
    def captured_positions(self) -> np.ndarray:
        """(M, 2) the normalised positions of the cameras that have frames here."""
        return np.array([self.positions[k] for k in sorted({f.camera for f in self.frames})])

    def sample_time_s(self, f: SourceFrame) -> float:
        """A frame's instant as a sample: its middle row's mid-exposure."""
        return float(f.time_of_row_s(self.resolution[1] / 2))

    def view_offset_m(self, x: float, y: float) -> np.ndarray:
        """A normalised view position → its offset from the reference camera on the reference plane, metres."""
        return np.linalg.solve(self._to_axes, np.array([x, y], float) * self.spacing_m)

    def parallax_px_per_spacing(self, relative_depth: np.ndarray | float) -> np.ndarray | float:
        """The flow's d (px per camera spacing) of a point at relative depth 1 − Z0/Z."""
        return np.asarray(relative_depth) * self.px_per_m * self.spacing_m

    def align(self, f: SourceFrame, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A source aligned to the reference pixels: (image, valid (H, W) bool, τ (H, W): each pixel's instant
        in the source (its row's, rolling shutter) in seconds)."""
        import cv2  # noqa: PLC0415

        w, h = self.resolution
        H = self.cal.homographies[f.camera]
        flags = cv2.INTER_LINEAR
        aligned = cv2.warpPerspective(np.asarray(image, np.float32), H, (w, h), flags=flags,
                                      borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        valid = np.isfinite(aligned).all(-1)
        v, u = np.mgrid[0:h, 0:w] + 0.5  # each reference pixel's row in the source, for its instant
        src = np.linalg.inv(H) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        rows = (src[1] / src[2]).reshape(h, w)
        return np.nan_to_num(aligned), valid, f.time_of_row_s(rows)

    def interpolate(self, images: dict[tuple[int, int], np.ndarray], view: tuple[float, float, float],
                    method: str = "flow", flow_params=None) -> Interpolated:
        """The virtual view at normalised (x, y) and time ``t`` **seconds** from the ``images`` {(camera, frame):
        colour-corrected float DN}: ``"flow"`` (multibaseline spatiotemporal flow, then the barycentric blend of
        the four warped sources), ``"blend"`` (the barycentric blend alone) or ``"cross-dissolve"`` (fig. 10a's
        dissolve of one camera: :meth:`dissolve_pair`)."""
        from pipeline.viewinterp import stflow  # noqa: PLC0415

        if method not in METHODS:
            raise ValueError(f"view interpolation method {method!r} is not one of {', '.join(METHODS)}")
        x, y, t = view
        if method == "cross-dissolve":
            picked, weights = self.dissolve_pair(x, y, t)
        else:
            src = self.sampler.sources((x, y, t / self.time_step_s))
            picked, weights = [int(i) for i in src.indices], src.weights
        missing = [self.frames[i] for i in picked if (self.frames[i].camera, self.frames[i].frame) not in images]
        if missing:
            raise ValueError(f"view ({x:g}, {y:g}, {t:g} s) needs camera {missing[0].camera}'s frame "
                             f"{missing[0].frame}, which is not among the frames given")
        aligned = [self.align(self.frames[i], images[(self.frames[i].camera, self.frames[i].frame)]) for i in picked]
        ims = [a[0] for a in aligned]
        valid = [a[1] for a in aligned]
        offsets = np.array([self.positions[self.frames[i].camera] - [x, y] for i in picked])
        taus = [(a[2] - t) / self.time_step_s for a in aligned]
        flow = None
        if method == "flow":
            flow = stflow.spatiotemporal_flow([im / FLOW_SCALE_DN for im in ims], offsets, taus,
                                              flow_params or stflow.FlowParams(), valid)
        image, weight = stflow.interpolate_view(ims, offsets, taus, np.asarray(weights, float), flow, valid)
        image = np.where(weight[..., None] > 0, image, np.nan)
        return Interpolated(image.astype(np.float32), weight, tuple(picked), np.asarray(weights, float), flow,
                            offsets, taus)

    def dissolve_pair(self, x: float, y: float, t: float) -> tuple[list[int], np.ndarray]:
        """SIG05 fig. 10(a)'s "cross-dissolve between two subsequent frames" of one 30 Hz camera: the camera
        nearest the view's normalised (x, y) (ties: the lower index), and of its own frames (its own stream,
        whatever its trigger phase: no other camera's frame is used, however near in time) the last whose
        sample instant is at or before ``t`` (s) and the next after it, weighted 1 − a and a, a = (t − t₀)/(t₁ − t₀)
        (linear in time). Returns their indices into :attr:`frames` and the weights."""
        cams = sorted({f.camera for f in self.frames})
        near = min(cams, key=lambda k: (np.hypot(*(self.positions[k] - [x, y])), k))
        own = sorted((self.sample_time_s(f), i) for i, f in enumerate(self.frames) if f.camera == near)
        before = [p for p in own if p[0] <= t]
        after = [p for p in own if p[0] > t]
        if not before or not after:
            raise ValueError(f"t = {t:g} s lies outside camera {near}'s frames ({own[0][0]:g}…{own[-1][0]:g} s); "
                             "choose an instant between its first and last frame")
        (t0, i0), (t1, i1) = before[-1], after[0]
        a = (t - t0) / (t1 - t0)
        return [i0, i1], np.array([1 - a, a])


FLOW_SCALE_DN = 255.0  #: the flow sees images in [0, 1]: 8-bit full scale
