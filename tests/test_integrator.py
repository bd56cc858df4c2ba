"""The all-emitter direct integrator: the same light as Mitsuba's path tracer, far less noise."""

import numpy as np
import pytest

import scenes
from simulator.constants import OBJECT_DISTANCE_M
from simulator.mitsuba_scene import MitsubaScene


def _render(scene_name: str, integrator: str, spp: int, seed: int, max_depth: int = 4) -> np.ndarray:
    scene = scenes.make_scene(scene_name, OBJECT_DISTANCE_M)
    backend = MitsubaScene(scene, max_depth=max_depth, integrator=integrator)
    mi = backend.mi
    backend.set_time(0.0)
    sensor = mi.load_dict({
        "type": "perspective", "fov": 30,
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[0, 0, 1], up=[0, -1, 0]),
        "film": {"type": "hdrfilm", "width": 128, "height": 96, "rfilter": {"type": "box"}},
    })
    return np.array(mi.render(backend.mi_scene, sensor=sensor, spp=spp, seed=seed))


@pytest.mark.parametrize("scene_name", ["fan", "balloon"])
def test_direct_matches_path_in_the_mean_with_less_noise(scene_name):
    """Per-pixel means agree within their noise; the direct estimator's noise is ≥ 2.5× lower at 16 spp
    (measured 4.0× fan, 2.8× balloon at this size; 6× on the fan at 320×240).

    Means: over 96×128 pixels at 256 spp each, the path tracer's pixel noise is ≈ 0.47/√64 ≈ 6 % and the
    mean over all pixels ≈ 0.2 % — 1.5 % allows the interreflection the direct integrator leaves out
    (measured 0.1 % fan, 0.4 % balloon)."""
    path = _render(scene_name, "path", 256, 1)
    direct = _render(scene_name, "direct", 256, 2)
    assert abs(direct.mean() / path.mean() - 1) < 0.015
    path16 = _render(scene_name, "path", 16, 3)
    direct16 = _render(scene_name, "direct", 16, 4)
    noise_path = np.sqrt(np.mean((path16 - direct) ** 2))
    noise_direct = np.sqrt(np.mean((direct16 - direct) ** 2))
    assert noise_direct * 2.5 < noise_path


def test_direct_sees_lights_and_smooth_specular_highlights():
    """The balloon's smooth coat reflects the key light: only the BSDF sample can find that path; the
    brightest pixels agree with the path tracer's."""
    path = _render("balloon", "path", 256, 5)
    direct = _render("balloon", "direct", 256, 6)
    hi = path.max(axis=-1) > np.percentile(path.max(axis=-1), 99.5)
    assert direct[hi].mean() == pytest.approx(path[hi].mean(), rel=0.15)


@pytest.mark.parametrize("integrator", ["direct", "path"])
def test_a_translucent_leaf_reflects_and_transmits_lambertian_light(integrator):
    """A translucent quad (reflectance ρ, transmittance τ) seen from the front: lit only from the front it
    shows ρ·E/π, lit only from behind τ·E/π (E/π a white Lambertian's radiance there: scenes.lighting)."""
    from scenes.base import Material, Scene, SceneObject
    from scenes.geometry import rectangle
    from scenes.lighting import light_for_white_level

    rho, tau = (0.3, 0.5, 0.2), (0.1, 0.4, 0.05)
    quad = rectangle(1.0, 1.0, (0.0, 0.0, 2.0))
    leaf = SceneObject("leaf", 1, quad.vertices, quad.faces, Material("translucent", rgb=rho, transmittance=tau))
    out = {}
    for side, (centre, normal) in {"front": ((0.0, -0.8, 1.2), (0.0, 0.0, -1.0)),
                                   "back": ((0.0, -0.8, 2.8), (0.0, 0.0, 1.0))}.items():
        light = light_for_white_level(centre, (0.0, 0.0, 2.0), (0.3, 0.3), 0.5, normal)
        backend = MitsubaScene(Scene("leaf", [leaf], [light], ambient=(0.0, 0.0, 0.0), distance_m=2.0),
                               integrator=integrator)
        mi = backend.mi
        backend.set_time(0.0)
        sensor = mi.load_dict({
            "type": "perspective", "fov": 4,
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[0, 0, 1], up=[0, -1, 0]),
            "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}}})
        out[side] = np.array(mi.render(backend.mi_scene, sensor=sensor, spp=256, seed=1)).reshape(-1, 3).mean(0)
    np.testing.assert_allclose(out["front"], 0.5 * np.array(rho), rtol=0.03)
    np.testing.assert_allclose(out["back"], 0.5 * np.array(tau), rtol=0.03)
