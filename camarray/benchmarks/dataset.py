"""``camarray bench dataset``: scale-out of ``camarray dataset`` on this machine, 1 vs 2 workers.

The same dataset (2 scenes × 2 variations of the fan and the balloon through 52 cameras, each capture in
parts of 13 cameras) is generated from nothing twice in temporary directories: with one Dask worker, then
with two, each worker one single-threaded render process at a time. Efficiency per worker is
T₁ / (2·T₂), measured on the whole command (cluster start and the last task's tail included); the target
is ≥ 0.8. The task reports split each task's wall time into its process start (Python, Mitsuba, the scene)
and its work, and the gap between the workers' busy time and the run's wall time is the scheduler's and the
tail's share — the figures docs/scale-out.md extrapolates to 100 nodes from.
"""

from __future__ import annotations

import os
import tempfile
import time

__all__ = ["run_dataset_benchmark", "bench_config", "du_bytes"]

CAMERAS_PER_TASK = 13


def bench_config(resolution: tuple[int, int], cameras: int | None) -> str:
    w, h = resolution
    rig = f"cameras = {cameras}\n" if cameras else ""
    return f"""
[dataset]
seed = 1
duration_s = 0.034
cameras_per_task = {CAMERAS_PER_TASK}

[render]
spp = 1

[[scene]]
name = "fan"
[[scene]]
name = "balloon"

[[rig]]
preset = "stanford-52"
resolution = [{w}, {h}]
{rig}
[[sensor]]
preset = "ov8610"
stream = "raw"

[vary]
"render.static_reuse" = [true, false]
"""


def du_bytes(root: str) -> int:
    return sum(os.path.getsize(os.path.join(d, n)) for d, _, names in os.walk(root) for n in names)


def run_dataset_benchmark(resolution: tuple[int, int], cameras: int | None = None) -> dict:
    from camarray.dataset.build import run_dataset  # noqa: PLC0415
    from camarray.dataset.config import load_dataset_config  # noqa: PLC0415

    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.toml")
        with open(path, "w") as f:
            f.write(bench_config(resolution, cameras))
        spec = load_dataset_config(path)
        for workers in (1, 2):
            out = os.path.join(tmp, f"w{workers}")
            t0 = time.perf_counter()
            index = run_dataset(spec, out, workers=workers, progress=False, threads_per_task=1)
            wall = time.perf_counter() - t0
            reports = index["_stats"]["reports"]
            parts = [r for r in reports if r["kind"] == "part"]
            busy = sum(r["wall_s"] for r in reports)
            runs[workers] = {
                "wall_s": wall, "tasks": len(reports), "part_tasks": len(parts),
                "task_wall_s_mean": busy / len(reports),
                "part_render_s_mean": sum(r["render_s"] for r in parts) / len(parts),
                "process_start_s_mean": sum(r["wall_s"] - r["render_s"] for r in parts) / len(parts),
                "finish_s_mean": sum(r["wall_s"] for r in reports if r["kind"] == "finish")
                / max(1, len(reports) - len(parts)),
                "busy_fraction": busy / (workers * wall),
                "bytes_written": du_bytes(out), "samples": len(index["samples"]),
                "peak_rss_bytes_max": max(r.get("peak_rss_bytes", 0) for r in reports),
            }
    t1, t2 = runs[1]["wall_s"], runs[2]["wall_s"]
    return {"resolution": list(resolution), "cameras": cameras or 52, "cameras_per_task": CAMERAS_PER_TASK,
            "cpu_count": os.cpu_count(), "workers_1": runs[1], "workers_2": runs[2],
            "speedup": t1 / t2, "efficiency_per_worker": t1 / (2 * t2), "target_efficiency": 0.8,
            "meets_target": t1 / (2 * t2) >= 0.8}
