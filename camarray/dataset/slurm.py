"""SLURM through dask-jobqueue: a dataset config's ``[cluster]`` table, ``kind = "slurm"``.

::

    [cluster]
    kind = "slurm"
    jobs = 100                  # SLURM jobs (nodes) to ask for
    [cluster.slurm]             # dask_jobqueue.SLURMCluster's arguments, as its documentation gives them
    queue = "normal"
    account = "camarray"
    cores = 16                  # per job
    processes = 16              # Dask workers per job: one single-threaded render each
    memory = "64GB"
    walltime = "04:00:00"
    worker_extra_args = ["--lifetime", "3h50m", "--lifetime-stagger", "5m"]   # leave before the walltime
    job_script_prologue = ["source /path/to/camarray/.venv/bin/activate"]

``camarray dataset CONFIG --print-job-script`` prints the job script it would submit (nothing is submitted).
Workers that reach their ``--lifetime`` leave cleanly; their running part is redone elsewhere (a part is
atomic), and ``adapt`` / ``scale`` brings up replacements. See docs/scale-out.md.
"""

from __future__ import annotations

from common.errors import ConfigError

__all__ = ["slurm_cluster", "job_script"]


def _slurm(cluster: dict):
    if cluster.get("kind", "local") != "slurm":
        raise ConfigError('the dataset config has no [cluster] kind = "slurm" table; add one (see '
                          "docs/scale-out.md) or leave out --print-job-script")
    try:
        from dask_jobqueue import SLURMCluster  # noqa: PLC0415
    except ImportError:
        raise ConfigError("SLURM needs dask-jobqueue: pip install dask-jobqueue") from None
    kwargs = dict(cluster.get("slurm", {}))
    kwargs.setdefault("cores", 1)
    kwargs.setdefault("memory", "4GB")
    try:
        return SLURMCluster(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"[cluster.slurm]: {exc}") from None


def slurm_cluster(cluster: dict):
    """A dask-jobqueue SLURMCluster asked for ``cluster["jobs"]`` jobs."""
    c = _slurm(cluster)
    c.scale(jobs=int(cluster.get("jobs", 1)))
    return c


def job_script(cluster: dict) -> str:
    """The SLURM job script each job would run (nothing is submitted)."""
    c = _slurm(cluster)
    try:
        return c.job_script()
    finally:
        c.close()
