"""How golden_model1.h5 and golden_model2.h5 are made (documentation, not run by the tests).

``python tests/data/make_golden.py tests/data`` runs the recipe of
tests/integration/test_golden.py (a 300-grain settled bed, a D = 4 intruder at v0 = 0.7,
t_max 30 tau_c, snapshots every 10 tau_c, one thread, friction models 1 and 2, with the
contact conventions and the spring-free start of the engine the files were first made with)
and writes the two run files; the test reruns the same configs and compares the files bit
for bit. Running this overwrites the stored files, which only makes sense on purpose: after
a deliberate change of the results' last bits, once the new runs were checked against the
stored ones to round-off (see the test's module docstring).
"""
import sys
import tempfile
from pathlib import Path

import granimpact as gi

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from test_golden import BASE, FORMER_CONVENTIONS  # noqa: E402

if __name__ == "__main__":
    out = sys.argv[1]
    beds = tempfile.mkdtemp()
    for model in (1, 2):
        cfg = gi.ImpactConfig.model_validate(BASE)
        contact = cfg.contact.with_model(model).model_copy(update=FORMER_CONVENTIONS)
        cfg = cfg.model_copy(update={"contact": contact})
        bed = gi.prepare_bed(cfg, cache_dir=beds, threads=1)
        bed.history = None
        gi.run_impact(cfg, out=f"{out}/golden_model{model}.h5", bed=bed, csv=False)
