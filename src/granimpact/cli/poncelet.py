"""CLI for ``granimpact poncelet``: predict with the Poncelet law, fit it to trajectories.

Heavy modules are imported inside the commands (keeps ``granimpact --help`` fast).
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from .common import JSON_HELP, console, emit

app = typer.Typer(
    help="Poncelet drag law m z'' = m g - f(z) - h(z) z'^2: predictions and fits. "
    "Units: SI (kg, m, s) for experiments, DEM (grain mass m, d, tau_c) for simulations.",
    no_args_is_help=True,
)


def _unit_name(units: str) -> str:
    from ..errors import InputError

    u = units.upper()
    if u not in ("SI", "DEM"):
        raise InputError(f"--units: must be SI or DEM, got {units!r}")
    return u


@app.command()
def predict(
    mass: float = typer.Option(..., "--mass", help="Intruder mass [kg in SI; grain masses m in DEM units], > 0."),
    f0: float = typer.Option(0.0, "--f0", help="Static resistance at the surface f0 [N; m d/tau_c^2]."),
    k: float = typer.Option(0.0, "--k", help="Depth slope of f = f0 + k z [N/m; m/tau_c^2], >= 0."),
    b: float = typer.Option(0.0, "--b", help="Drag coefficient h = b [kg/m; m/d], >= 0."),
    v0: List[float] = typer.Option(..., "--v0", help="Impact speed [m/s; d/tau_c], >= 0; repeat for several."),
    g: float = typer.Option(9.81, "--g", help="Gravity [m/s^2; d/tau_c^2 for DEM, pi^2/(2 k_n)]."),
    units: str = typer.Option("SI", "--units", help="Unit system of all values: SI or DEM (labels only)."),
    trajectory: Optional[Path] = typer.Option(
        None, "--trajectory", help="Write the trajectory t, z, v, a of the first --v0 to this CSV file."),
    n: int = typer.Option(1001, "--n", help="Samples of the written trajectory (uniform in time), >= 2."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Stopping depth z_stop and time t_stop of the law f = f0 + k z, h = b (closed forms).

    JSON keys: unit_system, units (the unit of each value), mass, f0, k, b, g, v0, K0, z_stop,
    t_stop, stops (null for a never-stopping intruder's inf values), trajectory (the CSV
    written, or null). One --v0 gives numbers, several give lists.
    """
    import numpy as np

    from ..analysis.poncelet_fit import UNIT_LABELS
    from ..fileio import atomic_path
    from ..models.poncelet import PonceletLaw

    u = _unit_name(units)
    m = mass
    _check_physical(mass=mass, f0=f0, k=k, b=b, g=g, v0=v0)
    law = PonceletLaw.linear(m, f0=f0, k=k, b=b, g=g)
    v = np.asarray(v0, dtype=float)
    zs = np.atleast_1d(law.z_stop(v))
    ts = np.atleast_1d(law.t_stop(v))
    single = len(v0) == 1
    pick = (lambda x: float(x[0])) if single else (lambda x: [float(y) for y in x])
    summary = {"unit_system": u, "mass": m, "f0": f0, "k": k, "b": b, "g": g, "v0": pick(v), "K0": pick(0.5 * m * v**2),
               "z_stop": pick(zs), "t_stop": pick(ts),
               "stops": bool(np.isfinite(zs[0])) if single else [bool(x) for x in np.isfinite(zs)],
               "trajectory": None}
    if trajectory is not None:
        from ..errors import InputError

        if not np.isfinite(ts[0]):
            raise InputError("--trajectory: this law never stops the intruder; nothing to write")
        tr = law.trajectory(float(v[0]), n=n)
        df = tr.to_frame()
        L = UNIT_LABELS[u]
        df.columns = [f"t [{L['t']}]", f"z [{L['z']}]", f"v [{L['v']}]", f"a [{L['a']}]"]
        with atomic_path(trajectory) as tmp:
            df.to_csv(tmp, index=False)
        summary["trajectory"] = str(trajectory)
    emit(summary, as_json, title=f"Poncelet prediction ({u} units)", system=u)


def _check_physical(**values) -> None:
    """Exit 2 naming the flag for a non-finite value, a negative one, or g <= 0."""
    import math

    from ..errors import InputError

    for name, v in values.items():
        for x in (v if isinstance(v, (list, tuple)) else [v]):
            if x is None:
                continue
            if not math.isfinite(x):
                raise InputError(f"--{name.replace('_', '-')}: must be a finite number, got {x}")
            if x < 0 or (name in ("mass", "g") and x == 0):
                bound = "> 0" if name in ("mass", "g") else ">= 0"
                raise InputError(f"--{name.replace('_', '-')}: must be {bound}, got {x}")


def _fit_summary(s: dict) -> dict:
    """The fit's summary in the CLI vocabulary: unit_system, and units keyed by value name."""
    from ..analysis.poncelet_fit import UNIT_LABELS
    from .common import summary_units

    s = dict(s)
    system = s.pop("units")
    s.pop("unit_labels", None)
    methods = {k: {kk: vv for kk, vv in m.items() if kk != "units"} for k, m in s["methods"].items()}
    names = {"mass": 1, "g": 1, **{k: 1 for m in methods.values() for k in m}}
    L = UNIT_LABELS[system]
    units = summary_units(names, system)
    units.update({k: v for k, v in {"h_eff": L["h"], "f0_eff": L["f"], "b_prime": L["bprime"],
                                    "z_ref": L["z"], "rms_v": L["v"]}.items() if k in names})
    return {"unit_system": system, **{k: v for k, v in s.items() if k != "methods"},
            "methods": methods, "units": units}


def _parse_columns(spec: Optional[str]) -> Optional[dict]:
    from ..errors import InputError

    if not spec:
        return None
    out = {}
    for part in spec.split(","):
        if "=" not in part:
            raise InputError(f"--columns: expected ROLE=NAME pairs like t=time,z=depth; got {part!r}")
        role, name = (x.strip() for x in part.split("=", 1))
        if role not in ("t", "z", "v", "a"):
            raise InputError(f"--columns: role must be one of t, z, v, a; got {role!r}")
        out[role] = name
    return out


@app.command()
def fit(
    paths: List[Path] = typer.Argument(..., help="Run files (.h5), CSV files, or folders of them (a sweep folder)."),
    out: Path = typer.Option(Path("poncelet_fit"), "--out", help="Folder for the tables (CSV) and plots (PNG)."),
    mass: Optional[float] = typer.Option(None, "--mass", help="Intruder mass for CSV input [kg; grain masses m], > 0."),
    g: Optional[float] = typer.Option(None, "--g", help="Gravity for CSV input [m/s^2; d/tau_c^2]."),
    units: str = typer.Option("SI", "--units", help="Unit system of CSV input: SI or DEM (run files are DEM)."),
    columns: Optional[str] = typer.Option(
        None, "--columns", help="CSV column names, e.g. t=time,z=depth,v=vz,a=az (defaults t|time, z|depth, v|vz, a|az)."),
    t_scale: float = typer.Option(1.0, "--t-scale", help="Multiply the CSV time column by this (e.g. 1e-3 for ms)."),
    z_scale: float = typer.Option(1.0, "--z-scale", help="Multiply the CSV depth column by this (1e-3 for mm; -1 if positive up)."),
    z_offset: float = typer.Option(0.0, "--z-offset", help="Surface position, subtracted after scaling [m; d]."),
    smoothing: str = typer.Option("savgol", "--smoothing", help="Derivatives: savgol, lowpass (zero-phase Butterworth) or none."),
    window: Optional[float] = typer.Option(
        None, "--window", help="Savitzky-Golay window [s; tau_c], default 1/8 of the impact duration."),
    polyorder: int = typer.Option(3, "--polyorder", help="Savitzky-Golay polynomial order, 2-6."),
    cutoff: Optional[float] = typer.Option(
        None, "--cutoff", help="Low-pass cutoff [Hz; 1/tau_c]; default 133 Hz (the paper's) in SI."),
    trim: Optional[float] = typer.Option(None, "--trim", help="Time dropped after impact and before the stop [s; tau_c], default 0."),
    measured: bool = typer.Option(True, "--measured/--no-measured", help="Use (smoothed) measured v, a columns when present."),
    bins: int = typer.Option(12, "--bins", help="Depth bins of the acceleration method, >= 2."),
    z_min: Optional[float] = typer.Option(None, "--z-min", help="Shallowest depth used for (f0, k, b) [m; d], e.g. below a surface transient."),
    z_max: Optional[float] = typer.Option(None, "--z-max", help="Deepest depth used for (f0, k, b) [m; d]."),
    v_ref: str = typer.Option(
        "fit", "--v-ref", help="Global fit start speeds: fit (free per trajectory) or impact (measured; needs z-min unset)."),
    n_boot: int = typer.Option(200, "--n-boot", help="Bootstrap resamples for the error bars, >= 10."),
    seed: int = typer.Option(0, "--seed", help="Random seed of the bootstrap."),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Fit f(z), h(z) and (f0, k, b) to a set of trajectories by every method; write tables and plots.

    Only the descending part (impact to the first zero of v) is used. JSON keys: unit_system,
    units (the unit of each value, by its name), n_trajectories, mass, g, smoothing, methods
    (acceleration, energy, global: f0, k, b and *_err; stop_depth: a, b_prime, c, h_eff,
    f0_eff), skipped (method: why), skipped_files (file of a folder: why), out, files.
    """
    from ..analysis.poncelet_fit import Smoothing, fit_all, load_trajectories
    from ..errors import InputError

    u = _unit_name(units)
    if n_boot < 10:
        raise InputError(f"--n-boot: must be >= 10, got {n_boot}")
    if bins < 2:
        raise InputError(f"--bins: must be >= 2, got {bins}")
    sm = Smoothing(method=smoothing, window=window, polyorder=polyorder, cutoff=cutoff,
                   use_measured=measured, trim=trim)
    _check_physical(mass=mass, g=g)
    import warnings

    with warnings.catch_warnings():  # skipped files are reported below, once
        warnings.simplefilter("ignore")
        ts = load_trajectories(paths, mass=mass, g=g, units=u, columns=_parse_columns(columns),
                               t_scale=t_scale, z_scale=z_scale, z_offset=z_offset,
                               use_measured=measured)
    for name, why in ts.skipped.items():
        console.print(f"[yellow]warning: skipped {name}[/yellow]: {why}")
    console.print(f"fitting {len(ts)} trajectories ({ts.units} units)")
    fr = None if (z_min is None and z_max is None) else (z_min, z_max)
    res = fit_all(ts, smoothing=sm, bins=bins, fit_range=fr, n_boot=n_boot, seed=seed, v_ref=v_ref)
    files = res.save(out)
    summary = _fit_summary(res.summary)
    summary["skipped_files"] = dict(ts.skipped)
    summary["out"] = str(out)
    summary["files"] = [str(p) for p in files]
    if as_json:
        emit(summary, True)
        return
    table = res.to_frame()
    console.print(table.to_string(index=False))
    for name, why in res.skipped.items():
        console.print(f"[yellow]skipped {name}[/yellow]: {why}")
    console.print(f"wrote {len(files)} files to {out}")
