"""Rig geometry and trigger/row timing (CVPR04 §3.1–§4), no rendering."""

import numpy as np
import pytest

from common.errors import ConfigError
from simulator.config import EXPOSURE_STEP_S, NATIVE_ROW_TIME_S, RigConfig, TimingConfig
from simulator.rig import build_rig
from simulator.timing import (
    FIRING_ORDERS,
    firing_order,
    frame_timings,
    high_speed_rate_hz,
    rendered_row_time_s,
    row_interval_s,
)

DIAGONAL_PITCH_M = 0.033 * np.sqrt(2)  # 46.7 mm: "only 47mm" (CVPR04 §3.3)


def rig(**kw):
    return build_rig(RigConfig(**kw), np.random.default_rng(1))


def test_stanford_52_layout():
    r = rig()
    assert len(r.cameras) == 52
    pos = r.positions_m
    sep = np.linalg.norm(pos[:, None] - pos[None], axis=-1).max()
    assert sep == pytest.approx(0.251, abs=0.0005)  # "251mm" maximum separation
    holes = {c.hole for c in r.cameras}
    for corner in [(0, 0), (0, 1), (1, 0), (7, 7), (7, 6), (6, 7), (0, 7), (7, 0)]:
        assert corner not in holes
    ref = r.cameras[r.reference].center_m
    assert np.linalg.norm(ref[:2]) == pytest.approx(0.033 / np.sqrt(2))  # a central camera


def test_intrinsics_from_physical_units():
    r = rig(variation=False)
    K = r.cameras[0].K
    assert K[0, 0] == pytest.approx(0.006 / 6.2e-6)  # ≈ 967.7 px
    assert K[0, 2] == 320 and K[1, 2] == 240
    small = rig(variation=False, resolution=(160, 120))
    assert small.cameras[0].K[0, 0] == pytest.approx(K[0, 0] / 4)  # same field of view


def test_sub_grid_and_count():
    assert len(rig(preset="grid", grid_rows=3, grid_cols=4).cameras) == 12
    assert len(rig(cameras=9).cameras) == 9
    with pytest.raises(ConfigError, match="unknown rig preset"):
        RigConfig(preset="nope")


def test_homographies_pure_translation_without_variation():
    r = rig(variation=False)
    for i in (0, 17, 51):
        H = r.homography_to_reference(i)
        assert np.allclose(H[:2, :2], np.eye(2), atol=1e-12) and np.allclose(H[2, :2], 0, atol=1e-15)
        # translation = f·Δx / D (plane-induced disparity)
        dx = r.cameras[i].center_m - r.cameras[r.reference].center_m
        assert H[0, 2] == pytest.approx(r.cameras[i].K[0, 0] * dx[0] / 3.0)


def test_homographies_not_translations_with_variation():
    r = rig()
    H = r.homography_to_reference(0)
    assert np.abs(H[:2, :2] - np.eye(2)).max() > 1e-4 or np.abs(H[2, :2]).max() > 1e-7


def test_on_plane_point_maps_by_true_homography():
    r = rig()
    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(-0.5, 0.5, (20, 2)), np.full(20, 3.0)]
    ref = r.cameras[r.reference].project(pts)
    for i in (0, 9, 40):
        p = r.cameras[i].project(pts)
        q = np.c_[p, np.ones(20)] @ r.homography_to_reference(i).T
        assert np.allclose(q[:, :2] / q[:, 2:], ref, atol=1e-9)


def test_variation_is_seeded():
    a = build_rig(RigConfig(), np.random.default_rng(5))
    b = build_rig(RigConfig(), np.random.default_rng(5))
    c = build_rig(RigConfig(), np.random.default_rng(6))
    assert np.array_equal(a.cameras[3].R, b.cameras[3].R)
    assert not np.array_equal(a.cameras[3].R, c.cameras[3].R)


@pytest.mark.parametrize("preset,kw", [("stanford-52", {}), ("grid", {"grid_rows": 5, "grid_cols": 7}),
                                       ("grid", {"grid_rows": 12, "grid_cols": 12})])
def test_adjacent_order_steps_at_most_one_diagonal(preset, kw):
    r = rig(preset=preset, **kw)
    order = firing_order("adjacent", [c.hole for c in r.cameras], r.positions_m)
    assert sorted(order) == list(range(len(r.cameras)))
    steps = np.linalg.norm(np.diff(r.positions_m[order], axis=0), axis=1)
    assert steps.max() <= DIAGONAL_PITCH_M + 1e-9


def test_distant_order_is_farther_than_adjacent():
    r = rig()
    holes = [c.hole for c in r.cameras]

    def mean_step(name):
        order = firing_order(name, holes, r.positions_m)
        assert sorted(order) == list(range(52))
        return np.linalg.norm(np.diff(r.positions_m[order], axis=0), axis=1).mean()

    assert mean_step("distant") > 3 * mean_step("adjacent")


def test_high_speed_rate():
    assert high_speed_rate_hz(52, 30.0) == 1560.0


@pytest.mark.parametrize("order", list(FIRING_ORDERS))
def test_row_timing_exact(order):
    r = rig()
    cfg = TimingConfig(order=order, board_skew_max_s=0.0, trigger_jitter_s=0.0)
    fo = firing_order(order, [c.hole for c in r.cameras], r.positions_m)
    frames = frame_timings(cfg, fo, 480, 2 / 30, np.random.default_rng(0))
    assert len(frames) == 52 * 2
    h = 1560.0
    for ft in frames:
        assert fo[ft.slot] == ft.camera
        assert ft.trigger_s == pytest.approx(ft.slot / h + ft.frame / 30.0, abs=1e-15)
        assert ft.row_time_s == NATIVE_ROW_TIME_S == 51.25e-6
        for row in (0, 1, 479):
            start, end = row_interval_s(ft, row)
            assert start == pytest.approx(ft.trigger_s + row * 51.25e-6, abs=1e-15)
            assert end - start == pytest.approx(3 * EXPOSURE_STEP_S)
    # 1/h ≈ 12.5 row times at 1560 fps; 650 row periods per frame
    assert (1 / h) / NATIVE_ROW_TIME_S == pytest.approx(12.51, abs=0.01)
    assert 650 * NATIVE_ROW_TIME_S == pytest.approx(1 / 30, rel=0.001)


def test_trigger_error_bounded_and_phase_offsets():
    r = rig(preset="grid", grid_rows=2, grid_cols=2)
    fo = firing_order("row-major", [c.hole for c in r.cameras], r.positions_m)
    offsets = (0.0, -1e-3, 2e-4, 0.0)
    cfg = TimingConfig(phase_offsets_s=offsets)
    frames = frame_timings(cfg, fo, 480, 1 / 30, np.random.default_rng(0))
    h = 4 * 30.0
    for ft in frames:
        nominal = 1e-3 + ft.slot / h + offsets[ft.camera]  # everything shifted so no trigger precedes 0
        assert abs(ft.trigger_s - nominal) <= 100e-9  # half the 200 ns bound between two boards


BOUND_S = 200e-9  # "accurate to within 200ns across the entire array" (CVPR04 §3.1)


def _deviations(seed, order="adjacent", frames=10):
    """A 52-camera capture's planned timings: (plan, {camera: [(frame, trigger − commanded, FrameTiming)]})."""
    from simulator.capture import plan_capture
    from simulator.config import CaptureConfig

    plan = plan_capture(CaptureConfig(seed=seed, duration_s=frames / 30, timing=TimingConfig(order=order)))
    by_cam = {}
    for ft in plan.frames:
        by_cam.setdefault(ft.camera, []).append((ft.frame, ft.trigger_s - ft.commanded_s, ft))
    return plan, by_cam


def test_default_trigger_error_model():
    cfg = TimingConfig()
    assert cfg.board_skew_max_s == BOUND_S
    assert cfg.trigger_jitter_s == 2e-9  # frequency-locked boards: clock-edge jitter only (our assumption)
    assert cfg.board_skew_half_width_s == pytest.approx(98e-9)  # 2 · (98 + 2) ns = 200 ns


@pytest.mark.parametrize("seed", range(6))
def test_board_skew_bound_holds_between_every_pair_of_boards(seed):
    """Every pair of boards, every frame (and across frames): their trigger errors differ by ≤ 200 ns."""
    plan, by_cam = _deviations(seed)
    assert len(by_cam) == 52
    dev = np.array([[d for _, d, _ in sorted(v, key=lambda x: x[0])] for _, v in sorted(by_cam.items())])
    assert dev.shape == (52, 10)  # 52 boards × 10 frames in 10/30 s
    pairwise = np.abs(dev[:, None, :] - dev[None, :, :]).max()  # same frame, every pair of boards
    assert pairwise <= BOUND_S + 1e-15
    assert np.ptp(dev) <= BOUND_S + 1e-15  # any two triggers of any two boards, any frames
    assert np.ptp(dev) > 0.8 * BOUND_S  # 52 boards use most of the bound: the skew is real, not negligible


@pytest.mark.parametrize("seed", range(3))
def test_board_skew_is_fixed_over_frames(seed):
    """A board's error is its fixed skew (recorded in the plan) plus jitter: it moves by ≤ 2·jitter between frames,
    while the boards differ from one another by up to the skew bound."""
    plan, by_cam = _deviations(seed)
    jitter = plan.cfg.timing.trigger_jitter_s
    assert len(plan.board_skews_s) == 52
    spreads = []
    for cam, entries in by_cam.items():
        unclipped = [(d, ft) for _, d, ft in entries if ft.trigger_s > 0.0]
        assert len(unclipped) >= len(entries) - 1  # only the capture's first trigger may be clipped at t = 0
        for d, ft in unclipped:
            assert ft.board_skew_s == plan.board_skews_s[cam]
            assert abs(d - ft.board_skew_s) <= jitter + 1e-15
        spreads.append(np.ptp([d for d, _ in unclipped]))
        assert abs(plan.board_skews_s[cam]) <= plan.cfg.timing.board_skew_half_width_s
    assert max(spreads) <= 2 * jitter + 1e-15
    assert np.ptp(plan.board_skews_s) > 20 * max(spreads)


def test_trigger_jitter_and_board_skew_statistics():
    """Seeded: the per-trigger jitter is uniform in ±2 ns (σ = 2/√3 ns), the board skews uniform in ±98 ns."""
    from scipy import stats

    jitter, skews = [], []
    for seed in range(10):
        plan, by_cam = _deviations(seed, frames=29)
        skews += plan.board_skews_s
        jitter += [d - ft.board_skew_s for entries in by_cam.values() for _, d, ft in entries if ft.trigger_s > 0]
    jitter, skews = np.array(jitter), np.array(skews)
    j, a = TimingConfig().trigger_jitter_s, TimingConfig().board_skew_half_width_s
    assert len(jitter) > 15000 and len(skews) == 520
    assert np.abs(jitter).max() <= j + 1e-15 and np.abs(jitter).max() > 0.99 * j
    assert abs(jitter.mean()) < 4 * j / np.sqrt(3 * len(jitter))  # unbiased
    assert jitter.std() == pytest.approx(j / np.sqrt(3), rel=0.03)
    assert stats.kstest(jitter, "uniform", args=(-j, 2 * j)).pvalue > 1e-3
    assert np.abs(skews).max() <= a and skews.std() == pytest.approx(a / np.sqrt(3), rel=0.1)
    assert stats.kstest(skews, "uniform", args=(-a, 2 * a)).pvalue > 1e-3


def test_board_skews_are_seeded_and_belong_to_the_boards():
    """Same config + seed ⇒ the same draws; another seed ⇒ other skews; the firing order does not change which
    board has which skew (they are drawn per camera index, before any trigger)."""
    a, _ = _deviations(3)
    b, _ = _deviations(3)
    assert a.board_skews_s == b.board_skews_s and a.frames == b.frames
    assert _deviations(4)[0].board_skews_s != a.board_skews_s
    assert _deviations(3, order="distant")[0].board_skews_s == a.board_skews_s


def test_trigger_error_config_is_checked_and_old_manifests_replay():
    with pytest.raises(ConfigError, match="jitter"):
        TimingConfig(board_skew_max_s=200e-9, trigger_jitter_s=150e-9)
    with pytest.raises(ConfigError, match="non-negative"):
        TimingConfig(board_skew_max_s=-1e-9, trigger_jitter_s=0.0)
    from simulator.config import CaptureConfig, capture_config_from_dict, to_dict

    cfg = CaptureConfig(duration_s=2 / 30)
    assert capture_config_from_dict(to_dict(cfg)) == cfg
    # a version-2 manifest: ±200 ns independent jitter, no board skew field
    old = to_dict(cfg)
    del old["timing"]["board_skew_max_s"]
    old["timing"]["trigger_jitter_s"] = 200e-9
    legacy = capture_config_from_dict(old).timing
    assert (legacy.board_skew_max_s, legacy.trigger_jitter_s, legacy.board_skew_half_width_s) == (400e-9, 200e-9, 0)
    r = rig(preset="grid", grid_rows=2, grid_cols=2)
    fo = firing_order("row-major", [c.hole for c in r.cameras], r.positions_m)
    frames = frame_timings(legacy, fo, 480, 2 / 30, np.random.default_rng(5))
    rng = np.random.default_rng(5)  # the version-2 draws: one uniform per trigger, nothing per board
    for cam in fo:  # in firing order, every frame the loop plans (the last lies past the duration)
        for f in range(int(np.ceil(2 / 30 * 30)) + 1):
            jit = rng.uniform(-200e-9, 200e-9)
            mine = [t for t in frames if (t.camera, t.frame) == (cam, f)]
            if mine:
                assert mine[0].board_skew_s == 0.0
                assert mine[0].trigger_s == max(0.0, mine[0].commanded_s + jit)


def test_rendered_row_time_and_global_shutter():
    assert rendered_row_time_s(TimingConfig(), 120) == pytest.approx(4 * 51.25e-6)
    assert rendered_row_time_s(TimingConfig(shutter="global"), 480) == 0.0


@pytest.mark.parametrize("exposure,match", [(0.0, "multiple of 205"), (3e-4, "multiple of 205"),
                                            (-205e-6, "multiple of 205"), (205e-6 * 163, "longer than the frame")])
def test_bad_exposure(exposure, match):
    with pytest.raises(ConfigError, match=match):
        TimingConfig(exposure_s=exposure)


def test_overlapped_exposure_allowed():
    assert TimingConfig(exposure_s=4 * 3 * EXPOSURE_STEP_S).exposure_steps == 12


def test_default_variation_gives_the_papers_residual_retiming_error():
    """CVPR04 §4: after retiming, "the maximum error is typically under two row times" in the centre third.
    The default per-camera variation (an assumption, not from the papers) must reproduce that: the pure
    geometry of the rig at 640×480 (one image row = one row time), over ten rig seeds."""
    from pipeline.highspeed.volume import vertical_shift_rows
    from pipeline.regions import central_grid
    from simulator.capture import plan_capture
    from simulator.config import CaptureConfig

    worst = []
    for seed in range(10):
        rig = plan_capture(CaptureConfig(seed=seed)).rig
        to_ref = rig.cameras[rig.reference].plane_matrix(rig.config.object_distance_m)
        pts, centre = central_grid(rig.config.resolution), np.array([[320.0, 240.0]])
        errors = []
        for cam in rig.cameras:
            H = to_ref @ np.linalg.inv(cam.plane_matrix(rig.config.object_distance_m))
            errors.append(np.abs(vertical_shift_rows(H, pts) - vertical_shift_rows(H, centre)[0]))
        worst.append(np.concatenate(errors).max())
    assert max(worst) < 2.0 and np.median(worst) > 0.5  # small, but not no variation at all


def test_constants_agree_across_layers():
    """sensors/ may not import simulator/ (the layer contract), so the register table, the sensor preset
    and the PTC keep their own copies of three datasheet constants: they must agree with simulator.constants."""
    from sensors.presets import sensor_preset
    from sensors.ptc import MAX_SIZE
    from sensors.registers import EXPOSURE_STEP_S as REGISTER_STEP_S
    from simulator import constants

    assert REGISTER_STEP_S == constants.EXPOSURE_STEP_S
    assert sensor_preset("ov8610").pixel_pitch_m == constants.PIXEL_PITCH_M
    assert MAX_SIZE == constants.NATIVE_RESOLUTION  # camarray sensor ptc measures at most the whole sensor
