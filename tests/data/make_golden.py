"""Produce a fixed small impact run file with the code as it is (before the architecture move)."""
import json, sys
from granimpact.config import ImpactConfig
from granimpact.dem import prepare_bed, run_impact
BASE = dict(bed=dict(n=300, width=20.0, height=20.0, settle_ke=1e-6, relax_time=20.0),
            intruder=dict(diameter=4.0),
            run=dict(t_max=30.0, threads=1, snapshot_every=10.0))
out = sys.argv[1]
for model in (1, 2):
    cfg = ImpactConfig.model_validate(BASE)
    cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(model)})
    bed = prepare_bed(cfg, cache_dir=out + "/beds", threads=1)
    run_impact(cfg, out=f"{out}/golden_model{model}.h5", bed=bed)
print(json.dumps(ImpactConfig.model_validate(BASE).model_dump()))
