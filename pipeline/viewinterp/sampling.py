"""How a planar array samples space and time, and how to trigger it (SIG05 §5.1, eq. 1; figs. 9–10).

Images aligned on a reference plane at depth Z0 see a point at signed distance z from it with parallax
p = Δx·d between cameras Δx apart, d = z / (z + Z0) its relative depth. A point moving at speed v on the near
depth plane (z_near from the reference plane) moves in one camera's image by v·Δt·Z0/(Z0 + z_near) in Δt.
Equating the two at the near plane gives the **time step** of eq. 1,

    Δt = Δx · z_near / (v · Z0),

the time over which the worst image motion equals the worst parallax between neighbours. Measuring space in
camera spacings and time in Δt, a view is a point (x, y, t), and the distance that bounds the image motion
between two views is the spatial Euclidean distance *plus* the temporal one (parallax and motion are not
orthogonal). The best triggers minimise the distance from any (x, y, t) to its nearest sample:

* **synchronous**: every camera at phase 0 (rows of samples with gaps between frames, fig. 9b);
* **staggered**: camera i starts at (Q·i mod N)/N of the frame period, Q ≈ N/3 and coprime with N, so that
  neighbours sit far apart in time and every one of the N start times is used (fig. 9b, blue);
* **tiled**: SIG05 §5.2's 3×3 tile of nine staggers, 1/270 s apart at 30 Hz, replicated across the array
  ("locally uniform ... sufficient" for comparing neighbouring images).

Host-side planning: only the array's design (positions) and the scene's expected depths and speed.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["time_step_s", "relative_depth", "default_q", "staggered_phases", "tiled_phases", "synchronous_phases",
           "normalised_samples", "nearest_sample_distance", "PATTERNS", "TILE", "COVERAGE_QUERIES"]

TILE = 3  #: SIG05 §5.2: "a 3x3 grid of triggers that is locally uniform and replicated across the array"
COVERAGE_QUERIES = 20000  #: random (x, y, t) views at which the nearest-sample distance is measured
PATTERNS = ("synchronous", "staggered", "tiled")


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be positive, got {v!r}")


def time_step_s(spacing_m: float, z_near_m: float, plane_m: float, speed_m_s: float) -> float:
    """Eq. 1: Δt = Δx·z_near / (v·Z0) — ``spacing_m`` Δx, ``z_near_m`` the near depth limit's distance from
    the reference plane, ``plane_m`` the reference plane's depth Z0, ``speed_m_s`` the scene's top speed v."""
    _check_positive(spacing_m=spacing_m, z_near_m=z_near_m, plane_m=plane_m, speed_m_s=speed_m_s)
    return spacing_m * z_near_m / (speed_m_s * plane_m)


def relative_depth(z_m: float, plane_m: float) -> float:
    """d = z / (z + Z0): the parallax per camera spacing of a point ``z_m`` from the reference plane."""
    return z_m / (z_m + plane_m)


def default_q(n: int) -> int:
    """The Q nearest N/3 that is coprime with N (SIG05 fig. 9: "roughly 1/3 and also relatively prime")."""
    candidates = sorted(range(1, max(n, 2)), key=lambda q: (abs(q - n / 3), q))
    return next(q for q in candidates if math.gcd(q, n) == 1)


def staggered_phases(n: int, q: int | None = None) -> np.ndarray:
    """(N,) trigger phases, fractions of the frame period: (Q·i mod N)/N."""
    if n < 1:
        raise ValueError(f"an array needs at least one camera, got {n}")
    q = default_q(n) if q is None else q
    if math.gcd(q, n) != 1:
        raise ValueError(f"Q = {q} shares a factor with N = {n}: some start times would repeat; choose Q coprime "
                         f"with N, e.g. {default_q(n)}")
    return (q * np.arange(n) % n) / n


def tiled_phases(holes: np.ndarray, tile: int = TILE) -> np.ndarray:
    """(N,) phases of the replicated tile×tile pattern: camera at (row, col) → (tile·(row mod tile) + col mod
    tile) / tile² of the frame period."""
    rc = np.asarray(holes, int)
    return (tile * (rc[:, 0] % tile) + rc[:, 1] % tile) / tile**2


def synchronous_phases(n: int) -> np.ndarray:
    return np.zeros(n)


def normalised_samples(positions_m: np.ndarray, phases: np.ndarray, spacing_m: float, dt_s: float,
                       frame_s: float, frames: int) -> np.ndarray:
    """(N·frames, 3) every captured view's (x, y, t): positions in camera spacings, times in Δt."""
    pos = np.asarray(positions_m, float)[:, :2] / spacing_m
    t = (np.arange(frames)[:, None] + np.asarray(phases, float)[None, :]) * frame_s / dt_s  # (frames, N)
    return np.c_[np.tile(pos, (frames, 1)), t.ravel()]


def nearest_sample_distance(samples: np.ndarray, t_range: tuple[float, float], rng: np.random.Generator,
                            queries: int = COVERAGE_QUERIES) -> dict:
    """Mean and maximum, over random views inside the samples' spatial extent and ``t_range`` (in Δt), of the
    distance to the nearest sample: spatial Euclidean + temporal (SIG05 §5.1)."""
    lo, hi = samples[:, :2].min(0), samples[:, :2].max(0)
    q = np.c_[rng.uniform(lo, hi, (queries, 2)), rng.uniform(*t_range, queries)]
    best = np.full(queries, np.inf)
    for chunk in np.array_split(samples, max(1, len(samples) // 256)):
        d = np.linalg.norm(q[:, None, :2] - chunk[None, :, :2], axis=2) + np.abs(q[:, None, 2] - chunk[None, :, 2])
        best = np.minimum(best, d.min(1))
    return {"mean": float(best.mean()), "p95": float(np.percentile(best, 95)), "max": float(best.max())}
