"""The closed-loop photoelastic check as a study: `granimpact reproduce photoelastic`.

One simulated impact is rendered as a photoelastic movie and analysed as if it had been filmed
(tracking, Poncelet fit, force signal, per-grain inversion); each measurement is compared with
the simulation's own truth against thresholds fixed in `granimpact.photoelastic.closed_loop`.
It is a single impact, so the sweep options (repeats, vary, scheduler, workers, cache_dir) do
not apply and are refused.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .registry import register


class PhotoelasticStudy:
    name = "photoelastic"
    title = "Closed loop: simulate, render, track, fit, measure and invert a photoelastic movie"

    def run(self, out: str | Path | None = None, *, quick: bool = False, repeats: int | None = None,
            vary: str | None = None, scheduler: str | None = None, workers: int | None = None,
            threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict:
        """Run the closed loop; write report.txt, figures and the run file under ``out``."""
        from ..dem.simulation import set_threads
        from ..photoelastic.closed_loop import run_closed_loop

        for flag, value in (("--repeats", repeats), ("--vary", vary), ("--scheduler", scheduler),
                            ("--workers", workers), ("--cache-dir", cache_dir)):
            if value is not None:
                raise InputError(f"{flag}: does not apply to the photoelastic study (one impact, "
                                 "beds kept in its own folder); leave it out")
        if threads is not None:
            set_threads(threads)
        out = Path(out) if out is not None else Path("reproduce") / (
            self.name + ("-quick" if quick else ""))
        res = run_closed_loop(quick=quick, out=out / "run")
        files = [str(p) for p in res.save(out)]
        checks = [{"name": c.name, "statement": f"{c.name} {c.sense} {c.threshold:g}",
                   "passed": bool(c.passed), "detail": f"measured {c.value:.4g}",
                   "informational": False} for c in res.checks]
        return {"study": self.name, "quick": quick, "out": str(out), "report": str(out / "report.txt"),
                "files": files, **{k: v for k, v in res.summary.items()
                                   if not isinstance(v, (dict, list))},
                "checks": checks, "all_passed": all(c["passed"] for c in checks),
                "failed": 0}  # runs that failed: the one impact either ran or raised


register(PhotoelasticStudy())
