"""EMVA 1288 conformance: the reference implementation recovers the configured sensor parameters."""

import json
import os
import subprocess

import numpy as np
import pytest

from sensors.presets import sensor_preset
from sensors.ptc import OFFSET_DN, simulate_ptc
from sensors.response import ResponseCurve, apply_response

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EMVA_PYTHON = os.path.join(REPO, ".venv-emva", "bin", "python")
DRIVER = os.path.join(REPO, "tests", "emva", "driver.py")
RELATIVE_TOLERANCE = 0.03  # "within a few percent"
SATURATION_TOLERANCE = 0.12  # EMVA's saturation is the variance peak: 3–11 % below the clip point
#: percentage points between the reference's LE and the noise-free curve's: the noise of the step means widens the
#: measured range (over seeds 1–8 with each shot-noise sampler, NumPy's and the inversion: LE min −0.26 … −0.04,
#: max 0.00 … 0.26; mean ± sd −0.13 ± 0.05 and 0.11 ± 0.06); 0.35 is the mean plus 4 sd (it was 0.25, which
#: seed 3 failed with one sampler and seed 7 with the other)
LE_TOLERANCE_POINTS = 0.35


def reference(descriptor: str) -> dict:
    assert os.path.exists(EMVA_PYTHON), "no .venv-emva: run `make test` (scripts/setup.sh creates it)"
    p = subprocess.run([EMVA_PYTHON, DRIVER, descriptor], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


@pytest.fixture(scope="module")
def linear_run(module_tmp):
    out = str(module_tmp("ptc_linear"))
    truth = simulate_ptc(sensor_preset("ov8610").replace(response="linear"), camera=3, seed=7, out=out)
    return truth, reference(os.path.join(out, truth["descriptor"]))


@pytest.mark.parametrize("key", ["K_DN_per_e", "QE_percent", "sigma_d_e", "DSNU_e", "PRNU_percent",
                                 "dark_current_e_per_s"])
def test_reference_recovers_configured_parameters(linear_run, key):
    truth, got = linear_run
    assert got[key] == pytest.approx(truth[key], rel=RELATIVE_TOLERANCE), (key, truth[key], got[key])


def test_saturation_and_linearity_of_linear_sensor(linear_run):
    truth, got = linear_run
    assert got["saturation_capacity_e"] == pytest.approx(truth["saturation_capacity_e"], rel=SATURATION_TOLERANCE)
    assert truth["steps"] >= 50
    assert max(abs(got["LE_min_percent"]), abs(got["LE_max_percent"])) < 0.4


def expected_linearity_error(truth: dict, descriptor: str, saturation_dn: float) -> tuple[float, float]:
    """EMVA 1288's LE — a 1/Y-weighted line through (μ_p, μ_y − μ_y.dark) over 5–95 % of the saturation
    signal ``saturation_dn`` — of the noise-free configured curve, at the dataset's own exposure steps."""
    curve = ResponseCurve(**truth["response_curve"])
    k, eta, dark = truth["K_DN_per_e"], truth["QE_percent"] / 100, truth["dark_current_e_per_s"]
    with open(descriptor) as f:
        steps = [line.split()[1:] for line in f if line.startswith("b ")][:-1]  # [:-1]: not the stack
    t = np.array([float(ns) for ns, _ in steps]) * 1e-9
    x = np.array([float(p) for _, p in steps])
    black = OFFSET_DN + k * dark * t
    y = apply_response(black + k * eta * x, curve) - apply_response(black, curve)
    sel = (y >= 0.05 * saturation_dn) & (y <= 0.95 * saturation_dn)
    b, a = np.polynomial.polynomial.polyfit(x[sel], y[sel], 1, w=1 / y[sel])
    dev = 100 * (y[sel] - (a * x[sel] + b)) / (a * x[sel] + b)
    return float(dev.min()), float(dev.max())


def test_nonlinearity_shows_in_linearity_error(tmp_path, linear_run):
    out = str(tmp_path)
    truth = simulate_ptc(sensor_preset("ov8610"), camera=3, seed=7, out=out)
    got = reference(os.path.join(out, truth["descriptor"]))
    lo, hi = expected_linearity_error(truth, os.path.join(out, truth["descriptor"]),
                                      got["saturation_mean_DN"] - OFFSET_DN)
    print(f"LE expected {lo:.2f} … {hi:.2f} %, reference {got['LE_min_percent']:.2f} … {got['LE_max_percent']:.2f} %")
    assert got["LE_min_percent"] == pytest.approx(lo, abs=LE_TOLERANCE_POINTS)
    assert got["LE_max_percent"] == pytest.approx(hi, abs=LE_TOLERANCE_POINTS)
    # the nonlinear sensor's LE range exceeds the linear one's by at least half the configured curve's own range
    # (seeds 1–8, the inversion sampler: linear 0.23–0.58, nonlinear minus linear 0.36–0.92 where the curve's own
    # range is 0.43–1.04; "twice the linear range", the check before, failed on seed 7's linear 0.58)
    _, lin = linear_run
    excess = (got["LE_max_percent"] - got["LE_min_percent"]) - (lin["LE_max_percent"] - lin["LE_min_percent"])
    assert hi - lo > 0.3, "camera 3's curve of this seed is too nearly linear to show in the LE"
    assert excess > 0.5 * (hi - lo), (excess, hi - lo)
