"""CLI of the DEM engine: bed, impact, contact-check, demo, config."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from .._util.validation import writable_dir
from .common import CACHE_DIR_HELP, JSON_HELP, THREADS_HELP, console, emit, file_stem, finite

Opt = typer.Option

# Options shared by the commands that build an ImpactConfig (None = keep the config's value).
CONFIG_HELP = "TOML file holding any of the sections [bed], [contact], [intruder], [run]; flags override it."


def build_config(config: Optional[Path] = None, base: dict | None = None, **flags):
    """ImpactConfig from an optional TOML file (or ``base``, a config dict), then the CLI
    flags that were given."""
    from ..config import ImpactConfig, load_toml, set_path

    cfg = load_toml(config) if config else (ImpactConfig.model_validate(base) if base else ImpactConfig())
    model = flags.pop("model", None)
    if model is not None and model not in (1, 2):
        from ..errors import InputError

        raise InputError(f"--model must be 1 (static friction) or 2 (kinetic only), got {model}")
    if model is not None:
        cfg = cfg.model_copy(update={"contact": cfg.contact.with_model(model)})
        cfg = ImpactConfig.model_validate(cfg.model_dump())
    paths = {
        "n": "bed.n", "width": "bed.width", "height": "bed.height",
        "polydispersity": "bed.polydispersity", "seed": "bed.seed",
        "e": "contact.grain.e", "mu": "contact.grain.mu", "alpha": "contact.alpha",
        "damping": "contact.damping", "k_n": "contact.k_n", "stiffness": "contact.stiffness",
        "v0": "intruder.v0", "x": "intruder.x", "diameter": "intruder.diameter",
        "mass": "intruder.mass", "dt": "run.dt", "t_max": "run.t_max",
        "record_every": "run.record_every", "snapshot_every": "run.snapshot_every",
        "stop_at_rest": "run.stop_at_rest", "threads": "run.threads",
        "shape": "intruder.shape", "slope": "intruder.slope", "tip_radius": "intruder.tip_radius",
        "tail": "intruder.tail", "aspect": "intruder.aspect", "shape_height": "intruder.height",
        "vertices": "intruder.vertices", "rounding": "intruder.rounding",
        "tilt": "intruder.theta0", "omega0": "intruder.omega0",
        "fixed_rotation": "intruder.fixed_rotation", "fixed_x": "intruder.fixed_x",
    }
    from ..errors import InputError

    from ..config import apply_params

    params = {}
    for key, value in flags.items():
        if value is not None:
            params[paths[key]] = _parse_vertices(value) if key == "vertices" else value
    if not params:
        return cfg
    try:  # all at once: a shape and its parameters are checked together
        return apply_params(cfg, params)
    except InputError as exc:  # name the flag the user typed
        msg = str(exc).split("}: ")[-1]  # drop the echo of all the params
        named = [k for k, v in flags.items() if v is not None and paths[k] in msg]
        if named:
            msg = f"--{named[0].replace('_', '-')}: {paths[named[0]]}: {msg}"
        raise InputError(msg) from None


def _parse_vertices(text: str):
    """--vertices as JSON [[x, y], ...] (d)."""
    import json

    from ..errors import InputError

    try:
        v = json.loads(text)
        v = [(float(a), float(b)) for a, b in v]
    except (ValueError, TypeError):
        raise InputError(f"--vertices: expected JSON [[x, y], ...] in d, got {text!r}") from None
    return v


def _progress(description: str, enabled: bool = True):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn(description), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                    disable=not enabled, transient=False)


def _bed(cfg, cache, threads, quiet=False):
    from ..dem.bed import prepare_bed
    from ..io.bedfile import bed_path, default_cache_dir

    cache = writable_dir(cache or default_cache_dir(), "--cache-dir")
    path = bed_path(cache, cfg.bed_key())
    with _progress("bed", not quiet) as prog:
        task = prog.add_task("bed", total=1.0)

        def cb(t, ke):
            # drag phase ends when KE/grain < threshold: show progress on a log scale
            frac = min(0.99, max(0.0, math.log10(max(ke, 1e-30) / 1e-2) /
                                 math.log10(cfg.bed.settle_ke / 1e-2)))
            prog.update(task, completed=frac)

        bed = prepare_bed(cfg, cache_dir=cache, threads=threads, progress=cb)
        prog.update(task, completed=1.0)
    return bed, path, bed.cached  # true only when the entry was valid and used


def _emit_impact(res, as_json: bool) -> None:
    s = dict(res.summary)
    s["out"] = str(res.path)
    s["files"] = [str(res.path), str(Path(res.path).with_suffix(".csv"))]
    emit(s, as_json, "impact", system="DEM")


def register(app: typer.Typer) -> None:
    @app.command("bed")
    def bed_cmd(
        config: Optional[Path] = Opt(None, "--config", help=CONFIG_HELP),
        n: Optional[int] = Opt(None, help="number of grains (default 6000), > 0"),
        width: Optional[float] = Opt(None, help="periodic box width L [d] (default 100)"),
        height: Optional[float] = Opt(None, help="height W of the placement region [d] (default 60)"),
        polydispersity: Optional[float] = Opt(None, help="r: diameters uniform in d(1±r), in [0, 1) (default 0.2)"),
        seed: Optional[int] = Opt(None, help="random seed of placement and sizes (default 0)"),
        model: Optional[int] = Opt(None, help="friction model: 1 = static (k_t = 0.8 k_n), 2 = kinetic only (k_t = 0)"),
        e: Optional[float] = Opt(None, help="grain-grain restitution, in (0, 1] (default 0.5)"),
        mu: Optional[float] = Opt(None, help="grain-grain friction coefficient, >= 0 (default 0.5)"),
        alpha: Optional[float] = Opt(None, help="normal force exponent, F = k x^alpha, in [1, 3] (default 1)"),
        threads: Optional[int] = Opt(None, "--threads", min=0, help=THREADS_HELP),
        cache_dir: Optional[Path] = Opt(None, "--cache-dir", help=CACHE_DIR_HELP),
        as_json: bool = Opt(False, "--json", help=JSON_HELP),
    ):
        """Prepare (or load from the cache) a settled bed and report its statistics:
        surface height [d], bulk packing fraction, mean coordination number."""
        cfg = build_config(config, n=n, width=width, height=height, polydispersity=polydispersity,
                           seed=seed, model=model, e=e, mu=mu, alpha=alpha, threads=threads)
        bed, path, cached = _bed(cfg, cache_dir, cfg.run.threads, quiet=as_json)
        st = bed.stats
        emit({"out": str(path), "cached": cached, "key": bed.key, "grains": st["grains"],
              "surface_height": st["surface_height"], "packing_fraction": st["packing_fraction"],
              "coordination": st["coordination"], "rattler_fraction": st["rattler_fraction"],
              "ke_final": st["ke_final"], "settle_time": st["t_total"],
              "settle_wall_s": st["settle_wall_s"]}, as_json, "bed", system="DEM")

    @app.command("impact")
    def impact_cmd(
        config: Optional[Path] = Opt(None, "--config", help=CONFIG_HELP),
        v0: Optional[float] = Opt(None, help="launch speed [d/tau_c], in [0, 20] (default 0.7)"),
        model: Optional[int] = Opt(None, help="friction model: 1 = static (k_t = 0.8 k_n), 2 = kinetic only (k_t = 0, the default)"),
        e: Optional[float] = Opt(None, help="grain-grain (and grain-intruder) restitution, in (0, 1] (default 0.5)"),
        mu: Optional[float] = Opt(None, help="grain-grain (and grain-intruder) friction, >= 0 (default 0.5)"),
        alpha: Optional[float] = Opt(None, help="normal force exponent, in [1, 3] (default 1)"),
        x: Optional[float] = Opt(None, "--x", help="drop position as a fraction of the box width L, in [0, 1] (default 0.5)"),
        diameter: Optional[float] = Opt(None, help="intruder diameter D_i [d] (default 10); for a shaped intruder its width W [d] across the motion"),
        shape: Optional[str] = Opt(None, help="intruder shape: disk (default), triangle, ogive, polygon or rectangle (a rigid body, free to translate and rotate)"),
        slope: Optional[float] = Opt(None, help="triangle edge slope s (nose length / half-width), dimensionless, in [0, 20] (default 1)"),
        tip_radius: Optional[float] = Opt(None, help="triangle corner (tip) radius [d], >= 0 (default 0)"),
        tail: Optional[float] = Opt(None, help="rectangular tail above a triangle or ogive nose [d], >= 0 (default 0; a slope-0 triangle needs > 0)"),
        aspect: Optional[float] = Opt(None, help="ogive nose a/b (nose length / half-width), dimensionless, in (0, 20] (default 1)"),
        shape_height: Optional[float] = Opt(None, "--shape-height", help="rectangle height [d], > 0 (default: its width)"),
        vertices: Optional[str] = Opt(None, help="polygon outline as JSON [[x, y], ...] [d], convex, y up"),
        rounding: Optional[float] = Opt(None, help="corner rounding radius of an ogive, polygon or rectangle [d], >= 0 (default 0)"),
        tilt: Optional[float] = Opt(None, help="initial tilt theta0 [rad], counter-clockwise, in [-pi, pi] (default 0)"),
        omega0: Optional[float] = Opt(None, help="initial angular velocity [1/tau_c], counter-clockwise, in [-10, 10] (default 0)"),
        fixed_rotation: Optional[bool] = Opt(None, "--fixed-rotation/--free-rotation", help="hold a shaped intruder's angular velocity at omega0 (default free)"),
        fixed_x: Optional[bool] = Opt(None, "--fixed-x/--free-x", help="hold a shaped intruder's horizontal velocity at 0 (default free)"),
        mass: Optional[float] = Opt(None, help="intruder mass [m] (default (D_i/d)^2: the grains' areal density)"),
        t_max: Optional[float] = Opt(None, help="simulated time after first contact [tau_c] (default 400)"),
        dt: Optional[float] = Opt(None, help="time step [tau_c], at most 0.1 (default 0.02)"),
        record_every: Optional[int] = Opt(None, help="record the intruder every k steps (default 1)"),
        snapshot_every: Optional[float] = Opt(None, help="time between grain/contact snapshots [tau_c] (default 20)"),
        stop_at_rest: Optional[bool] = Opt(None, "--stop-at-rest/--no-stop-at-rest", help="stop once the intruder has been at rest for run.rest_time [tau_c]"),
        n: Optional[int] = Opt(None, help="number of grains of the bed (default 6000)"),
        width: Optional[float] = Opt(None, help="bed width L [d] (default 100)"),
        height: Optional[float] = Opt(None, help="bed placement height W [d] (default 60)"),
        seed: Optional[int] = Opt(None, help="bed seed (default 0)"),
        threads: Optional[int] = Opt(None, "--threads", min=0, help=THREADS_HELP),
        cache_dir: Optional[Path] = Opt(None, "--cache-dir", help=CACHE_DIR_HELP),
        out: Path = Opt(Path("runs"), "--out", help="folder for the run file (.h5) and its CSV"),
        name: Optional[str] = Opt(None, help="run file name without extension (default impact-<config hash>)"),
        resume: Optional[Path] = Opt(None, "--resume", help="carry on an interrupted run from its latest checkpoint: the run file path (.h5) it was writing, or its .checkpoint.h5; the result is bit-identical to an uninterrupted run; other flags are not allowed"),
        from_run: Optional[Path] = Opt(None, "--from", help="start a new run from a snapshot of this run file (with --snapshot); its config unless flags override it; springs start at zero (snapshots hold none), so this is a new run, not a continuation"),
        snapshot: Optional[int] = Opt(None, "--snapshot", help="snapshot index of --from, in [0, number of snapshots)"),
        as_json: bool = Opt(False, "--json", help=JSON_HELP),
    ):
        """Drop an intruder (a disk, or a rigid triangle, ogive, polygon or rectangle) on a
        settled bed; write a run file and print the summary: z_stop, z_max, z_final [d],
        t_stop [tau_c], theta_final [rad], speed in particle-steps/s."""
        from ..config import config_hash
        from ..dem.impact import run_impact
        from ..errors import InputError

        given = {k: v for k, v in dict(config=config, v0=v0, model=model, e=e, mu=mu, alpha=alpha, x=x,
                 diameter=diameter, mass=mass, t_max=t_max, dt=dt, record_every=record_every,
                 snapshot_every=snapshot_every, stop_at_rest=stop_at_rest, n=n, width=width,
                 height=height, seed=seed, name=name, from_run=from_run, snapshot=snapshot,
                 cache_dir=cache_dir).items()
                 if v is not None}
        if resume is not None:
            if given:
                flags = ", ".join("--" + k.replace("_", "-") for k in given)
                raise InputError(f"--resume continues a run with its own config: drop {flags}")
            with _progress("impact (resumed)", not as_json) as prog:
                task = prog.add_task("impact", total=1.0)
                res = run_impact(resume=resume, threads=threads,
                                 progress=lambda f: prog.update(task, completed=f))
            _emit_impact(res, as_json)
            return
        if (from_run is None) != (snapshot is None):
            raise InputError("--from and --snapshot go together")
        if from_run is not None:
            from ..io.runfile import load_run

            base = load_run(from_run).config
            cfg = build_config(config, **{k: v for k, v in given.items() if k not in
                                          ("config", "name", "from_run", "snapshot", "cache_dir")},
                               threads=threads, base=base)
            path = Path(out) / f"{name or Path(from_run).stem + f'-from-{snapshot}'}.h5"
            with _progress("impact", not as_json) as prog:
                task = prog.add_task("impact", total=1.0)
                res = run_impact(cfg, out=path, start_from=(from_run, snapshot),
                                 progress=lambda f: prog.update(task, completed=f))
            _emit_impact(res, as_json)
            return

        cfg = build_config(config, v0=v0, model=model, e=e, mu=mu, alpha=alpha, x=x,
                           diameter=diameter, mass=mass, t_max=t_max, dt=dt, shape=shape,
                           slope=slope, tip_radius=tip_radius, tail=tail, aspect=aspect,
                           shape_height=shape_height, vertices=vertices, rounding=rounding,
                           tilt=tilt, omega0=omega0, fixed_rotation=fixed_rotation,
                           fixed_x=fixed_x,
                           record_every=record_every, snapshot_every=snapshot_every,
                           stop_at_rest=stop_at_rest, n=n, width=width, height=height,
                           seed=seed, threads=threads)
        stem = file_stem(name) if name is not None else None
        from ..dem.checks import check_setup
        from ..dem.impact import intruder_body

        intruder_body(cfg.intruder)  # a bad outline fails now, not after settling the bed
        check_setup(cfg)  # before the bed is settled
        out = writable_dir(out, "--out")
        bed, _, _ = _bed(cfg, cache_dir, cfg.run.threads, quiet=as_json)
        path = Path(out) / f"{stem or 'impact-' + config_hash(cfg.model_dump())}.h5"
        with _progress("impact", not as_json) as prog:
            task = prog.add_task("impact", total=1.0)
            res = run_impact(cfg, out=path, bed=bed, progress=lambda f: prog.update(task, completed=f))
        _emit_impact(res, as_json)

    @app.command("contact-check")
    def contact_check(
        pair: str = Opt("grain", help="the second body: grain, wall (fixed particle), intruder, or "
                        "all (grain-grain for the smallest, mean and largest grains, grain-wall, "
                        "grain-intruder, head-on)"),
        v0: float = Opt(0.1, "--v0", help="impact speed of the pair [d/tau_c], > 0"),
        angle: float = Opt(0.0, help="angle between the velocity and the line of centres [rad], in (-pi/2, pi/2)"),
        e: Optional[float] = Opt(None, help="restitution of that pair, in (0, 1] (default: the config's)"),
        mu: Optional[float] = Opt(None, help="friction of that pair, >= 0"),
        model: Optional[int] = Opt(None, help="friction model 1 (k_t = 0.8 k_n) or 2 (k_t = 0)"),
        alpha: Optional[float] = Opt(None, help="normal force exponent, in [1, 3]"),
        damping: Optional[str] = Opt(None, help="'paper' (gamma_n = -2 ln e / tau_c times m_eff; "
                                     "requested e = 0.5 really gives 0.49 for two mean grains, "
                                     "0.57 for the smallest, 0.42 for the largest, 0.36 "
                                     "grain-intruder, and the walls' e = 0.1 gives no rebound), "
                                     "'exact' (exact for two mean grains only) or 'exact_pair' "
                                     "(exact for every pair kind and size)"),
        diameter: float = Opt(1.0, help="diameter of the second body [d], in (0, 1e4] (the first is a mean grain); ignored with --pair all"),
        dt: float = Opt(0.002, help="time step [tau_c] (small: this measures the law, not the integrator)"),
        config: Optional[Path] = Opt(None, "--config", help=CONFIG_HELP),
        as_json: bool = Opt(False, "--json", help=JSON_HELP),
    ):
        """Simulate two-body collisions and print the measured restitution and contact
        duration [tau_c] next to the requested e (the paper's damping misses it, by an amount
        that depends on the pair's reduced mass)."""
        from ..config import set_path
        from ..dem.collision import binary_collision, pair_survey
        from ..errors import InputError

        if pair not in ("grain", "wall", "intruder", "all"):
            raise InputError(f"--pair must be grain, wall, intruder or all, got {pair!r}")
        finite(v0, "--v0", lo=0.0)
        finite(angle, "--angle", lo=-math.pi / 2, hi=math.pi / 2)
        finite(diameter, "--diameter", lo=0.0, hi=1e4, hi_open=False)
        finite(dt, "--dt", lo=0.0, hi=0.1, hi_open=False)
        cfg = build_config(config, model=model, alpha=alpha, damping=damping)
        if pair == "all":
            if e is not None or mu is not None:
                raise InputError("--e and --mu set one pair: use them without --pair all")
            rows = pair_survey(cfg.contact, cfg.bed.polydispersity, cfg.intruder.diameter, speed=v0, dt=dt)
            keep = ("case", "requested_e", "restitution", "duration", "separated", "diameters",
                    "note")
            summary = {"damping": cfg.contact.damping, "alpha": cfg.contact.alpha, "speed": v0,
                       "dt": dt, "pairs": [{k: r[k] for k in keep} for r in rows],
                       "units": {"speed": "d/tau_c", "dt": "tau_c", "pairs.duration": "tau_c",
                                 "pairs.diameters": "d"}}
            if as_json:
                emit(summary, True)
            else:
                for r in summary["pairs"]:
                    console.print(f"{r['case']:22s} requested e {r['requested_e']:.3f}  measured "
                                  f"{r['restitution']:.4f}  duration {r['duration']:.4f} tau_c"
                                  + (f"  ({r['note']})" if r["note"] else ""))
            return
        target = pair if pair != "intruder" else "intruder"
        if e is not None:
            cfg = set_path(cfg, f"contact.{target}.e", e)
        if mu is not None:
            cfg = set_path(cfg, f"contact.{target}.mu", mu)
        r = binary_collision(cfg.contact, pair, speed=v0, angle=angle, diameters=(1.0, diameter), dt=dt)
        r["requested_e"] = cfg.contact.pair(pair).e
        r["damping"] = cfg.contact.damping
        r["alpha"] = cfg.contact.alpha
        r["units"] = {k: "m d/tau_c" for k in r if k.startswith("impulse")}
        emit(r, as_json, "contact-check", system="DEM")

    @app.command("config")
    def config_cmd(
        config: Optional[Path] = Opt(None, "--config", help="start from this TOML file instead of the defaults"),
        out: Optional[Path] = Opt(None, "--out", help="write the TOML here instead of printing it"),
        as_json: bool = Opt(False, "--json", help="print the config as one JSON object"),
    ):
        """Print every parameter (the defaults, or a file's values) as TOML: a starting point
        for --config. Units: lengths d, masses m, times tau_c."""
        from ..fileio import write_text_atomic

        cfg = build_config(config)
        if as_json:
            emit(cfg.model_dump(), True)
        elif out:
            write_text_atomic(out, cfg.to_toml())
            console.print(f"wrote {out}")
        else:
            print(cfg.to_toml())

    @app.command("demo")
    def demo(
        out: Path = Opt(Path("granimpact-demo"), "--out", help="folder for the run file and the plots"),
        quick: bool = Opt(False, help="a small bed (1500 grains, 50 d wide) and 150 tau_c, for a first look"),
        model: int = Opt(2, help="friction model 1 (static) or 2 (kinetic only)"),
        threads: Optional[int] = Opt(None, "--threads", min=0, help=THREADS_HELP),
        cache_dir: Optional[Path] = Opt(None, "--cache-dir", help=CACHE_DIR_HELP),
        as_json: bool = Opt(False, "--json", help=JSON_HELP),
    ):
        """The main job in one command: a bed, an impact at v0 = 0.7 d/tau_c, plots of z(t)
        and of the bed coloured by force magnitude, and a photoelastic movie of the impact
        (photoelastic.mp4, one frame per 5 tau_c snapshot), written to --out."""
        from ..dem.impact import run_impact
        from ..io.runfile import load_run
        from .._util.plotting import plot_depth, plot_grains, save

        flags = dict(model=model, v0=0.7, threads=threads, snapshot_every=5.0)
        if quick:
            flags.update(n=1500, width=50.0, height=30.0, t_max=150.0)
        cfg = build_config(None, **flags)
        out = writable_dir(out, "--out")
        bed, _, _ = _bed(cfg, cache_dir, cfg.run.threads, quiet=as_json)
        path = out / "impact.h5"
        with _progress("impact", not as_json) as prog:
            task = prog.add_task("impact", total=1.0)
            res = run_impact(cfg, out=path, bed=bed, progress=lambda f: prog.update(task, completed=f))
        fig = plot_depth([res], labels=[f"v0 = 0.7 d/τc, model {model}"])
        fig.axes[0].set_title("intruder depth")
        written = save(fig, out / "depth", ("png", "pdf"))
        run = load_run(path)
        # the snapshot where the grains push hardest on the intruder shows the force chains
        import numpy as np

        ser = res.series
        fmag = np.interp(run.snapshot_times, ser["t"], np.hypot(ser["fx"], ser["fy"]))
        k = int(np.argmax(np.where(run.snapshot_times > 0, fmag, -1.0)))
        snap = run.snapshot(k)
        fig = plot_grains(snap.pos, snap.radius, snap.kind, snap.load, width=snap.width)
        fig.axes[0].set_title(f"force magnitude at t = {snap.t:.0f} τc")
        written += save(fig, out / "forces", ("png", "pdf"))
        # the same impact as a dark-field photoelastic movie (one frame per snapshot)
        from ..photoelastic.movie import render_run

        film = render_run(path, None, movie=out / "photoelastic.mp4", fps=10.0, px_per_d=8.0,
                          frames=False)
        s = {k: res.summary[k] for k in ("z_stop", "t_stop", "z_max", "z_final", "steps",
                                         "particles", "wall_s", "particle_steps_per_s")}
        s.update({"out": str(out),
                  "files": [str(path), str(path.with_suffix(".csv"))] + [str(p) for p in written]
                  + [film["movie"]],
                  "surface_height": bed.stats["surface_height"],
                  "packing_fraction": bed.stats["packing_fraction"]})
        emit(s, as_json, "demo", system="DEM")
        if not as_json:
            console.print(f"[bold]demo written to {out.resolve()}[/bold]")
