"""Property tests (hypothesis): trigger timing and plane-induced homographies hold for any rig and schedule.

Each property is the README's contract written as an invariant, checked on random camera counts, frame
rates, exposures, durations, phases, rig sizes, resolutions and seeds.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.geometric import apply_homography
from simulator.config import RigConfig, TimingConfig
from simulator.rig import build_rig
from simulator.timing import frame_timings

EXPOSURE_STEP_S = 205e-6
FAST = settings(max_examples=30, deadline=None, derandomize=True, database=None)  # seeded, no files


@st.composite
def schedules(draw):
    n = draw(st.integers(1, 12))
    fps = draw(st.floats(10.0, 120.0, allow_nan=False))
    max_steps = int((1.0 / fps) // EXPOSURE_STEP_S)
    steps = draw(st.integers(1, max(1, min(max_steps, 40))))
    skew_max = draw(st.sampled_from([0.0, 200e-9, 5e-6]))  # bound between any two boards' trigger errors
    jitter = draw(st.sampled_from([0.0, 0.01, 1.0])) * skew_max / 2  # at most half the bound
    use_phases = draw(st.booleans())
    phases = tuple(draw(st.lists(st.floats(-2e-3, 2e-3, allow_nan=False), min_size=n, max_size=n))) \
        if use_phases else ()
    cfg = TimingConfig(fps=fps, exposure_s=steps * EXPOSURE_STEP_S, board_skew_max_s=skew_max,
                       trigger_jitter_s=jitter, phase_offsets_s=phases)
    order = draw(st.permutations(list(range(n))))
    height = draw(st.sampled_from([36, 120, 240, 480]))
    duration = draw(st.floats(1e-4, 0.15, allow_nan=False))
    seed = draw(st.integers(0, 2**32 - 1))
    return cfg, list(order), height, duration, seed


@FAST
@given(schedules())
def test_frame_timings_invariants(schedule):
    cfg, order, height, duration, seed = schedule
    n = len(order)
    frames = frame_timings(cfg, order, height, duration, np.random.default_rng(seed))
    phases = np.asarray(cfg.phase_offsets_s, float) if cfg.phase_offsets_s else np.zeros(n)
    lead = max(0.0, -float(phases.min()))
    slot_of = {cam: i for i, cam in enumerate(order)}
    h = n * cfg.fps

    # sorted by (true) trigger time
    keys = [(t.trigger_s, t.camera) for t in frames]
    assert keys == sorted(keys)
    by_camera: dict[int, list] = {}
    for t in frames:
        assert t.slot == slot_of[t.camera]  # slot = position in the firing order
        scheduled = t.frame / cfg.fps + t.slot / h
        assert scheduled < duration  # only instants inside the capture
        assert abs(t.commanded_s - (scheduled + phases[t.camera] + lead)) <= 1e-12
        assert t.commanded_s + 1e-15 >= 0.0  # the lead keeps every commanded trigger at or after 0
        # the error is the board's fixed skew + a jitter, together within half the bound between two boards
        assert abs(t.board_skew_s) <= cfg.board_skew_half_width_s
        assert abs(t.trigger_s - t.commanded_s) <= cfg.board_skew_max_s / 2 + 1e-15
        if t.trigger_s > 0.0:  # not clipped at the capture's start
            assert abs(t.trigger_s - t.commanded_s - t.board_skew_s) <= cfg.trigger_jitter_s + 1e-15
        else:
            assert t.commanded_s + t.board_skew_s - cfg.trigger_jitter_s <= 1e-15
        assert t.exposure_s == cfg.exposure_s
        assert abs(t.row_time_s - cfg.row_time_s * 480 / height) <= 1e-18
        by_camera.setdefault(t.camera, []).append(t)
    errors = [t.trigger_s - t.commanded_s for t in frames]
    if errors:  # any two triggers of any two boards (CVPR04 §3.1: within 200 ns across the array)
        assert np.ptp(errors) <= cfg.board_skew_max_s + 1e-15

    for cam in range(n):
        mine = sorted(by_camera.get(cam, []), key=lambda t: t.frame)
        slot = slot_of[cam]
        # every scheduled frame of this camera is there, numbered 0, 1, 2, …
        expected = 0
        while expected / cfg.fps + slot / h < duration:
            expected += 1
        assert [t.frame for t in mine] == list(range(expected))
        assert len({t.board_skew_s for t in mine}) <= 1  # one fixed skew per board
        # consecutive frames are one frame period apart in commanded time
        if len(mine) > 1:
            np.testing.assert_allclose(np.diff([t.commanded_s for t in mine]), 1.0 / cfg.fps, rtol=0, atol=1e-12)


@FAST
@given(st.integers(1, 3), st.integers(1, 3), st.integers(0, 1000))
def test_frame_timings_jitter_is_seeded_and_present(n, frames_per_cam, seed):
    cfg = TimingConfig()  # board skew within ±98 ns, jitter ±2 ns
    order = list(range(n))
    dur = frames_per_cam / cfg.fps
    a = frame_timings(cfg, order, 240, dur, np.random.default_rng(seed))
    b = frame_timings(cfg, order, 240, dur, np.random.default_rng(seed))
    assert a == b  # same seed: same draws
    late = [t for t in a if t.commanded_s > 1e-6]  # away from the clip at t = 0
    if len(late) >= 2:
        assert any(t.trigger_s != t.commanded_s for t in late)
    for cam in order:  # one board's frames: the same skew, but a fresh jitter on every trigger
        mine = [t.trigger_s - t.commanded_s for t in late if t.camera == cam]
        if len(mine) >= 2:
            assert 0 < np.ptp(mine) <= 2 * cfg.trigger_jitter_s + 1e-15


@st.composite
def rigs(draw):
    rows, cols = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    w = draw(st.integers(8, 80)) * 8
    h = draw(st.integers(6, 60)) * 8
    distance = draw(st.sampled_from([1.5, 3.0, 6.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    cfg = RigConfig(preset="grid", grid_rows=rows, grid_cols=cols, resolution=(w, h), object_distance_m=distance)
    return build_rig(cfg, np.random.default_rng(seed)), seed


def _plane_points(rig, rng, n=20, z=None):
    """World points on the plane z (default: the object plane) inside the reference camera's view."""
    ref = rig.cameras[rig.reference]
    w, h = rig.config.resolution
    z = rig.config.object_distance_m if z is None else z
    px = np.c_[rng.uniform(0, w, n), rng.uniform(0, h, n), np.ones(n)]
    rays = px @ np.linalg.inv(ref.K).T @ ref.R  # world directions of those pixels
    s = (z - ref.center_m[2]) / rays[:, 2]
    return ref.center_m + rays * s[:, None]


@FAST
@given(rigs())
def test_reference_homography_is_identity(rig_seed):
    rig, _ = rig_seed
    np.testing.assert_allclose(rig.homography_to_reference(rig.reference), np.eye(3), atol=1e-12)


@FAST
@given(rigs())
def test_homography_maps_object_plane_points_to_the_reference_view(rig_seed):
    rig, seed = rig_seed
    rng = np.random.default_rng(seed)
    ref = rig.cameras[rig.reference]
    X = _plane_points(rig, rng)
    X_off = _plane_points(rig, rng, z=2 * rig.config.object_distance_m)
    for cam in rig.cameras:
        H = rig.homography_to_reference(cam.index)
        assert abs(H[2, 2] - 1.0) < 1e-12
        np.testing.assert_allclose(apply_homography(H, cam.project(X)), ref.project(X), atol=1e-7)
        # another plane: its own homography maps it, the object plane's does not (parallax)
        H2 = rig.homography_to_reference(cam.index, 2 * rig.config.object_distance_m)
        np.testing.assert_allclose(apply_homography(H2, cam.project(X_off)), ref.project(X_off), atol=1e-7)
        if np.linalg.norm(cam.center_m - ref.center_m) > 0:
            parallax = np.abs(apply_homography(H, cam.project(X_off)) - ref.project(X_off)).max()
            assert parallax > 1e-3


@FAST
@given(rigs(), st.floats(-1e-4, 1e-4), st.floats(-1e-4, 1e-4), st.floats(0.8, 1.25), st.floats(-0.3, 0.3))
def test_apply_homography_then_inverse_is_identity(rig_seed, p0, p1, scale, angle):
    rig, seed = rig_seed
    rng = np.random.default_rng(seed)
    w, h = rig.config.resolution
    pts = np.c_[rng.uniform(0, w, 50), rng.uniform(0, h, 50)]
    c, s = np.cos(angle), np.sin(angle)
    general = np.array([[scale * c, -scale * s, rng.uniform(-50, 50)],
                        [scale * s, scale * c, rng.uniform(-50, 50)], [p0, p1, 1.0]])
    for H in [rig.homography_to_reference(k) for k in range(len(rig.cameras))] + [general]:
        there = apply_homography(H, pts)
        np.testing.assert_allclose(apply_homography(np.linalg.inv(H), there), pts, atol=1e-8)
        if not np.allclose(H, np.eye(3)):
            assert np.abs(there - pts).max() > 1e-6  # it did move them
