"""``camarray dataset``: many samples rendered and captured on Dask distributed, resumable after a kill.

Each sample (:mod:`camarray.dataset.config`) is a capture rendered in parts (:mod:`simulator.parts`): one
task per part — (sample, camera range, frame range), keyed by the content hash of its inputs — then one task
that assembles the sample's capture, runs the sensor pass and writes ``sample.json`` with
``"complete": true``. Every task runs in a fresh Python process (``python -m camarray.dataset.task``) on a
Dask worker, so one render per process: a leak or a crash stays in it, and its memory is returned when it
ends. Parts are written to a temporary directory and renamed into place; a sample counts only when its
``sample.json`` says so (Kubric's pattern); ``dataset.json`` lists every sample and says ``"complete": true``
only when all are. Killed at any point and run again, the same command skips what is complete and ends with
the same bytes as an uninterrupted run.

Layout::

    OUT/dataset.json                 kind camarray-dataset: seed, config, samples [{id, scene, rig, sensor,
                                     variation, seed, path, complete}], complete
    OUT/samples/sNNNN/sample.json    kind camarray-sample: its config, sensor settings, capture and sensor
                                     directories, frame and camera counts, complete
    OUT/samples/sNNNN/capture/       a camarray capture (camarray render) with its sensor pass
                                     (camarray capture) inside it
    OUT/samples/sNNNN/preview.png    the first host frame of every camera

Clusters: an embedded ``LocalCluster`` (``--workers N``, the default), an existing scheduler
(``--scheduler tcp://HOST:8786``; its workers must see OUT at the same path and have camarray installed), or
SLURM through dask-jobqueue (``[cluster] kind = "slurm"``, see ``docs/scale-out.md``).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
import time

from camarray.dataset.config import DatasetSpec, Sample
from common.errors import ConfigError
from common.jit import THREADS_ENV
from common.jsonio import read_json, write_json
from common.progress import progress_bar
from simulator.config import to_dict
from simulator.parts import Part, part_dir, part_is_done, plan_parts, start

__all__ = ["run_dataset", "DATASET_KIND", "SAMPLE_KIND", "check_dataset_out", "connect", "sample_is_done",
           "SCHEDULER_TIMEOUT_S"]

DATASET_KIND = "camarray-dataset"
SAMPLE_KIND = "camarray-sample"
DATASET_VERSION = 1
SCHEDULER_TIMEOUT_S = 10.0  #: how long an existing scheduler has to answer, s
#: tries of a task beyond its first: a task whose process fails is run again this many times (Dask's
#: ``retries``), and one whose worker dies under it is given to another worker as often (Dask's
#: ``distributed.scheduler.allowed-failures``); then its sample is reported as failed and the rest go on
TASK_RETRIES = 2
PR_SET_PDEATHSIG = 1  #: prctl(2): the signal a process receives when its parent dies (Linux)


class TaskFailed(ConfigError):
    """A dataset task's process failed; the message carries its last line (and the fix, where it names one)."""


def _index(spec: DatasetSpec, done: set[str]) -> dict:
    return {"kind": DATASET_KIND, "version": DATASET_VERSION, "complete": len(done) == len(spec.samples),
            "seed": spec.seed, "config": spec.raw,
            "cameras_per_task": spec.cameras_per_task, "frames_per_task": spec.frames_per_task,
            "samples": [{"id": s.id, **s.describe, "seed": s.seed, "path": f"samples/{s.id}",
                         "complete": s.id in done} for s in spec.samples]}


def check_dataset_out(out: str, spec: DatasetSpec, overwrite: bool = False) -> None:
    """Refuse an ``out`` that is a file, holds something else, or holds a dataset of another config — unless
    ``overwrite``: a dataset of another config (and only a camarray dataset) is then deleted, and said so."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError(f"--out {out} is a file; choose a directory for the dataset")
    if not os.path.isdir(out) or not os.listdir(out):
        return
    found = read_json(os.path.join(out, "dataset.json"), ConfigError,
                      f"--out {out} exists and is not a camarray dataset; choose a new directory")
    if not isinstance(found, dict) or found.get("kind") != DATASET_KIND:
        raise ConfigError(f"--out {out} exists and is not a camarray dataset; choose a new directory")
    if found.get("config") != json.loads(json.dumps(spec.raw)) or found.get("seed") != spec.seed:
        if not overwrite:
            raise ConfigError(f"--out {out} holds a dataset of another config; choose a new directory, or give "
                              "--overwrite to delete it and start again")
        print(f"camarray dataset: --overwrite: deleting {out}, a dataset of another config", file=sys.stderr)
        for name in os.listdir(out):
            path = os.path.join(out, name)
            (shutil.rmtree if os.path.isdir(path) and not os.path.islink(path) else os.remove)(path)


def check_tasks_fit(spec: DatasetSpec, workers: int) -> None:
    """Refuse, before any work, a task that cannot fit in its worker's share of this machine's memory (each
    worker renders one part at a time: memory per worker is bounded by the largest part)."""
    from simulator.capture import available_memory_bytes, render_memory_bytes  # noqa: PLC0415

    have = available_memory_bytes()
    if have is None:
        return
    for sample in spec.samples:
        for part in plan_parts(sample.config, spec.cameras_per_task, spec.frames_per_task):
            need = render_memory_bytes(part.config(sample.config))
            if need * workers > have:
                raise ConfigError(f"sample {sample.id}: a task of {len(part.cameras)} cameras needs ≈ "
                                  f"{need / 2**30:.1f} GiB, more than the {have / workers / 2**30:.1f} GiB each of "
                                  f"{workers} workers has here; lower [dataset] cameras_per_task or set "
                                  "frames_per_task, or use fewer --workers")


def sample_dir(out: str, sample: Sample) -> str:
    return os.path.join(out, "samples", sample.id)


def sample_is_done(out: str, sample: Sample) -> bool:
    try:
        with open(os.path.join(sample_dir(out, sample), "sample.json")) as f:
            m = json.load(f)
    except (OSError, ValueError):
        return False
    return bool(m.get("complete")) and m.get("config") == json.loads(json.dumps(to_dict(sample.config)))


def connect(workers: int, scheduler: str | None, cluster: dict | None = None,
            timeout_s: float = SCHEDULER_TIMEOUT_S):
    """A Dask client: to ``scheduler`` (an address) if given, else a SLURM cluster if the config's
    ``[cluster]`` asks for one, else an embedded LocalCluster of ``workers`` single-threaded processes."""
    import dask  # noqa: PLC0415 — Dask is slow to import
    from dask.distributed import Client, LocalCluster  # noqa: PLC0415

    dask.config.set({"distributed.scheduler.allowed-failures": TASK_RETRIES})  # a dead worker's task: retried

    if scheduler:
        try:
            return Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError, ValueError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"--scheduler {scheduler} did not answer within {timeout_s:g} s ({first}); "
                              "start it (dask scheduler; dask worker ADDRESS) or leave --scheduler out for a "
                              "local cluster") from None
    if cluster and cluster.get("kind", "local") == "slurm":
        from camarray.dataset.slurm import slurm_cluster  # noqa: PLC0415

        return Client(slurm_cluster(cluster))
    if workers < 1:
        raise ConfigError(f"--workers {workers} must be at least 1")
    local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                         silence_logs=logging.CRITICAL)  # a failed task is reported by us, in one line
    return Client(local)


def run_task(kind: str, payload: dict, threads: int) -> dict:
    """Run one dataset task in a fresh Python process (one render per process); return its report."""
    env = {**os.environ, THREADS_ENV: str(threads),  # Dr.Jit's and OpenCV's (camarray.dataset.task)
           **{v: str(threads) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "camarray.dataset.task", kind], input=json.dumps(payload),
                          capture_output=True, text=True, env=env, preexec_fn=_die_with_parent)
    if proc.returncode != 0:  # raised: Dask runs it again (retries), then the parent says it in one line
        lines = [ln for ln in (proc.stderr or proc.stdout).splitlines() if ln.strip()]
        raise TaskFailed(f"{kind} task of {payload.get('sample', '?')} failed (exit {proc.returncode}): "
                         f"{lines[-1] if lines else 'no output'}")
    report = json.loads(proc.stdout.strip().splitlines()[-1]) if proc.stdout.strip() else {}
    return {**report, "kind": kind, "wall_s": time.perf_counter() - t0}


def _die_with_parent() -> None:
    """In the task's process, before it runs: be killed with the worker that started it (a worker killed
    mid-task leaves no render running on behind it; its task is run again on another worker)."""
    import ctypes  # noqa: PLC0415
    import signal  # noqa: PLC0415

    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _part_payload(out: str, sample: Sample, part: Part) -> dict:
    return {"sample": sample.id, "config": to_dict(sample.config), "capture": os.path.join(sample_dir(out, sample),
            "capture"), "part": {"cameras": list(part.cameras), "frames": list(part.frames),
                                 "ground_truth": part.ground_truth}}


def _finish_payload(out: str, spec: DatasetSpec, sample: Sample) -> dict:
    return {"sample": sample.id, "dir": sample_dir(out, sample), "config": to_dict(sample.config),
            "sensor": sample.sensor, "describe": sample.describe, "seed": sample.seed,
            "cameras_per_task": spec.cameras_per_task, "frames_per_task": spec.frames_per_task,
            "pipeline": spec.pipeline}


def run_dataset(spec: DatasetSpec, out: str, workers: int = 1, scheduler: str | None = None,
                progress: bool = True, threads_per_task: int | None = None,
                scheduler_timeout_s: float = SCHEDULER_TIMEOUT_S, overwrite: bool = False) -> dict:
    """Generate (or finish) the dataset ``spec`` in ``out``; return its index with ``_stats`` (task reports).
    ``overwrite``: a dataset of another config in ``out`` is deleted first (:func:`check_dataset_out`)."""
    check_dataset_out(out, spec, overwrite)
    if scheduler is None and not spec.cluster:
        check_tasks_fit(spec, workers)
    done = {s.id for s in spec.samples if sample_is_done(out, s)}
    todo = [s for s in spec.samples if s.id not in done]
    reports: list[dict] = []
    t0 = time.perf_counter()
    client = connect(workers, scheduler, spec.cluster, scheduler_timeout_s) if todo else None  # before any file
    os.makedirs(out, exist_ok=True)
    write_json(os.path.join(out, "dataset.json"), _index(spec, done))
    if client is not None:
        threads = threads_per_task or max(1, (os.cpu_count() or 1) // max(1, workers))
        try:
            reports = _submit_and_wait(client, spec, out, todo, done, threads, progress)
        finally:
            client.close()
            if client.cluster is not None:
                client.cluster.close()
    if spec.pipeline:  # the stages' scores of every sample, for people (the report draws them too); before
        # the index that says the dataset is complete
        from camarray.report.dataset import scores_markdown  # noqa: PLC0415
        from common.jsonio import write_atomic  # noqa: PLC0415

        write_atomic(os.path.join(out, "scores.md"), scores_markdown(out).encode())
    index = _index(spec, done)
    write_json(os.path.join(out, "dataset.json"), index)
    index["_stats"] = {"reports": reports, "wall_s": time.perf_counter() - t0, "samples_done_before":
                       len(spec.samples) - len(todo)}
    return index


def _submit_and_wait(client, spec: DatasetSpec, out: str, todo: list[Sample], done: set[str], threads: int,
                     progress: bool) -> list[dict]:
    from dask.distributed import as_completed  # noqa: PLC0415

    futures, finishing, owners = [], {}, {}
    for sample in todo:
        capture = os.path.join(sample_dir(out, sample), "capture")
        parts = plan_parts(sample.config, spec.cameras_per_task, spec.frames_per_task)
        start(capture, sample.config, parts)
        part_futures = [client.submit(run_task, "part", _part_payload(out, sample, p), threads,
                                      key=f"part-{p.key(sample.config)}", pure=False, retries=TASK_RETRIES)
                        for p in parts if not part_is_done(part_dir(capture, sample.config, p))]
        finish = client.submit(_after, part_futures, "finish", _finish_payload(out, spec, sample), threads,
                               key=f"finish-{sample.id}-{parts[0].key(sample.config)}", pure=False,
                               retries=TASK_RETRIES)
        futures += part_futures + [finish]
        finishing[finish.key] = sample
        owners.update({f.key: sample for f in [*part_futures, finish]})
    bar = progress_bar("camarray dataset", "task", total=len(futures)) if progress else None
    reports, failed = [], {}
    try:
        for fut in as_completed(futures):
            if fut.status != "finished":  # failed after its retries (or its parts did): the others go on
                sample = owners[fut.key]
                failed.setdefault(sample.id, _failure(fut))
                if bar is not None:
                    bar.update(1)
                continue
            report = fut.result()
            reports.append(report)
            if fut.key in finishing:
                done.add(finishing[fut.key].id)
                write_json(os.path.join(out, "dataset.json"), _index(spec, done))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if failed:
        first = next(iter(failed.items()))
        raise TaskFailed(f"{len(failed)} of {len(todo)} samples failed after {1 + TASK_RETRIES} tries each "
                         f"({', '.join(failed)}; {first[0]}: {first[1]}); the other samples are complete: fix it and "
                         "run the same command again to finish")
    return reports


def _failure(fut) -> str:
    """One line on why a task failed: its own error, or its worker's death (Dask's KilledWorker)."""
    try:
        exc = fut.exception()
    except Exception as exc_of_exception:  # noqa: BLE001 — the scheduler's own failure, said as it is
        exc = exc_of_exception
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if isinstance(exc, TaskFailed) else f"{type(exc).__name__}: {text}"


def _after(parts: list, kind: str, payload: dict, threads: int) -> dict:
    """Run a task once the tasks it was given (Dask resolves them first; a failed one fails this) have
    finished."""
    return run_task(kind, payload, threads)

