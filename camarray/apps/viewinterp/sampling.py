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
        _plot(plot_dir, holes, phases, samples, period, dt)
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


def _plot(out: str, holes: np.ndarray, phases: dict, samples: dict, period: float, dt_s: float) -> None:
    """``sampling-xt.png``: the middle row's samples in (x, t) per pattern (SIG05 fig. 9), frame boundaries
    drawn; ``sampling-xy.png``: every camera's trigger phase on the grid, with its colour bar in ms."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    row = holes[:, 0] == holes[len(holes) // 2, 0]  # one row of cameras, as fig. 9's linear array
    n_frames = SAMPLED_FRAMES
    fig, axes = plt.subplots(1, len(PATTERNS), figsize=(4.2 * len(PATTERNS), 3.4), sharey=True, layout="constrained")
    for ax, name in zip(axes, PATTERNS, strict=True):
        s = samples[name].reshape(n_frames, len(holes), 3)[:, row].reshape(-1, 3)
        for f in range(n_frames + 1):  # frame boundaries
            ax.axhline(f * period * dt_s * 1e3, color="0.8", lw=0.8)
        ax.scatter(s[:, 0], s[:, 2] * dt_s * 1e3, s=14, color="tab:blue" if name == "synchronous" else "tab:orange")
        ax.set_title(f"{name}: the middle row's samples", fontsize=9)
        ax.set_xlabel("x, camera spacings")
        ax.grid(alpha=0.2)
    axes[0].set_ylabel(f"t, ms ({n_frames} frames; grey: frame starts)")
    fig.savefig(os.path.join(out, "sampling-xt.png"), dpi=110)
    plt.close(fig)
    rows, cols = holes.max(0) + 1
    fig, axes = plt.subplots(1, len(PATTERNS), figsize=(4.2 * len(PATTERNS), 3.2), layout="constrained")
    for ax, name in zip(axes, PATTERNS, strict=True):
        grid = np.full((rows, cols), np.nan)
        grid[holes[:, 0], holes[:, 1]] = phases[name] * period * dt_s * 1e3
        im = ax.imshow(grid, cmap="viridis", vmin=0, vmax=period * dt_s * 1e3, interpolation="nearest")
        ax.set_title(f"{name}: trigger phase", fontsize=9)
        ax.set_xlabel("camera column")
        ax.set_ylabel("camera row")
    fig.colorbar(im, ax=axes, fraction=0.02, pad=0.01).set_label("trigger phase, ms after the first")
    fig.savefig(os.path.join(out, "sampling-xy.png"), dpi=110)
    plt.close(fig)
