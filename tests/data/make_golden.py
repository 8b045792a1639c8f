"""How golden_model1.h5 and golden_model2.h5 were made (documentation, not run by the tests).

They were produced with the package as it was before its reorganisation into io/, dem/,
models/, analysis/, sweep/, studies/ (then ``from granimpact.dem import prepare_bed,
run_impact``), by ``python tests/data/make_golden.py tests/data``: a 300-grain bed, a D = 4
intruder at v0 = 0.7, t_max 30 tau_c, snapshots every 10 tau_c, one thread, friction models
1 and 2. tests/integration/test_golden.py reruns the same configs and compares the files bit
for bit. The script below is the same recipe written against today's public API; running it
overwrites the stored files, which only makes sense on purpose (a deliberate change of results).
"""
import json
import sys

import granimpact as gi

BASE = dict(bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0),
            intruder=dict(diameter=4.0),
            run=dict(t_max=30.0, threads=1, snapshot_every=10.0))

if __name__ == "__main__":
    out = sys.argv[1]
    for model in (1, 2):
        cfg = gi.ImpactConfig.model_validate(BASE)
        cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(model)})
        bed = gi.prepare_bed(cfg, cache_dir=out + "/beds", threads=1)
        gi.run_impact(cfg, out=f"{out}/golden_model{model}.h5", bed=bed)
    print(json.dumps(gi.ImpactConfig.model_validate(BASE).model_dump()))
