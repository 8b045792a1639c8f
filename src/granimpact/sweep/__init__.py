"""Parameter sweeps of DEM impacts, run on Dask distributed, resumable.

A sweep is a list of runs; each run is the base `ImpactConfig` with some dotted fields set
(``intruder.v0``, ``contact.grain.e``, ``bed.seed``, ...). Runs that share a bed (the same
`ImpactConfig.bed_key`) share one prepared bed: it is prepared once (a Dask task), written to
the bed cache, and every run of that bed reads the cached file.

Folder layout of a sweep (``out``)::

    out/sweep.json              the plan: every run's id, name and swept parameters
    out/results.parquet         one row per run (see `RESULT_COLUMNS`), CSV beside it
    out/results.csv
    out/runs/<run_id>.h5        run file (written to a temporary name, renamed on success)
    out/runs/<run_id>.csv       its intruder time series
    out/runs/<run_id>.json      record of a finished run (summary, wall time, attempts)
    out/runs/<run_id>.error.json  record of a failed run (error text)

Resume: a run whose ``.h5`` exists and can be read is finished and skipped. A run with an
``.error.json`` is skipped too unless ``retry_failed``. Temporary files of interrupted runs
(``.<name>.*.tmp``) are never taken for finished runs and are removed on start.

Modules: `spec` (jobs and the TOML spec), `tasks` (what the workers run), `store` (state on
disk, results table), `execute` (the Dask event loop). The spec format is in docs/sweeps.md.
"""

from ..config import apply_params
from .execute import SweepOutcome, SweepProgress, default_workers, run_sweep
from .spec import RESULT_COLUMNS, STATUSES, Job, SweepSpec, build_jobs, parse_spec
from .store import effective_params, results_table, run_state, write_results

__all__ = ["RESULT_COLUMNS", "STATUSES", "Job", "SweepOutcome", "SweepProgress", "SweepSpec",
           "apply_params", "build_jobs", "default_workers", "effective_params", "parse_spec",
           "results_table", "run_state", "run_sweep", "write_results"]
