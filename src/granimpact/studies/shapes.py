"""The shape study: drag and rotation of circles, ogives and triangles, DEM beside the
collisional model (`granimpact reproduce shapes [--quick]`).

At equal intruder width W and mass M (circles: three diameters at the same mass), every shape
is dropped at several speeds and positions on one bed; a Poncelet fit per shape gives its drag
coefficient h0 (and f), which is set against the collisional model's I[C] of the same outline
(the model's shape objects, built in DEM units with 1 model metre = 1 d, also give the DEM
body). Triangles are dropped again with a small tilt: the growth of ln|theta| with depth is
set beside the model's lambda_+ (with the fitted B0), and the slope at which it turns
positive beside the model's critical slope. The checks, with their thresholds, are in
`granimpact.studies.shapes_checks`; the figures and the report in `shapes_report`.

Runs go through `granimpact.sweep.run_sweep` (Dask, resumable): a rerun of the study only
runs what is missing and redoes the analysis.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..models.collisional import shapes as ms
from ..models.collisional.functionals import B0_DEFAULT, H_INF_DEFAULT, I_functional
from ..models.collisional.model import CollisionalModel, TipDrag, critical_slope
from ..models.collisional.series import (TRIANGLE_AREA, TRIANGLE_MASS, TRIANGLE_WIDTH,
                                         PAPER_TIP_RADIUS)
from ..sweep import SweepSpec, build_jobs, run_sweep
from .impacts import _base, _log_invocation
from .registry import Check, register
from . import shapes_checks as sc

#: Full study: bed 80 x 40 d (3200 grains; the widest intruder, the 11.2 d circle, is 1/7 of
#: it), W = 8 d, M = 64 m; quick: 40 x 24 d (960 grains), W = 6 d. t_max covers the descent
#: (first stops come 25-50 tau_c after contact; the slender s = 3 nose sinks longer), which is
#: all the fits use. v0 = 1.5 is too fast for k_n = 4000 at this mass (overlaps above half a
#: grain diameter at the impact).
FULL = dict(bed=(80.0, 40.0), width=8.0, mass=64.0, t_max=100.0,
            v0=(0.3, 0.6, 0.9, 1.2), x=(0.2, 0.5, 0.8),
            circles=(0.8, 1.0, 1.4), ogives=(1.0, 2.0, 3.0),
            slopes=(0.0, 0.5, 1.0, 1.5, 2.0, 3.0), tilt_x=(0.3, 0.5, 0.7))
QUICK = dict(bed=(40.0, 24.0), width=6.0, mass=36.0, t_max=60.0,
             v0=(0.5, 0.8, 1.1), x=(0.5,), circles=(1.0,), ogives=(),
             slopes=(0.0, 2.0), tilt_x=(0.5,))
#: Tilt (rad) and speed (d/tau_c) of the rotation drops. 0.1 rad: the model's torque at 0.02
#: rad is no larger than the torque fluctuations of the random bed (~1 m d^2/tau_c^2).
TILT, TILT_V0 = 0.1, 1.1
#: Tip radius (every triangle corner) and ogive corner rounding, d; ogive nose polygon.
TIP_RADIUS, OGIVE_ROUNDING, OGIVE_VERTICES = 0.3, 0.1, 128
#: Triangles share the area TRI_AREA W^2 (the s = 3 nose is 0.75 W^2); ogives the area of the
#: a/b = 3 nose plus a tail of OGIVE_TAIL W.
TRI_AREA, OGIVE_TAIL = 0.8, 0.1
#: The Poncelet fits use depths from FIT_FROM nose lengths (capped at FIT_CAP W, and at least
#: FIT_MIN d: past the impact transient, which a flat nose has too) on, where the intruder is
#: engaged over its width (see docs/shapes.md: the fit's depth range).
FIT_FROM, FIT_CAP, FIT_MIN = 0.5, 0.4, 1.0


@dataclass
class ShapeCase:
    """One intruder of the study: the collisional shape (DEM units) and its DEM config."""

    key: str
    family: str
    param: float
    model: ms.Shape
    params: dict
    nose: float
    label: str = ""

    @property
    def I(self) -> float:
        """The collisional model's I[C] (d)."""
        return float(I_functional(self.model))


def cases(quick: bool = False) -> list[ShapeCase]:
    """The study's intruders: circles, ogives, triangles at equal width and mass."""
    p = QUICK if quick else FULL
    W, M = p["width"], p["mass"]
    out = []
    for f in p["circles"]:
        D = round(f * W, 6)
        out.append(ShapeCase(f"circle-D{D:g}", "circle", D, ms.Circle(D, mass=M),
                             {"intruder.shape": "disk", "intruder.diameter": D,
                              "intruder.mass": M}, D / 2, f"circle D = {D:g} d"))
    b = W / 2
    area = math.pi * 3 * b * b / 2 + OGIVE_TAIL * W * W
    for k in p["ogives"]:
        L = (area - math.pi * k * b * b / 2) / W
        out.append(ShapeCase(f"ogive-{k:g}", "ogive", k, ms.Ogive(k, W, L, mass=M),
                             {"intruder.shape": "ogive", "intruder.width": W,
                              "intruder.aspect": k, "intruder.tail": L,
                              "intruder.rounding": OGIVE_ROUNDING,
                              "intruder.n_vertices": OGIVE_VERTICES, "intruder.mass": M},
                             k * b, f"ogive a/b = {k:g}"))
    for s in p["slopes"]:
        T = ms.Triangle(s, W, area=TRI_AREA * W * W, tip_radius=TIP_RADIUS, mass=M)
        out.append(ShapeCase(f"triangle-s{s:g}", "triangle", s, T,
                             {"intruder.shape": "triangle", "intruder.width": W,
                              "intruder.slope": s, "intruder.tail": float(T.tail),
                              "intruder.tip_radius": TIP_RADIUS, "intruder.mass": M},
                             s * W / 2, f"triangle s = {s:g}"))
    return out


def base_config(quick: bool = False):
    p = QUICK if quick else FULL
    w, h = p["bed"]
    return _base(w, h, p["t_max"])


def study_spec(quick: bool = False) -> tuple[SweepSpec, dict]:
    """The sweep (every shape at every v0 and drop position, plus the tilted triangles) and
    run_id -> (case key, 'drop' | 'tilt')."""
    p = QUICK if quick else FULL
    base = base_config(quick)
    if max(c.model.width for c in cases(quick)) >= base.bed.width / 2:
        raise InputError("shape study: the bed must be at least twice as wide as the widest nose")
    jobs, meta = [], {}
    for c in cases(quick):
        for kind, grid, extra in (
                ("drop", {"intruder.v0": list(p["v0"]), "intruder.x": list(p["x"])}, {}),
                ("tilt", {"intruder.x": list(p["tilt_x"])},
                 {"intruder.theta0": TILT, "intruder.v0": TILT_V0})):
            if kind == "tilt" and c.family != "triangle":
                continue
            js = build_jobs(base, grid, [{"name": f"{c.key}-{kind}", **c.params, **extra}])
            jobs += js
            meta.update({j.run_id: (c.key, kind) for j in js})
    name = f"shapes{'-quick' if quick else ''}"
    spec = SweepSpec(name=name, base=base, jobs=jobs, retries=2,
                     description=f"granimpact reproduce shapes{' --quick' if quick else ''}")
    return spec, meta


def fit_depth_from(case: ShapeCase, width: float) -> float:
    """First depth (d) the Poncelet fits use for this shape."""
    return max(min(FIT_FROM * case.nose, FIT_CAP * width), FIT_MIN)


# -- analysis --------------------------------------------------------------------------------
def _series(sweep_dir: Path, file: str) -> pd.DataFrame:
    from ..io.runfile import load_run

    return load_run(Path(sweep_dir) / file).series


def _descent(s: pd.DataFrame) -> pd.DataFrame:
    """Samples from first contact to the first stop (v_z first <= 0)."""
    s = s[s["t"] >= 0]
    stop = np.nonzero(s["vz"].to_numpy() <= 0)[0]
    return s.iloc[: int(stop[0])] if stop.size else s


def fit_shape(case: ShapeCase, files: list[Path], z_from: float) -> dict:
    """Poncelet fits (global, a-v^2, energy, stop depth) of one shape's drops, from z_from."""
    from ..analysis.poncelet_fit import fit_all, load_trajectories

    row = {"n_drops": len(files), "fit_from": z_from}
    if len(files) < 3:
        row["fit_error"] = f"{len(files)} drops (need 3)"
        return row
    try:
        res = fit_all(load_trajectories(files), fit_range=(z_from, None), n_boot=100)
    except InputError as exc:
        row["fit_error"] = str(exc)
        return row
    for name, r in (("global", res.global_), ("acceleration", res.acceleration),
                    ("energy", res.energy)):
        if r is not None:
            row.update({f"h_{name}": r.b, f"h_{name}_err": r.b_err, f"f0_{name}": r.f0,
                        f"f0_{name}_err": r.f0_err, f"k_{name}": r.k})
    if res.stop_depth is not None:
        row.update(h_stop=res.stop_depth.h_eff, h_stop_err=res.stop_depth.h_eff_err)
    row["skipped"] = "; ".join(f"{k}: {v}" for k, v in res.skipped.items())
    return row


def side_drag_of(case: ShapeCase, series: list[pd.DataFrame], z_from: float) -> dict:
    """Drag coefficients of the triangle's sides (flat nose: its bottom) and tip, from the
    vertical contact force of each region against v^2 over the descents."""
    if case.family != "triangle" or not series:
        return {}
    ds = [_descent(s) for s in series]
    z = np.concatenate([d["z"].to_numpy() for d in ds])
    v = np.concatenate([d["vz"].to_numpy() for d in ds])
    cols = ["fy_left", "fy_right"] if case.param > 0 else ["fy_bottom"]
    if not all(c in ds[0] for c in cols):
        return {}
    F = np.concatenate([sum(d[c].to_numpy() for c in cols) for d in ds])
    h, e = sc.side_drag(z, v, F, z_from)
    out = {"h_sides": h, "h_sides_err": e}
    if "fy_tip" in ds[0]:
        out["h_tip"], out["h_tip_err"] = sc.side_drag(
            z, v, np.concatenate([d["fy_tip"].to_numpy() for d in ds]), z_from)
    return out


def rotation_of(series: list[pd.DataFrame], z_from: float) -> dict:
    """Growth rate of ln(theta/theta0) with depth over each tilted drop's descent from z_from:
    mean, std, and whether theta first moved back toward zero (the tilt restored)."""
    rates, back = [], []
    for s in series:
        d = _descent(s)
        z, th = d["z"].to_numpy(), d["theta"].to_numpy()
        r, _ = sc.growth_rate(z, th, z_min=z_from)
        rates.append(r)
        early = d[d["z"] <= 2.0]["theta"].to_numpy()
        back.append(bool(early.size and np.min(np.abs(early)) < 0.9 * TILT))
    r = np.asarray(rates, float)
    ok = r[np.isfinite(r)]
    return {"rate": float(ok.mean()) if ok.size else math.nan,
            "rate_std": float(ok.std(ddof=1)) if ok.size > 1 else math.nan,
            "n_tilt": int(ok.size), "turned_back": int(sum(back))}


def model_predictions(cs: list[ShapeCase], B0: float, quick: bool) -> dict:
    """The model's lambda_+ per triangle (1/d) with and without its tip term, and the critical
    slope of the study's triangle family, with the fitted B0 (m/d^2). The tip drag h_inf is the
    paper's, scaled as a length: h_inf/B0 = (0.2 / 7.6) m per 0.0965 m of width."""
    p = QUICK if quick else FULL
    W, M = p["width"], p["mass"]
    out = {"lambda_tip": {}, "lambda_notip": {}}
    if not (np.isfinite(B0) and B0 > 0):
        return {**out, "s_c_tip": math.nan, "s_c_notip": math.nan}
    h_inf = B0 * (H_INF_DEFAULT / B0_DEFAULT) * (W / TRIANGLE_WIDTH)
    tip = CollisionalModel(B0=B0, tip=TipDrag(h_inf=h_inf))
    notip = tip.without_tip()
    for c in cs:
        if c.family == "triangle":
            out["lambda_tip"][c.param] = tip.stability(c.model).lambda_plus
            out["lambda_notip"][c.param] = notip.stability(c.model).lambda_plus
    area = TRI_AREA * W * W
    out["s_c_tip"] = critical_slope(W, area, M, TIP_RADIUS, model=tip, n=40).s_c
    out["s_c_notip"] = critical_slope(W, area, M, TIP_RADIUS, model=notip, n=40).s_c
    out["h_inf"] = h_inf
    return out


def paper_critical_slopes() -> tuple[float, float]:
    """The model's critical slope of the paper's triangle family, with and without the tip."""
    a = critical_slope(TRIANGLE_WIDTH, TRIANGLE_AREA, TRIANGLE_MASS, PAPER_TIP_RADIUS)
    b = critical_slope(TRIANGLE_WIDTH, TRIANGLE_AREA, TRIANGLE_MASS, PAPER_TIP_RADIUS,
                       model=CollisionalModel().without_tip())
    return a.s_c, b.s_c


def analyse(res: pd.DataFrame, meta: dict, sweep_dir: Path, quick: bool) -> dict:
    """Per-shape table, the B0 line, ratios, rotation and the checks."""
    p = QUICK if quick else FULL
    cs = cases(quick)
    ok = res[res["status"] == "ok"]
    rows = []
    for c in cs:
        drops = ok[ok["run_id"].map(lambda r: meta.get(r) == (c.key, "drop"))]
        tilts = ok[ok["run_id"].map(lambda r: meta.get(r) == (c.key, "tilt"))]
        z_from = fit_depth_from(c, p["width"])
        files = [Path(sweep_dir) / f for f in drops["file"]]
        row = {"shape": c.key, "label": c.label, "family": c.family, "param": c.param,
               "I": c.I, "mass": c.model.mass, "nose": c.nose,
               "z_max_mean": float(drops["z_max"].mean()) if len(drops) else math.nan}
        row.update(fit_shape(c, files, z_from))
        if c.family == "triangle":
            row.update(side_drag_of(c, [_series(sweep_dir, f) for f in drops["file"]], z_from))
            if len(tilts):
                row.update(rotation_of([_series(sweep_dir, f) for f in tilts["file"]], z_from))
        rows.append(row)
    table = pd.DataFrame(rows).set_index("shape")
    for col in ("h_global", "h_global_err", "h_acceleration", "h_energy"):
        if col not in table:
            table[col] = math.nan
    # The collisional model's I[C] of a triangle counts its sides only (the tip's drag is a
    # separate term), so the line takes the triangles' side drag, measured from the sides'
    # own contact force; circles, ogives and the flat nose take their total h0. The side
    # regression's error treats correlated samples as independent, so each side drag carries
    # at least the relative error of its shape's global fit.
    pointed = (table["family"] == "triangle") & (table["param"] > 0)
    table["h_line"], table["h_line_err"] = table["h_global"], table["h_global_err"]
    if "h_sides" in table:
        use = pointed & np.isfinite(table["h_sides"])
        rel = np.fmax(table["h_sides_err"] / table["h_sides"], table["h_global_err"] / table["h_global"])
        table.loc[use, "h_line"] = table.loc[use, "h_sides"]
        table.loc[use, "h_line_err"] = (table["h_sides"] * rel)[use]
    line = sc.fit_origin_line(table["I"], table["h_line"], table["h_line_err"])
    line_total = sc.fit_origin_line(table["I"], table["h_global"], table["h_global_err"])
    table["h_pred"] = line.slope * table["I"]
    # the model adds a tip drag to pointed noses: the line through the shapes without one
    blunt = table[~((table["family"] == "triangle") & (table["param"] > 0))]
    line_blunt = sc.fit_origin_line(blunt["I"], blunt["h_global"], blunt["h_global_err"])
    # the model's B0 is the one without tip drag: the blunt shapes' line when there is one
    B0 = line_blunt.slope if line_blunt.n >= 2 and np.isfinite(line_blunt.slope) else line.slope
    pred = model_predictions(cs, B0, quick)
    pred["B0"] = B0
    tri_rows = table["family"] == "triangle"
    table.loc[tri_rows, "tip_excess"] = table.loc[tri_rows, "h_global"] - B0 * table.loc[tri_rows, "I"]
    if "h_inf" in pred:
        table.loc[tri_rows, "h_tip_model"] = TipDrag(h_inf=pred["h_inf"])(table.loc[tri_rows, "param"])
    out = {"table": table, "line": line, "line_blunt": line_blunt, "line_total": line_total,
           "pred": pred, "checks": []}
    checks = sc.check_fits(table)
    circ = table[table["family"] == "circle"].sort_values("param")
    checks += sc.check_line(line, list(zip(circ["param"], circ["h_global"])))
    checks.append(Check(
        "line_total_drag", f"every shape's total h0 (pointed triangles with their tip drag) on "
        f"one line through the origin: R^2 >= {sc.R2_MIN:g}",
        bool(np.isfinite(line_total.r2) and line_total.r2 >= sc.R2_MIN),
        f"B0 = {line_total.slope:.3f} ± {line_total.stderr:.3f} m/d², R² = {line_total.r2:.3f} "
        f"over {line_total.n} shapes (the model expects the tip drag above the line)",
        informational=True))
    if line_blunt.n >= 2:
        checks.append(Check(
            "line_without_tip", f"circles, ogives and the flat nose (no tip drag in the model) lie "
            f"on h0 = B0 I[C]: R^2 >= {sc.R2_MIN:g}",
            bool(np.isfinite(line_blunt.r2) and line_blunt.r2 >= sc.R2_MIN),
            f"B0 = {line_blunt.slope:.3f} ± {line_blunt.stderr:.3f} m/d², R² = {line_blunt.r2:.3f} "
            f"over {line_blunt.n} shapes", informational=True))
    og = table[table["family"] == "ogive"].sort_values("param")
    if len(og) >= 2:
        m = og["h_global"].to_numpy() / og["h_global"].iloc[0]
        pr = og["I"].to_numpy() / og["I"].iloc[0]
        out["ogive_ratios"] = (list(og["param"]), list(m), list(pr))
        checks += sc.check_ratios("ogive", "ogive h0 / h0(a/b = 1) with a/b",
                                  [f"a/b = {k:g}" for k in og["param"]], m, pr)
    tri = table[table["family"] == "triangle"].sort_values("param")
    if len(tri) >= 2 and "h_sides" in tri and tri["param"].iloc[0] == 0.0:
        s = tri["param"].to_numpy()
        m = tri["h_sides"].to_numpy() / tri["h_sides"].iloc[0]
        pr = 1.0 / (1.0 + s * s)
        out["side_ratios"] = (list(s), list(m), list(pr))
        checks += sc.check_ratios("side_drag", "triangle side drag / flat-nose drag with s",
                                  [f"s = {x:g}" for x in s], m, pr)
    elif len(tri) >= 2:
        h = tri["h_global"].to_numpy()
        checks.append(Check("triangle_order", "the flat nose drags more than the pointed one",
                            bool(h[0] > h[-1]), ", ".join(f"s = {a:g}: {b:.2f}" for a, b in
                                                           zip(tri["param"], h))))
    if "rate" in tri:
        rates = dict(zip(tri["param"], tri["rate"]))
        out["s_c_measured"] = sc.critical_slope_from(list(rates), list(rates.values()),
                                                     sc.STABLE_MAX)
        checks += sc.check_rotation(rates, out["s_c_measured"], pred.get("s_c_tip", math.nan))
    out["checks"] = checks
    return out


# -- the study ---------------------------------------------------------------------------------
@dataclass
class ShapeStudy:
    name: str = "shapes"
    title: str = ("Drag and rotation of circles, ogives and triangles at equal width and mass, "
                  "DEM beside the collisional model")
    paper_figure: str = "Figs. hzvsshape, photodrag, rotation"

    def run(self, out: str | Path | None = None, *, quick: bool = False, repeats: int | None = None,
            vary: str | None = None, scheduler: str | None = None, workers: int | None = None,
            threads: int | None = None, cache_dir: str | Path | None = None, progress=None) -> dict:
        """Run (or resume) the shape study and write its figures, tables and report."""
        if repeats is not None or vary not in (None, "x"):
            raise InputError("shapes: repeats and vary are fixed by the study (drop positions x); "
                             "leave --repeats and --vary out")
        t0 = time.perf_counter()
        spec, meta = study_spec(quick)
        out = Path(out) if out is not None else Path("reproduce") / spec.name
        out.mkdir(parents=True, exist_ok=True)
        outcome = run_sweep(spec, out / "sweep", scheduler=scheduler, workers=workers,
                            threads=threads, cache_dir=cache_dir, progress=progress)
        res = outcome.results
        result = analyse(res, meta, out / "sweep", quick)
        timing = _log_invocation(out, time.perf_counter() - t0, outcome.counts.get("done", 0))
        from .shapes_report import write_outputs

        files = write_outputs(out, self, spec, result, res, quick,
                              wall_s=time.perf_counter() - t0, timing=timing)
        checks = result["checks"] or [Check("runs", "the study's runs finished", False,
                                            "no run finished")]
        main = [c for c in checks if not c.informational]
        line = result["line"]
        return {"study": self.name, "quick": quick, "out": str(out), **files,
                "runs": len(res), "ok": int((res["status"] == "ok").sum()),
                "failed": int(res["status"].isin(["error", "killed"]).sum()),
                "bed_width": spec.base.bed.width, "B0": line.slope, "B0_err": line.stderr,
                "R2": line.r2, "B0_no_tip": result["line_blunt"].slope,
                "B0_no_tip_err": result["line_blunt"].stderr, "R2_no_tip": result["line_blunt"].r2,
                "s_c_measured": result.get("s_c_measured", math.nan),
                "s_c_model_tip": result["pred"].get("s_c_tip", math.nan),
                "s_c_model_notip": result["pred"].get("s_c_notip", math.nan),
                "shapes": _json_rows(result["table"]),
                "wall_s": time.perf_counter() - t0, "run_wall_s": float(res["wall_s"].sum()),
                "checks": [c.as_dict() for c in checks],
                "all_passed": bool(main) and all(c.passed for c in main)}


def _json_rows(table: pd.DataFrame) -> dict:
    keep = [c for c in table.columns if c not in ("label", "family", "skipped", "fit_error")]
    return {k: {c: (None if isinstance(v, float) and not math.isfinite(v) else
                    (float(v) if isinstance(v, (int, float, np.floating, np.integer)) else v))
                for c, v in r[keep].items()} for k, r in table.iterrows()}


register(ShapeStudy())
