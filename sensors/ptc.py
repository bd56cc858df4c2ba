"""EMVA 1288 photon-transfer measurement of one simulated camera (``camarray sensor ptc``).

As a test lab would measure a real camera (EMVA Standard 1288, release 4.0):
uniform monochromatic illumination of the bare sensor (no lens: no
vignetting) at ``WAVELENGTH_NM``, constant irradiance, an **exposure-time
sweep** of ``STEPS`` register settings from the minimum to past saturation,
two bright and two dark frames per step, and a stack of ``STACK`` bright and
``STACK`` dark frames at ≈ 50 % of saturation for the spatial
non-uniformities. Frames go through the full sensor model (photon shot noise,
dark current, DSNU/PRNU, full well, read/row noise, gain/offset registers,
response curve, ADC). A colour sensor is measured per CFA channel: the images
are the pixels of one green site of the Bayer pattern.

Output: ``EMVA1288descriptor.txt`` + ``images/*.png`` in the format of the
reference implementation (exposure in ns, mean photons per pixel), and
``truth.json`` with the configured values. Measuring at analog gain
``GAIN_CODE`` keeps the dark noise ≥ 0.5 DN, below which 8-bit quantisation
makes σ_d and DSNU unmeasurable (``tests/emva/README.md``).
"""

from __future__ import annotations

import json
import os

import numpy as np

from common.errors import SensorError
from sensors.camera import draw_sensor
from sensors.model import expose_electrons
from sensors.presets import SensorConfig
from sensors.registers import EXPOSURE_MAX_STEPS, EXPOSURE_STEP_S, Registers, analog_gain
from sensors.spectral import LIGHT_SPEED_M_S, PLANCK_J_S

__all__ = ["simulate_ptc", "check_ptc", "WAVELENGTH_NM", "STEPS", "STACK", "GAIN_CODE", "MIN_SIZE", "MAX_SIZE"]

WAVELENGTH_NM = 530.0  #: EMVA 1288 recommends narrow-band light; green LED centre, nm
STEPS = 60  #: exposure steps (EMVA 1288: at least 50)
STACK = 16  #: frames per spatial stack
GAIN_CODE = 16  #: analog gain ×2 during the measurement
OFFSET_DN = 20  #: black level during the measurement (dark frames stay above 0)
SATURATE_AT = 0.8  #: fraction of the exposure range where the sensor saturates
MIN_SIZE = 8  #: smallest region side, px: 4×4 images of one green site, where K, QE, σ_d, DSNU and PRNU all come out
MAX_SIZE = (640, 480)  #: the whole sensor, px (OV8610 datasheet: 640×480 VGA)


def check_ptc(camera: int, seed: int, size: tuple[int, int]) -> None:
    """Refuse, before anything is written, a measurement that cannot be made: the region must be even (the
    images are one site of each 2×2 CFA tile, and the descriptor gives their size as half the region's),
    between ``MIN_SIZE`` and the whole sensor; camera and seed index ``SeedSequence`` children (≥ 0)."""
    w, h = size
    if w % 2 or h % 2 or not (MIN_SIZE <= w <= MAX_SIZE[0] and MIN_SIZE <= h <= MAX_SIZE[1]):
        raise SensorError(f"--size {w}x{h}: the region must have even sides of {MIN_SIZE}..{MAX_SIZE[0]} x "
                          f"{MIN_SIZE}..{MAX_SIZE[1]} px (whole 2x2 CFA tiles on the sensor), e.g. --size 128x128")
    if camera < 0:
        raise SensorError(f"--camera {camera} must be ≥ 0")
    if seed < 0:
        raise SensorError(f"--seed {seed} must be non-negative")


def simulate_ptc(cfg: SensorConfig, camera: int, seed: int, out: str, size: tuple[int, int] = (128, 128)) -> dict:
    """Write an EMVA 1288 dataset for camera ``camera`` of the array (sensor drawn as in a capture)."""
    check_ptc(camera, seed, size)
    w, h = size
    seq = np.random.SeedSequence(seed).spawn(camera + 1)[camera]
    cam = draw_sensor(cfg, np.array([[1e3, 0, w / 2], [0, 1e3, h / 2], [0, 0, 1.0]]), size,
                      np.random.default_rng(seq))
    cam.illumination = np.ones((h, w))  # the bare sensor: no lens
    site = _green_site(cfg.cfa)
    qe = float(np.interp(WAVELENGTH_NM, cam.wavelengths_nm, cam.qe[:, 1]))
    k_sys = cam.conversion_gain_dn_per_e * analog_gain(GAIN_CODE)
    top = 2**cfg.bits - 1
    sat_e = min(cfg.full_well_e, (top - OFFSET_DN) / k_sys)
    max_s = EXPOSURE_MAX_STEPS * Registers().exposure_s / Registers().exposure
    photons_per_s = sat_e / qe / (SATURATE_AT * max_s)
    steps = np.unique(np.round(np.geomspace(1, EXPOSURE_MAX_STEPS, STEPS + 20)).astype(int))
    steps = np.unique(np.r_[steps, np.round(np.linspace(1, EXPOSURE_MAX_STEPS, STEPS)).astype(int)])
    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1288, camera]))
    lines = ["v 4.0", f"n {cfg.bits} {w // 2} {h // 2}"]

    def frames(step: int, bright: bool, count: int, tag: str) -> list[str]:
        reg = Registers((GAIN_CODE,) * 3, (OFFSET_DN,) * 3, int(step))
        mu_e = np.full((h, w), qe * photons_per_s * reg.exposure_s if bright else 0.0)
        names = []
        for i in range(count):
            raw = expose_electrons(cam, mu_e, reg, rng).raw[site[0]::2, site[1]::2]
            name = f"images/{tag}_{step:03d}_{'b' if bright else 'd'}{i:02d}.png"
            _write(os.path.join(out, name), raw)
            names.append(f"i {name}")
        return names

    for step in steps:
        t_ns = f"{_exposure_ns(step):d}"
        photons = photons_per_s * step * EXPOSURE_STEP_S
        lines += [f"b {t_ns} {photons:.6f}", *frames(step, True, 2, "t"), f"d {t_ns}", *frames(step, False, 2, "t")]
    mid = int(steps[np.argmin(np.abs(steps - 0.5 * SATURATE_AT * EXPOSURE_MAX_STEPS))])
    spatial_ns = f"{_exposure_ns(mid) + 1:d}"  # its own exposure key (1 ns apart) so it is not a temporal pair
    lines += [f"b {spatial_ns} {photons_per_s * mid * EXPOSURE_STEP_S:.6f}", *frames(mid, True, STACK, "s"),
              f"d {spatial_ns}", *frames(mid, False, STACK, "s")]
    with open(os.path.join(out, "EMVA1288descriptor.txt"), "w") as f:
        f.write("\n".join(lines) + "\n")

    green = (slice(site[0], None, 2), slice(site[1], None, 2))
    truth = {
        "sensor": cfg.name, "camera": camera, "seed": seed, "bits": cfg.bits, "response": cfg.response,
        "wavelength_nm": WAVELENGTH_NM, "gain_code": GAIN_CODE, "steps": len(steps),
        "K_DN_per_e": k_sys,
        "QE_percent": 100 * qe,
        "sigma_d_e": float(np.hypot(cam.read_noise_e, cfg.row_noise_e)),
        "DSNU_e": float(cam.dsnu_e[green].std()),
        "PRNU_percent": float(100 * cam.prnu[green].std()),
        "dark_current_e_per_s": cam.dark_current_e_per_s,
        "irradiance_w_per_m2": photons_per_s * PLANCK_J_S * LIGHT_SPEED_M_S / (WAVELENGTH_NM * 1e-9)
        / cfg.pixel_pitch_m**2,
        "saturation_capacity_e": float(sat_e),
        "full_well_e": cfg.full_well_e,
        "response_curve": vars(cam.response),
        "descriptor": "EMVA1288descriptor.txt",
    }
    with open(os.path.join(out, "truth.json"), "w") as f:
        json.dump(truth, f, indent=1)
    return truth


def _exposure_ns(step) -> int:
    """An exposure of ``step`` register steps in whole nanoseconds (the descriptor's unit and key)."""
    return round(int(step) * EXPOSURE_STEP_S * 1e9)


def _green_site(cfa: str) -> tuple[int, int]:
    """(row, col) of the first green site in the 2×2 CFA tile."""
    i = cfa.index("G")
    return divmod(i, 2)


def _write(path: str, image: np.ndarray) -> None:
    import cv2  # noqa: PLC0415

    if not cv2.imwrite(path, image):
        raise OSError(f"could not write {path}")

