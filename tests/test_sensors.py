"""The sensor model: statistics, fixed patterns, vignetting, mosaic, invertibility, registers, MPEG-2."""

import numpy as np
import pytest

from common.errors import SensorError
from evaluation.metrics import psnr_db
from sensors.camera import draw_sensor, relative_illumination
from sensors.cfa import DEMOSAIC_METHODS, cfa_channels, demosaic, mosaic
from sensors.model import electrons, expose, invert, mean_electrons
from sensors.presets import sensor_preset
from sensors.registers import Registers
from sensors.response import ResponseCurve, apply_response, invert_response
from sensors.stream import decode_mpeg2, encode_mpeg2, stream_info

K = np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]])
RES = (64, 48)
Z_4SIGMA = 4.0  # statistical tests fail with probability ≈ 6e-5 each


def cam(preset="ov8610", seed=0, **kw):
    cfg = sensor_preset(preset).replace(**kw) if kw else sensor_preset(preset)
    return draw_sensor(cfg, K, RES, np.random.default_rng(seed))


def test_electrons_are_poisson_plus_gaussian():
    c = cam(prnu=0.0, dsnu_e=0.0, row_noise_e=0.0)
    n, mu, t = 200_000, 400.0, 1e-3
    c.prnu, c.dsnu_e = np.zeros(n), np.zeros(n)
    e = electrons(c, np.full(n, mu), t, np.random.default_rng(3))
    mean = mu + c.dark_current_e_per_s * t
    var = mean + c.read_noise_e**2
    assert abs(e.mean() - mean) < Z_4SIGMA * np.sqrt(var / n)
    assert abs(e.var() - var) < Z_4SIGMA * var * np.sqrt(2 / n)


def test_shot_noise_exact_at_low_counts():
    c = cam(read_noise_e=0.0, dark_current_e_per_s=0.0, prnu=0.0, dsnu_e=0.0, row_noise_e=0.0)
    c.read_noise_e = 0.0
    n, mu = 100_000, 0.7
    c.prnu, c.dsnu_e = np.zeros(n), np.zeros(n)
    e = electrons(c, np.full(n, mu), 1e-3, np.random.default_rng(4))
    assert np.all(e == np.round(e))  # whole electrons
    for k in range(4):
        p = np.exp(-mu) * mu**k / np.prod(range(1, k + 1))
        assert abs((e == k).mean() - p) < Z_4SIGMA * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize("lam", [0.0, 0.3, 4.0, 60.0, 2500.0, 40_000.0])
def test_poisson_by_inversion_draws_the_poisson_distribution(lam):
    """χ² of the counts against Poisson(λ) over its central bins (each expecting ≥ 50), from λ = 0 to a full
    well: the inversion is exact wherever it starts."""
    from scipy import stats

    from sensors.model import poisson_by_inversion

    n = 100_000
    k = poisson_by_inversion(np.random.default_rng(11).random(n), np.full(n, lam))
    assert np.all(k == np.round(k)) and k.min() >= 0
    if lam == 0:
        assert not k.any()
        return
    lo, hi = stats.poisson.ppf([1e-3, 1 - 1e-3], lam).astype(int)
    edges = np.unique(np.linspace(lo, hi + 1, 40).astype(int))
    observed = np.histogram(k, np.concatenate([[-0.5], edges[1:-1] - 0.5, [np.inf]]))[0]
    cdf = stats.poisson.cdf(edges[1:-1] - 1, lam)
    expected = n * np.diff(np.concatenate([[0.0], cdf, [1.0]]))
    chi2 = float(((observed - expected) ** 2 / expected).sum())
    assert chi2 < stats.chi2.ppf(1 - 1e-4, len(expected) - 1), (lam, chi2)


def test_the_proven_start_gives_the_counts_of_the_exact_steps():
    """The Cornish–Fisher start kept where one exact CDF value and P(K = k) prove it (sensors.model.
    poisson_by_inversion) gives every count that the exact steps from that start give: at λ from 0 to a full
    well with u down to 1e-12 and up to 1 − 1e-14 (the start is least sure there) and at the ends of a step (u
    set to the CDF itself at the count), and past PROVEN_MAX_LAMBDA, where the margin is not taken as proof."""
    from scipy import special

    from sensors.model import _settle, cornish_fisher_start, poisson_by_inversion

    rng = np.random.default_rng(5)
    lam = np.concatenate([np.zeros(500), rng.random(20_000) * 3, rng.random(20_000) * 300, rng.random(20_000) * 4e4])
    u = rng.random(lam.size)
    u[::3] = rng.random(u[::3].size) * 1e-12
    u[1::3] = 1 - rng.random(u[1::3].size) * 1e-14
    edge = np.arange(lam.size) % 7 == 0  # u exactly at P(K ≤ k) for a count near the mean: a tie at the step
    u[edge] = special.pdtr(np.floor(lam[edge]), lam[edge])
    huge = 10.0 ** rng.uniform(8.5, 10, 2_000)  # exact steps only
    lam, u = np.concatenate([lam, huge]), np.concatenate([u, rng.random(huge.size)])
    np.testing.assert_array_equal(poisson_by_inversion(u, lam), _settle(cornish_fisher_start(u, lam), lam, u))


def test_a_render_that_differs_in_its_last_bits_keeps_the_frames_noise():
    """Two CPUs' renders differ in their last bits (Dr.Jit compiles for the host: AVX2 against AVX-512 gave
    79 % of an 80×60 fan frame different, by up to 7e-5 relative). The frame's noise must follow the radiance
    continuously: counts move by at most one electron, and the read noise after them takes the same draws. A
    sampler whose number of draws depends on μ (NumPy's rejection sampler) re-randomised the whole frame."""
    c = cam(prnu=0.0, dsnu_e=0.0)
    n = 200_000
    c.prnu, c.dsnu_e = np.zeros(n), np.zeros(n)
    mu = np.random.default_rng(1).uniform(0, 3000, n)
    nudged = mu * (1 + np.random.default_rng(2).uniform(-7e-5, 7e-5, n))
    a = electrons(c, mu, 1e-3, np.random.default_rng(5))
    b = electrons(c, nudged, 1e-3, np.random.default_rng(5))
    moved = np.abs(a - b)
    assert moved.max() <= 1 + 1e-9, moved.max()
    assert (moved > 1e-9).mean() < 0.1  # at μ ≈ 1500 a 0.05 e⁻ shift moves about 5 % of counts


def dark_mean(c, frames, seed):
    rng = np.random.default_rng(seed)
    zero = np.zeros(RES[::-1] + (3,))
    return np.mean([expose(c, zero, c.factory_registers.with_(exposure=20), rng).linear_dn
                    for _ in range(frames)], axis=0)


def test_fixed_patterns_fixed_across_frames_and_differ_across_cameras():
    a = cam(seed=1, dsnu_e=40.0, read_noise_e=5.0)
    b = cam(seed=2, dsnu_e=40.0, read_noise_e=5.0)
    def pattern(c, seed):  # the dark image minus each CFA channel's mean (the offsets differ by design)
        d = dark_mean(c, 30, seed)
        for ch in range(3):
            d[c.channels == ch] -= d[c.channels == ch].mean()
        return d

    a1, a2, b1 = pattern(a, 10), pattern(a, 11), pattern(b, 12)
    same = np.corrcoef(a1.ravel(), a2.ravel())[0, 1]
    other = np.corrcoef(a1.ravel(), b1.ravel())[0, 1]
    assert same > 0.9 and abs(other) < 0.15


def test_vignetting_is_cos4_at_known_field_angles():
    ill = relative_illumination(K, RES, lens_falloff=0.0)
    for u, v in [(32, 24), (63, 24), (0, 0), (45, 40)]:
        x, y = (u + 0.5 - 32) / 100, (v + 0.5 - 24) / 100
        theta = np.arctan(np.hypot(x, y))
        assert ill[v, u] == pytest.approx(np.cos(theta) ** 4, rel=1e-12)
    with_falloff = relative_illumination(K, RES, lens_falloff=0.2)
    assert with_falloff[0, 0] == pytest.approx(ill[0, 0] * (1 - 0.2 * (31.5**2 + 23.5**2) / (32**2 + 24**2)))


def test_mosaic_keeps_each_pixels_own_channel():
    ch = cfa_channels("BGGR", 4, 4)
    assert ch.tolist() == [[2, 1, 2, 1], [1, 0, 1, 0], [2, 1, 2, 1], [1, 0, 1, 0]]
    rgb = np.random.default_rng(0).random((6, 8, 3))
    m = mosaic(rgb, "RGGB")
    assert m[0, 0] == rgb[0, 0, 0] and m[0, 1] == rgb[0, 1, 1] and m[1, 1] == rgb[1, 1, 2]
    c = cam("ideal")
    mu = mean_electrons(c, rgb[:48, :64] if rgb.shape[0] >= 48 else np.resize(rgb, (48, 64, 3)), 1e-3)
    radiance = np.resize(rgb, (48, 64, 3))
    expected = np.einsum("hwi,hwi->hw", radiance, c.electron_rate[c.channels]) * 1e-3 * c.illumination
    np.testing.assert_allclose(mean_electrons(c, radiance, 1e-3), expected, rtol=1e-5)
    assert mu.shape == (48, 64)
    out = demosaic(mosaic(radiance, "BGGR"), "BGGR", "bilinear")
    own = np.take_along_axis(out, cfa_channels("BGGR", 48, 64)[..., None], 2)[..., 0]
    inner = (slice(1, -1), slice(1, -1))  # colour-demosaicing's bilinear filters the border samples too
    np.testing.assert_allclose(own[inner], mosaic(radiance, "BGGR")[inner], atol=1e-9)  # keeps its sample
    yy, xx = np.mgrid[0:48, 0:64]
    smooth = np.stack([0.2 + 0.01 * xx, 0.3 + 0.005 * yy, 0.5 + 0.002 * (xx + yy)], axis=-1)
    for method in DEMOSAIC_METHODS:  # every method reconstructs a smooth image (away from the border)
        rec = demosaic(mosaic(smooth, "BGGR"), "BGGR", method)
        assert np.abs(rec - smooth)[4:-4, 4:-4].max() < 0.01, method


@pytest.mark.parametrize("preset", ["ideal", "ov8610"])
def test_noise_free_is_deterministic_and_invertible(preset):
    c = cam(preset, noise=False)
    reg = Registers((8, 8, 8), (16, 16, 16), 3)
    radiance = np.random.default_rng(5).uniform(0.05, 0.5, RES[::-1] + (3,))
    a = expose(c, radiance, reg, np.random.default_rng(1)).raw
    b = expose(c, radiance, reg, np.random.default_rng(2)).raw
    assert np.array_equal(a, b)
    own = mean_electrons(c, radiance, 1.0) / c.illumination  # electrons/s per pixel, on-axis units
    recovered = invert(c, a, reg)
    usable = (a > 20) & (a < 230)
    step = 1.0 / (c.conversion_gain_dn_per_e * reg.gains()[1] * reg.exposure_s)  # 1 DN in e⁻/s
    assert usable.mean() > 0.5
    assert np.abs(recovered - own)[usable].max() < 1.5 * step


def test_response_curve_shape_and_inverse():
    r = ResponseCurve("ov8610-knee", 16.0, 240.0, 0.03, 255.0)
    y = np.linspace(-200, 600, 5000)
    out = apply_response(y, r)
    assert np.all(np.diff(out) >= 0) and out.min() >= 0 and out.max() <= 255
    inside = (y > -50) & (y < 400)
    assert np.all(np.diff(out[inside]) > 0)  # strictly increasing over the range that matters
    mid = (y > 40) & (y < 220)
    assert np.abs(out[mid] - y[mid]).max() < 1.0  # close to linear in the middle
    top = apply_response(np.array([245.0, 250.0, 300.0]), r)
    assert top[0] < 245 and top[1] < 250 and top[2] < 255  # compressive near the top
    assert apply_response(np.array([8.0]), r)[0] > 8  # and near the bottom
    np.testing.assert_allclose(invert_response(out[inside], r), y[inside], atol=0.05)


def test_uncalibrated_cameras_disagree():
    white = np.full(RES[::-1] + (3,), 0.4)
    means = []
    for seed in range(6):
        c = cam(seed=seed)
        raw = expose(c, white, c.factory_registers, np.random.default_rng(seed)).raw
        means.append([raw[c.channels == ch].mean() for ch in range(3)])
    means = np.array(means)
    assert (means.max(0) - means.min(0)).min() > 15  # DN: every channel differs visibly between cameras


@pytest.mark.parametrize("kw,match", [({"gain": (64, 8, 8)}, "gain"), ({"offset": (8, -1, 8)}, "offset"),
                                      ({"exposure": 0}, "exposure"), ({"exposure": 200}, "exposure"),
                                      ({"gain": (1.5, 8, 8)}, "gain"), ({"phase_s": 0.05}, "phase")])
def test_register_ranges(kw, match):
    with pytest.raises(SensorError, match=match):
        Registers(**kw)


def test_exposure_steps():
    assert Registers.exposure_steps(615e-6) == 3
    with pytest.raises(SensorError, match="multiple of 205"):
        Registers.exposure_steps(300e-6)


def test_unknown_preset():
    with pytest.raises(SensorError, match="unknown sensor preset"):
        sensor_preset("nope")


def test_mpeg2_round_trip_and_compression():
    """640×480 at 30 fps, 4 Mb/s: the paper's ≈ 17.5–18:1 against 8-bit raw, with a usable PSNR."""
    import cv2

    rng = np.random.default_rng(0)
    base = cv2.resize((rng.random((30, 40, 3)) * 255).astype(np.uint8), (640, 480), interpolation=cv2.INTER_CUBIC)
    frames = [np.roll(base, 2 * i, axis=1) for i in range(30)]
    data = encode_mpeg2(frames, 30, 4_000_000)
    decoded = decode_mpeg2(data)
    assert len(decoded) == 30
    info = stream_info(data)
    ratio_es, ratio_file = 30 * 640 * 480 / info.es_bytes, 30 * 640 * 480 / len(data)
    psnr = min(psnr_db(a, b) for a, b in zip(frames, decoded, strict=True))
    print(f"MPEG-2 at 4 Mb/s: compression {ratio_es:.1f}:1 (file {ratio_file:.1f}:1), min PSNR {psnr:.1f} dB")
    assert 17.5 < ratio_file < ratio_es < 18.5 and psnr > 30  # the paper: ≈ 17.5–18:1; 4 Mb/s of VGA: 18.4:1


def noisy_moving_texture(n=30, w=320, h=240, noise=8.0, seed=0):
    """A texture panning 3 px a frame under fresh Gaussian noise: hard to compress, as the rendered fan is."""
    import cv2

    rng = np.random.default_rng(seed)
    base = cv2.resize((rng.random((h // 16, w // 16 + n, 3)) * 255).astype(np.uint8), (w + 3 * n, h),
                      interpolation=cv2.INTER_CUBIC).astype(float)
    return [np.clip(base[:, 3 * i:3 * i + w] + rng.normal(0, noise, (h, w, 3)), 0, 255).astype(np.uint8)
            for i in range(n)]


# 1 Mb/s at 320×240: the bits per pixel of 4 Mb/s at 640×480; I-frame only needs more (at 1 Mb/s even the
# coarsest quantiser makes 37 kbit pictures of this texture, 12 % over the 33 kbit a frame allows)
@pytest.mark.parametrize("n,noise,gop,rate", [(30, 8.0, 12, 1_000_000), (9, 12.0, 12, 1_000_000),
                                              (30, 8.0, 1, 2_000_000)])
def test_mpeg2_delivers_the_set_rate(n, noise, gop, rate):
    """The elementary stream carries the set rate × the clip's duration (within 5 %; FFmpeg's one-pass rate
    control alone overshot short clips by ≈ 10 %), mostly as picture data, and the file a little more."""
    frames = noisy_moving_texture(n, noise=noise)
    info = stream_info(encode_mpeg2(frames, 30, rate, gop))
    assert info.frames == n
    assert abs(info.bitrate_bps(30) / rate - 1) < 0.05, info
    assert info.stuffing_bytes < 0.1 * info.es_bytes, info  # the encoder's own pictures, not padding
    assert info.file_bytes > info.es_bytes and info.bitrate_bps(30, "file") > info.bitrate_bps(30)


def test_mpeg2_intra_only_and_gop():
    """--intra-only (GOP 1): every picture an I-frame (SIG05 §3.1: "I-frame only video"), and it decodes;
    the default GOP: an I-frame every 12."""
    import io

    import av

    frames = noisy_moving_texture(30)
    intra = encode_mpeg2(frames, 30, 2_000_000, gop=1)
    assert stream_info(intra).picture_types == "I" * 30
    with av.open(io.BytesIO(intra), format="mpeg") as c:
        decoded = list(c.decode(video=0))
    assert len(decoded) == 30 and all(f.key_frame for f in decoded)
    assert min(psnr_db(a, f.to_ndarray(format="rgb24")) for a, f in zip(frames, decoded, strict=True)) > 20
    assert stream_info(encode_mpeg2(frames, 30, 1_000_000)).picture_types == ("I" + "P" * 11) * 2 + "I" + "P" * 5
    with pytest.raises(SensorError, match="GOP"):
        encode_mpeg2(frames, 30, 1_000_000, gop=0)


def test_mpeg2_same_frames_same_bytes():
    frames = noisy_moving_texture(12)
    for gop in (12, 1):
        assert encode_mpeg2(frames, 30, 1_000_000, gop) == encode_mpeg2(frames, 30, 1_000_000, gop)
    assert encode_mpeg2(frames, 30, 1_000_000, 1) != encode_mpeg2(frames, 30, 1_000_000, 12)
