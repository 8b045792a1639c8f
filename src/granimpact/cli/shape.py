"""CLI for ``granimpact shape``: collisional drag, torque and stability of intruder noses (SI units)."""

from __future__ import annotations

import math

import numpy as np
from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import JSON_HELP, emit

app = typer.Typer(
    help="Collisional model of intruder shapes (docs/collisional.md): drag h0 = B0 I[C] + tip "
    "term, torque, rotational stability Gamma^2 and growth rate lambda_+. SI units throughout.",
    no_args_is_help=True,
)

B0Opt = Annotated[float, typer.Option("--B0", help="Collisional coefficient B0 in kg/m^2.")]
HInfOpt = Annotated[float, typer.Option("--h-inf", help="Asymptotic tip drag h_inf in kg/m "
                                        "(h_tip = h_inf (1 - exp(-2 s)), sharp noses only).")]
TipOpt = Annotated[bool, typer.Option("--tip/--no-tip", help="Include the tip drag and tip "
                                      "torque of a sharp nose.")]
ApproxOpt = Annotated[str, typer.Option(
    "--approximation", help="Eigenvalue approximation: 'constant-speed' (lambda = +-Gamma) or "
    "'drag-deceleration' (lambda = h/2m +- sqrt(h^2/4m^2 + Gamma^2)).")]
JsonOpt = Annotated[bool, typer.Option("--json", help=JSON_HELP)]
DemOpt = Annotated[bool, typer.Option(
    "--dem", help="Also print the DEM body an impact would use (key 'dem'): the outline in "
    "grain diameters d, area [d^2], mass [m, grains' areal density], inertia [m d^2], "
    "bounding radius [d], core vertices [d] and rounding [d].")]
GrainOpt = Annotated[float, typer.Option(
    "--grain-diameter", help="Mean grain diameter d in m that converts the shape to DEM units "
    "(with --dem), > 0.")]
NVertOpt = Annotated[int, typer.Option(
    "--n-vertices", help="Vertices of a polygonised curved outline (with --dem), >= 3.")]
MassOpt = Annotated[Optional[float], typer.Option(
    "--mass", help="Intruder mass [kg] (default: bronze sheet, 20.49 kg/m^2 times the area).")]


def _model(B0, h_inf, tip, approximation):
    from ..models.collisional import CollisionalModel, TipDrag

    return CollisionalModel(B0=B0, tip=TipDrag(h_inf=h_inf) if tip else None,
                            approximation=approximation)


def dem_geometry(shape, grain_diameter: float, n_vertices: int = 64) -> dict:
    """The DEM body of a model shape (`Spheropolygon.from_shape`, area-matched outline, mass
    from the grains' areal density) as a JSON-ready dict in DEM units (d, m, m d^2)."""
    from ..dem.spheropolygon import Spheropolygon
    from ..errors import InputError

    if not (math.isfinite(grain_diameter) and grain_diameter > 0):
        raise InputError(f"--grain-diameter: must be > 0 m, got {grain_diameter}")
    body = Spheropolygon.from_shape(shape, grain_diameter, n_vertices=n_vertices)
    out = body.summary()
    out.update(core_vertices=body.vertices.tolist(), grain_diameter_m=grain_diameter,
               width=float(np.ptp(body.outline()[:, 0])), lowest_point=body.lowest_point(),
               units="lengths d, mass m, inertia m d^2, area d^2")
    return out


def _report(shape, B0, h_inf, tip, approximation, as_json, extra=None, dem=False,
            grain_diameter=4e-3, n_vertices=64):
    summary = _model(B0, h_inf, tip, approximation).evaluate(shape).summary
    summary.update(extra or {})
    if dem:
        summary["dem"] = dem_geometry(shape, grain_diameter, n_vertices)
    summary["units"] = {k: u for k, u in (("area", "m^2"), ("inertia", "kg m^2")) if k in summary}
    emit(summary, as_json, title=f"granimpact shape {shape.name}", system="SI")


@app.command()
def circle(
    diameter: Annotated[float, typer.Option("--diameter", help="Disk diameter D [m].")],
    mass: MassOpt = None,
    B0: B0Opt = 7.6,
    h_inf: HInfOpt = 0.2,
    approximation: ApproxOpt = "constant-speed",
    as_json: JsonOpt = False,
    dem: DemOpt = False,
    grain_diameter: GrainOpt = 4e-3,
    n_vertices: NVertOpt = 64,
):
    """Circular intruder: I = 2D/3 (m), no torque (J = 0)."""
    from ..models.collisional.shapes import Circle

    _report(Circle(diameter, mass=mass), B0, h_inf, True, approximation, as_json,
            {"diameter": diameter}, dem, grain_diameter, n_vertices)


@app.command()
def ogive(
    aspect: Annotated[float, typer.Option("--aspect", help="Nose aspect ratio a/b "
                                          "(a along the motion, b = D/2); dimensionless, > 0.")],
    width: Annotated[float, typer.Option("--width", help="Width D = 2b [m].")],
    tail: Annotated[float, typer.Option("--tail", help="Rectangular tail length L in m.")] = 0.0,
    mass: MassOpt = None,
    B0: B0Opt = 7.6,
    h_inf: HInfOpt = 0.2,
    approximation: ApproxOpt = "constant-speed",
    as_json: JsonOpt = False,
    dem: DemOpt = False,
    grain_diameter: GrainOpt = 4e-3,
    n_vertices: NVertOpt = 64,
):
    """Ogive: half-ellipse nose on a rectangular tail."""
    from ..models.collisional.shapes import Ogive

    _report(Ogive(aspect, width, tail, mass=mass), B0, h_inf, True, approximation, as_json,
            {"aspect": aspect, "width": width, "tail": tail}, dem, grain_diameter, n_vertices)


@app.command()
def triangle(
    slope: Annotated[float, typer.Option("--slope", help="Edge slope s = cot(half angle), "
                                         "dimensionless, >= 0.")],
    width: Annotated[float, typer.Option("--width", help="Base width W [m].")],
    area: Annotated[Optional[float], typer.Option(
        "--area", help="Total area A in m^2; sets the tail length (give --area or --tail).")] = None,
    tail: Annotated[Optional[float], typer.Option(
        "--tail", help="Tail length L in m (instead of --area).")] = None,
    mass: MassOpt = None,
    tip_radius: Annotated[float, typer.Option("--tip-radius", help="Tip rounding radius r [m] "
                                              "(geometry only).")] = 1.5e-3,
    tip: TipOpt = True,
    B0: B0Opt = 7.6,
    h_inf: HInfOpt = 0.2,
    approximation: ApproxOpt = "constant-speed",
    as_json: JsonOpt = False,
    dem: DemOpt = False,
    grain_diameter: GrainOpt = 4e-3,
):
    """Triangular nose on a rectangular tail: I = W/(1+s^2), plus the tip term."""
    from ..models.collisional.shapes import Triangle

    shape = Triangle(slope, width, tail=tail, area=area, tip_radius=tip_radius, mass=mass)
    _report(shape, B0, h_inf, tip, approximation, as_json,
            {"slope": slope, "half_angle_deg": math.degrees(shape.half_angle),
             "width": width, "tail": shape.tail}, dem, grain_diameter)


@app.command("critical-slope")
def critical_slope_cmd(
    width: Annotated[float, typer.Option("--width", help="Base width W [m].")],
    area: Annotated[float, typer.Option("--area", help="Total area A in m^2 (fixed).")],
    mass: MassOpt = None,
    tip_radius: Annotated[float, typer.Option("--tip-radius", help="Tip radius r [m].")] = 1.5e-3,
    tip: TipOpt = True,
    B0: B0Opt = 7.6,
    h_inf: HInfOpt = 0.2,
    approximation: ApproxOpt = "constant-speed",
    as_json: JsonOpt = False,
):
    """Slope s_c where Gamma^2 of the triangle family (fixed W, A, mass) changes sign."""
    from ..models.collisional import critical_slope

    res = critical_slope(width, area, mass, tip_radius=tip_radius,
                         model=_model(B0, h_inf, tip, approximation))
    emit({"s_c": res.s_c, "sign_changes": res.sign_changes, "s_max": float(res.slopes[-1]),
          "tip": tip, "approximation": approximation, "criterion": "Gamma^2 > 0 is unstable",
          "B0": B0}, as_json, title="critical slope")


@app.command()
def series(
    name: Annotated[str, typer.Argument(help="Series name; only 'paper' (the paper's intruders).")],
    out: Annotated[Path, typer.Option("--out", help="Folder for series.csv/json and plots.")] = Path(
        "shape-series"),
    ogive_tail: Annotated[str, typer.Option(
        "--ogive-tail", help="a/b = 3 ogive tail: 'quoted' (4.15 cm) or 'b' (4.65 cm).")] = "quoted",
    B0: B0Opt = 7.6,
    h_inf: HInfOpt = 0.2,
    approximation: ApproxOpt = "constant-speed",
    as_json: JsonOpt = False,
):
    """Table and plots of a shape series (h0 vs I, h0 vs s, lambda_+ vs s, shapes to scale)."""
    from ..errors import InputError
    from ..models.collisional.series import paper_series

    if name != "paper":
        raise InputError(f"name: unknown series {name!r}; allowed: 'paper'")
    res = paper_series(_model(B0, h_inf, True, approximation), ogive_tail=ogive_tail)
    files = res.write(out)
    summary = res.summary
    summary.update({"out": str(out), "files": [str(f) for f in files]})
    if as_json:
        emit(summary, True)
        return
    from rich.console import Console
    from rich.table import Table

    cols = ["label", "I", "h0_sides", "h0_tip", "h0", "gamma2", "lambda_plus",
            "lambda_plus_no_tip"]
    table = Table(title=f"paper series (B0 = {B0:g} kg/m^2, approximation {approximation})")
    for c in cols:
        table.add_column(c)
    for r in res.rows:
        table.add_row(*[r[c] if isinstance(r[c], str) else f"{r[c]:.4g}" for c in cols])
    con = Console()
    con.print(table)
    con.print(f"s_c with tip = {res.s_c_tip:.4g}, without tip = {res.s_c_no_tip:.4g}; "
              f"B0 fit of the quoted h0 values = {res.quoted_fit.B0:.3g} ± "
              f"{res.quoted_fit.stderr:.2g} kg/m^2")
    con.print(str(out))
