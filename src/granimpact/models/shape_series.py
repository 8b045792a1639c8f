"""The paper's intruders (section "Intruder Shape") through the collisional model: table and plots.

* four bronze circles, D = 6.35, 10.16, 12.7, 20.32 cm;
* ogives of width D = 9.3 cm, a/b = 1, 2, 3, tails set for equal mass; the a/b = 3 tail is the
  quoted 4.15 cm (``ogive_tail="quoted"``) or b = 4.65 cm (``"b"``): the text gives both
  (docs/theory.md §4 item 5). Plus one small ogive a/b = 1, b = 3 cm, L = 7.7 cm;
* seven triangles s = 0, 0.5, ..., 3 with W = 9.65 cm, A = 0.0107 m^2, m = 0.219 kg, tip radius
  1.5 mm; the s = 0 body is the s = 3 body turned upside down.

All plates are bronze sheet (20.49 kg/m^2) unless a mass is quoted.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .collisional import CollisionalModel, critical_slope, fit_B0
from .shapes import PAPER_TIP_RADIUS, Circle, Ogive, Triangle

CIRCLE_DIAMETERS = (0.0635, 0.1016, 0.127, 0.2032)
OGIVE_WIDTH = 0.093
OGIVE_ASPECTS = (1.0, 2.0, 3.0)
TRIANGLE_WIDTH, TRIANGLE_AREA, TRIANGLE_MASS = 0.0965, 0.0107, 0.219
TRIANGLE_SLOPES = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
#: Drag coefficients quoted in the paper's text (kg/m): h ~ 5.5 D for circles (Fig. hzvsshape a)
#: and the side slope 0.36 of the s = 1 triangle (Fig. photodrag). Not a data table.
QUOTED_CIRCLE_SLOPE = 5.5
QUOTED_S1_SIDES = 0.36


def paper_intruders(ogive_tail: str = "quoted"):
    """[(label, family, parameter, shape)] for the paper's intruders."""
    if ogive_tail not in ("quoted", "b"):
        raise InputError(f"ogive_tail: must be 'quoted' (4.15 cm) or 'b' (4.65 cm), got {ogive_tail!r}")
    out = [(f"circle D={D * 100:.2f}cm", "circle", D, Circle(D)) for D in CIRCLE_DIAMETERS]
    b = OGIVE_WIDTH / 2
    L3 = 0.0415 if ogive_tail == "quoted" else b
    area = math.pi * 3 * b * b / 2 + OGIVE_WIDTH * L3
    for k in OGIVE_ASPECTS:
        L = (area - math.pi * k * b * b / 2) / OGIVE_WIDTH
        out.append((f"ogive a/b={k:g}", "ogive", k, Ogive(k, OGIVE_WIDTH, L)))
    out.append(("ogive a/b=1 small", "ogive", 1.0, Ogive(1.0, 0.06, 0.077)))
    tri = {s: Triangle(s, TRIANGLE_WIDTH, area=TRIANGLE_AREA, mass=TRIANGLE_MASS,
                       tip_radius=PAPER_TIP_RADIUS) for s in TRIANGLE_SLOPES if s > 0}
    out.append(("triangle s=0 (s=3 flipped)", "triangle", 0.0,
                tri[3.0].flipped(name="triangle s=0 (s=3 flipped)")))
    out += [(f"triangle s={s:g}", "triangle", s, tri[s]) for s in TRIANGLE_SLOPES if s > 0]
    return out


@dataclass
class SeriesResult:
    """Rows of the paper series plus the triangle-family critical slopes and a quoted-value B0 fit."""

    rows: list
    shapes: list
    model: CollisionalModel
    s_c_tip: float
    s_c_no_tip: float
    quoted_fit: object

    def table(self):
        import pandas as pd

        return pd.DataFrame(self.rows)

    def summary(self) -> dict:
        return {"approximation": self.model.approximation, "B0": self.model.B0,
                "s_c_tip": self.s_c_tip, "s_c_no_tip": self.s_c_no_tip,
                "B0_quoted_fit": self.quoted_fit.B0, "B0_quoted_fit_stderr": self.quoted_fit.stderr,
                "rows": self.rows}

    # -- plots ---------------------------------------------------------------------------
    def plot_h0_vs_I(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        for fam, mk in (("circle", "o"), ("ogive", "s"), ("triangle", "^")):
            r = [x for x in self.rows if x["family"] == fam]
            ax.plot([x["I"] for x in r], [x["h0_sides"] for x in r], mk, label=fam)
        x = np.linspace(0.0, 1.05 * max(r["I"] for r in self.rows), 2)
        ax.plot(x, self.model.B0 * x, "k-", label=f"B0 = {self.model.B0:g} kg/m²")
        ax.set_xlabel("I[C] (m)")
        ax.set_ylabel("h0 (sides, kg/m)")
        ax.legend()
        return ax.figure

    def _family(self, n=61):
        s = np.linspace(0.0, 3.0, n)
        fam = [Triangle(v, TRIANGLE_WIDTH, area=TRIANGLE_AREA, mass=TRIANGLE_MASS) for v in s]
        return s, fam

    def plot_h0_vs_s(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        s, fam = self._family()
        d = [self.model.drag(t) for t in fam]
        ax.plot(s, [x.h0_sides for x in d], "k-", label="sides B0 W/(1+s²)")
        ax.plot(s, [x.h0_tip for x in d], "b--", label="tip h_tip(s)")
        ax.plot(s, [x.h0 for x in d], "r-", label="total")
        tri = [r for r in self.rows if r["family"] == "triangle"]
        ax.plot([r["param"] for r in tri], [r["h0"] for r in tri], "ro")
        ax.plot([r["param"] for r in tri], [r["h0_sides"] for r in tri], "ks", mfc="none")
        ax.plot([r["param"] for r in tri], [r["h0_tip"] for r in tri], "bx")
        ax.set_xlabel("slope s")
        ax.set_ylabel("h0 (kg/m)")
        ax.legend()
        return ax.figure

    def plot_lambda_vs_s(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        s, fam = self._family()
        no_tip = self.model.without_tip()
        ax.plot(s, [self.model.stability(t).lambda_plus for t in fam], "r-", label="with tip")
        ax.plot(s, [no_tip.stability(t).lambda_plus for t in fam], "b--", label="without tip")
        tri = [r for r in self.rows if r["family"] == "triangle"]
        ax.plot([r["param"] for r in tri], [r["lambda_plus"] for r in tri], "ro")
        ax.plot([r["param"] for r in tri], [r["lambda_plus_no_tip"] for r in tri], "bs", mfc="none")
        ax.set_xlabel("slope s")
        ax.set_ylabel("lambda_+ (1/m)")
        ax.set_title(f"approximation: {self.model.approximation}", fontsize=8)
        ax.legend()
        return ax.figure

    def plot_shapes(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(12, 3))
        x0 = 0.0
        for _, _, _, sh in self.shapes:
            lo, hi = sh.lower_extent(0.0)
            sh.plot(ax=ax, offset=(x0 - lo, 0.0))
            x0 += hi - lo + 0.02
        ax.set_title("paper intruders to scale (m)")
        return ax.figure

    def plot(self, ax=None):
        """All four panels in one Figure (``ax`` ignored: the figure has its own layout)."""
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(12, 8))
        gs = fig.add_gridspec(2, 3)
        self.plot_h0_vs_I(fig.add_subplot(gs[0, 0]))
        self.plot_h0_vs_s(fig.add_subplot(gs[0, 1]))
        self.plot_lambda_vs_s(fig.add_subplot(gs[0, 2]))
        self.plot_shapes(fig.add_subplot(gs[1, :]))
        fig.tight_layout()
        return fig

    def write(self, out) -> list[Path]:
        """Write series.csv, series.json and the plots into folder ``out`` atomically."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..fileio import atomic_path

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        written = []
        with atomic_path(out / "series.csv") as tmp:
            self.table().to_csv(tmp, index=False)
        written.append(out / "series.csv")
        with atomic_path(out / "series.json") as tmp:
            from ..cli.common import _clean

            tmp.write_text(json.dumps(_clean(self.summary()), indent=1))
        written.append(out / "series.json")
        for name, fn in (("h0_vs_I", self.plot_h0_vs_I), ("h0_vs_s", self.plot_h0_vs_s),
                         ("lambda_vs_s", self.plot_lambda_vs_s), ("shapes", self.plot_shapes)):
            fig = fn()
            with atomic_path(out / f"{name}.png", suffix=".png") as tmp:
                fig.savefig(tmp, dpi=110, format="png")
            plt.close(fig)
            written.append(out / f"{name}.png")
        return written


def paper_series(model: CollisionalModel | None = None, ogive_tail: str = "quoted") -> SeriesResult:
    """Drag and stability of every paper intruder, the triangle s_c and a quoted-value B0 fit."""
    model = model or CollisionalModel()
    no_tip = model.without_tip()
    shapes = paper_intruders(ogive_tail)
    rows = []
    for label, fam, par, sh in shapes:
        rep, rep0 = model.evaluate(sh), no_tip.stability(sh)
        d, st = rep.drag, rep.stability
        rows.append({"label": label, "family": fam, "param": par, "width": sh.width,
                     "area": sh.area, "mass": sh.mass, "inertia": sh.inertia, "I": d.I,
                     "h0_sides": d.h0_sides, "h0_tip": d.h0_tip, "h0": d.h0,
                     "J_theta": st.J_theta, "gamma2": st.gamma2, "lambda_plus": st.lambda_plus,
                     "gamma2_no_tip": rep0.gamma2, "lambda_plus_no_tip": rep0.lambda_plus,
                     "unstable": st.unstable})
    s_tip = critical_slope(TRIANGLE_WIDTH, TRIANGLE_AREA, TRIANGLE_MASS, model=model).s_c
    s_no = critical_slope(TRIANGLE_WIDTH, TRIANGLE_AREA, TRIANGLE_MASS, model=no_tip).s_c
    # quoted values: sides-only drag against I (circles: h = 5.5 D; s = 1 triangle: 0.36)
    pts = [(r["I"], QUOTED_CIRCLE_SLOPE * r["param"]) for r in rows if r["family"] == "circle"]
    pts += [(r["I"], QUOTED_S1_SIDES) for r in rows if r["family"] == "triangle" and r["param"] == 1]
    fit = fit_B0([p[0] for p in pts], h0=[p[1] for p in pts])
    return SeriesResult(rows, shapes, model, s_tip, s_no, fit)
