"""The virtual host (`camarray.cameras.host.ArrayHost`) and the sensor pass (`camarray.cameras.sensor_pass.apply_sensors`)
on tiny renders: register access, triggering, fresh noise, and the truth firewall between what the host
commanded and what happened (CVPR04 §3.1: triggers accurate to 200 ns across the array)."""

import json
import math
import os

import numpy as np
import pytest
from conftest import tiny_config

from camarray.cameras.host import ArrayHost
from camarray.cameras.sensor_pass import apply_sensors
from common.errors import SensorError
from sensors.registers import Registers
from simulator.capture import render_capture
from simulator.config import RenderConfig, TimingConfig

PHASES = (0.0, 1.0e-4, 2.5e-4, 4.0e-4)  #: per camera index, seconds (non-negative: no lead)
JITTER_S = TimingConfig().trigger_jitter_s  #: per trigger, ±2 ns
SKEW_MAX_S = TimingConfig().board_skew_max_s  #: between any two boards, 200 ns


@pytest.fixture(scope="module")
def static_dir(module_tmp):
    """A checkerboard (static) through the 2×2 rig, two frame periods, with per-camera trigger phases."""
    d = str(module_tmp("static") / "capture")
    render_capture(tiny_config(scene="checkerboard", duration_s=2 / 30,
                               timing=TimingConfig(phase_offsets_s=PHASES)), d, progress=False)
    return d


@pytest.fixture(scope="module")
def fan_dir(module_tmp):
    """The fan (moving): just long enough that every camera fires once (slot 3 of 4 at 3/120 s)."""
    d = str(module_tmp("fan") / "capture")
    render_capture(tiny_config(scene="fan", duration_s=0.026, render=RenderConfig(spp=1, gt_spp=1)), d,
                   progress=False, ground_truth=False)
    return d


def test_register_writes_read_back(static_dir):
    host = ArrayHost(static_dir)
    before = {k: host.registers(k) for k in range(host.n_cameras)}
    new = Registers(gain=(20, 30, 40), offset=(5, 6, 7), exposure=before[2].exposure, phase_s=0.0)
    assert new != before[2]
    host.set_registers(2, new)
    assert host.registers(2) == new
    assert all(host.registers(k) == before[k] for k in (0, 1, 3))  # only camera 2 was written


def test_exposure_must_match_the_render_on_a_moving_scene(fan_dir):
    host = ArrayHost(fan_dir)
    assert not host.static
    r = host.registers(1)
    with pytest.raises(SensorError, match=r"camera 1: exposure 4 steps differs from the rendered 3"):
        host.set_registers(1, r.with_(exposure=r.exposure + 1))
    assert host.registers(1) == r  # a refused write changes nothing
    host.set_registers(1, r.with_(gain=(30, 30, 30)))  # gains do not change when light is gathered
    assert host.registers(1).gain == (30, 30, 30)


def test_exposure_may_change_on_a_static_scene_and_is_used(static_dir):
    host = ArrayHost(static_dir)
    assert host.static
    r = host.registers(0)
    means = []
    for steps in (1, 3, 6):
        host.set_registers(0, r.with_(exposure=steps))
        assert host.registers(0).exposure == steps
        means.append(host.capture(cameras=[0])[0].mean())
    assert means[0] + 10 < means[1] < means[2] - 10  # more light gathered, brighter frames


def test_capture_returns_8_bit_bayer_frames(static_dir):
    host = ArrayHost(static_dir)
    w, h = host.resolution
    assert (w, h) == (48, 36) and host.n_cameras == 4
    frames = host.capture()
    assert sorted(frames) == [0, 1, 2, 3]
    for raw in frames.values():
        assert raw.dtype == np.uint8 and raw.shape == (h, w)  # one mosaic plane, not RGB
        assert 0 < raw.mean() < 255 and raw.std() > 1
    assert sorted(host.capture(frame=1, cameras=[3])) == [3]
    with pytest.raises(SensorError, match="no frame 5"):
        host.capture(frame=5)
    rgb = host.capture_rgb(cameras=[0])[0]
    assert rgb.dtype == np.uint8 and rgb.shape == (h, w, 3)


def test_each_trigger_has_fresh_noise_and_the_seed_reproduces(static_dir):
    a_host, b_host = ArrayHost(static_dir, seed=3), ArrayHost(static_dir, seed=3)
    regs = Registers(gain=(16, 16, 16), offset=(10, 10, 10), exposure=3)
    for host in (a_host, b_host):
        for k in range(host.n_cameras):
            host.set_registers(k, regs)
    first, second = a_host.capture(), a_host.capture()
    for k in first:
        diff = first[k].astype(int) - second[k].astype(int)
        assert (diff != 0).mean() > 0.2  # fresh temporal noise on every trigger
        assert abs(diff.mean()) < 1.0  # but the same light and the same registers
    again = b_host.capture()  # another host, same sensor seed and registers: the same first trigger
    for k in first:
        np.testing.assert_array_equal(again[k], first[k])
    other = ArrayHost(static_dir, seed=4)
    for k in range(other.n_cameras):
        other.set_registers(k, regs)
    assert any((other.capture()[k] != first[k]).mean() > 0.2 for k in first)  # other cameras, other frames


def test_the_same_seed_is_the_same_physical_array_in_every_capture(static_dir, fan_dir):
    def factory(host):  # the physical camera's own gains and offsets (exposure and phase follow the render)
        return [(host.registers(k).gain, host.registers(k).offset) for k in range(4)]

    a, b = ArrayHost(static_dir, seed=0), ArrayHost(fan_dir, seed=0)
    assert factory(a) == factory(b)
    assert factory(a) != factory(ArrayHost(static_dir, seed=1))


def test_higher_gain_is_brighter(static_dir):
    host = ArrayHost(static_dir)
    r = host.registers(1)
    means = []
    for code in (0, 16, 32, 48):
        host.set_registers(1, r.with_(gain=(code, code, code)))
        means.append(float(np.mean([host.capture(cameras=[1])[1].mean() for _ in range(2)])))
    assert all(b > a + 5 for a, b in zip(means, means[1:], strict=False)), means
    assert means[-1] < 250  # not merely saturating


def test_host_exposes_no_manifest_rig_or_drawn_sensors(static_dir):
    host = ArrayHost(static_dir)
    public = {n for n in dir(host) if not n.startswith("_")}
    for name in ("manifest", "rig", "sensors", "cameras", "frames"):
        assert name not in public
    for name in public:
        value = getattr(host, name)
        if not callable(value):
            assert not isinstance(value, (dict, list)), name  # scalars and tuples only: nothing to leak
    assert host.reference in range(host.n_cameras)
    assert host.cfa == "BGGR"


def _floats(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _floats(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _floats(v)
    elif isinstance(obj, float) and not obj.is_integer():
        yield obj


def _keys(obj):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield k
            yield from _keys(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _keys(v)


def test_host_side_records_commanded_triggers_and_the_render_the_true_ones(static_dir):
    regs = {str(k): {"phase_s": p} for k, p in enumerate(PHASES)}
    host = apply_sensors(static_dir, "ov8610", "raw", seed=0, registers=regs)
    sensor_dir = os.path.join(static_dir, "sensor-ov8610-raw-s0")
    assert os.path.abspath(host["_dir"]) == os.path.abspath(sensor_dir)
    with open(os.path.join(sensor_dir, "manifest.json")) as f:
        host_manifest = json.load(f)
    with open(os.path.join(static_dir, "manifest.json")) as f:
        render = json.load(f)
    fps, n = host_manifest["fps"], host_manifest["cameras"]
    assert (fps, n) == (30.0, 4)
    true = {(e["camera"], e["frame"]): e["trigger_s"] for e in render["frames"]}
    assert len(host_manifest["frames"]) == len(true) == 8
    deviations, jitters = [], []
    for e in host_manifest["frames"]:
        commanded = e["frame"] / fps + e["slot"] / (n * fps) + PHASES[e["camera"]]
        assert e["trigger_s"] == pytest.approx(commanded, abs=1e-12)
        assert e["registers"]["phase_s"] == PHASES[e["camera"]]
        assert e["slot"] == host_manifest["firing_order"].index(e["camera"])
        deviations.append(true[(e["camera"], e["frame"])] - e["trigger_s"])
        jitters.append(deviations[-1] - render["board_skews_s"][e["camera"]])
        assert not ({"commanded_trigger_s", "true_trigger_s", "jitter_s", "board_skew_s"} & set(e))
    assert not ({"board_skews_s", "board_skew_s"} & set(_keys(host_manifest)))  # the skews are truth
    deviations, jitters = np.array(deviations), np.array(jitters)
    assert np.ptp(deviations) <= SKEW_MAX_S + 1e-15  # 200 ns between any two boards (CVPR04 §3.1)
    assert np.ptp(deviations) > 0.1 * SKEW_MAX_S  # each board its own skew, not one common offset
    assert np.count_nonzero(deviations) >= len(deviations) - 1  # (one may be clipped at t = 0)
    assert np.sum(np.abs(jitters) <= JITTER_S + 1e-15) >= len(jitters) - 1  # the rest is a small jitter
    assert np.count_nonzero(jitters) >= len(jitters) - 1

    # the truth firewall: no sensors.json and none of its drawn parameters on the host side
    host_files = [os.path.join(dp, f) for dp, _, fs in os.walk(sensor_dir) for f in fs]
    assert host_files and not any(os.path.basename(p) == "sensors.json" for p in host_files)
    truth_path = os.path.join(static_dir, "truth", "sensor-ov8610-raw-s0", "sensors.json")
    with open(truth_path) as f:
        truth = json.load(f)
    assert sorted(truth["cameras"]) == ["0", "1", "2", "3"]
    drawn = truth["cameras"]["0"]
    secret_keys = set(drawn) - {"factory_registers"}  # a host may read its registers, nothing else
    assert {"prnu", "dsnu_e", "read_noise_e", "conversion_gain_dn_per_e"} <= secret_keys
    assert not (secret_keys | {"sensor_config"}) & set(_keys(host_manifest))
    secret_values = {v for c in truth["cameras"].values()
                     for k, v0 in c.items() if k != "factory_registers" for v in _floats(v0)}
    assert secret_values and not any(math.isclose(v, s, rel_tol=1e-9) for v in _floats(host_manifest)
                                     for s in secret_values)


def test_phase_register_must_match_the_render(fan_dir):
    """A trigger phase changes when light is gathered: on a moving scene it needs a new render, like exposure."""
    host = ArrayHost(fan_dir)
    with pytest.raises(SensorError, match="trigger phase"):
        host.set_registers(1, host.registers(1).with_(phase_s=5e-3))
    with pytest.raises(SensorError, match="phase register"):
        apply_sensors(str(fan_dir), "ov8610", "raw", seed=0, registers={"1": {"phase_s": 5e-3}})


def test_a_released_frame_is_read_again_and_captures_as_before(fan_dir):
    """ArrayHost.release drops a frame's light from memory (a video's frames, once captured); a later capture
    of that frame reads it again: the same light, so the same frame for the same trigger."""
    a, b = ArrayHost(fan_dir), ArrayHost(fan_dir)
    first = a.capture(0, cameras=[0, 1])
    assert {k for k in a._light if k[1] == 0} == {(0, 0), (1, 0)}
    a.release(0)
    assert not any(k[1] == 0 for k in a._light)
    b.capture(0, cameras=[0, 1])  # b's first trigger, as a's was
    again = b.capture(0, cameras=[0, 1])
    a_again = a.capture(0, cameras=[0, 1])  # a's second trigger, its light read again
    assert all(np.array_equal(a_again[k], again[k]) for k in (0, 1))
    assert all(first[k].shape == again[k].shape for k in (0, 1))


def test_an_array_is_drawn_once_per_process_and_each_caller_gets_its_own_sensors():
    """camarray.cameras.sensor_pass.draw_array_sensors: the same rig, resolution, sensor and seed give the
    sensors of a fresh draw, whose patterns are drawn once (shared, read-only) while each caller's objects, and
    their per-exposure caches, are its own; another seed is another array."""
    from camarray.cameras.sensor_pass import draw_array_sensors
    from sensors.camera import draw_sensor
    from sensors.presets import DEFAULT_SENSOR, sensor_preset
    from simulator.config import RigConfig
    from simulator.rig import build_rig

    rig = build_rig(RigConfig(preset="grid", grid_rows=1, grid_cols=2, resolution=(32, 24)), np.random.default_rng(0))
    cfg = sensor_preset(DEFAULT_SENSOR)
    a, b = draw_array_sensors(rig, (32, 24), cfg, 3), draw_array_sensors(rig, (32, 24), cfg, 3)
    seqs = np.random.SeedSequence(3).spawn(2)
    fresh = [draw_sensor(cfg, c.K, (32, 24), np.random.default_rng(s)) for c, s in zip(rig.cameras, seqs, strict=True)]
    for x, y, z in zip(a, b, fresh, strict=True):
        assert x is not y and x.dsnu_e is y.dsnu_e and not x.dsnu_e.flags.writeable
        for name in ("dsnu_e", "prnu", "illumination", "channels", "electron_rate"):
            np.testing.assert_array_equal(getattr(x, name), getattr(z, name))
        assert x.conversion_gain_dn_per_e == z.conversion_gain_dn_per_e and x.response == z.response
    a[0].pixel_weights(1e-3)
    assert getattr(b[0], "_weights_key", None) is None  # a's cache is not b's
    assert not np.array_equal(draw_array_sensors(rig, (32, 24), cfg, 4)[0].dsnu_e, a[0].dsnu_e)
