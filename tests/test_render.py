"""Rendering: the pixel-list sensor, time slicing, motion blur, ground truth (Mitsuba, small)."""

import math

import numpy as np
import pytest
from conftest import tiny_config

from scenes.base import Material, Scene, SceneObject
from simulator.capture import plan_capture
from simulator.config import RenderConfig, RigConfig, TimingConfig
from simulator.render import CaptureRenderer


def render_all(scene, cfg, ground_truth=False, seed=0):
    plan = plan_capture(cfg)
    r = CaptureRenderer(scene, plan, ground_truth=ground_truth)
    out = {}
    r.run(seed, lambda e, img: out.__setitem__(e.key, img), progress=False)
    return plan, r, out


def plate(name, oid, x0, x1, y0, y1, z, rgb, transform_at=None, speed=0.0):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    f = np.array([[0, 2, 1], [0, 3, 2]])  # normal toward -z (the cameras)
    return SceneObject(name, oid, v, f, Material("diffuse", rgb), transform_at=transform_at,
                       max_speed_m_per_s=speed)


def ambient_scene(objects):
    """Objects under a uniform unit environment, in front of a black wall at z = 6 m."""
    wall = plate("wall", 99, -20.0, 20.0, -20.0, 20.0, 6.0, (0.0, 0.0, 0.0))
    return Scene("test", [*objects, wall], [], ambient=(1.0, 1.0, 1.0), distance_m=RigConfig().object_distance_m)


def test_pixel_list_sensor_matches_mitsuba_perspective():
    """Our pinhole rays reproduce Mitsuba's perspective camera (same image, statistically)."""
    import scenes
    from simulator.flat_sensor import mi

    cfg = tiny_config(rig=RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(40, 30),
                                    variation=False), render=RenderConfig(spp=64))
    scene = scenes.make_scene("fan", cfg.rig.object_distance_m, rev_per_s=0.0)
    plan, r, out = render_all(scene, cfg)
    ours = out[next(iter(out))]
    cam = plan.rig.cameras[0]
    fov = math.degrees(2 * math.atan(20 / cam.K[0, 0]))
    sensor = mi.load_dict({"type": "perspective", "fov": fov, "fov_axis": "x",
                           "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[0, 0, 1],
                                                                      up=[0, -1, 0]),
                           "film": {"type": "hdrfilm", "width": 40, "height": 30, "rfilter": {"type": "box"}}})
    theirs = np.asarray(mi.render(r.backend.mi_scene, sensor=sensor, spp=256, seed=7))
    diff = ours - theirs
    assert abs(diff.mean()) < 0.01  # no bias
    assert np.median(np.abs(diff)) < 0.05  # same picture, pixel for pixel (noise only)
    assert np.corrcoef(ours.ravel(), theirs.ravel())[0, 1] > 0.95



@pytest.mark.parametrize("integrator", ["direct", "path"])
def test_the_filmless_call_is_bit_identical_to_mi_render(integrator):
    """The pixel-list renderer takes render_sample's steps itself (no film): every lane's value is the one
    mi.render gives on a one-pixel-per-lane film, for both integrators, at 1 and 4 spp."""
    import scenes
    from simulator.flat_sensor import JIT, PixelListRenderer, make_pixel_list_sensor, mi
    from simulator.mitsuba_scene import MitsubaScene
    from simulator.render import camera_tables

    if not JIT:
        pytest.skip("the scalar fallback renders through mi.render itself")
    cfg = tiny_config(rig=RigConfig(preset="grid", grid_rows=1, grid_cols=2, resolution=(40, 30)))
    plan = plan_capture(cfg)
    scene = scenes.make_scene("fan", cfg.rig.object_distance_m)
    backend = MitsubaScene(scene, integrator=integrator)
    backend.set_time(0.004)
    centers, q = camera_tables(plan.rig.cameras)
    size = 1024
    renderer = PixelListRenderer(backend.mi_scene, centers, q, size)
    rng = np.random.default_rng(5)
    n = 1000  # padded to the size by null-camera entries
    cam = rng.integers(0, 2, n).astype(np.uint32)
    col, row = rng.integers(0, 40, n).astype(np.float32), rng.integers(0, 30, n).astype(np.float32)
    for spp in (1, 4):
        ours = renderer.render(cam, col, row, spp, [99])
        sensor = make_pixel_list_sensor(size, spp)
        sensor.set_cameras(renderer.centers, renderer.q)
        pad = size - n
        sensor.set_pixels(np.concatenate([cam, np.full(pad, renderer.null_camera, np.uint32)]),
                          np.concatenate([col, np.zeros(pad, np.float32)]),
                          np.concatenate([row, np.zeros(pad, np.float32)]))
        film = np.asarray(mi.render(backend.mi_scene, sensor=sensor, spp=1, seed=mi.UInt32(99)))
        lanes = film.reshape(size, spp, 3)[:n]
        theirs = lanes[:, 0] if spp == 1 else lanes.sum(axis=1, dtype=np.float32) / np.float32(spp)
        assert ours.mean() > 0.01, "a black render would compare equal"
        assert np.array_equal(ours, theirs), (integrator, spp, np.abs(ours - theirs).max())
def test_the_light_sources_of_a_render_add_up_to_the_whole():
    """sample_sources (static-light reuse, issue 28 item 2): each estimator term belongs to one source and the
    sampler draws the same numbers whatever the mask, so renders of a partition of the sources, at one seed,
    sum to the render of them all (rounding apart), and the mask of every source gives that render exactly."""
    import scenes
    from simulator.flat_sensor import JIT, PixelListRenderer
    from simulator.light_sources import ALL_SOURCES, SEEN_BIT
    from simulator.mitsuba_scene import MitsubaScene
    from simulator.render import camera_tables

    if not JIT:
        pytest.skip("light-source masks need a JIT variant")
    cfg = tiny_config(rig=RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(40, 30)))
    backend = MitsubaScene(scenes.make_scene("fan", cfg.rig.object_distance_m))
    backend.set_time(0.004)
    renderer = PixelListRenderer(backend.mi_scene, *camera_tables(plan_capture(cfg).rig.cameras), 1024)
    v, u = np.mgrid[0:30, 0:40]
    cam, col, row = np.zeros(1200, np.uint32), u.ravel().astype(np.float32), v.ravel().astype(np.float32)
    seeds = [7, 8]
    whole = renderer.render(cam, col, row, 4, seeds)
    n_emitters = len(backend.mi_scene.emitters())
    assert n_emitters >= 3
    rng = np.random.default_rng(0)
    part = rng.integers(0, 1 << n_emitters, 1200).astype(np.uint32) | np.where(rng.random(1200) < 0.5, SEEN_BIT, 0)
    part = part.astype(np.uint32)
    a = renderer.render(cam, col, row, 4, seeds, part)
    b = renderer.render(cam, col, row, 4, seeds, np.uint32(ALL_SOURCES) & ~part)
    assert np.array_equal(renderer.render(cam, col, row, 4, seeds, np.full(1200, ALL_SOURCES, np.uint32)), whole)
    assert a.mean() > 0.01 and b.mean() > 0.01, "a black part would add up trivially"
    np.testing.assert_allclose(a + b, whole, rtol=1e-5, atol=1e-6)
    one_light = renderer.render(cam, col, row, 4, seeds, np.full(1200, 1, np.uint32))
    assert not np.allclose(one_light, whole, rtol=0.05), "a mask that renders every source anyway"


def test_row_time_zero_equals_global_shutter():
    import scenes

    scene = scenes.make_scene("fan", RigConfig().object_distance_m)
    a = render_all(scene, tiny_config(timing=TimingConfig(row_time_s=0.0)))[2]
    b = render_all(scene, tiny_config(timing=TimingConfig(shutter="global")))[2]
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k])


def test_rolling_shutter_rows_see_different_times():
    """With a rolling shutter, a moving edge is sheared across rows; with a global one it is not."""
    speed = 20.0  # m/s to the right

    def move(t):
        T = np.eye(4)
        T[0, 3] = speed * t
        return T
    scene = ambient_scene([plate("plate", 1, -2.0, 0.0, -1.5, 1.5, 3.0, (0.8, 0.8, 0.8), move, speed)])
    rig = RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(64, 48), variation=False)
    edges = {}
    for shutter in ("rolling", "global"):
        cfg = tiny_config(rig=rig, timing=TimingConfig(shutter=shutter, board_skew_max_s=0.0, trigger_jitter_s=0.0),
                          render=RenderConfig(spp=8), duration_s=1e-4)
        img = next(iter(render_all(scene, cfg)[2].values()))[..., 0]
        edges[shutter] = (img > 0.4).sum(axis=1)  # edge column per row
    rs, gs = edges["rolling"], edges["global"]
    assert np.ptp(gs) <= 1
    # row r is exposed r·row_time later, so the edge is f·v·Δt/z pixels further right
    f_px = 0.006 / (6.2e-6 * 640 / 64)
    row_time = 51.25e-6 * 480 / 48
    expected = f_px * speed * (47 * row_time) / 3.0  # ≈ 15.5 px
    assert rs[-1] - rs[0] == pytest.approx(expected, abs=1.5)
    assert np.all(np.diff(rs) >= 0)


def test_motion_blur_of_moving_edge_matches_analytic_integral():
    speed = 30.0  # m/s: at 320 px width (f ≈ 484 px) the edge moves ≈ 12 px during the 2.46 ms exposure

    def move(t):
        T = np.eye(4)
        T[0, 3] = speed * t
        return T
    albedo = 0.8
    scene = ambient_scene([plate("plate", 1, -2.0, 0.0, -1.5, 1.5, 3.0, (albedo,) * 3, move, speed)])
    rig = RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(320, 4), variation=False)
    exposure = 12 * 205e-6
    cfg = tiny_config(rig=rig, timing=TimingConfig(shutter="global", exposure_s=exposure, board_skew_max_s=0.0,
                                                    trigger_jitter_s=0.0),
                      render=RenderConfig(spp=256, max_motion_px=0.05), duration_s=1e-4)
    plan, r, out = render_all(scene, cfg)
    img = next(iter(out.values()))[..., 0].mean(axis=0)
    cam = plan.rig.cameras[0]
    f, cx = cam.K[0, 0], cam.K[0, 2]
    t0 = plan.frames[0].trigger_s
    ts = t0 + (np.arange(4000) + 0.5) / 4000 * exposure
    u_edge = cx + f * (speed * ts) / 3.0
    u = np.arange(320)[:, None]
    coverage = np.clip(u_edge[None] - u, 0.0, 1.0).mean(axis=1)  # exact box-pixel coverage, time-averaged
    expected = albedo * coverage
    blur = slice(int(u_edge.min()) - 3, int(u_edge.max()) + 4)
    assert (u_edge.max() - u_edge.min()) > 5  # a real blur, several pixels long
    np.testing.assert_allclose(img[blur], expected[blur], atol=0.03)


def test_ground_truth_depth_and_ids_are_exact():
    from simulator.ground_truth import trace_depth_and_ids

    scene = ambient_scene([plate("near", 1, -0.3, 0.0, -0.3, 0.3, 2.0, (0.5,) * 3),
                           plate("far", 2, -5.0, 5.0, -5.0, 5.0, 3.0, (0.5,) * 3)])
    cfg = tiny_config(rig=RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(40, 30)))
    plan = plan_capture(cfg)
    r = CaptureRenderer(scene, plan)
    cam = plan.rig.cameras[0]
    z, ids = trace_depth_and_ids(r.backend, cam, (40, 30), 0.0)
    near = ids == 1
    assert near.any() and (ids == 2).any() and set(np.unique(ids)) <= {1, 2, 99}
    np.testing.assert_allclose(z[near], 2.0 - cam.center_m[2], rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(z[ids == 2], 3.0, rtol=2e-3, atol=1e-2)
    # the near plate covers exactly the pixels whose centre ray lands on it
    from simulator.ground_truth import pixel_centre_rays
    o, d = pixel_centre_rays(cam, (40, 30))
    hit = o + d * ((2.0 - o[:, 2]) / d[:, 2])[:, None]
    inside = ((hit[:, 0] > -0.3) & (hit[:, 0] < 0.0) & (abs(hit[:, 1]) < 0.3)).reshape(30, 40)
    assert np.array_equal(inside, near)


def test_fan_rotates_in_ground_truth():
    """The blade mask in ground truth turns by 2π·rev·Δt between two instants."""
    import scenes
    from scenes.fan import FanConfig, blade_angle_rad
    from simulator.ground_truth import trace_depth_and_ids

    cfg = tiny_config(rig=RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=(200, 150),
                                    variation=False))
    plan = plan_capture(cfg)
    r = CaptureRenderer(scenes.make_scene("fan", cfg.rig.object_distance_m), plan)
    cam = plan.rig.cameras[0]
    masks = [trace_depth_and_ids(r.backend, cam, (200, 150), t)[1] == 1 for t in (0.0, 0.004)]
    yy, xx = np.nonzero(masks[0])
    # rotate the t=0 mask by the motion law about the fan centre (image centre) and compare
    fan = FanConfig(distance_m=cfg.rig.object_distance_m)
    dtheta = blade_angle_rad(fan, 0.004) - blade_angle_rad(fan, 0.0)
    cx, cy = 100 - 0.5, 75 - 0.5
    c, s = math.cos(dtheta), math.sin(dtheta)
    xr = cx + c * (xx - cx) - s * (yy - cy)
    yr = cy + s * (xx - cx) + c * (yy - cy)
    rot = np.zeros_like(masks[0])
    rot[np.clip(np.round(yr).astype(int), 0, 149), np.clip(np.round(xr).astype(int), 0, 199)] = True
    inter = (rot & masks[1]).sum()
    union = (rot | masks[1]).sum()
    assert inter / union > 0.8
    unrotated = (masks[0] & masks[1]).sum() / (masks[0] | masks[1]).sum()
    assert unrotated < inter / union - 0.1


@pytest.mark.parametrize("offset", ["drawn", "largest float32 below 1"])
def test_every_scheduled_sample_lies_inside_its_rows_exposure(monkeypatch, offset):
    """Regression: float32 rounding once scheduled a sample one instant past its row's exposure, which was
    never rendered (uninitialised memory in one pixel of one ground-truth frame). Every pixel gets exactly its
    T samples, each at a distinct instant inside its row's exposure, none outside [j0, j1]."""
    import simulator.timeslice as timeslice
    from simulator.timeslice import Exposure, TimeLattice, _expand, _Plan

    if offset != "drawn":
        class Extreme:
            def random(self, shape, dtype):
                return np.full(shape, np.nextafter(np.float32(1), np.float32(0)), dtype)

        monkeypatch.setattr(timeslice.np.random, "default_rng", lambda *a: Extreme())
    lattice = TimeLattice(205e-6 / 8, 1)
    e = Exposure("gt", 0, 0.0346153846, 0.0, 1 / 1560, 64, 48, 16, 10**9 + 54)
    plan = _Plan(e, lattice, seed=0)
    plan.activate()
    counts = np.zeros(64 * 48, int)
    for j in range(plan.j0 - 3, plan.j1 + 4):
        idx = _expand(*plan.runs(j))
        assert len(np.unique(idx)) == len(idx)  # at most once per instant
        assert len(idx) == 0 or plan.j0 <= j <= plan.j1
        rows = plan.row[idx].astype(int)
        assert np.all(j >= plan.first[rows]) and np.all(j <= plan.last[rows])
        counts[idx] += 1
    assert np.all(counts == plan.t[plan.row.astype(int)])  # every pixel gets its T samples


def test_small_files_zip_every_exr_and_change_no_pixel(tmp_path):
    """Renders write uncompressed EXR unless asked for small files (issue 28: ZIP costs ~3× the write time);
    RenderConfig.small_files ZIPs every file, truth included, with the same pixels."""
    import OpenEXR

    from simulator.capture import render_capture
    from simulator.exr import read_exr

    written = {}
    for small in (False, True):
        out = tmp_path / ("small" if small else "plain")
        render_capture(tiny_config(scene="fan", render=RenderConfig(spp=2, gt_spp=2, small_files=small)), str(out),
                       progress=False)
        written[small] = {p.relative_to(out): p for p in out.rglob("*.exr")}
    assert set(written[False]) == set(written[True]) and any("ground_truth" in str(p) for p in written[False])
    for rel, plain in written[False].items():
        small = written[True][rel]
        with OpenEXR.File(str(plain)) as a, OpenEXR.File(str(small)) as b:
            assert a.header()["compression"] == OpenEXR.NO_COMPRESSION, rel
            assert b.header()["compression"] == OpenEXR.ZIP_COMPRESSION, rel
        (ra, ea, _), (rb, eb, _) = read_exr(str(plain)), read_exr(str(small))
        assert np.array_equal(ra, rb) and all(np.array_equal(ea[k], eb[k]) for k in ea), rel
    truth = [rel for rel in written[False] if str(rel).startswith("ground_truth")]
    assert sum(written[True][r].stat().st_size for r in truth) < 0.9 * sum(written[False][r].stat().st_size
                                                                          for r in truth)
