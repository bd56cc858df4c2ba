"""Fast checks of the renderer-agnostic scenes (geometry, motion laws, colours, registry)."""

from __future__ import annotations

import dataclasses
import json
import re
import warnings

import numpy as np
import pytest

from scenes import SCENES, make_scene, scene_config, scene_names
from scenes.backdrop import brick_texture, make_backdrop
from scenes.balloon import BalloonConfig, make_balloon, puncture_point, tear_radius_m
from scenes.fan import BLADE_SEGMENTS, FanConfig, blade_angle_rad, make_fan
from scenes.geometry import (
    box,
    cylinder,
    disk,
    face_normals,
    rectangle,
    rotation_about_axis,
    rotation_between,
    transform_points,
    triangle_areas,
    uv_sphere,
)
from scenes.lighting import white_level
from scenes.targets import (
    CheckerboardConfig,
    ColorCheckerConfig,
    checkerboard_corners_world,
    colorchecker_patches,
    make_checkerboard,
    make_colorchecker,
)
from scenes.vista import chart_square_corners
from simulator.constants import OBJECT_DISTANCE_M

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # colour warns that matplotlib is absent
    import colour

ALL = scene_names()
D = OBJECT_DISTANCE_M  # m; the rig's default object plane, where every scene here is built


@pytest.fixture(scope="module")
def scenes():
    return {n: make_scene(n, D) for n in ALL}


# --- every scene -----------------------------------------------------------------------


def test_registry_keys():
    assert set(ALL) == {"fan", "balloon", "foliage", "room", "vista", "checkerboard", "colorchecker", "white",
                        "flat", "lens-chart", "ball", "top", "registration-wall"}


@pytest.mark.parametrize("name", ALL)
def test_scene_is_well_formed(scenes, name):
    s = scenes[name]
    ids = [o.object_id for o in s.objects]
    assert len(set(ids)) == len(ids) and min(ids, default=1) >= 1  # the light box (flat) is a light alone
    assert len({o.name for o in s.objects}) == len(s.objects)
    for o in s.objects:
        assert re.fullmatch(r"[a-z0-9_]+", o.name)
        v, f = o.vertices, o.faces
        assert v.ndim == 2 and v.shape[1] == 3 and np.isfinite(v).all()
        assert f.ndim == 2 and f.shape[1] == 3 and np.issubdtype(f.dtype, np.integer)
        assert f.min() >= 0 and f.max() < len(v)
        assert (triangle_areas(v, f) > 0).all()
        if o.uv is not None:
            assert o.uv.shape == (len(v), 2)
            assert o.uv.min() >= 0 and o.uv.max() <= 1
        tex = o.material.texture
        if tex is not None:
            assert tex.ndim == 3 and tex.shape[2] == 3 and 0 <= tex.min() <= tex.max() <= 1
        if o.transform_at is not None:
            m = o.transform_at(0.0123)
            assert m.shape == (4, 4)
            np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
        if o.vertices_at is not None:
            assert o.vertices_at(0.0).shape == v.shape
        assert o.max_speed_m_per_s >= 0 and (o.max_speed_m_per_s > 0) != o.is_static
    for light in s.lights:
        assert np.isclose(np.linalg.norm(light.normal), 1) and min(light.radiance) > 0
    json.dumps(dataclasses.asdict(scene_config(name, D)))


def _level(s) -> float:
    return sum(white_level(li, (0.0, 0.0, s.distance_m)) for li in s.lights) + s.ambient[0]


@pytest.mark.parametrize("name", [n for n in ALL if n not in ("room", "flat", "lens-chart", "vista")])
def test_white_level_at_object_plane(scenes, name):
    assert 0.5 <= _level(scenes[name]) <= 0.8


def test_the_room_is_dim_and_the_light_box_uniform(scenes):
    """The hybrid aperture's room is lit at about its light_level, far below the targets' 0.6; the light box
    is one emitter of its radiance, facing the array, with nothing else in the scene."""
    level = scene_config("room", D).light_level
    assert level <= 0.6 / 20 and level <= _level(scenes["room"]) <= 3 * level
    box = scenes["flat"]
    assert box.objects == [] and len(box.lights) == 1 and box.ambient == (0.0, 0.0, 0.0)
    assert box.lights[0].normal == (0.0, 0.0, -1.0) and box.lights[0].radiance == (scene_config("flat", D).radiance,) * 3


def test_the_lens_chart_hangs_tilted_black_squares_before_the_light_box(scenes):
    chart, cfg = scenes["lens-chart"], scene_config("lens-chart", D)
    assert chart.lights == scenes["flat"].lights and chart.ambient == (0.0, 0.0, 0.0)
    (squares,) = chart.objects
    assert squares.material.rgb == (0.0, 0.0, 0.0) and np.all(squares.vertices[:, 2] < D)
    first = squares.vertices[:4]  # one square's corners: its sides turned by the tilt
    side = first[1] - first[0]
    turn = np.degrees(np.arctan2(side[1], side[0])) % 90
    assert min(turn, 90 - turn) == pytest.approx(cfg.tilt_deg, abs=1e-6)
    assert np.linalg.norm(side) == pytest.approx(cfg.square_m)


def test_targets_lit_uniformly(scenes):
    s = scenes["white"]
    xs, ys = np.meshgrid(np.linspace(-0.6, 0.6, 7), np.linspace(-0.45, 0.45, 5))
    e = [sum(white_level(li, (x, y, D)) for li in s.lights) for x, y in zip(xs.flat, ys.flat, strict=True)]
    assert min(e) / max(e) > 0.9


def test_backdrop_covers_every_view():
    d = 4.5
    w = make_backdrop(d).vertices
    hx, hy = np.tan(np.deg2rad(36.6 / 2)) * d + 0.13, np.tan(np.deg2rad(27.9 / 2)) * d + 0.13
    assert w[:, 0].min() < -hx and w[:, 0].max() > hx and w[:, 1].min() < -hy and w[:, 1].max() > hy
    assert np.array_equal(brick_texture.__wrapped__(4.0, 3.0), brick_texture.__wrapped__(4.0, 3.0))


@pytest.mark.parametrize("name, subject, front", [("fan", "fan", "foreground"),
                                                  ("balloon", "balloon", "shoulders")])
def test_layout_in_view_without_occlusion(scenes, name, subject, front):
    """Pinhole 640 × 480, f = 6 mm / 6.2 µm px, cameras at x = ±0.13 m: all in view, apart."""
    f_px = 6e-3 / 6.2e-6
    objs = {o.name: o for o in scenes[name].objects}

    def project(o, cx):
        v = o.vertices if o.transform_at is None else transform_points(o.transform_at(0.0), o.vertices)
        return f_px * (v[:, 0] - cx) / v[:, 2] + 320, f_px * v[:, 1] / v[:, 2] + 240

    for cx in (-0.13, 0.0, 0.13):
        us, vs = project(objs[subject], cx)
        uf, vf = project(objs[front], cx)
        assert 0 < us.min() and us.max() < 640 and 0 < vs.min() and vs.max() < 480
        assert vf.min() < 480 and 0 < uf.max() and uf.min() < 640  # foreground visible
        assert us.max() < uf.min() or vs.max() < vf.min()  # ... and beside / below the subject


# --- geometry --------------------------------------------------------------------------


def test_rectangle_faces_array_and_uv_top_left():
    m = rectangle(2.0, 1.0, (0.5, 0.2, 3.0), segments=(3, 2))
    assert (face_normals(m.vertices, m.faces)[:, 2] < 0).all()
    top_left = np.argmin(m.vertices[:, 0] + m.vertices[:, 1])
    np.testing.assert_allclose(m.uv[top_left], [0, 0])
    np.testing.assert_allclose(m.uv[:, 0], (m.vertices[:, 0] + 0.5) / 2.0)
    np.testing.assert_allclose(m.uv[:, 1], (m.vertices[:, 1] - 0.2 + 0.5) / 1.0)
    assert np.isclose(triangle_areas(m.vertices, m.faces).sum(), 2.0)
    d = disk(0.5, 16, (0, 0, 1))
    assert (face_normals(d.vertices, d.faces)[:, 2] < 0).all()


@pytest.mark.parametrize("mesh, area", [
    (uv_sphere(0.5, 24, 48, (1, 2, 3)), 4 * np.pi * 0.25),
    (uv_sphere(0.5, 24, 48, (1, 2, 3), unshared=True), 4 * np.pi * 0.25),
    (box((1, 2, 3), (1, 2, 3)), 22.0),
    (cylinder(0.5, 2.0, 64, (1, 2, 3), axis=(0, 1, 1)), 2 * np.pi * 0.5 * 2 + 2 * np.pi * 0.25),
])
def test_closed_meshes_outward(mesh, area):
    c = np.array([1, 2, 3])
    n = face_normals(mesh.vertices, mesh.faces)
    assert (np.einsum("ij,ij->i", n, mesh.vertices[mesh.faces].mean(1) - c) > 0).all()
    assert np.isclose(triangle_areas(mesh.vertices, mesh.faces).sum(), area, rtol=0.01)


def test_rotations():
    r = rotation_about_axis((0, 0, 1), np.pi / 2)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # x → y: clockwise on screen
    for a, b in [((0, 0, 1), (0, 1, 1)), ((1, 0, 0), (-1, 0, 0)), ((0, 1, 0), (0, 1, 0))]:
        q = rotation_between(a, b)
        np.testing.assert_allclose(q @ np.array(a, float), np.array(b) / np.linalg.norm(b), atol=1e-12)
        assert np.isclose(np.linalg.det(q), 1)


# --- fan -------------------------------------------------------------------------------


def test_fan_motion_law():
    cfg = FanConfig(distance_m=D, rev_per_s=7.0, phase_rad=0.3)
    fan = make_fan(cfg).objects[0]
    assert fan.object_id == 1
    tip = fan.vertices[np.argmax(np.linalg.norm(fan.vertices[:, :2], axis=1))]
    assert np.isclose(np.linalg.norm(tip[:2]), cfg.blade_radius_m)
    p0 = transform_points(fan.transform_at(0.0), tip[None])[0]
    centre = np.array([0, 0, cfg.distance_m])
    for t in (0.001, 0.0123, 0.1):
        assert np.isclose(blade_angle_rad(cfg, t), 2 * np.pi * 7.0 * t + 0.3)
        rot = rotation_about_axis((0, 0, 1), 2 * np.pi * 7.0 * t)
        pt = transform_points(fan.transform_at(t), tip[None])[0]
        np.testing.assert_allclose(pt, centre + rot @ (p0 - centre), atol=1e-12)


def test_fan_speed_bound_and_front_faces():
    cfg = FanConfig(distance_m=D, guard=True)
    s = make_fan(cfg)
    fan = s.objects[0]
    assert len(fan.faces) <= 400 and s.objects[-1].object_id == 4
    bound = fan.max_speed_m_per_s
    assert np.isclose(bound, 2 * np.pi * cfg.rev_per_s * cfg.blade_radius_m)
    dt = 1e-6
    for t in (0.0, 0.0071, 0.05):
        a = transform_points(fan.transform_at(t), fan.vertices)
        b = transform_points(fan.transform_at(t + dt), fan.vertices)
        speed = np.linalg.norm(b - a, axis=1) / dt
        assert speed.max() <= bound * 1.01 and speed.max() > 0.95 * bound
    blade_faces = fan.faces[: cfg.blades * 2 * np.prod(BLADE_SEGMENTS)]  # blades come first
    assert (face_normals(fan.vertices, blade_faces)[:, 2] < 0).all()  # front faces the array
    assert np.ptp(fan.vertices[blade_faces][..., 2]) > 0.01  # twisted, not flat


# --- balloon ---------------------------------------------------------------------------


def test_balloon_tear():
    cfg = BalloonConfig(distance_m=D)
    skin = make_balloon(cfg).objects[0]
    assert skin.object_id == 1 and 4000 <= len(skin.faces) <= 8000
    assert skin.max_speed_m_per_s == cfg.tear_speed_m_per_s
    np.testing.assert_allclose(puncture_point(cfg), [0, -cfg.radius_m, D])
    assert tear_radius_m(cfg, 0.0) == 0 and tear_radius_m(cfg, cfg.puncture_time_s) == 0
    for dt in (1e-4, 5e-4, 1e-3):
        assert np.isclose(tear_radius_m(cfg, cfg.puncture_time_s + dt), cfg.tear_speed_m_per_s * dt)
    rest_area = triangle_areas(skin.vertices, skin.faces)
    assert (triangle_areas(skin.vertices_at(0.005), skin.faces) == rest_area).all()
    p, c = puncture_point(cfg), np.asarray(cfg.center_m)
    cen = skin.vertices[skin.faces].mean(1) - c
    u = (p - c) / cfg.radius_m
    arc = cfg.radius_m * np.arccos(np.clip(cen @ u / np.linalg.norm(cen, axis=1), -1, 1))
    t = cfg.puncture_time_s + 1e-3
    area = triangle_areas(skin.vertices_at(t), skin.faces)
    inside = arc < tear_radius_m(cfg, t)
    assert 0 < inside.sum() < len(inside)
    assert (area[inside] == 0).all() and np.allclose(area[~inside], rest_area[~inside])
    assert (triangle_areas(skin.vertices_at(1.0), skin.faces) == 0).all()


# --- targets ---------------------------------------------------------------------------


def test_checkerboard_corners_and_texture():
    cfg = CheckerboardConfig(distance_m=D)
    corners = checkerboard_corners_world(cfg)
    sx, sy = cfg.squares
    assert corners.shape == ((sx - 1) * (sy - 1), 3)
    grid = corners.reshape(sy - 1, sx - 1, 3)
    np.testing.assert_allclose(np.diff(grid[..., 0], axis=1), cfg.square_m)
    np.testing.assert_allclose(np.diff(grid[..., 1], axis=0), cfg.square_m)
    assert np.allclose(corners[:, 2], cfg.distance_m) and corners[0, 0] < 0 and corners[0, 1] < 0
    board = make_checkerboard(cfg).objects[0]
    tex = board.material.texture[..., 0]
    h, w = tex.shape
    x0, y0 = board.vertices[:, 0].min(), board.vertices[:, 1].min()
    sq = np.ptp(board.vertices[:, 0]) / w
    for x, y, _ in corners:
        j, i = (x - x0) / sq, (y - y0) / sq  # texel coordinates: exactly on texel corners
        assert np.isclose(j, round(j)) and np.isclose(i, round(i))
        i, j = round(i), round(j)
        q = tex[i - 1:i + 1, j - 1:j + 1]
        assert q[0, 0] == q[1, 1] != q[0, 1] == q[1, 0]
    assert (tex[0] == tex.max()).all()  # white border


def test_colorchecker_matches_colour_science():
    cfg = ColorCheckerConfig(distance_m=D)
    patches = colorchecker_patches(cfg)
    assert len(patches) == 24 and patches[0][0] == "dark skin"
    data = colour.CCS_COLOURCHECKERS["ColorChecker24 - After November 2014"]
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    xyz = colour.xyY_to_XYZ(np.array(list(data.data.values())))
    xyz65 = colour.chromatic_adaptation(xyz, colour.xy_to_XYZ(data.illuminant), colour.xy_to_XYZ(d65),
                                        method="Von Kries", transform="Bradford")
    ref = np.clip(colour.XYZ_to_sRGB(xyz65, illuminant=d65, apply_cctf_encoding=False), 0, 1)
    got = np.array([p[1] for p in patches])
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert [p[0] for p in patches] == list(data.data)
    greys = got[18:].mean(1)
    assert (np.diff(greys) < 0).all() and patches[18][0].startswith("white")
    centres = np.array([p[2] for p in patches]).reshape(4, 6, 3)
    np.testing.assert_allclose(np.diff(centres[..., 0], axis=1), cfg.patch_m + cfg.gap_m)
    np.testing.assert_allclose(np.diff(centres[..., 1], axis=0), cfg.patch_m + cfg.gap_m)
    obj = make_colorchecker(cfg).objects[0]
    np.testing.assert_allclose(obj.material.texture.reshape(24, 3), got, atol=1e-6)


# --- registry --------------------------------------------------------------------------


def test_registry_errors_and_overrides():
    with pytest.raises(ValueError, match="unknown scene 'nope'"):
        make_scene("nope", D)
    with pytest.raises(ValueError, match="'bogus'"):
        make_scene("fan", D, bogus=1)
    cfg = scene_config("checkerboard", D, squares=[8, 6])
    assert cfg.squares == (8, 6) and isinstance(cfg, SCENES["checkerboard"][0])
    assert make_scene("fan", D, rev_per_s=3.0).objects[0].max_speed_m_per_s == pytest.approx(
        2 * np.pi * 3.0 * 0.18)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="positive number of metres"):
            scene_config("white", bad)
    with pytest.raises(ValueError, match="distance_m='far' must be a number"):
        scene_config("white", D, distance_m="far")  # a CLI --set that is not a number
    with pytest.raises(ValueError, match="hidden by the backdrop at 4.5 m"):
        make_scene("fan", 5.0)
    assert scene_config("balloon", 5.0, backdrop_distance_m=6.0).center_m == (0.0, 0.0, 5.0)


def _subject_centre(scene) -> np.ndarray:
    """World centre [m] of the subject (object id 1) at t = 0: bounding-box middle; for the light box (no
    object), its light's centre."""
    if not scene.objects:
        return np.asarray(scene.lights[0].center)
    o = next(o for o in scene.objects if o.object_id == 1)
    v = o.vertices if o.transform_at is None else transform_points(o.transform_at(0.0), o.vertices)
    return (v.min(0) + v.max(0)) / 2


@pytest.mark.parametrize("name", ALL)
def test_subject_on_the_callers_object_plane(name):
    """The caller's object distance places the subject (and ``Scene.distance_m``); an explicit
    ``distance_m`` override wins over it; the default-plane scene is unchanged."""
    for d in (2.0, 3.5):
        s = make_scene(name, d)
        assert s.distance_m == d and scene_config(name, d).distance_m == d
        np.testing.assert_allclose(_subject_centre(s), [0.0, 0.0, d], atol=0.02)
    s = make_scene(name, 2.0, distance_m=3.5)
    assert s.distance_m == 3.5 and scene_config(name, 2.0, distance_m=3.5).distance_m == 3.5
    np.testing.assert_allclose(_subject_centre(s), [0.0, 0.0, 3.5], atol=0.02)
    assert dataclasses.asdict(scene_config(name, D))["distance_m"] == D  # manifests record the depth
    with pytest.raises(TypeError):
        SCENES[name][0]()  # no default depth


def test_foliage_hides_swaying_people_behind_swaying_leaves_and_can_drop_them():
    """SIG05 fig. 11's setting: translucent leaves (3) between the array and the toy (1) and people (4, 5);
    people and leaves sway within their declared speed bounds, the leaves' edges far less than the people
    (about a millimetre); leaves=false is the occluder-free truth, leaf_sway_deg=0 still leaves."""
    import scenes
    from scenes.foliage import LEAVES_ID, SUBJECT_IDS

    scene = scenes.make_scene("foliage", 3.0)
    ids = {o.object_id: o for o in scene.objects}
    assert LEAVES_ID in ids and all(i in ids for i in SUBJECT_IDS)
    assert ids[LEAVES_ID].material.kind == "translucent" and max(ids[LEAVES_ID].material.transmittance) > 0
    leaves_z = ids[LEAVES_ID].vertices[:, 2]
    assert leaves_z.max() < 2.0 < 3.0 - 0.2  # in front of every subject
    ts = np.linspace(0, 1, 201)
    for i in (*SUBJECT_IDS, LEAVES_ID):
        o = ids[i]
        v = np.stack([o.vertices_at(t) for t in ts])
        speed = np.linalg.norm(np.diff(v, axis=0), axis=-1).max() / (ts[1] - ts[0])
        assert 0.005 < speed <= o.max_speed_m_per_s  # they move, and no faster than declared
        sweep = np.linalg.norm(v - o.vertices, axis=-1).max()
        assert (0.0005 < sweep < 0.003) if i == LEAVES_ID else sweep > 0.02  # m: leaves tremble, people sway
    still = scenes.make_scene("foliage", 3.0, leaf_sway_deg=0.0)
    assert next(o for o in still.objects if o.object_id == LEAVES_ID).is_static
    bare = scenes.make_scene("foliage", 3.0, leaves=False)
    assert LEAVES_ID not in {o.object_id for o in bare.objects}
    with pytest.raises(ValueError, match="between the array and the people"):
        scenes.make_scene("foliage", 3.0, leaves_distance_m=3.5)


def test_the_ball_flies_and_spins_at_its_configured_speeds():
    from scenes.ball import ball_centre_m

    cfg = scene_config("ball", D)
    (ball, wall) = make_scene("ball", D).objects
    a, b = ball.transform_at(0.0), ball.transform_at(0.01)
    assert np.allclose(b[:3, 3] - a[:3, 3], [cfg.speed_m_s * 0.01, 0, 0])  # flying right
    assert np.allclose(b[:3, 3], ball_centre_m(cfg, 0.01))
    turn = np.degrees(np.arccos(np.clip((np.trace(b[:3, :3] @ a[:3, :3].T) - 1) / 2, -1, 1)))
    assert turn == pytest.approx(360 * cfg.spin_rev_per_s * 0.01)  # spinning about its vertical axis
    tip = ball.vertices @ b[:3, :3].T + b[:3, 3] - (ball.vertices @ a[:3, :3].T + a[:3, 3])
    assert np.linalg.norm(tip, axis=1).max() / 0.01 <= ball.max_speed_m_per_s + 1e-9  # the bound holds
    assert wall.is_static and wall.vertices[:, 2].min() > D + cfg.radius_m
    with pytest.raises(ValueError, match="in front of the wall"):
        make_scene("ball", D, backdrop_distance_m=D + 0.05)


def test_the_top_spins_leans_precesses_and_glides_on_the_table_at_its_configured_rates():
    from scenes.top import table_height_m, top_centre_m, top_pose

    cfg = scene_config("top", D)
    top, wall, table, body, floor = make_scene("top", D).objects
    axis = [top_pose(cfg, t)[:3, :3] @ [0.0, -1.0, 0.0] for t in (0.0, 0.1)]
    for a in axis:  # the body axis leans tilt_deg from the vertical (up is −y) …
        assert np.degrees(np.arccos(-a[1])) == pytest.approx(cfg.tilt_deg)
    swing = np.degrees(np.arctan2(axis[0][2], axis[0][0]) - np.arctan2(axis[1][2], axis[1][0])) % 360
    assert min(swing, 360 - swing) == pytest.approx(360 * cfg.precession_rev_per_s * 0.1)  # … and precesses
    dt = 1e-4  # … spins about it at spin + precession (the two are about nearly the same axis)
    a, b = top_pose(cfg, 0.0), top_pose(cfg, dt)
    turn = np.degrees(np.arccos(np.clip((np.trace(b[:3, :3] @ a[:3, :3].T) - 1) / 2, -1, 1))) / dt
    assert 360 * cfg.spin_rev_per_s < turn <= 360 * (cfg.spin_rev_per_s + cfg.precession_rev_per_s) + 1e-6
    middle = [m[:3, :3] @ [0.0, -np.ptp(top.vertices[:, 1]) / 2, 0.0] + m[:3, 3] for m in (a, b)]
    assert np.allclose(middle[1] - middle[0], [cfg.speed_m_s * dt, 0, 0]) and np.allclose(middle[0], top_centre_m(cfg, 0))
    moved = top.vertices @ b[:3, :3].T + b[:3, 3] - (top.vertices @ a[:3, :3].T + a[:3, 3])
    assert np.linalg.norm(moved, axis=1).max() / dt <= top.max_speed_m_per_s  # the renderer's bound holds
    for m in (a, top_pose(cfg, 0.3)):  # the tip stands on the table
        assert m[1, 3] == pytest.approx(table_height_m(cfg)) and np.allclose(table.vertices[:, 1], m[1, 3])
    assert table.is_static and wall.is_static and wall.vertices[:, 2].min() > D + 2 * cfg.radius_m
    assert floor.vertices[:, 1].min() > 0.3 and body.vertices[:, 1].max() > floor.vertices[:, 1].max() - 1e-9  # below
    # every SIG05 camera (they reach 0.27 m below the axis), the counter's body standing on it
    with pytest.raises(ValueError, match="falls over"):
        make_scene("top", D, tilt_deg=70)


def test_vista_lies_within_a_fifth_of_its_distance_and_is_lit_by_sun_and_sky():
    """SIG05 §4.1: a scene ≈ 120 m away, ± 20 m, so 34 mm of camera separation gives < 0.5 px of parallax;
    the sun far behind the array, the sky the brightest thing seen directly, a lamp in the walkway."""
    scene = make_scene("vista", 120.0)
    for o in scene.objects:
        z = o.vertices[:, 2]
        assert 0.75 * 120 < z.min() and z.max() < 1.65 * 120, o.name  # the meadow reaches the farthest
    assert {o.name for o in scene.objects} == {"hills", "meadow", "trees", "walkway", "radar", "chart", "chart_square"}
    corners = chart_square_corners(scene_config("vista", 120.0))
    square = next(o for o in scene.objects if o.name == "chart_square")
    assert np.allclose(np.sort(square.vertices, 0), np.sort(corners, 0))  # where the evaluation looks for it
    sun, lamp = scene.lights
    assert sun.center[2] < -500 and max(sun.radiance) > 1e4  # 1 km away, behind the array
    assert white_level(lamp, (0.0, 0.0, 0.0)) == 0 or lamp.center[2] > 100  # the lamp is in the walkway
    assert max(scene.ambient) == scene_config("vista", 120.0).sky_level


def test_the_vistas_car_drives_on_the_meadow_below_the_chart_and_parks_when_still():
    """The HDR video's moving object (``vehicle``): a car standing on the meadow, in front of the chart and
    below its board, moving at ``vehicle_speed_m_s`` along +x; at speed 0 a static, parked car; none by default."""
    from scenes.vista import CAR_ID, car_centre_m

    assert "car" not in {o.name for o in make_scene("vista", 120.0).objects}
    cfg = scene_config("vista", 120.0, vehicle=True, vehicle_speed_m_s=20.0)
    car = next(o for o in make_scene("vista", 120.0, vehicle=True).objects if o.name == "car")
    assert car.object_id == CAR_ID and car.max_speed_m_per_s == 20.0 and not car.is_static
    ground = cfg.ground_drop * 120.0
    at0, at1 = (car.vertices @ car.transform_at(t)[:3, :3].T + car.transform_at(t)[:3, 3] for t in (0.0, 0.1))
    assert at0[:, 1].max() == pytest.approx(ground)  # its wheels on the meadow (y down)
    np.testing.assert_allclose(at1 - at0, [[2.0, 0.0, 0.0]] * len(at0), atol=1e-9)  # 20 m/s for 0.1 s
    meadow = next(o for o in make_scene("vista", 120.0).objects if o.name == "meadow")
    assert meadow.vertices[:, 2].min() < at0[:, 2].min() and at0[:, 2].max() < meadow.vertices[:, 2].max()
    board = next(o for o in make_scene("vista", 120.0).objects if o.name == "chart")
    # seen from the rig, its roof lies lower in the picture than the chart board's foot: it never hides the chart
    roof = np.degrees(np.arctan(at0[:, 1].min() / at0[:, 2].max()))
    foot = np.degrees(np.arctan(board.vertices[:, 1][board.vertices[:, 1] < ground - 1].max() / board.vertices[:, 2].min()))
    assert roof > foot, (roof, foot)
    assert np.allclose(car_centre_m(cfg, 0.5) - car_centre_m(cfg, 0.0), [10.0, 0.0, 0.0])
    parked = next(o for o in make_scene("vista", 120.0, vehicle=True, vehicle_speed_m_s=0.0).objects
                  if o.name == "car")
    assert parked.is_static and np.allclose(parked.vertices, at0)
