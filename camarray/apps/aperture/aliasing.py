"""The refocused brick wall's stripes, measured: the sparse aperture's own aliasing, not a bug.

``python -m camarray.apps.aperture.aliasing DIR OUT`` — DIR a calibrated capture of a scene with the brick
backdrop (the fan's, as ``scripts/results.sh`` makes ``results/refocus``). A synthetic aperture of cameras one
step ``b`` apart, focused at Z, lays the copies of a wall at Z_w shifted f·b·(1/Z − 1/Z_w) px from camera to
camera. Where that shift is a whole number n of the wall's brick courses (pitch P m, P·f/Z_w px), the copies
of the horizontal mortar lines land on one another and the out-of-focus wall keeps stripes:

    1/Z_n = (1/Z_w) · (1 + n·P/b)

(the fan at 320×240 through sig05-wide: b = 76.2 mm, P = 75 mm, Z_w = 4.5 m → Z_1 = 2.27 m, beside the focal
stack's 2.22 m). The sweep refocuses the capture at ``count`` depths, measures the stripes' amplitude (the
luma's vertical Fourier component at the course frequency, relative to its mean) with every camera and with
every other row and column of cameras (step 2b: its stripes move to the depths its own step predicts), and
writes ``aliasing.json`` and ``aliasing.png`` (amplitude against depth, the predicted depths marked, and the
sum of the aperture's N rows of copies, |sin(πNs)/(N sin(πs))| for a shift of s courses per row, scaled to the
measured peak: its sidelobes are the faint stripes between the peaks).
"""

from __future__ import annotations

import os
import sys

import numpy as np

from camarray.apps.common import load_views
from camarray.apps.depth.run import camera_step_m
from common.errors import ConfigError, SensorError
from common.jsonio import write_json
from pipeline.aperture.refocus import FocalPlane, refocus

__all__ = ["aliasing_sweep", "stripe_amplitude", "aliasing_depths_m", "row_sum_amplitude"]

LUMA = np.array([0.299, 0.587, 0.114])


def stripe_amplitude(image: np.ndarray, period_px: float) -> float:
    """The amplitude of ``image``'s horizontal stripes of ``period_px``: the magnitude of its luma's vertical
    Fourier component at 1/period (averaged over the columns, pixels no camera saw left out), over the mean."""
    y = np.asarray(image, float) @ LUMA
    cols = np.isfinite(y).all(0)
    y = y[:, cols]
    rows = np.arange(y.shape[0])[:, None]
    component = (y - y.mean(0)) * np.exp(-2j * np.pi * rows / period_px)
    return float(2 * np.abs(component.mean(0)).mean() / y.mean())


def aliasing_depths_m(wall_m: float, pitch_m: float, step_m: float, z_range: tuple[float, float]) -> list[float]:
    """The depths 1/Z_n = (1/Z_w)(1 + n·P/b), n = 1, 2, …, that lie in ``z_range`` (m)."""
    out, n = [], 1
    while (z := 1.0 / ((1.0 / wall_m) * (1 + n * pitch_m / step_m))) >= z_range[0]:
        if z <= z_range[1]:
            out.append(z)
        n += 1
    return out


def row_sum_amplitude(shift_periods: np.ndarray, rows: int) -> np.ndarray:
    """What is left of stripes after averaging ``rows`` copies each shifted ``shift_periods`` periods from the
    last: |sin(π·N·s) / (N·sin(π·s))| (the Dirichlet kernel; 1 at whole periods, sidelobes between)."""
    s = np.asarray(shift_periods, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.abs(np.sin(np.pi * rows * s) / (rows * np.sin(np.pi * s)))
    return np.where(np.abs(np.sin(np.pi * s)) < 1e-12, 1.0, d)


def aliasing_sweep(directory: str, out: str, near_m: float = 1.8, far_m: float = 3.2, count: int = 57) -> dict:
    import scenes  # noqa: PLC0415 — the evaluation side: the wall's distance and brick pitch are the scene's
    from evaluation.truth import load_config  # noqa: PLC0415
    from scenes.backdrop import BRICK_M, MORTAR_M  # noqa: PLC0415

    if not os.path.isfile(os.path.join(directory, "manifest.json")):
        raise ConfigError(f"{directory} is not a render; give a calibrated capture of the fan (scripts/results.sh "
                          "makes out/refocus-fan)")
    cfg = load_config(directory)
    scene = scenes.scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    wall_m = getattr(scene, "backdrop_distance_m", None)
    if wall_m is None:
        raise ConfigError(f"{directory} renders {cfg.scene}, which has no brick backdrop; use a capture of the fan")
    views, cal, host = load_views(directory, 0)
    pitch_m, f = BRICK_M[1] + MORTAR_M, host.focal_length_px
    period_px = pitch_m * f / wall_m
    step = camera_step_m(cal.positions_m)
    grid = {k: np.round(np.asarray(p[:2], float) / step).astype(int) for k, p in cal.positions_m.items()}
    apertures = {"every camera": (sorted(views), step),
                 "every other row and column": (sorted(k for k in views if k in grid and not (grid[k] % 2).any()),
                                                2 * step)}
    depths = np.linspace(near_m, far_m, count)
    result = {"kind": "camarray-refocus-aliasing", "source": directory, "wall_m": wall_m,
              "course_pitch_m": pitch_m, "focal_length_px": f, "course_period_px": period_px,
              "depths_m": depths.tolist(), "apertures": {}}
    for name, (cams, b) in apertures.items():
        amplitude = [stripe_amplitude(refocus({k: views[k] for k in cams}, cal, FocalPlane(float(z)))[0], period_px)
                     for z in depths]
        rows = len({int(grid[k][1]) for k in cams})  # the aperture's rows: the copies the stripes add over
        model = row_sum_amplitude(b * (wall_m / depths - 1) / pitch_m, rows) * max(amplitude)
        result["apertures"][name] = {"cameras": len(cams), "rows": rows, "step_m": b, "amplitude": amplitude,
                                     "row_sum_model": model.tolist(),
                                     "predicted_m": aliasing_depths_m(wall_m, pitch_m, b, (near_m, far_m)),
                                     "peak_m": float(depths[int(np.argmax(amplitude))])}
    os.makedirs(out, exist_ok=True)
    _plot(out, result)
    write_json(os.path.join(out, "aliasing.json"), result)
    return result


def _plot(out: str, result: dict) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    for (name, a), colour in zip(result["apertures"].items(), ("tab:blue", "tab:orange"), strict=True):
        ax.plot(result["depths_m"], a["amplitude"], color=colour,
                label=f"{name}: {a['cameras']} cameras, step {a['step_m'] * 1e3:.1f} mm; predicted peaks "
                      f"{', '.join(f'{z:.2f}' for z in a['predicted_m'])} m")
        ax.plot(result["depths_m"], a["row_sum_model"], color=colour, ls=":", lw=1,
                label=f"the sum of {a['rows']} rows' copies, scaled to the peak")
        for z in a["predicted_m"]:
            ax.axvline(z, color=colour, ls="--", lw=0.9)
    ax.set_xlabel("focus depth, m")
    ax.set_ylabel("wall stripes' amplitude (relative)")
    ax.set_title(f"brick courses ({result['course_period_px']:.1f} px) through the refocused aperture; dashed: "
                 "predicted 1/Z = (1/Z_w)(1 + n·P/b)", fontsize=8)
    fig.legend(loc="outside lower center", ncols=1, fontsize=7)
    ax.grid(alpha=0.3)
    fig.savefig(os.path.join(out, "aliasing.png"), dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m camarray.apps.aperture.aliasing DIR OUT (DIR: a calibrated capture of the fan)",
              file=sys.stderr)
        return 2
    try:
        r = aliasing_sweep(argv[0], argv[1])
    except (ConfigError, SensorError, OSError) as exc:
        print(f"camarray aliasing: error: {exc}", file=sys.stderr)
        return 2
    for name, a in r["apertures"].items():
        print(f"{name}: stripes peak at {a['peak_m']:.3f} m; predicted "
              f"{', '.join(f'{z:.3f}' for z in a['predicted_m'])} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
