"""Row-exact time-sliced rendering of many cameras' exposures.

Mitsuba 3.9 has no motion blur, so time is sliced (``shared/notes/mitsuba.md``):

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
* A static scene needs no time sampling: each exposure is rendered once.

The value of a pixel is the mean linear-sRGB radiance over its row's exposure
(Mitsuba units); the sensor model turns it into photons.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from simulator.config import EXPOSURE_STEP_S

__all__ = ["Exposure", "TimeLattice", "choose_lattice", "render_exposures"]


@dataclass(frozen=True)
class Exposure:
    """One image to integrate: rows r exposed over [trigger + r·row_time, … + exposure).

    ``camera`` indexes the camera table given to :func:`render_exposures`;
    ``uid`` is a stable integer used to seed its random time offsets; ``spp`` its
    sample budget per pixel.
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
    """Per-exposure bookkeeping: lattice ranges per row, random offsets, accumulator."""

    def __init__(self, e: Exposure, lattice: TimeLattice, seed: int):
        rows = np.arange(e.height)
        start = e.trigger_s + rows * e.row_time_s
        self.first, self.last = lattice.instants(start, start + e.exposure_s)
        self.n = self.last - self.first + 1
        self.end = int(self.last.max())
        if (self.n < 1).any():
            raise ValueError(f"exposure {e.key} is shorter than one time bin")
        self.t = np.minimum(self.n, math.ceil(e.spp / lattice.spp_per_instant))
        self.frac = (self.t / self.n).astype(np.float32)
        self.e = e
        self.seed = seed
        self.offsets: np.ndarray | None = None
        self.acc: np.ndarray | None = None

    def activate(self) -> None:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x5EED, self.e.uid]))
        self.offsets = rng.random((self.e.height, self.e.width), dtype=np.float32)
        self.acc = np.zeros((self.e.height * self.e.width, 3), np.float64)

    def pixels_at(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Flat pixel indices sampling instant j, and their weights."""
        r0 = int(np.searchsorted(self.last, j, "left"))
        r1 = int(np.searchsorted(self.first, j, "right"))
        if r1 <= r0:
            return np.empty(0, np.int64), np.empty(0)
        rows = np.arange(r0, r1)
        w = self.e.width
        full = self.t[rows] == self.n[rows]
        i = (j - self.first[rows]).astype(np.float32)
        a = i * self.frac[rows]
        sel = ((self.offsets[rows] - a[:, None]) % 1.0) < self.frac[rows][:, None]
        sel[full] = True
        rr, cc = np.nonzero(sel)
        flat = (rows[rr] * w + cc).astype(np.int64)
        return flat, 1.0 / self.t[rows[rr]]


def _render_batch(backend, sensor, seed_root, tag, rows_cols, spp):
    """Render concatenated pixel lists in chunks of the sensor's P; return (total, 3)."""
    import mitsuba as mi  # noqa: PLC0415 — loaded by the backend

    cam, col, row = rows_cols
    total = len(cam)
    out = np.empty((total, 3), np.float32)
    size = sensor.size
    for c, lo in enumerate(range(0, total, size)):
        hi = min(total, lo + size)
        pad = size - (hi - lo)
        sensor.set_pixels(
            np.pad(cam[lo:hi], (0, pad)), np.pad(col[lo:hi], (0, pad)), np.pad(row[lo:hi], (0, pad))
        )
        seed = int(np.random.SeedSequence([seed_root, *tag, c]).generate_state(1)[0])
        img = mi.render(backend.mi_scene, sensor=sensor, spp=int(spp), seed=seed)
        out[lo:hi] = np.asarray(img).reshape(-1, 3)[: hi - lo]
    return out


def render_exposures(
    backend,
    sensor_factory: Callable[[int], object],
    exposures: list[Exposure],
    lattice: TimeLattice,
    seed: int,
    batch_pixels: int,
    on_done: Callable[[Exposure, np.ndarray], None],
    progress: Callable[[Iterable], Iterable] = lambda it: it,
) -> int:
    """Render every exposure; call ``on_done(exposure, (H, W, 3) float32)`` as each completes.

    Returns the number of camera samples traced (padding excluded).
    """
    if lattice.dt_s is None:
        return _render_static(backend, sensor_factory, exposures, seed, batch_pixels, on_done, progress)
    plans = [_Plan(e, lattice, seed) for e in exposures]
    starts = np.array([p.first.min() for p in plans])
    ends = np.array([p.last.max() for p in plans])
    order = np.argsort(starts, kind="stable")
    j0, j1 = int(starts.min()), int(ends.max())
    expected = _expected_pixels_per_instant(plans, j0, j1)
    size = int(min(batch_pixels, max(1024, math.ceil(expected.max() * 1.03 / 1024) * 1024)))
    sensor = sensor_factory(size)
    active: list[_Plan] = []
    nxt = 0
    samples = 0
    for j in progress(range(j0, j1 + 1)):
        while nxt < len(order) and starts[order[nxt]] <= j:
            plan = plans[order[nxt]]
            plan.activate()
            active.append(plan)
            nxt += 1
        parts = [(p, *p.pixels_at(j)) for p in active]
        parts = [x for x in parts if len(x[1])]
        if parts:
            backend.set_time((j + 0.5) * lattice.dt_s)
            cams = np.concatenate([np.full(len(f), p.e.camera, np.uint32) for p, f, _ in parts])
            flat = np.concatenate([f for _, f, _ in parts])
            widths = np.concatenate([np.full(len(f), p.e.width) for p, f, _ in parts])
            col = (flat % widths).astype(np.float32)
            row = (flat // widths).astype(np.float32)
            vals = _render_batch(backend, sensor, seed, (j,), (cams, col, row), lattice.spp_per_instant)
            samples += len(flat) * lattice.spp_per_instant
            lo = 0
            for p, f, w in parts:
                p.acc[f] += vals[lo : lo + len(f)] * w[:, None]
                lo += len(f)
        for p in [p for p in active if p.end <= j]:
            active.remove(p)
            on_done(p.e, p.acc.reshape(p.e.height, p.e.width, 3).astype(np.float32))
            p.acc = p.offsets = None
    return samples


def _expected_pixels_per_instant(plans: list[_Plan], j0: int, j1: int) -> np.ndarray:
    """Expected number of pixels rendered at each instant (to size the film once)."""
    diff = np.zeros(j1 - j0 + 2)
    for p in plans:
        np.add.at(diff, p.first - j0, p.e.width * p.frac)
        np.add.at(diff, p.last - j0 + 1, -p.e.width * p.frac)
    return np.cumsum(diff)[:-1]


def _render_static(backend, sensor_factory, exposures, seed, batch_pixels, on_done, progress):
    """A static scene: each exposure rendered once with its full sample budget."""
    backend.set_time(0.0)
    samples = 0
    for spp in sorted({e.spp for e in exposures}):
        group = [e for e in exposures if e.spp == spp]
        per_image = group[0].width * group[0].height
        size = int(min(batch_pixels, max(per_image, 1024)))
        sensor = sensor_factory(size)
        for e in progress(group):
            n = e.width * e.height
            flat = np.arange(n)
            cams = np.full(n, e.camera, np.uint32)
            vals = _render_batch(backend, sensor, seed, (e.uid,),
                                 (cams, (flat % e.width).astype(np.float32),
                                  (flat // e.width).astype(np.float32)), spp)
            samples += n * spp
            on_done(e, vals.reshape(e.height, e.width, 3))
    return samples
