"""Row-exact time-sliced rendering of many cameras' exposures.

Mitsuba 3.9 has no motion blur, so time is sliced (``docs/notes/mitsuba.md``):

* Time is cut into a lattice of bins of width Δt = 205 µs / m, with sample
  instants at the bin centres (j + ½)·Δt. m adapts to the scene: the fastest
  image point moves at most ``max_motion_px`` between instants. An exposure of
  n·205 µs therefore contains exactly n·m instants whatever its start — rows of
  a rolling shutter, staggered triggers and jitter are all handled alike.
* Each pixel of a row estimates the mean radiance over its row's exposure with
  T time samples, stratified over the row's instants by a per-pixel random
  offset (T = all instants when samples are plentiful), each instant rendered
  at ``spp_t`` samples: about ``spp`` samples per pixel in all.
* Per instant, the scene is moved once and every (camera, row, column) pixel
  that samples that instant is rendered in **one** ``mi.render`` call through
  :class:`simulator.flat_sensor.PixelListSensor` (fixed P, padded).
* An exposure may list only some of its pixels (``Exposure.pixels``): the
  dynamic ones, when :mod:`simulator.render` reuses the static ones.
* A static scene — or an exposure's static pixels — needs no time sampling:
  each is rendered once (:func:`render_once`).

The value of a pixel is the mean linear-sRGB radiance over its row's exposure
(Mitsuba units); the sensor model turns it into photons.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from simulator.constants import EXPOSURE_STEP_S
from simulator.light_sources import ALL_SOURCES

__all__ = ["Exposure", "TimeLattice", "choose_lattice", "render_exposures", "render_once"]


@dataclass(frozen=True)
class Exposure:
    """One image to integrate: rows r exposed over [trigger + r·row_time, … + exposure).

    ``camera`` indexes the camera table given to :func:`render_exposures`;
    ``uid`` is a stable integer used to seed its random time offsets; ``spp`` its
    sample budget per pixel. ``pixels``: the row-major flat indices of the pixels
    to render (sorted), or None for all of them. ``sources``: with ``pixels``, each listed pixel's light-source
    mask (uint32, :mod:`simulator.light_sources`: the light it renders of those sources only); None: every
    source.
    """

    key: str
    camera: int
    trigger_s: float
    row_time_s: float
    exposure_s: float
    width: int
    height: int
    spp: int
    uid: int
    pixels: np.ndarray | None = field(default=None, compare=False, repr=False)
    sources: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.sources is not None and (self.pixels is None or len(self.sources) != len(self.pixels)):
            raise ValueError(f"exposure {self.key}: a light-source mask needs one entry per listed pixel")

    def pixel_indices(self) -> np.ndarray:
        return np.arange(self.width * self.height) if self.pixels is None else self.pixels


@dataclass(frozen=True)
class TimeLattice:
    """Sample instants (j + ½)·dt_s; ``dt_s = None`` for a static scene."""

    dt_s: float | None
    spp_per_instant: int

    def instants(self, start_s: np.ndarray, end_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First and last lattice index inside each [start, end) (inclusive)."""
        first = np.ceil(np.asarray(start_s) / self.dt_s - 0.5 - 1e-9).astype(np.int64)
        last = np.ceil(np.asarray(end_s) / self.dt_s - 0.5 - 1e-9).astype(np.int64) - 1
        return first, last


def choose_lattice(
    max_image_speed_px_per_s: float, max_motion_px: float, exposure_s: float, spp: int
) -> TimeLattice:
    """The coarsest lattice whose steps move the image by at most ``max_motion_px``."""
    if max_image_speed_px_per_s <= 0:
        return TimeLattice(None, spp)
    m = max(1, math.ceil(max_image_speed_px_per_s * EXPOSURE_STEP_S / max_motion_px))
    dt = EXPOSURE_STEP_S / m
    n = max(1, round(exposure_s / dt))
    return TimeLattice(dt, max(1, math.ceil(spp / n)))


class _Plan:
    """One exposure's sample schedule: which pixels sample which instant.

    Pixel p of row r (instants ``first[r] … first[r] + n[r] − 1``) takes T[r] samples at the instants
    ``first[r] + ⌊(k + U_p)·s[r]⌋``, k = 0…T[r]−1, s = n/T ≥ 1, with U_p uniform in [0, 1): stratified in
    time, all instants when T = n. Read the other way, the row's samples at offset o = j − first[r] are the
    pixels whose U_p lies in [o/s − k, (o + 1)/s − k) for k = ⌊o/s⌋ and k + 1 — at most two ranges of U.
    Each row's pixels are kept sorted by U, so those ranges are two contiguous runs found by binary search:
    no per-sample schedule is built or sorted, and each pixel's samples are summed as they arrive.
    """

    def __init__(self, e: Exposure, lattice: TimeLattice, seed: int):
        if e.row_time_s < 0:
            raise ValueError(f"exposure {e.key}: rows must be read top to bottom (row time ≥ 0)")
        rows = np.arange(e.height)
        start = e.trigger_s + rows * e.row_time_s
        self.first, self.last = lattice.instants(start, start + e.exposure_s)
        self.n = self.last - self.first + 1
        if (self.n < 1).any():
            raise ValueError(f"exposure {e.key} is shorter than one time bin")
        self.t = np.minimum(self.n, math.ceil(e.spp / lattice.spp_per_instant))
        # per-row counts only: a plan waits, from the start of the capture, for its turn (pixel lists are
        # made in activate and freed in finish, so the memory held grows with the open exposures only)
        rows = np.arange(e.height) if e.pixels is None else e.pixels // e.width
        self.pixels_per_row = np.bincount(rows, minlength=e.height) * (e.width if e.pixels is None else 1)
        present = self.pixels_per_row > 0
        self.j0 = int(self.first[present].min()) if present.any() else int(self.first.min())
        self.j1 = int(self.last[present].max()) if present.any() else self.j0 - 1
        self.e = e
        self.seed = seed

    def activate(self) -> None:
        """Draw the time offsets and sort each row's pixels by them (memory is held until finish)."""
        e = self.e
        self.pixels = e.pixel_indices()
        self.pixel_row = self.pixels // e.width
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x5EED, e.uid]))
        u = rng.random(e.height * e.width, dtype=np.float32)  # every pixel's draw, rendered or not
        u = u if e.pixels is None else u[self.pixels]
        key = self.pixel_row + u.astype(np.float64)  # row + U: sorted, each row's pixels in order of U
        self.order = np.argsort(key, kind="stable")
        self.key = key[self.order]
        flat = self.pixels[self.order]
        self.col = (flat % e.width).astype(np.float32)
        self.row = (flat // e.width).astype(np.float32)
        self.sources = None if e.sources is None else e.sources[self.order]
        self.sums = np.zeros((len(flat), 3), np.float32)  # ≤ T (≪ 2¹⁰) terms: float32 is exact to 1e-4 relative

    def runs(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Start and end (exclusive) of the runs of sorted pixels that sample instant j."""
        r0 = int(np.searchsorted(self.last, j, "left"))  # the first row still open at j
        r1 = int(np.searchsorted(self.first, j, "right"))  # the rows opened by j
        if r1 <= r0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        r = np.arange(r0, r1)
        o = j - self.first[r0:r1]
        per = self.t[r0:r1] / self.n[r0:r1]  # 1/s: the share of U one instant covers
        k = np.floor(o * per)
        lo_a, hi_a = o * per - k, np.minimum((o + 1) * per - k, 1.0)  # U range of sample k
        hi_b = np.maximum((o + 1) * per - k - 1, 0.0)  # U range [0, hi_b) of sample k + 1
        a_lo, a_hi, b_lo, b_hi = np.searchsorted(
            self.key, np.concatenate([r + lo_a, r + hi_a, r + 0.0, r + hi_b]), "left").reshape(4, -1)
        starts, ends = np.concatenate([a_lo, b_lo]), np.concatenate([a_hi, b_hi])
        keep = ends > starts
        return starts[keep], ends[keep]

    def finish(self) -> np.ndarray:
        """Mean over each pixel's samples: (H, W, 3) float32 for a whole exposure, (P, 3) for a pixel list;
        frees the schedule."""
        e = self.e
        values = np.empty((len(self.pixels), 3), np.float32)
        values[self.order] = self.sums / self.t[self.pixel_row[self.order]][:, None]
        self.key = self.col = self.row = self.sums = self.order = self.pixels = self.pixel_row = None
        self.sources = None
        return values.reshape(e.height, e.width, 3) if e.pixels is None else values


def _seeds(seed_root: int, tag: tuple[int, ...], count: int) -> list[int]:
    return [int(np.random.SeedSequence([seed_root, *tag, c]).generate_state(1)[0]) for c in range(count)]


def render_exposures(
    renderer_factory: Callable[[int], object],
    set_time: Callable[[float], None],
    exposures: list[Exposure],
    lattice: TimeLattice,
    seed: int,
    batch_pixels: int,
    on_done: Callable[[Exposure, np.ndarray], None],
    progress: Callable[[Iterable], Iterable] = lambda it: it,
    static_time_s: float = 0.0,
) -> int:
    """Render every exposure; call ``on_done(exposure, values)`` as each completes, with values (H, W, 3)
    float32 for a whole exposure and (P, 3) for one with a pixel list. With a static lattice each exposure
    is rendered once, at ``static_time_s``.

    ``renderer_factory(P)`` returns an object with ``render(cam, col, row, spp, seeds, sources)``
    (see :class:`simulator.flat_sensor.PixelListRenderer`). Returns the number of
    samples traced, padding excluded.
    """
    for e in [e for e in exposures if e.pixels is not None and len(e.pixels) == 0]:
        on_done(e, np.zeros((0, 3), np.float32))  # nothing to render
    exposures = [e for e in exposures if e.pixels is None or len(e.pixels)]
    if not exposures:
        return 0
    if lattice.dt_s is None:
        return render_once(renderer_factory, set_time, exposures, seed, batch_pixels, on_done, progress,
                           static_time_s)
    plans = sorted((_Plan(e, lattice, seed) for e in exposures), key=lambda p: p.j0)
    j0, j1 = plans[0].j0, max(p.j1 for p in plans)
    expected = _expected_samples_per_instant(plans, j0, j1)
    size = int(min(batch_pixels, max(1024, math.ceil(expected.max() * 1.05 / 1024) * 1024)))
    renderer = _SizeClasses(renderer_factory, size)
    active: list[_Plan] = []
    nxt, samples = 0, 0
    for j in progress(range(j0, j1 + 1)):
        while nxt < len(plans) and plans[nxt].j0 <= j:
            plans[nxt].activate()
            active.append(plans[nxt])
            nxt += 1
        parts = [(p, _expand(*p.runs(j))) for p in active]
        parts = [(p, idx) for p, idx in parts if len(idx)]
        if parts:
            set_time((j + 0.5) * lattice.dt_s)
            cam = np.concatenate([np.full(len(idx), p.e.camera, np.uint32) for p, idx in parts])
            col = np.concatenate([p.col[idx] for p, idx in parts])
            row = np.concatenate([p.row[idx] for p, idx in parts])
            sources = _sources_of([(p.sources, idx) for p, idx in parts])
            vals = renderer.render(cam, col, row, lattice.spp_per_instant, seed, (j,), sources)
            samples += len(cam) * lattice.spp_per_instant
            at = 0
            for p, idx in parts:
                p.sums[idx] += vals[at : at + len(idx)]  # a pixel samples an instant at most once
                at += len(idx)
        for p in [p for p in active if p.j1 <= j]:
            active.remove(p)
            on_done(p.e, p.finish())
    return samples


def _sources_of(parts: list[tuple[np.ndarray | None, np.ndarray]]) -> np.ndarray | None:
    """The light-source masks of a render call's pixels, from each part's (masks or None, indices); None when
    every pixel renders every source."""
    if all(masks is None for masks, _ in parts):
        return None
    return np.concatenate([np.full(len(idx), ALL_SOURCES, np.uint32) if masks is None else masks[idx]
                           for masks, idx in parts])


def _expand(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The indices of the runs [start, end), concatenated."""
    lengths = ends - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return offsets + np.arange(total)


class _SizeClasses:
    """Pixel-list renderers of sizes P, P/2, P/4: a call pads to the smallest that fits,
    so that padding stays small at the ramps of a capture (each size compiles once)."""

    def __init__(self, factory, size: int):
        self.factory = factory
        self.sizes = sorted({max(1024, size // d // 1024 * 1024) for d in (4, 2)} | {size})
        self.renderers: dict[int, object] = {}

    def render(self, cam, col, row, spp, seed, tag, sources=None):
        size = next((s for s in self.sizes if s >= len(cam)), self.sizes[-1])
        if size not in self.renderers:
            self.renderers[size] = self.factory(size)
        seeds = _seeds(seed, tag, math.ceil(len(cam) / size))
        return self.renderers[size].render(cam, col, row, spp, seeds, sources)


def _expected_samples_per_instant(plans: list[_Plan], j0: int, j1: int) -> np.ndarray:
    """Expected number of pixel samples at each instant (to size the film once)."""
    diff = np.zeros(j1 - j0 + 2)
    for p in plans:
        rows = p.pixels_per_row > 0  # rows without pixels to render may lie outside [j0, j1]
        w = (p.pixels_per_row * p.t / p.n)[rows]
        np.add.at(diff, p.first[rows] - j0, w)
        np.add.at(diff, (p.first + p.n)[rows] - j0, -w)
    return np.cumsum(diff)[:-1]


def render_once(renderer_factory, set_time, exposures, seed, batch_pixels, on_done, progress=lambda it: it,
                time_s: float = 0.0) -> int:
    """Each exposure's pixels rendered once, at ``time_s``, with its full sample budget: a static scene, or the
    static pixels of a moving one. Same callback and return value as :func:`render_exposures`."""
    set_time(time_s)
    samples = 0
    size = int(min(batch_pixels, max(1024, max(len(e.pixel_indices()) for e in exposures))))
    renderer = renderer_factory(size)
    for e in progress(exposures):
        flat = e.pixel_indices()
        n = len(flat)
        cam = np.full(n, e.camera, np.uint32)
        vals = renderer.render(cam, (flat % e.width).astype(np.float32), (flat // e.width).astype(np.float32),
                               e.spp, _seeds(seed, (e.uid,), math.ceil(n / size)), e.sources)
        samples += n * e.spp
        on_done(e, vals.reshape(e.height, e.width, 3) if e.pixels is None else vals)
    return samples
