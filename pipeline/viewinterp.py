"""Which captured views a virtual view at (x, y, t) is made from (SIG05 §5.2): "a three-dimensional Delaunay
triangulation of the camera sampling points ... the views from the tetrahedron which encloses the desired
(x, y, t) view", blended "using their barycentric weights in the tetrahedron".

Samples and views are in the normalised space of :mod:`pipeline.sampling` (camera spacings, time steps). A
view outside the samples' convex hull has no enclosing tetrahedron: it is refused (extrapolating in space or
time is not what the paper does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ViewSampler", "SourceViews"]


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
