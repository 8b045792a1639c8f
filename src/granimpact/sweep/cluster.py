"""Batch-system clusters for sweeps: Slurm or PBS workers through dask-jobqueue.

The job settings (cores, memory, walltime, queue, account, ...) come from dask-jobqueue's own
configuration (``~/.config/dask/jobqueue.yaml``, keys ``jobqueue.slurm.*`` or
``jobqueue.pbs.*``) or from a YAML file of the same layout given as ``config_file``. granimpact
adds to each job's prologue the thread settings of its runs (``NUMBA_NUM_THREADS``, one BLAS
thread). Needs the optional extra ``cluster`` (``pip install granimpact[cluster]``).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

KINDS = ("slurm", "pbs")


def _module():
    try:
        import dask_jobqueue
    except ImportError:
        raise InputError("--cluster needs dask-jobqueue: pip install 'granimpact[cluster]'") from None
    return dask_jobqueue


def _settings(kind: str, config_file: str | Path | None, threads: int) -> tuple[dict, dict]:
    """The dask config to use (``config_file`` over the user's) and granimpact's keyword
    arguments for the job (its prologue); dask-jobqueue reads everything else from the config."""
    import dask.config
    import yaml

    if kind not in KINDS:
        raise InputError(f"--cluster: must be one of {', '.join(KINDS)}, got {kind!r}")
    _module()  # loads dask-jobqueue's defaults into dask.config
    conf = {}
    if config_file is not None:
        path = Path(config_file)
        try:
            conf = yaml.safe_load(path.read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise InputError(f"--cluster-config: cannot read {path}: {exc}") from None
        if not isinstance(conf, dict):
            raise InputError(f"--cluster-config: {path} must hold a mapping (jobqueue: {kind}: ...)")
        conf = _dotted(conf)  # dask.config.set replaces whole top-level entries otherwise
    with dask.config.set(conf):
        section = dict(dask.config.get(f"jobqueue.{kind}", default={}) or {})
    for key in ("cores", "memory"):
        if section.get(key) in (None, ""):
            raise InputError(f"--cluster-config: jobqueue.{kind}.{key} is not set (in the file or "
                             "~/.config/dask/jobqueue.yaml); dask-jobqueue needs it")
    prologue = list(section.get("job-script-prologue") or [])
    prologue += [f"export NUMBA_NUM_THREADS={int(threads)}", "export OMP_NUM_THREADS=1",
                 "export OPENBLAS_NUM_THREADS=1", "export MKL_NUM_THREADS=1"]
    return conf, {"job_script_prologue": prologue}


def _dotted(tree: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict) and v:
            out.update(_dotted(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _classes(kind: str):
    jq = _module()
    return {"slurm": (jq.SLURMCluster, jq.slurm.SLURMJob),
            "pbs": (jq.PBSCluster, jq.pbs.PBSJob)}[kind]


def job_script(kind: str, config_file: str | Path | None = None, threads: int = 1,
               scheduler: str = "tcp://SCHEDULER:8786") -> str:
    """The batch script one worker job would be submitted with (no scheduler is started)."""
    import dask.config

    conf, kw = _settings(kind, config_file, threads)
    _, job = _classes(kind)
    with dask.config.set(conf):
        try:
            return job(scheduler=scheduler, name="granimpact", **kw).job_script()
        except (TypeError, ValueError) as exc:
            raise InputError(f"--cluster-config: {exc}") from None


def make_cluster(kind: str, config_file: str | Path | None, workers: int, threads: int):
    """A dask-jobqueue cluster (its scheduler runs here) asking for ``workers`` worker jobs."""
    import dask.config

    conf, kw = _settings(kind, config_file, threads)
    cls, _ = _classes(kind)
    with dask.config.set(conf):
        try:
            cluster = cls(**kw)
        except (TypeError, ValueError) as exc:
            raise InputError(f"--cluster-config: {exc}") from None
    cluster.scale(jobs=int(workers))
    return cluster
