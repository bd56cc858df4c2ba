"""The enclosing tetrahedron of a virtual view (SIG05 §5.2) among an array's (x, y, t) samples."""

import numpy as np
import pytest

from pipeline.viewinterp.interpolate import ViewSampler
from pipeline.viewinterp.sampling import (
    normalised_samples,
    staggered_phases,
    synchronous_phases,
    time_step_s,
)


def _samples(phases):
    r, c = np.mgrid[0:8, 0:12]
    pos = (np.c_[c.ravel(), r.ravel()] - [5.5, 3.5]) * 0.0762
    return normalised_samples(pos, phases, 0.0762, time_step_s(0.0762, 1.0, 3.0, 2.0), 1 / 30, 3)


@pytest.mark.parametrize("phases", [staggered_phases(96), synchronous_phases(96)])
def test_a_view_is_the_barycentric_mix_of_its_tetrahedrons_four_samples(phases):
    samples = _samples(phases)
    sampler = ViewSampler(samples)
    rng = np.random.default_rng(1)
    lo, hi = samples.min(0), samples.max(0)
    for view in rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), (50, 3)):
        src = sampler.sources(view)
        assert len(set(src.indices)) == 4 and np.all(src.weights >= 0) and src.weights.sum() == pytest.approx(1)
        assert src.weights @ samples[src.indices] == pytest.approx(view, abs=1e-6)
        # the four are near: within about a camera spacing and a frame of the view
        assert np.abs(samples[src.indices, :2] - view[:2]).max() < 2.5


def test_a_captured_view_is_its_own_source_and_a_view_outside_the_hull_is_refused():
    samples = _samples(staggered_phases(96))
    sampler = ViewSampler(samples)
    src = sampler.sources(tuple(samples[200]))
    assert src.weights.max() == pytest.approx(1.0) and src.indices[np.argmax(src.weights)] == 200
    with pytest.raises(ValueError, match="outside the captured views' convex hull"):
        sampler.sources((0.0, 0.0, samples[:, 2].max() + 1.0))
    with pytest.raises(ValueError, match="at least four"):
        ViewSampler(samples[:3])


# --- the host's ArrayViews: synthetic captures with known parallax and motion --------------------------------------

from pipeline.calibration.file import Calibration  # noqa: E402
from pipeline.viewinterp.interpolate import ArrayViews, SourceFrame  # noqa: E402

SPACING, PERIOD, STEP = 0.0762, 1 / 30, 1 / 270  # m, s, s (the tile's 9 staggers: one time step apart)
D_PX, MOTION = 2.0, np.array([1.0, -0.4])  # parallax px per spacing; motion px per time step
SIZE = (80, 60)
ROW_TIME = PERIOD / 2 / SIZE[1]  # the readout takes half a frame: a strong rolling shutter


def _texture(rng):
    import cv2

    noise = rng.uniform(0, 255, (SIZE[1] + 80, SIZE[0] + 80, 3)).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), 2.5) * 3 - 255


def _image(texture, x, y, t_map):
    """What a view at (x, y) shows when each pixel is seen at t_map (s): the texture at p − d·(x, y) − m·t/Δt
    (so that the view's pixel p is the source's p + d·(x_k − x) + m·(t_k − t)/Δt)."""
    import cv2

    v, u = np.mgrid[0:SIZE[1], 0:SIZE[0]].astype(np.float32)
    mx = u + 40 - D_PX * x - MOTION[0] * t_map / STEP
    my = v + 40 - D_PX * y - MOTION[1] * t_map / STEP
    return cv2.remap(texture, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR)


def _capture(rng, phases):
    """3×3 cameras around the reference (4), three frames each, identity homographies, rolling shutters."""
    holes = [(r, c) for r in range(3) for c in range(3)]
    positions = {k: np.array([c - 1.0, r - 1.0]) * SPACING for k, (r, c) in enumerate(holes)}
    cal = Calibration(reference=4, homographies={k: np.eye(3) for k in positions}, registers={}, luts={}, ccms={},
                      excluded={}, positions_m=positions, plane_from_reference=np.diag([0.5, 0.5, 1.0]),
                      plane_unit_m=0.01, object_distance_m=3.0)
    texture = _texture(rng)
    frames, images = [], {}
    rows = np.mgrid[0:SIZE[1], 0:SIZE[0]][0] + 0.5
    for k, (r, c) in enumerate(holes):
        for f in range(3):
            src = SourceFrame(k, f, f * PERIOD + phases[k] * PERIOD, ROW_TIME, 0.0)
            frames.append(src)
            images[(k, f)] = _image(texture, c - 1.0, r - 1.0, src.time_of_row_s(rows))
    return ArrayViews(cal, frames, SIZE, SPACING, STEP), images, texture


def test_the_hosts_samples_are_the_cameras_positions_in_spacings_and_their_frames_middle_rows_instants():
    from pipeline.viewinterp.sampling import tiled_phases

    views, images, _ = _capture(np.random.default_rng(0), tiled_phases(np.array([(r, c) for r in range(3) for c in range(3)])))
    assert views.px_per_m == pytest.approx(200.0)  # 0.5 plane units per px, 1 unit = 1 cm
    f = views.frames[5]
    assert views.samples[5] == pytest.approx([*(views.positions[f.camera]), views.sample_time_s(f) / STEP])
    assert views.positions[0] == pytest.approx([-1, -1]) and views.positions[4] == pytest.approx([0, 0])
    _, valid, when = views.align(f, images[(f.camera, f.frame)])
    assert valid.all() and when[10, 3] == pytest.approx(f.trigger_s + 10 * ROW_TIME)  # row 10's mid-exposure
    assert views.view_offset_m(1.0, -1.0) == pytest.approx([SPACING, -SPACING])
    assert views.parallax_px_per_spacing(0.5) == pytest.approx(0.5 * 200 * SPACING)


def test_flow_recovers_the_view_that_blending_ghosts_and_the_dissolve_mixes_one_cameras_frames():
    from pipeline.viewinterp.sampling import tiled_phases

    rng = np.random.default_rng(3)
    views, images, texture = _capture(rng, tiled_phases(np.array([(r, c) for r in range(3) for c in range(3)])))
    inner = (slice(12, -12), slice(12, -12))  # away from the borders the sources do not cover
    for x, y, t in [(0.3, -0.4, 0.045), (-0.55, 0.2, 0.052)]:
        truth = _image(texture, x, y, np.full(SIZE[::-1], t))
        flow = views.interpolate(images, (x, y, t), "flow")
        blend = views.interpolate(images, (x, y, t), "blend")
        err = {k: np.sqrt(np.mean((m.image[inner] - truth[inner]) ** 2)) for k, m in (("flow", flow), ("blend", blend))}
        assert err["flow"] < 2.0 and err["blend"] > 5 * err["flow"], err
        assert np.median(flow.flow.d[inner]) == pytest.approx(D_PX, abs=0.15)
        assert np.median(flow.flow.u[inner]) == pytest.approx(MOTION[0], abs=0.15)
        assert np.median(flow.flow.v[inner]) == pytest.approx(MOTION[1], abs=0.15)
    # the synchronous baseline: the nearest camera's frames before and after, weighted by nearness in time
    sync, sync_images, _ = _capture(rng, np.zeros(9))
    t = PERIOD + 0.25 * PERIOD + sync.sample_time_s(sync.frames[0])  # a quarter of the way from frame 1 to 2
    dissolve = sync.interpolate(sync_images, (0.9, 0.1, t), "cross-dissolve")
    picked = [sync.frames[i] for i in dissolve.sources]
    assert [(f.camera, f.frame) for f in picked] == [(5, 1), (5, 2)]  # camera (row 1, col 2), at (1, 0)
    assert dissolve.weights == pytest.approx([0.75, 0.25])
    np.testing.assert_allclose(dissolve.image, 0.75 * sync_images[(5, 1)] + 0.25 * sync_images[(5, 2)], atol=1e-3)
    with pytest.raises(ValueError, match="outside camera 5's frames"):
        sync.interpolate(sync_images, (0.9, 0.1, 0.0), "cross-dissolve")
    with pytest.raises(ValueError, match="not one of"):
        sync.interpolate(sync_images, (0.0, 0.0, t), "splat")
