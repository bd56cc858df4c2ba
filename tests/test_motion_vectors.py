"""Ground-truth motion vectors (simulator.ground_truth.motion_vectors): each pixel's surface point carried to
another instant by its object's motion and projected, checked against the ball's motion worked out by hand."""

import numpy as np
import pytest

from scenes import make_scene, scene_config
from scenes.ball import ball_centre_m
from scenes.geometry import rotation_about_axis
from simulator.ground_truth import motion_vectors, pixel_centre_rays
from simulator.rig import Camera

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
