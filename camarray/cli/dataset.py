"""``camarray dataset``: many samples, rendered and captured on Dask, resumable (:mod:`camarray.dataset.build`)."""

from __future__ import annotations

import os

from camarray.cli.options import check_writable
from common.errors import ConfigError

__all__ = ["add_parsers"]

# Each command imports its application when it runs, not when the parser is built: `camarray --help` and
# every bad-option error stay fast. import-linter still sees these edges.


def add_parsers(sub) -> dict:
    p = sub.add_parser("dataset", help="a dataset: every scene × rig × sensor × variation of a TOML config, "
                                       "rendered and captured on Dask; run it again to resume")
    p.add_argument("config", help="dataset config (TOML; example: docs/examples/dataset.toml)")
    p.add_argument("--out", default=None, help="dataset directory (default out/datasets/<config name>)")
    p.add_argument("--workers", type=int, default=1,
                   help="local Dask workers, one single-threaded render each (default %(default)s)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.1:8786 (its workers must see --out)")
    p.add_argument("--scheduler-timeout", type=float, default=10.0, metavar="S",
                   help="how long --scheduler has to answer, s (default %(default)s)")
    p.add_argument("--threads", type=int, default=None,
                   help="Dr.Jit threads per task (default: the cores / --workers)")
    p.add_argument("--print-job-script", action="store_true",
                   help="with [cluster] kind = \"slurm\": print the SLURM job script and stop")
    p.add_argument("--overwrite", action="store_true",
                   help="when --out holds a dataset of another config, delete it and start again")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return {"dataset": _dataset}


def _dataset(args) -> int:
    from camarray.dataset.build import run_dataset  # noqa: PLC0415
    from camarray.dataset.config import load_dataset_config  # noqa: PLC0415

    spec = load_dataset_config(args.config)
    if args.print_job_script:
        from camarray.dataset.slurm import job_script  # noqa: PLC0415

        print(job_script(spec.cluster))
        return 0
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers} must be at least 1")
    if args.threads is not None and args.threads < 1:
        raise ConfigError(f"--threads {args.threads} must be at least 1")
    out = args.out or os.path.join("out", "datasets", os.path.splitext(os.path.basename(args.config))[0])
    check_writable(out)
    index = run_dataset(spec, out, args.workers, args.scheduler, progress=not args.quiet,
                        threads_per_task=args.threads, scheduler_timeout_s=args.scheduler_timeout,
                        overwrite=args.overwrite)
    s = index["_stats"]
    before = f" ({s['samples_done_before']} were already complete)" if s["samples_done_before"] else ""
    n = len(index["samples"])
    print(f"camarray: dataset {out}: {n} sample{'s' * (n != 1)} complete{before} in {s['wall_s']:.1f} s; "
          f"index {out}/dataset.json")
    return 0
