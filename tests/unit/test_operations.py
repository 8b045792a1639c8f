"""Operations: `sweep --cluster slurm|pbs` job scripts (dask-jobqueue, no batch system or
scheduler needed), root -v/-q logging, the numba compile notice, the Dask dashboard line."""

from __future__ import annotations

import json
import logging
import time

import pytest
from typer.testing import CliRunner

from granimpact.cli import app
from granimpact.errors import InputError

pytest.importorskip("dask_jobqueue")

SPEC = '[sweep]\nname = "s"\n[bed]\nn = 300\n[grid]\n"intruder.v0" = [0.3, 0.6]\n'
JOBQUEUE = """
jobqueue:
  {kind}:
    cores: 4
    memory: 8GB
    walltime: "02:00:00"
    queue: short
    account: granular
"""


@pytest.mark.parametrize("kind, directive, queue, account", [
    ("slurm", "#SBATCH", "#SBATCH -p short", "#SBATCH -A granular"),
    ("pbs", "#PBS", "#PBS -q short", "#PBS -A granular"),
])
def test_cluster_job_script_from_config_file(tmp_path, kind, directive, queue, account):
    (tmp_path / "s.toml").write_text(SPEC)
    (tmp_path / "jq.yaml").write_text(JOBQUEUE.format(kind=kind))
    r = CliRunner().invoke(app, ["sweep", str(tmp_path / "s.toml"), "--cluster", kind,
                                 "--cluster-config", str(tmp_path / "jq.yaml"), "--threads", "2",
                                 "--dry-run", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert len(s["runs"]) == 2
    script = s["job_script"].splitlines()
    assert script[0].startswith("#!")
    assert queue in script and account in script
    assert any(line.startswith(directive) and "02:00:00" in line for line in script)
    assert "export NUMBA_NUM_THREADS=2" in script  # each run's numba threads
    assert any("dask_worker" in line or "dask-worker" in line for line in script)


def test_cluster_config_needs_cores_and_memory(tmp_path):
    from granimpact.sweep.cluster import job_script

    (tmp_path / "jq.yaml").write_text("jobqueue:\n  slurm:\n    cores: 4\n")
    with pytest.raises(InputError, match="--cluster-config.*memory"):
        job_script("slurm", tmp_path / "jq.yaml")
    with pytest.raises(InputError, match="--cluster"):
        job_script("sge", tmp_path / "jq.yaml")


@pytest.mark.parametrize("flags, level", [([], logging.INFO), (["-v"], logging.DEBUG),
                                          (["-q"], logging.WARNING)])
def test_root_verbosity(tmp_path, flags, level):
    r = CliRunner().invoke(app, flags + ["cache", "path", "--cache-dir", str(tmp_path)])
    assert r.exit_code == 0, r.output
    assert logging.getLogger("granimpact").level == level


def test_compile_notice_only_when_slow(caplog):
    from granimpact._util import logs

    logs._told.clear()
    with caplog.at_level(logging.INFO, logger="granimpact"):
        with logs.compile_notice("test-fast", delay=0.5):
            pass
        assert not caplog.records  # returned before the delay: nothing said
        with logs.compile_notice("test-slow", delay=0.05):
            time.sleep(0.3)  # stands for a cold numba compile
    assert any("compiling the numba kernels" in r.getMessage() for r in caplog.records)
    assert logs.compiled("test-slow") and logs.compiled("test-fast")


def test_dashboard_link_is_announced():
    from granimpact.sweep.execute import _announce

    class Client:
        dashboard_link = "http://127.0.0.1:8787/status"

    said = []

    class Progress:
        def message(self, text, level="info"):
            said.append(text)

    _announce(Client(), Progress())
    assert said == ["Dask dashboard: http://127.0.0.1:8787/status"]
