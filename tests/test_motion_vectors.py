"""Ground-truth motion vectors (simulator.ground_truth.motion_vectors): each pixel's surface point carried to
another instant by its object's motion and projected, checked against the ball's motion worked out by hand."""

import json

import numpy as np
import pytest
from conftest import tiny_config

from scenes import make_scene, scene_config
from scenes.ball import ball_centre_m
from scenes.geometry import rotation_about_axis
from simulator.capture import render_capture
from simulator.config import RenderConfig, RigConfig, TimingConfig
from simulator.exr import read_exr
from simulator.ground_truth import motion_vectors, pixel_centre_rays
from simulator.rig import Camera, Rig

D = 3.0


def _view(camera, size):
    """Depth and ids of the ball scene at t = 0, traced analytically: the ball a sphere, the wall a plane."""
    w, h = size
    cfg = scene_config("ball", D)
    o, d = pixel_centre_rays(camera, size)
    c, r = ball_centre_m(cfg, 0.0), cfg.radius_m
    b = d @ (o[0] - c)
    disc = b * b - (np.sum((o[0] - c) ** 2) - r * r)
    t_ball = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    t_wall = (cfg.backdrop_distance_m - o[0, 2]) / d[:, 2]
    t_hit = np.minimum(t_ball, t_wall)
    depth = (t_hit * d[:, 2]).reshape(h, w)
    ids = np.where(t_ball < t_wall, 1, 2).reshape(h, w).astype(np.uint32)
    return depth, ids


def test_the_ball_moves_and_the_wall_stays():
    size = (64, 48)
    camera = Camera(0, (0, 0), np.zeros(3), np.eye(3), np.array([[400.0, 0, 32], [0, 400.0, 24], [0, 0, 1]]))
    scene = make_scene("ball", D)
    cfg = scene_config("ball", D)
    depth, ids = _view(camera, size)
    flow = motion_vectors(scene, camera, depth, ids, 0.0, 0.01)
    assert np.all(flow[ids == 2] == 0)  # the wall is static
    # the pixel through the ball's centre sees its front point, carried by the flight and the spin
    v, u = 24, 32
    ray = np.array([u + 0.5 - 32, v + 0.5 - 24, 400.0])
    p = ray * depth[v, u] / ray[2]  # the surface point that pixel sees
    c0, c1 = ball_centre_m(cfg, 0.0), ball_centre_m(cfg, 0.01)
    spin = rotation_about_axis((0.0, 1.0, 0.0), 2 * np.pi * cfg.spin_rev_per_s * 0.01)
    q = c1 + spin @ (p - c0)
    expected = 400.0 * q[:2] / q[2] + [32, 24] - [u + 0.5, v + 0.5]
    assert flow[v, u] == pytest.approx(expected, abs=1e-3)
    flight = 400 * cfg.speed_m_s * 0.01 / depth[v, u]
    assert abs(flow[v, u, 0] - flight) > 0.5  # the spin counts too (it carries the front point against the flight)
    back = motion_vectors(scene, camera, depth, ids, 0.0, -0.01)
    assert back[v, u, 0] < 0  # and earlier it was to the left


def test_pixels_that_hit_nothing_have_no_motion():
    camera = Camera(0, (0, 0), np.zeros(3), np.eye(3), np.array([[10.0, 0, 4], [0, 10.0, 3], [0, 0, 1]]))
    depth = np.full((6, 8), np.inf, np.float32)
    flow = motion_vectors(make_scene("ball", D), camera, depth, np.zeros((6, 8), np.uint32), 0.0, 0.01)
    assert np.isnan(flow).all()


@pytest.mark.slow
def test_every_camera_frame_gets_its_truth_each_row_at_its_own_instant(tmp_path):
    """``render.camera_truth``: beside each camera frame its depth, ids and motion, row by row at the row's own
    mid-exposure: the rolling shutter skews the flying ball in the truth as in the frame, and each row's motion
    vectors carry it onto the next frame's ball."""
    size = (96, 72)
    cfg = tiny_config(scene="ball", scene_params={"speed_m_s": 12.0, "start_x_m": -0.15},
                      rig=RigConfig(preset="grid", grid_rows=1, grid_cols=1, resolution=size, variation=False),
                      timing=TimingConfig(trigger="synchronous"), duration_s=2 / 30,
                      render=RenderConfig(spp=2, gt_spp=1, camera_truth=True))
    m = render_capture(cfg, str(tmp_path), progress=False)
    frames = sorted(m["frames"], key=lambda f: f["frame"])
    truth = [read_exr(str(tmp_path / f["truth_path"]))[1] for f in frames]
    camera = Rig.from_json(json.loads((tmp_path / "rig.json").read_text())).cameras[0]
    ball = scene_config("ball", cfg.rig.object_distance_m, speed_m_s=12.0, start_x_m=-0.15)
    f0, t0 = frames[0], truth[0]
    ids = t0["id"].astype(int)
    rows = [r for r in range(size[1]) if (ids[r] == 1).sum() >= 4]
    assert len(rows) > 10
    for r in rows:  # each row's ball is where the ball was at that row's instant: the skew of a rolling shutter
        t_row = f0["trigger_s"] + r * f0["row_time_s"] + f0["exposure_s"] / 2
        cols = np.flatnonzero(ids[r] == 1) + 0.5
        x_centre = camera.project(ball_centre_m(ball, t_row)[None])[0, 0]
        assert abs(cols.mean() - x_centre) < 1.5, r  # the chord's middle lies under the centre
    skew = camera.project(ball_centre_m(ball, f0["trigger_s"] + size[1] * f0["row_time_s"])[None])[0, 0] - \
        camera.project(ball_centre_m(ball, f0["trigger_s"])[None])[0, 0]
    assert skew > 3  # the test means something: the ball moves several px during the readout
    # motion to the next frame carries each ball pixel onto the next frame's ball
    v, u = np.nonzero(ids == 1)
    flow = np.stack([t0["motion.x"], t0["motion.y"]], -1)[v, u]
    assert np.isfinite(flow).all() and np.all(flow[:, 0] > 10)  # 12 m/s to the right
    target = np.round([u + 0.5 + flow[:, 0], v + 0.5 + flow[:, 1]]).astype(int)
    inside = (target[0] >= 0) & (target[0] < size[0]) & (target[1] >= 0) & (target[1] < size[1])
    hits = truth[1]["id"].astype(int)[target[1][inside], np.minimum(target[0][inside], size[0] - 1)] == 1
    assert inside.sum() > 20 and hits.mean() > 0.9
    assert np.all(t0["motion.x"][ids == 2] == 0) and np.all(t0["Z"][ids == 1] < t0["Z"][ids == 2].min())
