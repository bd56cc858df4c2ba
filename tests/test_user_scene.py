"""User scenes: a Mitsuba XML plus a motion TOML, rendered through a rig with its ground truth.

Motion laws are checked against their definitions (keyframe values, speed bounds against finite
differences); the conversion against Mitsuba itself (ray casts on its analytic shapes, its own texture
lookups); a render of a test-written scene against the analytic depth and projection; the docs' example
is rendered through the CLI so that it cannot rot; bad input ends in one line and leaves nothing complete.
"""

import json
import math
import os
import re
import textwrap

import numpy as np
import pytest

from camarray.cli import main
from common.errors import ConfigError
from scenes.motion import MotionError, Rates, load_motion, parse_motion
from simulator.capture import render_capture
from simulator.config import CaptureConfig, RenderConfig, RigConfig
from simulator.exr import read_exr
from simulator.ground_truth import pixel_centre_rays
from simulator.mitsuba_env import load_mitsuba, to_jit
from simulator.rig import Rig
from simulator.user_scene import USER_SCENE, load_user_scene, user_scene_params

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "docs", "examples", "user_scene")
BACKDROP_Z_M = 4.0  #: the test scene's backdrop plane
CUBE_CENTRE_M = (-0.2, 0.0, 3.0)  #: the cube's centre at t = 0 (half-size 0.1 m)
CUBE_VELOCITY_M_PER_S = 12.0  #: sideways (+x): 0.1 m = 3.2 px at 64×48 between two truth frames (1/120 s)
DEPTH_RTOL = 1e-6  #: float32 ray-plane depth against float64 geometry (measured: 1.2e-7)
SPEED_SLACK = 1e-9  #: m/s a speed bound may fall short of a finite difference by (rounding)


def write(path, text: str) -> str:
    path.write_text(textwrap.dedent(text))
    return str(path)


def scene_xml(tmp_path, extra: str = "") -> str:
    """A backdrop at z = 4 m facing the array, a small cube, an area light above, a constant environment."""
    return write(tmp_path / "scene.xml", f"""\
        <scene version="3.0.0">
            <sensor type="perspective"/>
            <shape type="rectangle" id="backdrop">
                <transform name="to_world"><scale x="3" y="2"/><rotate y="1" angle="180"/>
                    <translate z="{BACKDROP_Z_M}"/></transform>
                <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.5, 0.5"/></bsdf>
            </shape>
            <shape type="cube" id="cube">
                <transform name="to_world"><scale value="0.1"/>
                    <translate x="{CUBE_CENTRE_M[0]}" y="{CUBE_CENTRE_M[1]}" z="{CUBE_CENTRE_M[2]}"/></transform>
                <bsdf type="plastic"><rgb name="diffuse_reflectance" value="0.8, 0.2, 0.1"/></bsdf>
            </shape>
            <shape type="rectangle" id="lamp">
                <transform name="to_world"><scale x="0.5" y="0.25"/><rotate x="1" angle="-90"/>
                    <translate y="-1" z="2"/></transform>
                <emitter type="area"><rgb name="radiance" value="20"/></emitter>
            </shape>
            <emitter type="constant"><rgb name="radiance" value="0.05"/></emitter>
            {extra}
        </scene>
        """)


def cube_motion(tmp_path) -> str:
    return write(tmp_path / "motion.toml", f"""\
        [cube]
        velocity_m_per_s = [{CUBE_VELOCITY_M_PER_S}, 0.0, 0.0]
        """)


# --- motion laws ------------------------------------------------------------------------------------------

def test_keyframes_interpolate_translation_linearly_and_rotation_by_slerp():
    motion = parse_motion({"box": {"pivot_m": [0, 0, 3], "keyframe": [
        {"time_s": 0.0},
        {"time_s": 0.1, "translate_m": [0.2, 0, 0], "axis": [0, 0, 1], "angle_deg": 90}]}})["box"]
    bound = motion.bind(np.array([[0.5, 0.0, 3.0], [-0.5, 0.0, 3.0]]))
    point = np.array([0.5, 0.0, 3.0, 1.0])  # 0.5 m right of the pivot
    half = bound.transform_at(0.05) @ point  # translated 0.1 m, turned 45° (+x toward +y)
    np.testing.assert_allclose(half[:3], [0.1 + 0.5 * math.cos(math.pi / 4), 0.5 * math.sin(math.pi / 4), 3.0],
                               atol=1e-12)
    np.testing.assert_allclose((bound.transform_at(0.1) @ point)[:3], [0.2, 0.5, 3.0], atol=1e-12)
    np.testing.assert_allclose(bound.transform_at(-1.0), np.eye(4), atol=1e-12)  # held before the first
    np.testing.assert_allclose(bound.transform_at(5.0), bound.transform_at(0.1), atol=1e-12)  # and after
    # translation 2 m/s + a quarter turn in 0.1 s at 0.5 m: 2 + (π/2)/0.1·0.5
    assert bound.max_speed_m_per_s == pytest.approx(2 + math.pi / 2 / 0.1 * 0.5)


def test_euler_angles_turn_about_fixed_x_then_y_then_z():
    def rotation(frame):
        m = parse_motion({"s": {"pivot_m": [0, 0, 0], "keyframe": [{"time_s": 0, **frame}]}})["s"]
        return m.bind(np.zeros((1, 3))).transform_at(0.0)[:3, :3]

    np.testing.assert_allclose(rotation({"euler_xyz_deg": [0, 30, 0]}),
                               rotation({"axis": [0, 1, 0], "angle_deg": 30}), atol=1e-12)
    r = rotation({"euler_xyz_deg": [90, 0, 90]})  # +y → +z (about x), then +z stays (about z)
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # +x stays, then → +y


def finite_difference_speed(bound, rest: np.ndarray, t0: float, t1: float, n: int = 4001) -> float:
    times = np.linspace(t0, t1, n)
    if bound.vertices_at is not None:
        points = np.array([bound.vertices_at(t) for t in times])
    else:
        h = np.c_[rest, np.ones(len(rest))]
        points = np.array([(h @ bound.transform_at(t).T)[:, :3] for t in times])
    return float((np.linalg.norm(np.diff(points, axis=0), axis=2) / np.diff(times)[:, None]).max())


@pytest.mark.parametrize("seed", range(4))
def test_speed_bounds_hold_against_finite_differences(seed, tmp_path):
    rng = np.random.default_rng(seed)
    rest = rng.normal(size=(40, 3)) * 0.2 + [0, 0, 3]
    keyframes = parse_motion({"s": {"keyframe": [
        {"time_s": float(t), "translate_m": rng.normal(size=3).tolist(), "euler_xyz_deg": rng.uniform(-80, 80, 3).tolist()}
        for t in np.cumsum(rng.uniform(0.01, 0.05, 4))]}})["s"]
    axis = rng.normal(size=3)
    rates = Rates(rng.normal(size=3), axis / np.linalg.norm(axis), float(rng.uniform(-5, 5)))
    frames = rest + np.cumsum(rng.normal(size=(5, 40, 3)) * 0.01, axis=0)
    np.savez(tmp_path / "v.npz", times_s=np.cumsum(rng.uniform(0.01, 0.03, 5)), vertices=frames)
    write(tmp_path / "m.toml", 'cloth = { vertices = "v.npz" }\n')
    animation = load_motion(str(tmp_path / "m.toml"))["cloth"]
    for motion in (keyframes, rates, animation):
        bound = motion.bind(rest)
        actual = finite_difference_speed(bound, rest, -0.01, 0.3)
        assert actual <= bound.max_speed_m_per_s + SPEED_SLACK
        assert actual > 0.5 * bound.max_speed_m_per_s  # a bound, not a guess: within a factor of 2


def test_spin_bound_uses_the_distance_from_the_axis():
    rest = np.array([[0.3, -1.0, 0.0], [0.0, 1.0, 0.0]])  # 0.3 m from the y axis at most, 1 m along it
    bound = Rates(np.zeros(3), np.array([0.0, 1.0, 0.0]), 2.0, np.zeros(3)).bind(rest)
    assert bound.max_speed_m_per_s == pytest.approx(2 * math.pi * 2.0 * 0.3)


def test_vertex_animation_interpolates_and_checks_its_vertex_count(tmp_path):
    rest = np.zeros((3, 3))
    frames = np.stack([rest, rest + [0.1, 0, 0]])
    np.savez(tmp_path / "v.npz", times_s=np.array([0.0, 0.02]), vertices=frames)
    write(tmp_path / "m.toml", '[cloth]\nvertices = "v.npz"\n')
    bound = load_motion(str(tmp_path / "m.toml"))["cloth"].bind(rest, "cloth")
    np.testing.assert_allclose(bound.vertices_at(0.01), rest + [0.05, 0, 0])
    assert bound.max_speed_m_per_s == pytest.approx(5.0)
    with pytest.raises(MotionError, match="3 vertices per frame, but shape 'cloth' has 2"):
        load_motion(str(tmp_path / "m.toml"))["cloth"].bind(np.zeros((2, 3)), "cloth")


BAD_MOTION = {
    "malformed": ("[box]\nvelocity_m_per_s = [1, 0, 0\n", "not valid TOML"),
    "unknown-key": ("[box]\nvelocity = [1, 0, 0]\n", "unknown key 'velocity'; allowed: keyframe, pivot_m, "
                    "velocity_m_per_s, spin, vertices"),
    "keyframe-key": ("[[box.keyframe]]\ntime_s = 0\nrotate = 3\n", "keyframe 1: unknown key 'rotate'; allowed: time_s"),
    "two-kinds": ("[box]\nvelocity_m_per_s = [1, 0, 0]\nvertices = \"v.npz\"\n", "one kind per shape"),
    "no-motion": ("[box]\n", "gives no motion"),
    "not-a-table": ("box = 3\n", "must be a table"),
    "times-decrease": ("[[box.keyframe]]\ntime_s = 0.1\n[[box.keyframe]]\ntime_s = 0.05\n", "increase strictly"),
    "spin-without-rate": ("[box]\nspin = { axis = [0, 1, 0] }\n", "rev_per_s is missing"),
    "short-vector": ("[box]\nvelocity_m_per_s = [1, 0]\n", "list of 3 numbers"),
    "euler-and-axis": ("[[box.keyframe]]\ntime_s = 0\neuler_xyz_deg = [0, 0, 1]\naxis = [0, 0, 1]\nangle_deg = 1\n",
                       "not both"),
    "missing-npz": ("[box]\nvertices = \"nowhere.npz\"\n", "cannot be read"),
}


@pytest.mark.parametrize("case", list(BAD_MOTION))
def test_bad_motion_files_are_refused_by_name(case, tmp_path):
    text, message = BAD_MOTION[case]
    path = write(tmp_path / "m.toml", text)
    with pytest.raises(MotionError, match=message) as info:
        load_motion(path)
    assert str(info.value).startswith(path) or str(info.value).startswith(f"motion file {path}")
    assert "\n" not in str(info.value)


def test_malformed_toml_names_line_and_column(tmp_path):
    path = write(tmp_path / "m.toml", "[box]\nvelocity_m_per_s = = 3\n")
    with pytest.raises(MotionError, match=r"line 2, column 20"):
        load_motion(path)


# --- Mitsuba's scene → ours -------------------------------------------------------------------------------

def test_conversion_names_ids_materials_lights_and_ambient(tmp_path):
    xml = scene_xml(tmp_path, extra="""
        <shape type="sphere" id="ball"><point name="center" x="0.3" y="0" z="3"/><float name="radius" value="0.1"/>
            <bsdf type="roughplastic"><rgb name="diffuse_reflectance" value="0.1, 0.6, 0.2"/>
                <float name="alpha" value="0.3"/></bsdf></shape>
        <shape type="disk" id="coin"><transform name="to_world"><scale value="0.05"/><translate z="2"/></transform>
        </shape>""")
    scene = load_user_scene(xml, cube_motion(tmp_path), distance_m=3.0)
    assert [(o.object_id, o.name) for o in scene.objects] == [(1, "backdrop"), (2, "cube"), (3, "ball"), (4, "coin")]
    kinds = {o.name: (o.material.kind, o.material.rgb) for o in scene.objects}
    assert kinds["cube"] == ("plastic", (0.8, 0.2, 0.1)) and kinds["ball"] == ("roughplastic", (0.1, 0.6, 0.2))
    assert kinds["coin"] == ("diffuse", (0.5, 0.5, 0.5))  # Mitsuba's default BSDF
    assert scene.objects[2].material.roughness == pytest.approx(0.3)
    assert scene.ambient == (0.05, 0.05, 0.05)
    (lamp,) = scene.lights
    assert lamp.center == (0.0, -1.0, 2.0) and lamp.size_m == (1.0, 0.5) and lamp.radiance == (20.0, 20.0, 20.0)
    np.testing.assert_allclose(lamp.normal, [0, 1, 0], atol=1e-7)  # facing down
    cube = scene.objects[1]
    assert cube.transform_at is not None and cube.max_speed_m_per_s == pytest.approx(CUBE_VELOCITY_M_PER_S)
    np.testing.assert_allclose(cube.transform_at(0.01)[:3, 3], [0.12, 0, 0])
    assert all(o.is_static for o in scene.objects if o.name != "cube")
    np.testing.assert_allclose(scene.objects[0].vertices[:, 2], BACKDROP_Z_M, atol=1e-6)


def _mesh_scene(mi, obj):
    mesh = mi.Mesh("m", len(obj.vertices), len(obj.faces), has_vertex_texcoords=True)
    p = mi.traverse(mesh)
    p["vertex_positions"] = to_jit(mi.Float, obj.vertices.astype(np.float32).ravel())
    p["faces"] = to_jit(mi.UInt32, obj.faces.astype(np.uint32).ravel())
    p["vertex_texcoords"] = to_jit(mi.Float, obj.uv.astype(np.float32).ravel())
    p.update()
    return mi.load_dict({"type": "scene", "m": mesh}, parallel=False)


def test_tessellated_shapes_match_mitsubas_analytic_ones():
    """Ray casts: the same hits, normals facing the same way (mirroring and flipped transforms included) and
    the same uv within the tessellation's interpolation (a fraction of one grid cell)."""
    mi, variant = load_mitsuba()
    if variant.startswith("scalar"):
        pytest.skip("vectorised ray casts need a JIT variant")
    t = mi.ScalarTransform4f
    shapes = {
        "rectangle": {"type": "rectangle", "to_world": t().translate([0.1, -0.2, 4]) @ t().rotate([0, 1, 0], 180)
                      @ t().rotate([0, 0, 1], 30) @ t().scale([0.7, 0.4, 1])},
        "mirrored-rectangle": {"type": "rectangle", "to_world": t().translate([0, 0, 2]) @ t().scale([-0.5, 0.5, 1])},
        "flipped-rectangle": {"type": "rectangle", "flip_normals": True, "to_world": t().translate([0, 0, 2])},
        "disk": {"type": "disk", "to_world": t().translate([0, 0, 3]) @ t().rotate([1, 0, 0], 160) @ t().scale(0.5)},
        "mirrored-disk": {"type": "disk", "to_world": t().translate([0, 0, 3]) @ t().scale([-0.5, 0.5, 0.5])},
        "sphere": {"type": "sphere", "center": [0.05, 0.1, 2.5], "radius": 0.6},
        "mirrored-sphere": {"type": "sphere", "to_world": t().translate([0, 0, 3]) @ t().scale([-0.5, 0.5, 0.5])},
        "flipped-sphere": {"type": "sphere", "flip_normals": True, "center": [0, 0, 3], "radius": 0.5},
    }
    rng = np.random.default_rng(0)
    d = rng.normal(size=(3000, 3)) * [0.12, 0.12, 0] + [0, 0, 1]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(mi.Point3f(0, 0, 0), mi.Vector3f(*[to_jit(mi.Float, d[:, k].copy()) for k in range(3)]))
    for name, shape in shapes.items():
        scene = {"type": "scene", "s": shape}
        ours = load_user_scene(scene, distance_m=3.0).objects[0]
        theirs_scene, ours_scene = mi.load_dict(scene, parallel=False), _mesh_scene(mi, ours)  # alive while traced
        a, b = theirs_scene.ray_intersect(ray), ours_scene.ray_intersect(ray)
        hit_a, hit_b = np.array(a.is_valid()), np.array(b.is_valid())
        assert (hit_a != hit_b).mean() < 0.002, name  # only at the silhouette of a sphere's facets
        both = hit_a & hit_b
        assert both.sum() > 1000, name
        dots = np.einsum("ij,ij->i", np.array(a.n).T[both], np.array(b.n).T[both])
        assert dots.min() > 0.99, name
        du = np.abs(np.array(a.uv).T[both] - np.array(b.uv).T[both])
        du = np.minimum(du, 1 - du)  # across the seam
        assert du.max() < 0.01, name


def test_bitmap_reflectance_matches_mitsubas_own_lookup(tmp_path):
    mi, variant = load_mitsuba()
    if variant.startswith("scalar"):
        pytest.skip("vectorised texture lookups need a JIT variant")
    import drjit as dr

    texels = np.random.default_rng(3).uniform(size=(6, 10, 3)).astype(np.float32)
    bitmap = mi.Bitmap(texels).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, srgb_gamma=True)
    bitmap.write(str(tmp_path / "tex.png"))
    xml = write(tmp_path / "t.xml", """\
        <scene version="3.0.0"><shape type="cube" id="crate"><bsdf type="diffuse">
            <texture type="bitmap" name="reflectance"><string name="filename" value="tex.png"/></texture>
        </bsdf></shape></scene>""")
    material = load_user_scene(xml, distance_m=3.0).objects[0].material
    assert material.texture.shape == (6, 10, 3)
    bsdf = mi.load_file(xml).shapes()[0].bsdf()
    v, u = np.mgrid[0:6, 0:10]
    si = dr.zeros(mi.SurfaceInteraction3f, 60)
    si.uv = mi.Point2f(to_jit(mi.Float, ((u + 0.5) / 10).ravel()), to_jit(mi.Float, ((v + 0.5) / 6).ravel()))
    theirs = np.array(bsdf.eval_attribute_3("reflectance", si)).T.reshape(6, 10, 3)
    np.testing.assert_allclose(material.texture, theirs, atol=2e-6)


UNSUPPORTED = {
    "twosided": ('<shape type="cube" id="c"><bsdf type="twosided"><bsdf type="diffuse"/></bsdf></shape>',
                 "BSDF TwoSidedBRDF is not supported.*one-sided"),
    "conductor": ('<shape type="cube" id="c"><bsdf type="conductor"/></shape>', "use diffuse, plastic or roughplastic"),
    "ior": ('<shape type="cube" id="c"><bsdf type="plastic"><float name="int_ior" value="1.7"/></bsdf></shape>',
            "int_ior"),
    "ggx": ('<shape type="cube" id="c"><bsdf type="roughplastic"><string name="distribution" value="ggx"/></bsdf>'
            '</shape>', "beckmann"),
    "point-light": ('<emitter type="point"><point name="position" x="0" y="0" z="1"/></emitter>',
                    "emitter PointLight is not supported"),
    "sphere-light": ('<shape type="sphere" id="s"><emitter type="area"/></shape>', "emitters go on rectangles"),
    "turned-light": ('<shape type="rectangle" id="l"><transform name="to_world"><rotate z="1" angle="30"/>'
                     '</transform><emitter type="area"/></shape>', "turned about its normal"),
    "cylinder": ('<shape type="cylinder" id="c"/>', "a Cylinder is not supported"),
    "no-id": ('<shape type="cube"/>', "has no id"),
    "reserved-id": ('<shape type="cube" id="light_0"/>', "reserved"),
}


@pytest.mark.parametrize("case", list(UNSUPPORTED))
def test_unsupported_content_is_refused_by_name(case, tmp_path):
    body, message = UNSUPPORTED[case]
    xml = write(tmp_path / "u.xml", f'<scene version="3.0.0">{body}</scene>')
    with pytest.raises(ConfigError, match=message) as info:
        load_user_scene(xml, distance_m=3.0)
    assert "\n" not in str(info.value)


def test_config_hashes_follow_the_files_and_stale_configs_are_refused(tmp_path):
    from simulator.user_scene import build_scene

    (tmp_path / "tex.png").write_bytes(b"one")  # hashed as a file the scene names, whatever it holds
    xml = scene_xml(tmp_path, extra='<texture type="bitmap" id="t"><string name="filename" value="tex.png"/>'
                                    '</texture>')
    motion = cube_motion(tmp_path)
    params = user_scene_params(xml, motion)
    assert set(params["sha256"]) == {os.path.abspath(p) for p in (xml, motion, tmp_path / "tex.png")}
    (tmp_path / "tex.png").write_bytes(b"two")
    assert user_scene_params(xml, motion)["sha256"] != params["sha256"]  # a new config, a new content hash
    cfg = CaptureConfig(scene=USER_SCENE, scene_params=params)
    with pytest.raises(ConfigError, match="tex.png is missing or changed since this capture's config was made"):
        build_scene(cfg)


# --- rendered through a rig, with ground truth -------------------------------------------------------------

def test_render_through_stanford_52_gives_depth_and_ids(tmp_path):
    xml, motion = scene_xml(tmp_path), cube_motion(tmp_path)
    cfg = CaptureConfig(scene=USER_SCENE, scene_params=user_scene_params(xml, motion), duration_s=1 / 60,
                        rig=RigConfig(preset="stanford-52", cameras=4, resolution=(64, 48)),
                        render=RenderConfig(spp=1, gt_spp=1))
    out = tmp_path / "cap"
    render_capture(cfg, str(out), progress=False)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert manifest["object_ids"] == {"0": "none", "1": "backdrop", "2": "cube"}
    assert manifest["scene_config"]["xml"] == os.path.abspath(xml)
    assert set(manifest["scene_config"]["sha256"]) == {os.path.abspath(xml), os.path.abspath(motion)}
    rig = Rig.from_json(json.loads((out / "rig.json").read_text()))
    camera = rig.cameras[manifest["reference_camera"]]
    o, d = pixel_centre_rays(camera, (64, 48))
    s = (BACKDROP_Z_M - o[:, 2]) / d[:, 2]  # ray length to the backdrop plane
    backdrop_z = (s[:, None] * d) @ camera.R[2]
    centres = []
    assert len(manifest["ground_truth"]) >= 2
    for g in manifest["ground_truth"][:2]:
        _, truth, _ = read_exr(str(out / g["path"]))
        z, ids = truth["Z"].ravel(), truth["id"].ravel()
        on = ids == 1
        assert on.mean() > 0.8
        np.testing.assert_allclose(z[on], backdrop_z[on], rtol=DEPTH_RTOL)
        t = g["time_s"] + g["exposure_s"] / 2  # the truth's instant: mid-exposure
        centre = np.array(CUBE_CENTRE_M) + [CUBE_VELOCITY_M_PER_S * t, 0, 0]
        u, v = camera.project(centre[None])[0]
        assert truth["id"][int(v), int(u)] == 2
        rows, cols = np.nonzero(truth["id"] == 2)
        np.testing.assert_allclose([cols.mean() + 0.5, rows.mean() + 0.5], [u, v], atol=0.75)  # a symmetric cube
        centres.append(u)
    assert centres[1] - centres[0] > 2.5  # it moved ≈ 3.2 px between the two instants


def test_the_docs_example_renders_through_the_cli(tmp_path, capsys):
    out = tmp_path / "example"
    rc = main(["render", os.path.join(EXAMPLE, "scene.xml"), "--motion", os.path.join(EXAMPLE, "motion.toml"),
               "--rig", "stanford-52", "--cameras", "2", "--resolution", "32x24", "--spp", "1", "--gt-spp", "1",
               "--duration", "0.001", "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True and manifest["config"]["scene"] == USER_SCENE
    assert manifest["object_ids"] == {"0": "none", "1": "wall", "2": "box", "3": "ball"}


# --- bad input through the CLI -----------------------------------------------------------------------------

def bad_cli_cases(tmp_path) -> dict:
    xml = scene_xml(tmp_path)
    return {
        "malformed-motion": ([xml, "--motion", write(tmp_path / "bad.toml", "[cube]\nvelocity_m_per_s = [1, 0\n")],
                             "is not valid TOML"),
        "mitsuba-cannot-load": ([write(tmp_path / "bad.xml", '<scene version="3.0.0"><shape type="nosuch" id="a"/>'
                                       "</scene>")], "Mitsuba cannot load it: At "),
        "not-xml": ([write(tmp_path / "broken.xml", "<scene version='3.0.0'><shape\n")], "Mitsuba cannot load it"),
        "motion-for-a-missing-shape": ([xml, "--motion", write(tmp_path / "m.toml", "[cub]\nvelocity_m_per_s = "
                                                               "[1, 0, 0]\n")],
                                       r"\[cub\] is not a shape of scene file .*; its shapes are backdrop, cube"),
        "motion-for-a-light": ([xml, "--motion", write(tmp_path / "l.toml", "[lamp]\nvelocity_m_per_s = [1, 0, 0]\n")],
                               "lights do not move"),
        "missing-scene-file": ([str(tmp_path / "nowhere.xml")], "does not exist"),
        "missing-motion-file": ([xml, "--motion", str(tmp_path / "nowhere.toml")], "does not exist"),
        "motion-without-xml": (["fan", "--motion", cube_motion(tmp_path)], "--motion applies to a Mitsuba scene"),
        "set-with-xml": ([xml, "--set", "rev_per_s=3"], "applies to the built-in scenes"),
    }


@pytest.mark.parametrize("case", ["malformed-motion", "mitsuba-cannot-load", "not-xml", "motion-for-a-missing-shape",
                                  "motion-for-a-light", "missing-scene-file", "missing-motion-file",
                                  "motion-without-xml", "set-with-xml"])
def test_bad_input_is_one_line_and_leaves_nothing_complete(case, tmp_path, capfd):
    args, message = bad_cli_cases(tmp_path)[case]
    out = tmp_path / "out"
    rc = main(["render", *args, "--cameras", "1", "--resolution", "8x6", "--out", str(out), "--quiet"])
    err = capfd.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("camarray: error:"), err
    assert re.search(message, lines[0]), lines[0]
    manifest = out / "manifest.json"
    assert not manifest.exists() or json.loads(manifest.read_text()).get("complete") is not True
    assert not out.exists()  # refused before anything was written
