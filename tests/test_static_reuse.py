"""Static-pixel reuse: the dynamic mask is conservative, and reuse renders the same images in expectation."""

import dataclasses

import numpy as np
import pytest
from conftest import tiny_config

import scenes
from common.errors import ConfigError
from scenes.base import AreaLight, Material, Scene, SceneObject
from scenes.geometry import uv_sphere
from simulator.capture import plan_capture
from simulator.config import RenderConfig, RigConfig
from simulator.ground_truth import pixel_centre_rays
from simulator.render import CaptureRenderer
from simulator.static_mask import reuse_blocker, swept_spheres

BALL_RADIUS_M = 0.12
BALL_Z_M, WALL_Z_M = 2.0, 3.0
LIGHT = AreaLight(center=(0.0, -1.2, 0.6), normal=(0.0, 0.62, 0.78), size_m=(0.3, 0.3), radiance=(40.0,) * 3)


def ball_path_m(t: float, duration_s: float) -> np.ndarray:
    """The ball's centre: across the view, left to right, over the capture."""
    return np.array([-0.5 + t / duration_s, 0.0, BALL_Z_M])


def shadow_scene(duration_s: float) -> Scene:
    """A diffuse ball crossing in front of a wall; the light above throws its shadow low on the wall."""
    mesh = uv_sphere(BALL_RADIUS_M, 8, 16)

    def transform_at(t):
        m = np.eye(4)
        m[:3, 3] = ball_path_m(t, duration_s)
        return m

    ball = SceneObject("ball", 1, mesh.vertices, mesh.faces, Material("diffuse", (0.8, 0.8, 0.8)),
                       transform_at=transform_at, max_speed_m_per_s=1.0 / duration_s)
    v = np.array([[-3, -3, WALL_Z_M], [3, -3, WALL_Z_M], [3, 3, WALL_Z_M], [-3, 3, WALL_Z_M]], float)
    wall = SceneObject("wall", 2, v, np.array([[0, 2, 1], [0, 3, 2]]), Material("diffuse", (0.6, 0.6, 0.6)))
    return Scene("shadow", [ball, wall], [LIGHT], ambient=(0.02,) * 3, distance_m=BALL_Z_M)


def one_camera(resolution=(64, 48), duration_s=0.1, **render):
    rig = RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=resolution, variation=False)
    return tiny_config(rig=rig, duration_s=duration_s, render=RenderConfig(spp=4, gt_spp=8, **render))


def render(scene, cfg, seed=0, ground_truth=False):
    r = CaptureRenderer(scene, plan_capture(cfg), ground_truth=ground_truth)
    out = {}
    stats = r.run(seed, lambda e, img: out.__setitem__(e.key, img), progress=False)
    return r, out, stats


def crossed_by_shadow(cfg, span_s) -> np.ndarray:
    """(H, W): wall pixels (at their centres) that the ball hides some of the light from at some instant of
    the capture's time span, found by brute force: 200 instants × a 5×5 grid of points on the light."""
    o, d = pixel_centre_rays(plan_capture(cfg).rig.cameras[0], cfg.rig.resolution)
    x = o + d * ((WALL_Z_M - o[:, 2]) / d[:, 2])[:, None]
    n = np.asarray(LIGHT.normal) / np.linalg.norm(LIGHT.normal)
    a = np.cross(n, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    s = np.linspace(-0.5, 0.5, 5)
    pts = [np.asarray(LIGHT.center) + i * LIGHT.size_m[0] * a + j * LIGHT.size_m[1] * b for i in s for j in s]
    hit = np.zeros(len(x), bool)
    for t in np.linspace(*span_s, 200):
        c = ball_path_m(t, cfg.duration_s)
        for p in pts:
            seg = p - x
            k = np.clip(((c - x) * seg).sum(1) / (seg * seg).sum(1), 0, 1)
            hit |= ((x + seg * k[:, None] - c) ** 2).sum(1) <= BALL_RADIUS_M**2
    return hit.reshape(cfg.rig.resolution[::-1])


def seen_directly(cfg, span_s) -> np.ndarray:
    """(H, W): pixels whose centre ray passes through the ball at some instant of the capture."""
    o, d = pixel_centre_rays(plan_capture(cfg).rig.cameras[0], cfg.rig.resolution)
    out = np.zeros(len(d), bool)
    for t in np.linspace(*span_s, 200):
        c = ball_path_m(t, cfg.duration_s) - o[0]
        out |= ((c - d * (d @ c)[:, None]) ** 2).sum(1) <= BALL_RADIUS_M**2
    return out.reshape(cfg.rig.resolution[::-1])


def test_moving_shadow_on_static_wall_is_classified_dynamic():
    """Every wall pixel the ball's shadow crosses is time-sliced — including the many the ball itself never
    covers, which only the shadow rays to the light can find."""
    cfg = one_camera()
    scene = shadow_scene(cfg.duration_s)
    r = CaptureRenderer(scene, plan_capture(cfg), ground_truth=False)
    dynamic = r._dynamic_masks(lambda it: it)[0]
    shadow = crossed_by_shadow(cfg, r.span_s)
    direct = seen_directly(cfg, r.span_s)
    assert (shadow & ~direct).sum() > 100, "test scene: the shadow must fall outside the ball's own image"
    assert dynamic[shadow].all(), f"{(shadow & ~dynamic).sum()} shadow pixels were classified static"
    assert dynamic[direct].all()
    assert 0.2 < 1 - dynamic.mean(), "most of the wall never sees the ball or its shadow"


def test_dynamic_pixels_are_told_apart_by_cause():
    """dynamic_causes (issue 28, item 2): the pixels the ball itself can cover are dynamic by visibility; the
    shadow's pixels that the ball never covers are dynamic through lighting only, the light being the one
    source whose light the ball hides there (the ambient's share, 0.02, stays below the tolerance far off)."""
    from simulator.static_mask import dynamic_causes, dynamic_mask

    cfg = one_camera()
    scene = shadow_scene(cfg.duration_s)
    r = CaptureRenderer(scene, plan_capture(cfg), ground_truth=False)
    spheres = swept_spheres(scene, *r.span_s)
    r.backend.set_time(r.span_s[0])
    camera = r.plan.rig.cameras[0]
    tolerance = cfg.render.static_tolerance
    causes = dynamic_causes(r.backend, camera, cfg.rig.resolution, spheres, tolerance)
    dynamic = dynamic_mask(r.backend, camera, cfg.rig.resolution, spheres, tolerance)
    assert np.array_equal(causes["dynamic"], dynamic)
    shadow, direct = crossed_by_shadow(cfg, r.span_s), seen_directly(cfg, r.span_s)
    assert causes["visibility"][direct].all()
    assert not causes["visibility"][shadow & ~_grown(direct, 3)].any()  # the shadow away from the ball's path
    lighting_only = dynamic & ~causes["visibility"]
    assert lighting_only[shadow & ~_grown(direct, 3)].all()
    assert (causes["hideable_sources"][shadow & ~_grown(direct, 3)] >= 1).all()
    assert (causes["hideable_sources"] <= 2).all()  # two sources: the light and the ambient
    assert not (dynamic & ~causes["visibility"] & (causes["hideable_sources"] == 0)).any()


def _grown(mask: np.ndarray, px: int) -> np.ndarray:
    import cv2

    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)).astype(bool)


TILE_PX = 16  #: z-scores per 16×16 tile: 256 independent pixel differences each (near-normal)


def tile_z_scores(a: dict, b: dict, keys) -> np.ndarray:
    """Per frame and tile: the mean pixel difference a − b over its standard error (render noise is
    independent from pixel to pixel)."""
    out = []
    for k in keys:
        d = (a[k] - b[k]).mean(2)
        h, w = d.shape
        tiles = d[: h // TILE_PX * TILE_PX, : w // TILE_PX * TILE_PX].reshape(
            h // TILE_PX, TILE_PX, w // TILE_PX, TILE_PX).swapaxes(1, 2).reshape(-1, TILE_PX**2)
        out.append(tiles.mean(1) / (tiles.std(1, ddof=1) / TILE_PX + 1e-12))
    return np.concatenate(out)


def assert_same_in_expectation(scene, cfg, ground_truth=True):
    _, reused, stats = render(scene, cfg, seed=1, ground_truth=ground_truth)
    _, uniform, _ = render(scene, dataclasses.replace(cfg, render=dataclasses.replace(
        cfg.render, static_reuse=False, static_light_reuse=False)), seed=2, ground_truth=ground_truth)
    assert stats["static_reuse"]["enabled"]
    assert 0 < min(stats["static_reuse"]["static_fraction_per_camera"]) < 1
    z = tile_z_scores(reused, uniform, sorted(reused))
    # |z| < 5 in every tile of every frame: a false alarm has probability < 1e-3 over the ≤ 10³ tiles tested
    assert np.abs(z).max() < 5, f"reused vs uniform render: tile z-scores up to {np.abs(z).max():.1f}"
    return reused, uniform


def test_reuse_matches_uniform_render_on_the_moving_shadow():
    cfg = one_camera()
    assert_same_in_expectation(shadow_scene(cfg.duration_s), cfg)


@pytest.mark.parametrize("name, duration_s", [("fan", 0.05), pytest.param("balloon", 0.05, marks=pytest.mark.slow)])
def test_reuse_matches_uniform_render(name, duration_s):
    cfg = one_camera(resolution=(80, 60), duration_s=duration_s)
    cfg = dataclasses.replace(cfg, scene=name)
    scene = scenes.make_scene(name, cfg.rig.object_distance_m)
    assert_same_in_expectation(scene, cfg)


def test_static_light_reuse_matches_uniform_render_on_the_moving_shadow():
    """Static-light reuse (issue 28, item 2): the shadow's pixels, dynamic through the light only, time-slice
    that light alone and add the ambient rendered once; the same images in expectation, truth included."""
    cfg = one_camera(static_light_reuse=True)
    r, out, _ = render(shadow_scene(cfg.duration_s), cfg)
    causes = r._dynamic_causes(lambda it: it)[0]
    assert (causes["dynamic"] & ~causes["visibility"]).mean() > 0.05, "no lighting-only pixels to test"
    assert_same_in_expectation(shadow_scene(cfg.duration_s), cfg)


@pytest.mark.parametrize("name", ["fan", pytest.param("balloon", marks=pytest.mark.slow)])
def test_static_light_reuse_matches_uniform_render(name):
    cfg = one_camera(resolution=(80, 60), duration_s=0.05, static_light_reuse=True)
    cfg = dataclasses.replace(cfg, scene=name)
    assert_same_in_expectation(scenes.make_scene(name, cfg.rig.object_distance_m), cfg)


def test_the_statistical_test_catches_lights_matched_to_the_wrong_emitters(monkeypatch):
    """With the light's and the ambient's emitter bits swapped, the light's moving shadow is rendered once, at
    the start: the same test fails (it has the power to see a wrong source split)."""
    import simulator.static_mask as static_mask

    right = static_mask._source_bits
    monkeypatch.setattr(static_mask, "_source_bits", lambda backend: right(backend)[::-1])
    cfg = one_camera(static_light_reuse=True)
    with pytest.raises(AssertionError, match="z-scores"):
        assert_same_in_expectation(shadow_scene(cfg.duration_s), cfg, ground_truth=False)


def test_the_statistical_test_catches_a_mask_that_misses_the_shadow():
    """With the tolerance raised so far that every shadow passes as static, the frames where the shadow
    stands elsewhere than at t = 0 fail the same test: it has the power to see a wrong mask."""
    cfg = one_camera(static_tolerance=1e6)
    with pytest.raises(AssertionError, match="z-scores"):
        assert_same_in_expectation(shadow_scene(cfg.duration_s), cfg, ground_truth=False)


def test_static_pixels_carry_the_same_values_in_every_frame():
    cfg = one_camera()
    r, out, _ = render(shadow_scene(cfg.duration_s), cfg)
    dynamic = r._dynamic_masks(lambda it: it)[0]
    frames = [out[k] for k in sorted(out) if k.startswith("cam")]
    assert len(frames) >= 3
    for f in frames[1:]:
        assert np.array_equal(f[~dynamic], frames[0][~dynamic])
        assert not np.array_equal(f[dynamic], frames[0][dynamic])


def test_paths_the_mask_cannot_bound_turn_reuse_off_with_a_note():
    cfg = one_camera(integrator="path")
    _, _, stats = render(shadow_scene(cfg.duration_s), cfg)
    assert not stats["static_reuse"]["enabled"] and "interreflections" in stats["static_reuse"]["note"]
    assert stats["static_reuse"]["static_fraction_per_camera"] is None


def test_unbounded_motion_gives_no_mask_and_a_clear_error():
    """A moving object with no speed bound has no sweep (no mask) and cannot be time-sliced either."""
    cfg = one_camera()
    scene = shadow_scene(cfg.duration_s)
    scene.objects[0].max_speed_m_per_s = float("inf")
    note = reuse_blocker(scene, "direct")
    assert note is not None and "ball" in note and "speed bound" in note
    with pytest.raises(ConfigError, match="ball.*speed bound"):
        CaptureRenderer(scene, plan_capture(cfg))


def test_swept_spheres_hold_the_object_at_every_instant():
    scene = shadow_scene(0.1)
    spheres = swept_spheres(scene, 0.0, 0.1)
    ball = scene.objects[0]
    for t in np.linspace(0, 0.1, 97):
        verts = ball.vertices + ball.transform_at(t)[:3, 3]
        dist = np.linalg.norm(verts[:, None] - spheres.centres_m[None], axis=2) - spheres.radii_m
        assert (dist.min(1) <= 1e-9).all()
    assert len(spheres.radii_m) < 40  # merged: not one sphere per sample


def test_bad_reuse_settings_are_refused():
    with pytest.raises(ConfigError, match="static-tolerance"):
        RenderConfig(static_tolerance=-1.0)
    with pytest.raises(ConfigError, match="static_spp"):
        RenderConfig(static_spp=0)


def test_truth_depth_and_ids_traced_only_where_they_can_change_equal_a_full_trace():
    from simulator.ground_truth import GroundTruthTracer, trace_depth_and_ids

    cfg = one_camera()
    r, _, _ = render(shadow_scene(cfg.duration_s), cfg)
    cam = r.plan.rig.cameras[0]
    tracer = GroundTruthTracer(r.backend, cam, cfg.rig.resolution, r.masks[0])
    for t in (0.0, 0.03, 0.06, 0.09):
        z, ids = tracer(t)
        z_full, ids_full = trace_depth_and_ids(r.backend, cam, cfg.rig.resolution, t)
        assert np.array_equal(z, z_full) and np.array_equal(ids, ids_full)
        assert (ids == 1).any()  # the ball is in view
