"""CLI for sweeps (`granimpact sweep`) and the paper's studies (`granimpact reproduce`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import CACHE_DIR_HELP, JSON_HELP, console, emit

_SCHED = ("Address of a running Dask scheduler (tcp://host:8786) to send the runs to, instead "
          "of a local cluster; see docs/sweeps.md for Slurm with dask-jobqueue.")
_WORKERS = "Local cluster: number of worker processes (default: one per core)."
_THREADS = ("numba threads per run, >= 0; 0 or unset = all cores shared among the workers "
            "(cores // workers, i.e. 1 with one worker per core, so that runs do not "
            "oversubscribe the cores).")
_CACHE = CACHE_DIR_HELP


def register(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep_cmd(
        spec: Path = typer.Argument(..., help="Sweep file (TOML): [sweep], config sections, "
                                    "[grid] and/or [[runs]]; see docs/sweeps.md."),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="Sweep folder (default: "
                                           "sweeps/<name>). Run it again to resume."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help=_SCHED),
        workers: Optional[int] = typer.Option(None, "--workers", min=1, help=_WORKERS),
        threads: Optional[int] = typer.Option(None, "--threads", min=0, help=_THREADS),
        retries: Optional[int] = typer.Option(None, "--retries", min=0, help="Resubmit a run "
                                              "whose worker died up to this many times "
                                              "(default: [sweep] retries, else 2)."),
        retry_failed: bool = typer.Option(False, "--retry-failed", help="Also run again the "
                                          "runs recorded as failed by an earlier invocation."),
        cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help=_CACHE),
        cluster: Optional[str] = typer.Option(None, "--cluster", help="Run the workers as "
                                              "batch jobs: slurm or pbs (dask-jobqueue, extra "
                                              "'cluster'); --workers is then the number of jobs."),
        cluster_config: Optional[Path] = typer.Option(None, "--cluster-config", help="YAML file "
                                                      "in dask-jobqueue's layout (jobqueue: slurm: "
                                                      "cores, memory, walltime, queue, ...); "
                                                      "default ~/.config/dask/jobqueue.yaml."),
        dry_run: bool = typer.Option(False, "--dry-run", help="List the runs (and, with "
                                     "--cluster, the job script) and exit."),
        as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
    ):
        """Run a grid and/or list of DEM impacts on Dask (resumable).

        Writes every run file into OUT/runs and the results table OUT/results.parquet (CSV
        beside it): one row per run with all parameters, z_stop, t_stop, z_max, t_at_z_max,
        z_final, rebound = z_max - z_final (depths in d, times in tau_c from first contact),
        overshoot, wall_s (seconds), status (ok/error/killed/pending) and error text.
        Exit code 0 when every run is ok, 1 when some failed, 2 on bad input, 130 on Ctrl-C.
        JSON keys: name, out, results, results_csv, runs, skipped, done, failed, ok, error,
        killed, pending, wall_s, interrupted.
        """
        from ..sweep import parse_spec, run_sweep
        from .common import RichSweepProgress

        from ..errors import InputError

        sp = parse_spec(spec)
        if cluster_config is not None and cluster is None:
            raise InputError("--cluster-config: give --cluster slurm or pbs with it")
        if cluster is not None and scheduler is not None:
            raise InputError("--cluster starts its own scheduler: drop --scheduler")
        script = None
        if cluster is not None:
            from ..sweep.cluster import job_script

            script = job_script(cluster, cluster_config, threads=threads or sp.threads or 1)
        if dry_run:
            rows = [{"run_id": j.run_id, "params": j.params, "bed_key": j.bed_key} for j in sp.jobs]
            if as_json:
                emit({"name": sp.name, "runs": rows, "job_script": script}, True)
            else:
                for r in rows:
                    console.print(f"{r['run_id']}  bed {r['bed_key']}  {r['params']}")
                console.print(f"{len(rows)} runs, {len({r['bed_key'] for r in rows})} beds")
                if script is not None:
                    console.print(f"job script ({cluster}):\n{script}", markup=False)
            return
        try:
            outcome = run_sweep(sp, out, scheduler=scheduler, workers=workers, threads=threads,
                                retries=retries, retry_failed=retry_failed, cache_dir=cache_dir,
                                progress=RichSweepProgress(), cluster=cluster,
                                cluster_config=cluster_config)
        except KeyboardInterrupt:
            console.print("[yellow]interrupted: finished runs are kept; run the same command "
                          "again to resume")
            raise typer.Exit(130)
        emit(outcome.summary, as_json, title=f"sweep {sp.name}", system="DEM")
        if outcome.counts.get("error", 0) or outcome.counts.get("killed", 0):
            raise typer.Exit(1)

    @app.command("reproduce")
    def reproduce_cmd(
        name: str = typer.Argument(..., help="Study: speeds (paper Fig. basic), restitution "
                                   "(Fig. 200x200_en0.9), friction (Fig. friction), "
                                   "propagation (Figs. M-prime-scaling, spacetime-plots, "
                                   "vary-M; alpha = 1.4, front speed and participation), "
                                   "shapes (Figs. hzvsshape, photodrag, rotation: circles, ogives, "
                                   "triangles; h0 vs I[C], B0, rotation growth rates)."),
        quick: bool = typer.Option(False, "--quick", help="Reduced version: small bed "
                                   "(40 x 24 d; 60 x 40 d for restitution), t_max 150-200 "
                                   "tau_c, fewer speeds, one repeat; shapes: 40 x 24 d, three "
                                   "shapes, three drops each)."),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="Study folder (default: "
                                           "reproduce/<name>[-quick]). Run again to resume."),
        repeats: Optional[int] = typer.Option(None, "--repeats", min=1, help="Drop positions "
                                              "or bed seeds per condition (default 3, --quick 1)."),
        vary: Optional[str] = typer.Option(None, "--vary", help="What the repeats vary: x (drop "
                                 "position, one bed; the default) or seed (bed seed, one bed "
                                 "each). The propagation study repeats over bed seeds only."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help=_SCHED),
        workers: Optional[int] = typer.Option(None, "--workers", min=1, help=_WORKERS),
        threads: Optional[int] = typer.Option(None, "--threads", min=0, help=_THREADS),
        cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help=_CACHE),
        as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
    ):
        """Reproduce one DEM study of the paper: figure (PNG, PDF), data table and report.

        The report (OUT/report.md) lists each trend check as PASS or FAIL with its numbers
        (depths in d, speeds in d/tau_c, times in tau_c). Exit code 0 when the study ran
        (whatever the checks say), 1 when some runs failed, 2 on bad input.
        JSON keys: study, quick, out, figure_png, figure_pdf, table, curves, report, results,
        runs, ok, failed, wall_s, run_wall_s, checks (list of name, statement, passed,
        detail, informational), all_passed.
        """
        from ..studies.registry import reproduce
        from .common import RichSweepProgress

        try:
            summary = reproduce(name, out, quick=quick, repeats=repeats, vary=vary,
                                scheduler=scheduler, workers=workers, threads=threads,
                                cache_dir=cache_dir, progress=RichSweepProgress())
        except KeyboardInterrupt:
            console.print("[yellow]interrupted: finished runs are kept; run the same command "
                          "again to resume")
            raise typer.Exit(130)
        if as_json:
            emit(summary, True, system="DEM")
        else:
            for ch in summary["checks"]:
                tag = "[green]PASS" if ch["passed"] else "[red]FAIL"
                info = " (informational)" if ch["informational"] else ""
                console.print(f"{tag}[/]{info} {ch['name']}: {ch['detail']}")
            emit({k: v for k, v in summary.items() if k != "checks"}, False, system="DEM",
                 title=f"reproduce {name}")
        if summary["failed"]:
            raise typer.Exit(1)
