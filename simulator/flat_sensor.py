"""A Mitsuba sensor that renders an arbitrary list of (camera, row, column) pixels.

Lane ``i`` of a render (P·spp lanes, pixel-major, as Mitsuba's
``SamplingIntegrator`` lays them out) belongs to list entry ``i // spp``, whose
camera index and pixel coordinates are gathered from Dr.Jit arrays. Changing
the pixel list does not recompile as long as P is fixed (pad to P).

**No film, bit-reproducible.** In JIT variants a render call does not go through ``mi.render``: it takes the
steps of Mitsuba's ``SamplingIntegrator::render_sample`` itself (seed the sampler, draw the film position and
the aperture sample, ask the sensor for the ray, the integrator for its radiance) and returns each lane's
radiance, P·spp lanes; the mean over each entry's spp lanes is taken in NumPy (a fixed order). The lanes draw
the same numbers as ``mi.render`` on a (P·spp)×1 film, one film pixel per lane, at Mitsuba spp = 1, so the
values are bit-identical to it (``tests/test_render.py``), without the film's writes and development. Neither
ever sums an entry's samples in a film: a P×1 film at spp samples would scatter-add them atomically, and
Dr.Jit's LLVM back end cuts a launch into blocks at multiples of its SIMD width (8 lanes with AVX2, 16 with
AVX-512) that run on different threads: an entry whose spp lanes straddle a block boundary (spp = 12, 6, …;
16 with AVX2 when a block is an odd number of packets) was summed in the order the threads happened to run,
and its value varied by an ulp from run to run (issue 25).

Rays follow the project's pinhole model: pixel (u, v) with u, v continuous
pixel coordinates (pixel (0, 0) covers [0, 1)², centre (0.5, 0.5)) looks along
``Rᵀ K⁻¹ (u, v, 1)`` from the camera centre. The sub-pixel position is drawn
from the sensor's aperture sample (uniform in the pixel: a box filter), which
the integrator provides because ``m_needs_sample_3`` is set.

In the ``scalar_rgb`` fallback there are no lanes: samples arrive one by one
and the entry is recovered from the film position on a 64-wide film whose
width is a power of two (so the division is exact; an entry is only
misattributed when a pixel jitter rounds up to the next pixel, p ≈ 2⁻¹⁹).
The fallback evaluates the sensor in Python per sample: it is for small
renders only.
"""

from __future__ import annotations

import contextlib
import gc

import numpy as np

from simulator.mitsuba_env import load_mitsuba, to_jit

__all__ = ["PixelListSensor", "make_pixel_list_sensor", "PixelListRenderer"]

mi, _variant = load_mitsuba()
import drjit as dr  # noqa: E402 — must follow load_mitsuba (sets DRJIT_LIBLLVM_PATH)

JIT = dr.is_jit_v(mi.Float)
SCALAR_FILM_WIDTH = 64  #: film width in the scalar fallback (a power of two: exact division)


class PixelListSensor(mi.Sensor):
    """Sensor over a padded list of P pixels of many pinhole cameras."""

    def __init__(self, props):
        mi.Sensor.__init__(self, props)
        self.m_needs_sample_3 = True
        self.size = 0
        self.cam = dr.zeros(mi.UInt32, 1)
        self.col = dr.zeros(mi.Float, 1)
        self.row = dr.zeros(mi.Float, 1)
        self.centers = dr.zeros(mi.Float, 3)
        self.q = dr.zeros(mi.Float, 9)

    def set_cameras(self, centers_m: np.ndarray, q: np.ndarray) -> None:
        """Per camera: centre (N, 3) in metres and Q = Rᵀ K⁻¹ (N, 3, 3)."""
        if not JIT:
            self.centers, self.q = np.asarray(centers_m, float), np.asarray(q, float)
            return
        self.centers = to_jit(mi.Float, np.ascontiguousarray(centers_m, np.float32).ravel())
        self.q = to_jit(mi.Float, np.ascontiguousarray(q, np.float32).ravel())

    def set_pixels(self, cam, col, row) -> None:
        """The pixel list (length P): NumPy arrays, or Dr.Jit arrays already owned by Dr.Jit."""
        if len(cam) != self.size:
            raise ValueError(f"pixel list has {len(cam)} entries, film expects {self.size}")
        if not JIT or dr.is_jit_v(cam):
            self.cam, self.col, self.row = cam, col, row
            return
        self.cam = to_jit(mi.UInt32, np.ascontiguousarray(cam, np.uint32))
        self.col = to_jit(mi.Float, np.ascontiguousarray(col, np.float32))
        self.row = to_jit(mi.Float, np.ascontiguousarray(row, np.float32))

    def _scalar_ray(self, time, sample2, sample3):
        w = SCALAR_FILM_WIDTH
        h = -(-self.size // w)
        i = min(int(sample2.y * h), h - 1) * w + min(int(sample2.x * w), w - 1)
        i = min(i, self.size - 1)
        cam = int(self.cam[i])
        d = self.q[cam] @ [self.col[i] + sample3.x, self.row[i] + sample3.y, 1.0]
        d /= np.linalg.norm(d)
        ray = mi.Ray3f(mi.Point3f(*self.centers[cam]), mi.Vector3f(*d), time, mi.Color0f())
        return ray, mi.Spectrum(1.0)

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        if not JIT:
            return self._scalar_ray(time, sample2, sample3)
        lanes = dr.width(sample2)
        idx = dr.arange(mi.UInt32, lanes) // max(1, lanes // self.size)  # pixel-major lanes
        cam = dr.gather(mi.UInt32, self.cam, idx, active)
        u = dr.gather(mi.Float, self.col, idx, active) + sample3.x
        v = dr.gather(mi.Float, self.row, idx, active) + sample3.y
        q = [dr.gather(mi.Float, self.q, cam * 9 + k, active) for k in range(9)]
        c = [dr.gather(mi.Float, self.centers, cam * 3 + k, active) for k in range(3)]
        d = mi.Vector3f(
            q[0] * u + q[1] * v + q[2],
            q[3] * u + q[4] * v + q[5],
            q[6] * u + q[7] * v + q[8],
        )
        ray = mi.Ray3f(mi.Point3f(c[0], c[1], c[2]), dr.normalize(d), time, mi.Color0f())
        return ray, mi.Spectrum(1.0)

    def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
        ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
        return mi.RayDifferential3f(ray), weight

    def to_string(self):
        return f"PixelListSensor[size={self.size}]"


mi.register_sensor("camarray_pixel_list", lambda props: PixelListSensor(props))


def _with_pixels(sensor: PixelListSensor, cam, col, row) -> PixelListSensor:
    sensor.cam, sensor.col, sensor.row = cam, col, row
    return sensor
FREEZE = __import__("os").environ.get("CAMARRAY_FREEZE", "1") == "1"


def make_pixel_list_sensor(size: int, lanes_per_entry: int = 1) -> PixelListSensor:
    """A sensor over ``size`` list entries with a box-filtered HDR film of ``size × lanes_per_entry`` pixels
    (one row; 64 wide in scalar mode, where ``lanes_per_entry`` must be 1)."""
    if not JIT and lanes_per_entry != 1:
        raise ValueError("the scalar fallback's film has one pixel per entry (lanes_per_entry = 1)")
    pixels = int(size) * int(lanes_per_entry)
    width = pixels if JIT else SCALAR_FILM_WIDTH
    sensor = mi.load_dict(
        {
            "type": "camarray_pixel_list",
            "film": {
                "type": "hdrfilm",
                "width": width,
                "height": -(-pixels // width),
                "pixel_format": "rgb",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": "independent"},
        }
    )
    sensor.size = int(size)
    return sensor


@contextlib.contextmanager
def _no_cyclic_gc():
    """Python's cyclic garbage collector held off for a frozen call: a collection that ran while ``dr.freeze``
    was recording freed Dr.Jit variables of dead renderers mid-recording and aborted the process (seen once in a
    test that builds many renderers; reference counting still frees everything acyclic meanwhile)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


class PixelListRenderer:
    """Renders pixel lists of any length through fixed-size pixel-list sensors (:class:`PixelListSensor`).

    The camera table gets one extra *null camera* whose rays leave the array
    backwards (direction −z from the origin) and hit nothing: padding entries
    cost almost nothing. In JIT variants each spp has its own sensor and render
    call, which returns every sample's radiance (see the module notes: no film,
    bit-reproducible sums), and that call is frozen (``dr.freeze``): replaying recorded kernels skips
    re-tracing the integrator on every call; results are identical to an
    unfrozen call.
    """

    def __init__(self, mi_scene, centers_m: np.ndarray, q: np.ndarray, size: int, freeze: bool = FREEZE):
        self.scene = mi_scene
        self.null_camera = len(centers_m)
        null_q = np.zeros((1, 3, 3))
        null_q[0, 2, 2] = -1.0
        self.centers = np.vstack([centers_m, np.zeros((1, 3))])
        self.q = np.concatenate([q, null_q])
        self.size = int(size)
        self.freeze = freeze and JIT
        self._calls: dict[tuple[int, bool], object] = {}  # per spp and source masks (JIT), or one (scalar)

    def _call_for(self, spp: int, masked: bool = False):
        """The render call of ``spp`` samples per entry, ``call(scene, cam, col, row, seed[, sources])`` →
        radiance per lane (JIT: ``size × spp`` lanes, entry-major) or film image (scalar); with ``masked``, of
        each entry's light sources only (JIT; see :meth:`render`). Made, and in JIT variants frozen, at first
        use."""
        key = (spp, masked) if JIT else (0, False)
        if masked and not JIT:
            raise ValueError("light-source masks need a JIT variant (the scalar fallback renders every source)")
        if key not in self._calls:
            sensor = make_pixel_list_sensor(self.size, spp if JIT else 1)
            sensor.set_cameras(self.centers, self.q)
            if JIT:
                self._calls[key] = self._lanes_call(sensor, spp, masked)
            else:  # the film sums the samples one by one
                self._calls[key] = lambda scene, cam, col, row, seed: mi.render(
                    scene, sensor=_with_pixels(sensor, cam, col, row), spp=spp, seed=seed)
        return self._calls[key]

    def _lanes_call(self, sensor, spp: int, masked: bool):
        """Each lane's radiance, without a film: the steps of Mitsuba's ``SamplingIntegrator::render_sample``
        for this sensor (film position, then aperture sample; no shutter or wavelength sample), in the same
        order from a sampler seeded as ``mi.render`` seeds it — so every lane draws the same numbers and the
        result is bit-identical to ``mi.render`` on a one-pixel-per-lane film (``tests/test_render.py``),
        without the film's writes and development (≈ 20 % of the call at 640×480). ``masked``: the call takes
        one more argument, each entry's light-source mask, and asks the integrator for those sources only."""
        lanes = self.size * spp
        sampler = sensor.sampler().clone()
        integrator = self.scene.integrator()

        def call(scene, sensor, sampler, cam, col, row, seed, sources=None):
            sensor.cam, sensor.col, sensor.row = cam, col, row
            sampler.set_sample_count(1)
            sampler.set_samples_per_wavefront(1)
            sampler.seed(seed, lanes)
            lane = mi.Float(dr.arange(mi.UInt32, lanes))
            position = mi.Vector2f(lane, 0.0) + sampler.next_2d()
            film_position = mi.Vector2f(position.x / lanes, position.y)  # the film's 1 × lanes crop
            aperture = sampler.next_2d()
            ray, weight = sensor.sample_ray_differential(0.0, 0.0, film_position, aperture)
            if sources is None:
                radiance, _, _ = integrator.sample(scene, sampler, ray, None, True)
            else:
                lane_sources = dr.gather(mi.UInt32, sources, dr.arange(mi.UInt32, lanes) // spp)
                radiance = integrator.sample_sources(scene, sampler, ray, lane_sources, True)
            return weight * radiance

        call = dr.freeze(call, warn_after=10**6) if self.freeze else call
        if masked:
            return lambda scene, cam, col, row, seed, sources: call(scene, sensor, sampler, cam, col, row, seed,
                                                                     sources)
        return lambda scene, cam, col, row, seed: call(scene, sensor, sampler, cam, col, row, seed)

    def render(self, cam: np.ndarray, col: np.ndarray, row: np.ndarray, spp: int,
               seeds: list[int], sources: np.ndarray | None = None) -> np.ndarray:
        """Mean radiance (n, 3) of each listed pixel; ``seeds`` gives one seed per chunk of P. ``sources``
        (n,) uint32: each pixel's light-source mask (:mod:`simulator.light_sources`: the light of those
        sources only; JIT variants and ``camarray_direct``); None: every source."""
        n = len(cam)
        spp = int(spp)
        call = self._call_for(spp, sources is not None)
        out = np.empty((n, 3), np.float32)
        for c, lo in enumerate(range(0, n, self.size)):
            hi = min(n, lo + self.size)
            pad = self.size - (hi - lo)
            cam_c = np.concatenate([cam[lo:hi], np.full(pad, self.null_camera, np.uint32)])
            col_c = np.concatenate([col[lo:hi], np.zeros(pad, np.float32)])
            row_c = np.concatenate([row[lo:hi], np.zeros(pad, np.float32)])
            if JIT:
                cam_j, col_j, row_j = (to_jit(mi.UInt32, cam_c.astype(np.uint32)), to_jit(mi.Float, col_c),
                                       to_jit(mi.Float, row_c))
                extra = () if sources is None else (to_jit(mi.UInt32, np.concatenate(
                    [sources[lo:hi], np.zeros(pad, np.uint32)]).astype(np.uint32)),)
                with _no_cyclic_gc():
                    radiance = call(self.scene, cam_j, col_j, row_j, mi.UInt32(seeds[c]), *extra)
                lanes = np.stack([np.asarray(radiance[ch]) for ch in range(3)], -1).reshape(self.size, spp, 3)
                lanes = lanes[: hi - lo]
                # the mean of each entry's samples, in NumPy's fixed order (as a film would: the sum over the
                # summed box weights, spp)
                out[lo:hi] = lanes[:, 0] if spp == 1 else lanes.sum(axis=1, dtype=np.float32) / np.float32(spp)
            else:
                img = call(self.scene, cam_c, col_c, row_c, int(seeds[c]))
                out[lo:hi] = np.asarray(img).reshape(-1, 3)[: hi - lo]
        return out
