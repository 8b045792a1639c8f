"""Every simulation parameter, with its unit, default and allowed range (pydantic).

All DEM quantities are dimensionless: lengths in d, masses in m, times in tau_c
(see `granimpact.units`). A TOML file holds the same sections as `ImpactConfig`:
``[bed]``, ``[contact]`` (with ``[contact.grain]``, ``[contact.wall]``, ``[contact.intruder]``),
``[intruder]`` and ``[run]``. Unknown keys are refused.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import sys
import tomllib
from pathlib import Path
from typing import Annotated, Literal, Optional

from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, StrictBool, field_validator,
                      model_validator)

from .errors import InputError
from .units import K_LINEAR, gravity_dem
from ._util.provenance import ENGINE_VERSION


#: revision of the gravity relaxation of beds with bed.gravity_after < 1 (part of their cache
#: key, so that a changed relaxation never reuses old beds)
PRELOAD_REVISION = 2
#: revision of the 'compact' bed preparation (dem.packing; part of its beds' cache key)
COMPACT_REVISION = 6


def _integer(v):
    """Integers only: a bool, a float (even 3.0) or a string is refused, not coerced."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise ValueError(f"must be an integer, got {type(v).__name__} {v!r}")
    return int(v)


def _number(v):
    """Real numbers only: a bool or a string is refused, not coerced (finiteness is checked by
    ``allow_inf_nan=False``)."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ValueError(f"must be a number, got {type(v).__name__} {v!r}")
    return float(v)


#: Field types of every config: no bool for an int or a number, no float for an int, no
#: string for either; numbers must be finite (the models set ``allow_inf_nan=False``).
Int = Annotated[int, BeforeValidator(_integer)]
Float = Annotated[float, BeforeValidator(_number)]
Bool = StrictBool


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False,
                              allow_inf_nan=False)


class PairParams(_Strict):
    """Contact parameters of one pair of body kinds."""

    e: Float = Field(0.5, gt=0.0, le=1.0, description="coefficient of restitution, in (0, 1]")
    mu: Float = Field(0.5, ge=0.0, description="Coulomb friction coefficient, >= 0")
    kt_ratio: Float = Field(
        0.0, ge=0.0, le=10.0,
        description="tangential spring stiffness k_t / k_n: 0.8 = model 1 (static friction), "
        "0 = model 2 (kinetic friction only)",
    )


class ContactConfig(_Strict):
    """The contact law shared by all pairs, and the parameters of each pair kind."""

    alpha: Float = Field(
        1.0, ge=1.0, le=3.0,
        description="normal force exponent: F = k x^alpha (1 linear, 1.4 photoelastic, 1.5 Hertz)",
    )
    k_n: Float = Field(
        4000.0, gt=0.0,
        description="dimensionless stiffness k = k_n m g / d; sets gravity g = pi^2/(2 k_n) in DEM units",
    )
    stiffness: Float = Field(
        K_LINEAR, gt=0.0,
        description="normal stiffness k in m d^(1-alpha) / tau_c^2; pi^2/2 makes the linear "
        "contact of two mean grains last exactly tau_c",
    )
    damping: Literal["paper", "exact", "exact_pair"] = Field(
        "paper",
        description="normal damping from e (alpha = 1): 'paper' eta = gamma_n m_eff with gamma_n = "
        "-2 ln(e)/tau_c (e = 0.491 for two mean grains at e = 0.5, 0.36 grain-intruder, no bounce "
        "grain-wall at e = 0.1); 'exact' the gamma_n that gives e exactly for two mean grains, "
        "times m_eff; 'exact_pair' eta = c(e, alpha) sqrt(m_eff k) x^((alpha-1)/2), which gives e "
        "for every pair kind and size. alpha != 1 always uses the 'exact_pair' form",
    )
    lever_arm: Literal["contact_point", "radius"] = Field(
        "contact_point",
        description="torque lever arm of body i: 'contact_point' r_i - x/2 (the contact point "
        "midway in the overlap x; conserves angular momentum, LAMMPS and MercuryDPM) or 'radius' r_i",
    )
    spring: Literal["rotate", "project"] = Field(
        "rotate",
        description="carrying the tangential spring onto the new tangent plane each step: "
        "'rotate' keeps its length (LAMMPS, MercuryDPM), 'project' drops the normal component",
    )
    slide_reset: Literal["with_damping", "elastic"] = Field(
        "with_damping",
        description="spring length when the Coulomb cap is hit: 'with_damping' xi = -(F_c t + "
        "eta_t v_t)/k_t (the trial force with the spring would equal the capped force, LAMMPS), "
        "'elastic' xi = -F_c t / k_t",
    )
    clamp_damping: Bool = Field(
        False,
        description="clamp the normal force at 0 (no attractive dashpot near separation) in the "
        "force and in the Coulomb cap mu max(F_n, 0); false = mu |F_n| with the attractive tail "
        "(the paper's law), like LAMMPS without limit_damping",
    )
    grain: PairParams = Field(default_factory=lambda: PairParams(e=0.5, mu=0.5, kt_ratio=0.0))
    wall: PairParams = Field(default_factory=lambda: PairParams(e=0.1, mu=0.9, kt_ratio=0.0))
    intruder: Optional[PairParams] = Field(
        None, description="grain-intruder pair; None = the same as grain-grain"
    )

    @property
    def gravity(self) -> float:
        """Gravity in DEM units, d/tau_c^2 (`granimpact.units.gravity_dem`)."""
        return gravity_dem(self.k_n)

    def pair(self, kind: str) -> PairParams:
        if kind == "intruder":
            return self.intruder or self.grain
        return getattr(self, kind)

    def with_model(self, model: int) -> "ContactConfig":
        """Friction model 1 (k_t = 0.8 k_n) or 2 (k_t = 0) for every pair kind."""
        if model not in (1, 2):
            raise InputError(f"model must be 1 (static friction) or 2 (kinetic only), got {model}")
        ratio = 0.8 if model == 1 else 0.0
        upd = {"grain": self.grain.model_copy(update={"kt_ratio": ratio}),
               "wall": self.wall.model_copy(update={"kt_ratio": ratio})}
        if self.intruder is not None:
            upd["intruder"] = self.intruder.model_copy(update={"kt_ratio": ratio})
        return self.model_copy(update=upd)


#: bed fields that only the 'compact' preparation reads (left out of the key of 'settle' beds)
COMPACT_FIELDS = ("method", "compact_dt", "compact_damp_dt")


class BedConfig(_Strict):
    """Geometry and preparation of the grain bed (lengths in d)."""

    n: Int = Field(6000, gt=0, le=2_000_000, description="number of grains, > 0")
    width: Float = Field(100.0, gt=2.0, description="periodic box width L, in d")
    height: Float = Field(60.0, gt=1.0, description="height W of the region the grains are placed in, in d")
    polydispersity: Float = Field(
        0.2, ge=0.0, lt=1.0, description="r: diameters uniform in d(1 +- r), in [0, 1)"
    )
    seed: Int = Field(0, ge=0, description="random seed of the grain placement and sizes")
    wall_diameter: Float = Field(1.0, gt=0.0, le=5.0, description="diameter of the wall particles, in d")
    top_gap: Float = Field(
        40.0, ge=5.0, description="distance from the placement region to the top wall, in d"
    )
    settle_ke: Float = Field(
        1e-8, gt=0.0, description="settled when the kinetic energy per grain is below this, in m d^2/tau_c^2"
    )
    settle_drag: Float = Field(
        0.05, ge=0.0, description="temporary global drag rate while settling, in 1/tau_c"
    )
    settle_mu: Optional[Float] = Field(
        0.0, ge=0.0,
        description="friction coefficient of all contacts during the drag phase (0 packs both "
        "friction models to the paper's 0.85-0.86); None = the material's own mu",
    )
    relax_time: Float = Field(
        100.0, ge=0.0, description="relaxation without drag after settling, in tau_c"
    )
    max_settle_time: Float = Field(
        20000.0, gt=0.0, description="give up settling after this time, in tau_c"
    )
    gravity_after: Float = Field(
        1.0, gt=0.0, le=1.0,
        description="gravity of the bed after settling and of the impact, as a fraction of the "
        "default g = pi^2/(2 k_n), in (0, 1]; below 1 the bed settled at g is relaxed to it "
        "(dem.preload), which lowers the static contact forces (the preload) by this factor",
    )
    gravity_ramp: Float = Field(
        100.0, gt=0.0, le=10000.0,
        description="time over which gravity is lowered to gravity_after, in tau_c, in (0, 1e4]",
    )
    method: Literal["settle", "compact"] = Field(
        "settle",
        description="bed preparation: 'settle' (random placement, slow settling under drag "
        "settle_drag) or 'compact' (placement in O(N), a short fall under settle_drag, "
        "near-critical drag until at rest: about 7x fewer steps, the same height, packing "
        "and impact depths for both friction models; see docs/beds.md)",
    )
    compact_dt: Float = Field(
        0.05, gt=0.0, le=0.1,
        description="time step of the fall and of the relaxation of method 'compact', in "
        "tau_c, in (0, 0.1]",
    )
    compact_damp_dt: Float = Field(
        0.2, gt=0.0, le=0.2,
        description="time step of the damping phase of method 'compact' (between the fall "
        "and the relaxation, frictionless), in tau_c, in (0, 0.2]; the phase takes at most "
        "0.6 of the stability bound of the bed's stiffest contact, so beds with very light "
        "grains use a smaller step",
    )

    def stored(self) -> dict:
        """The fields a bed depends on (its cache key and bed file): the compact method's
        fields only for method 'compact', so that settled beds keep their keys and files."""
        return self.model_dump(exclude=set(COMPACT_FIELDS) if self.method == "settle" else None)

    @model_validator(mode="after")
    def _fits(self):
        area = self.n * math.pi / 4 * (1 + self.polydispersity**2 / 3)
        if area > 0.8 * self.width * self.height:
            raise ValueError(
                f"n = {self.n} grains cover {area:.0f} d^2, more than 0.8 of the placement region "
                f"width*height = {self.width * self.height:.0f} d^2: raise bed.height or bed.width"
            )
        return self


INTRUDER_SHAPES = ("disk", "triangle", "ogive", "polygon", "rectangle")


class IntruderConfig(_Strict):
    """The intruder: a disk, or a rigid spheropolygon (lengths in d, masses in m, speeds in
    d/tau_c, angles in rad). A shaped intruder is free to translate and rotate unless
    ``fixed_x`` / ``fixed_rotation``; see docs/shaped-intruders.md."""

    diameter: Float = Field(10.0, gt=0.0, description="intruder diameter D_i, in d")
    mass: Optional[Float] = Field(
        None, gt=0.0, description="intruder mass in m; None = the grains' areal density, (D_i/d)^2"
    )
    x: Float = Field(0.5, ge=0.0, le=1.0, description="drop position as a fraction of the box width L, in [0, 1]")
    v0: Float = Field(0.7, ge=0.0, le=20.0, description="launch speed downward, in d/tau_c, in [0, 20]")
    gap: Float = Field(0.05, ge=0.0, le=10.0, description="initial gap between intruder and surface, in d")
    shape: Literal["disk", "triangle", "ogive", "polygon", "rectangle"] = Field(
        "disk", description="intruder shape: disk (of diameter), triangle, ogive, polygon or rectangle")
    width: Optional[Float] = Field(
        None, gt=0.0, description="width W of a shaped intruder across the motion, in d; None = diameter")
    slope: Float = Field(1.0, ge=0.0, le=20.0, description="triangle edge slope s (nose length / half-width), in [0, 20]")
    tip_radius: Float = Field(0.0, ge=0.0, description="triangle corner (tip) radius of curvature, in d")
    tail: Float = Field(0.0, ge=0.0, description="length of the rectangular tail above a triangle or ogive nose, in d")
    aspect: Float = Field(1.0, gt=0.0, le=20.0, description="ogive nose a/b (nose length over half-width), in (0, 20]")
    height: Optional[Float] = Field(None, gt=0.0, description="rectangle height, in d; None = width")
    vertices: Optional[list[tuple[Float, Float]]] = Field(
        None, description="polygon outline: convex vertices [[x, y], ...] in d (y up, the nose is the lowest part)")
    rounding: Float = Field(0.0, ge=0.0, description="corner rounding radius of an ogive, polygon or rectangle, in d")
    n_vertices: Int = Field(64, ge=3, le=2048, description="vertices of the polygonised ogive nose")
    theta0: Float = Field(0.0, ge=-3.1416, le=3.1416, description="initial tilt (counter-clockwise), in rad, in [-pi, pi]")
    omega0: Float = Field(0.0, ge=-10.0, le=10.0, description="initial angular velocity (counter-clockwise), in 1/tau_c")
    fixed_rotation: Bool = Field(False, description="hold the intruder's angular velocity at omega0")
    fixed_x: Bool = Field(False, description="hold the intruder's horizontal velocity at 0")

    @model_validator(mode="after")
    def _shape_fields(self):
        if self.shape == "polygon" and not self.vertices:
            raise ValueError("intruder.vertices: a polygon intruder needs at least 3 vertices [[x, y], ...] in d")
        if self.shape != "polygon" and self.vertices is not None:
            raise ValueError(f"intruder.vertices: only for shape = 'polygon' (shape is {self.shape!r})")
        if self.shape == "triangle" and self.slope == 0.0 and self.tail == 0.0:
            raise ValueError("intruder.tail: a flat (slope 0) triangle needs tail > 0 d")
        return self

    @property
    def shaped(self) -> bool:
        return self.shape != "disk"

    @property
    def width_value(self) -> float:
        """Width across the motion (d): ``width``, else ``diameter``."""
        return self.width if self.width is not None else self.diameter

    @property
    def mass_value(self) -> float:
        """Mass of a disk intruder (m); a shaped intruder's default mass follows from its area
        (`granimpact.dem.impact.intruder_body`)."""
        return self.mass if self.mass is not None else self.diameter**2


class RunConfig(_Strict):
    """Integration, output and stopping (times in tau_c)."""

    dt: Float = Field(0.02, gt=0.0, description="time step in tau_c; at most 0.1 (tau_c/10)")
    t_max: Float = Field(400.0, gt=0.0, description="stop this long after first contact, in tau_c")
    t_contact_max: Float = Field(
        2000.0, gt=0.0, description="give up if no contact by this time after launch, in tau_c"
    )
    stop_at_rest: Bool = Field(False, description="stop once the intruder has been at rest for rest_time")
    rest_speed: Float = Field(1e-3, gt=0.0, description="intruder speed below which it is at rest "
                              "(for stop_at_rest and the summary's z_rest), in d/tau_c")
    rest_time: Float = Field(50.0, gt=0.0, description="time at rest before stopping, and before "
                             "z_rest is taken, in tau_c")
    record_every: Int = Field(1, ge=1, description="record the intruder time series every k steps")
    snapshot_every: Float = Field(
        20.0, gt=0.0, description="time between snapshots of all grains and contacts, in tau_c"
    )
    checkpoint_every: Float = Field(
        50.0, gt=0.0, description="time between checkpoints kept for blow-up recovery, in tau_c"
    )
    skin: Float = Field(0.3, gt=0.0, le=2.0, description="neighbour-list skin, in d")
    rebuild_every: Int = Field(
        0, ge=0, description="rebuild the neighbour list every k steps and whenever a particle moved "
        "skin/2; 0 = only when a particle moved skin/2"
    )
    threads: Int = Field(0, ge=0, description="numba threads; 0 = all cores")
    reorder: Literal["auto", "on", "off"] = Field(
        "auto", description="keep the bodies in memory in a spatial order when they are "
        "scattered (results unchanged up to the order of sums; a scattered 40,000-grain bed "
        "steps 2-3x faster): auto = from 20,000 bodies, on = any size, off = never (a warning "
        "when scattered)"
    )

    @field_validator("dt")
    @classmethod
    def _dt(cls, v):
        if v > 0.1:
            raise ValueError(f"{v} tau_c is above the stability limit tau_c/10 = 0.1 (allowed: 0 < dt <= 0.1)")
        return v

    @model_validator(mode="after")
    def _intervals(self):
        # an interval below one step would fire on every step (a snapshot every step fills the
        # disk); stop and rest times shorter than a step cannot be resolved
        for name in ("snapshot_every", "checkpoint_every", "rest_time"):
            v = getattr(self, name)
            if v < self.dt:
                raise ValueError(f"run.{name} = {v:g} tau_c is shorter than one time step "
                                 f"run.dt = {self.dt:g} tau_c (allowed: >= run.dt)")
        return self


class ImpactConfig(_Strict):
    """Everything one impact run needs."""

    bed: BedConfig = Field(default_factory=BedConfig)
    contact: ContactConfig = Field(default_factory=ContactConfig)
    intruder: IntruderConfig = Field(default_factory=IntruderConfig)
    run: RunConfig = Field(default_factory=RunConfig)

    @model_validator(mode="after")
    def _intruder_fits(self):
        if self.intruder.shaped and self.intruder.width_value >= self.bed.width:
            raise ValueError(
                f"intruder.width = {self.intruder.width_value} d must be smaller than the box "
                f"width bed.width = {self.bed.width} d")
        if self.intruder.diameter >= self.bed.width:
            raise ValueError(
                f"intruder.diameter = {self.intruder.diameter} d must be smaller than the box "
                f"width bed.width = {self.bed.width} d"
            )
        # the launched intruder sits `gap` above the surface, itself at most bed.height (the
        # top of the placement region); it must clear the top wall's particles
        room = self.bed.top_gap - 0.5 * self.bed.wall_diameter
        need = self.intruder.diameter + self.intruder.gap
        if need >= room:
            raise ValueError(
                f"intruder.diameter + intruder.gap = {need:g} d does not fit below the top wall: "
                f"bed.top_gap - bed.wall_diameter/2 = {room:g} d (raise bed.top_gap or lower "
                f"intruder.diameter)"
            )
        return self

    def bed_key(self) -> str:
        """Hash of everything the settled bed depends on (its cache key); the grain-intruder
        contact is not among them."""
        contact = self.contact.model_dump(exclude={"intruder"})
        # the gravity fields enter only when used, so that default beds keep their keys
        plain = {"gravity_after", "gravity_ramp"} if self.bed.gravity_after == 1.0 else None
        bed = self.bed.stored()
        for k in plain or ():
            bed.pop(k)
        key = {"bed": bed, "contact": contact,
               "dt": self.run.dt, "skin": self.run.skin, "engine": ENGINE_VERSION}
        if plain is None:  # relaxed beds: the revision of the relaxation (dem.preload)
            key["preload"] = PRELOAD_REVISION
        if self.bed.method == "compact":
            key["compact"] = COMPACT_REVISION
        return config_hash(key)

    @property
    def gravity(self) -> float:
        """Gravity of the impact, d/tau_c^2: the contact's default times bed.gravity_after."""
        return self.contact.gravity * self.bed.gravity_after

    def to_toml(self) -> str:
        return dump_toml(self.model_dump(exclude_none=True))


def config_hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def load_toml(path: str | Path) -> ImpactConfig:
    """Read an `ImpactConfig` from a TOML file; bad values and unknown keys raise InputError."""
    from pydantic import ValidationError

    path = Path(path)
    data = read_toml(path, "config file")
    try:
        return ImpactConfig.model_validate(data)
    except ValidationError as exc:
        raise InputError(f"{path}: " + describe_validation(exc)) from None


def read_toml(path: str | Path, what: str = "file") -> dict:
    """Parse a TOML file; a missing, unreadable (directory, binary, not UTF-8) or malformed
    file raises InputError naming it. An empty file is allowed (all defaults) with a note on
    stderr, since it is more often a mistake than a choice."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"{what} {path} is a directory, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {path} is not UTF-8 text (a binary file?): {exc.reason} "
                         f"at byte {exc.start}") from None
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    if "\x00" in text:
        raise InputError(f"{what} {path} is a binary file, not TOML")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    if not data:
        print(f"note: {what} {path} is empty: every value is the default", file=sys.stderr)
    return data


def describe_validation(exc) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "config"
        msg = err["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)


def apply_params(cfg: ImpactConfig, params: dict) -> ImpactConfig:
    """``cfg`` with each dotted field of ``params`` set (validated).

    Fields of ``contact.intruder`` are set last: the intruder pair starts as a copy of the
    grain pair (when unset), so grain values given in the same run are inherited first.
    """
    from pydantic import ValidationError

    data = cfg.model_dump()
    for dotted in sorted(params, key=lambda k: k.startswith("contact.intruder.")):
        node, keys = data, dotted.split(".")
        for k in keys[:-1]:
            if not isinstance(node, dict) or k not in node:
                raise InputError(f"unknown config field {dotted!r}")
            if node[k] is None:  # contact.intruder unset = the same as contact.grain
                node[k] = dict(data["contact"]["grain"])
            node = node[k]
        if not isinstance(node, dict) or keys[-1] not in node or isinstance(node[keys[-1]], dict):
            raise InputError(f"unknown config field {dotted!r}")
        node[keys[-1]] = params[dotted]
    try:  # validated once, so that e.g. bed.n and bed.width may change together
        return ImpactConfig.model_validate(data)
    except ValidationError as exc:
        where = f"{params}: " if len(params) > 1 else ""
        raise InputError(where + describe_validation(exc)) from None


def set_path(cfg: ImpactConfig, dotted: str, value) -> ImpactConfig:
    """Return a copy of ``cfg`` with the field at ``dotted`` (e.g. 'contact.grain.mu') set."""
    return apply_params(cfg, {dotted: value})


def dump_toml(data: dict) -> str:
    """Minimal TOML writer for nested dicts of scalars (what our configs hold)."""
    lines: list[str] = []

    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        return json.dumps(str(v))

    def walk(d, prefix):
        flat = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if prefix and flat:
            lines.append(f"[{prefix}]")
        for k, v in flat.items():
            lines.append(f"{k} = {scalar(v)}")
        if flat:
            lines.append("")
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}.{k}" if prefix else k)

    walk(data, "")
    return "\n".join(lines)
