"""``camarray sampling``: the time step of SIG05 eq. 1 for a rig and a scene, and how well synchronous,
staggered and tiled triggers sample (x, y, t) (§5.1, figs. 9–10); ``--plot DIR`` draws the samples.

Prints Δt, the frame period in Δt, each pattern's nearest-sample distance (mean, 95th percentile, max over
random views; spatial Euclidean + temporal, in camera spacings and Δt) and writes, with ``--plot``:

* ``DIR/sampling-xt.png``: fig. 9's (x, t) plot of one row of cameras over three frames, one panel per pattern;
* ``DIR/sampling-xy.png``: each camera's trigger phase over the array, one panel per pattern (the (x, y, t)
  samples seen from above: colour is t within the frame);
* ``DIR/sampling.json``: the numbers;
* ``DIR/<pattern>.toml``: the rig as a rig file (:mod:`simulator.rig_file`) whose cameras carry that pattern's
  trigger phases — ``camarray render --rig DIR/staggered.toml …`` renders with them.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from camarray.apps.pictures import contact_sheet, write_png
from common.errors import ConfigError
from common.jsonio import write_json
from pipeline.viewinterp.sampling import (
    PATTERNS,
    default_q,
    nearest_sample_distance,
    normalised_samples,
    staggered_phases,
    synchronous_phases,
    tiled_phases,
    time_step_s,
)
from simulator.config import RIG_PRESET_TABLE
from simulator.layouts import grid_holes

__all__ = ["run_sampling", "write_rig_file", "SAMPLED_FRAMES"]

SAMPLED_FRAMES = 3  #: frames of samples; the views scored lie in the middle one
PLOT_SIZE = (720, 360)  #: one (x, t) panel, px
SEED = 0  #: the random views the coverage is measured at


def _grid(preset: str) -> tuple[np.ndarray, np.ndarray, float]:
    """The preset's holes (row, col), their positions (m, centred) and spacing."""
    if preset not in RIG_PRESET_TABLE or RIG_PRESET_TABLE[preset].grid is None:
        grids = [k for k, v in RIG_PRESET_TABLE.items() if v.grid is not None]
        raise ConfigError(f"--rig {preset!r}: sampling needs a grid rig; choose one of {', '.join(grids)}")
    p = RIG_PRESET_TABLE[preset]
    holes = np.array(grid_holes(*p.grid))
    pos = (holes[:, ::-1] - holes[:, ::-1].mean(0)) * p.spacing_m
    return holes, pos, p.spacing_m


def run_sampling(preset: str, z_near_m: float, plane_m: float, speed_m_s: float, fps: float,
                 q: int | None = None, plot_dir: str | None = None) -> dict:
    holes, pos, spacing = _grid(preset)
    try:
        dt = time_step_s(spacing, z_near_m, plane_m, speed_m_s)
        phases = {"synchronous": synchronous_phases(len(holes)), "staggered": staggered_phases(len(holes), q),
                  "tiled": tiled_phases(holes)}
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    frame = 1.0 / fps
    period = frame / dt
    rng = np.random.default_rng(SEED)
    out = {"rig": preset, "cameras": len(holes), "spacing_m": spacing, "z_near_m": z_near_m, "plane_m": plane_m,
           "speed_m_s": speed_m_s, "fps": fps, "time_step_s": dt, "frame_period_in_time_steps": period,
           "q": default_q(len(holes)) if q is None else q, "tile_stagger_s": frame / 9, "patterns": {}}
    samples = {}
    for name in PATTERNS:
        samples[name] = normalised_samples(pos, phases[name], spacing, dt, frame, SAMPLED_FRAMES)
        out["patterns"][name] = nearest_sample_distance(samples[name], (period, 2 * period), rng)
    if plot_dir:
        os.makedirs(plot_dir, exist_ok=True)
        _plot(plot_dir, holes, phases, samples, period)
        write_json(os.path.join(plot_dir, "sampling.json"), out)
        for name in PATTERNS:
            write_rig_file(os.path.join(plot_dir, f"{name}.toml"), preset, pos, phases[name] * frame, plane_m)
    return out


def write_rig_file(path: str, preset: str, positions_m: np.ndarray, phases_s: np.ndarray, plane_m: float) -> None:
    """The grid preset as a rig file: its lens, its aim (converging on the plane, as the preset does), every
    camera's position and trigger phase."""
    p = RIG_PRESET_TABLE[preset]
    lens = {k: v for k, v in dataclasses.asdict(p.lens).items() if v is not None and v != 0}
    lines = [f"# {preset} with trigger phases (camarray sampling)", f'name = "{preset}-{os.path.basename(path)[:-5]}"',
             f"object_distance_m = {plane_m!r}"]
    if p.converge:
        lines.append(f"converge_m = {plane_m!r}")
    lines += ["", "[lens]", *(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"' for k, v in lens.items())]
    for (x, y), phase in zip(positions_m, phases_s, strict=True):
        lines += ["", "[[camera]]", f"position_m = [{float(x)!r}, {float(y)!r}, 0.0]", f"phase_s = {float(phase)!r}"]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def _plot(out: str, holes: np.ndarray, phases: dict, samples: dict, period: float) -> None:
    import cv2  # noqa: PLC0415

    w, h = PLOT_SIZE
    row = holes[:, 0] == holes[len(holes) // 2, 0]  # one row of cameras, as fig. 9's linear array
    n_frames = SAMPLED_FRAMES
    xt = []
    for name in PATTERNS:
        img = np.full((h, w, 3), 255, np.uint8)
        s = samples[name].reshape(n_frames, len(holes), 3)[:, row].reshape(-1, 3)
        x0, x1 = s[:, 0].min() - 0.5, s[:, 0].max() + 0.5
        t1 = n_frames * period
        for f in range(n_frames + 1):  # frame boundaries
            y = int(h - 20 - (h - 40) * f * period / t1)
            cv2.line(img, (0, y), (w, y), (210, 210, 210), 1)
        for x, _, t in s:
            c = (int((x - x0) / (x1 - x0) * (w - 20)) + 10, int(h - 20 - (h - 40) * t / t1))
            cv2.circle(img, c, 5, (200, 60, 20) if name != "synchronous" else (30, 30, 200), -1, cv2.LINE_AA)
        cv2.putText(img, "x (camera spacings) ->", (10, h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                    cv2.LINE_AA)
        cv2.putText(img, f"t (time steps), {n_frames} frames", (10, 44), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0),
                    1, cv2.LINE_AA)
        xt.append(img[..., ::-1])
    write_png(os.path.join(out, "sampling-xt.png"), contact_sheet(xt, list(PATTERNS), cols=3))
    rows, cols = holes.max(0) + 1
    cell = 40
    xy = []
    for name in PATTERNS:
        grid = np.zeros((rows, cols))
        grid[holes[:, 0], holes[:, 1]] = phases[name]
        img = cv2.applyColorMap((grid * 255 / max(grid.max(), 1e-9) if grid.max() > 0 else grid).astype(np.uint8),
                                cv2.COLORMAP_VIRIDIS)
        xy.append(cv2.resize(img, (cols * cell, rows * cell), interpolation=cv2.INTER_NEAREST)[..., ::-1])
    write_png(os.path.join(out, "sampling-xy.png"), contact_sheet(xy, [f"{p}: phase" for p in PATTERNS], cols=3))
