"""Figures shared by the CLI and the result objects (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

from ..kinds import GRAIN, INTRUDER, WALL

import numpy as np


def new_figure(figsize=(6.0, 4.5), layout: str | None = "constrained"):
    """A matplotlib Figure (constrained layout unless ``layout`` says otherwise), not registered
    with pyplot, so library code never picks a backend or leaks open figures. The one figure
    factory of the package."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout=layout)


def new_axes(figsize=(6.4, 4.8)):
    """One Axes on a `new_figure` without a layout engine (matplotlib's default size)."""
    return new_figure(figsize, layout=None).add_subplot()


def plot_depth(results, ax=None, labels=None):
    """z(t) curves of one or more impacts (ImpactResult, Run or DataFrame with t, z)."""
    fig = ax.figure if ax is not None else new_figure((5.5, 3.8))
    ax = ax or fig.add_subplot()
    for k, r in enumerate(results):
        s = getattr(r, "series", r)
        lab = labels[k] if labels else None
        ax.plot(s["t"], s["z"], lw=1.2, label=lab)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel(r"$t$ [$\tau_c$]")
    ax.set_ylabel(r"$z$ [$d$]  (depth, down)")
    ax.invert_yaxis()
    if labels:
        ax.legend(frameon=False, fontsize=8)
    return fig


def plot_grains(pos, radius, kind, value=None, width=None, ax=None, cmap="inferno",
                label="force magnitude [m d/τ_c²]", vmax=None, window=None):
    """Disks drawn to scale, coloured by ``value`` (e.g. per-grain force); walls grey,
    the intruder outlined. ``window`` = (xmin, xmax, ymin, ymax) crops the view."""
    from matplotlib.collections import EllipseCollection
    from matplotlib.colors import Normalize

    fig = ax.figure if ax is not None else new_figure((8, 5))
    ax = ax or fig.add_subplot()
    pos, radius, kind = np.asarray(pos), np.asarray(radius), np.asarray(kind)
    grains = kind == GRAIN
    d = 2 * radius
    if value is None:
        value = np.zeros(len(radius))
    value = np.asarray(value)
    vm = vmax if vmax is not None else (np.percentile(value[grains], 99.5) if grains.any() else 1.0)
    norm = Normalize(0.0, max(vm, 1e-12))
    ec = EllipseCollection(d[grains], d[grains], 0.0, units="xy", offsets=pos[grains],
                           offset_transform=ax.transData, cmap=cmap, norm=norm,
                           edgecolors="none")
    ec.set_array(value[grains])
    ax.add_collection(ec)
    walls = kind == WALL
    if walls.any():
        ax.add_collection(EllipseCollection(d[walls], d[walls], 0.0, units="xy",
                                            offsets=pos[walls], offset_transform=ax.transData,
                                            facecolors="0.55", edgecolors="none"))
    intr = kind == INTRUDER
    if intr.any():
        ax.add_collection(EllipseCollection(d[intr], d[intr], 0.0, units="xy",
                                            offsets=pos[intr], offset_transform=ax.transData,
                                            facecolors="#3b75af", edgecolors="k", linewidths=0.8))
    fig.colorbar(ec, ax=ax, label=label, shrink=0.8)
    if window is None:
        top = (pos[grains | intr, 1] + radius[grains | intr]).max() if (grains | intr).any() else 1
        window = (0, width if width else pos[:, 0].max(), pos[:, 1].min() - 1, top + 1)
    ax.set_xlim(window[0], window[1])
    ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x$ [$d$]")
    ax.set_ylabel(r"$y$ [$d$]")
    return fig


def save(fig, path: str | Path, formats=("png",), dpi: float | None = 150) -> list:
    """Save ``fig`` atomically as ``path`` with each suffix of ``formats``; returns the paths
    written. ``dpi`` None keeps the figure's own resolution. The one figure-saving routine."""
    from pathlib import Path

    from ..fileio import atomic_path

    out = []
    path = Path(path)
    for fmt in formats:
        target = path.with_suffix("." + fmt)
        with atomic_path(target, suffix="." + fmt) as tmp:
            if dpi is None:
                fig.savefig(tmp, format=fmt)
            else:
                fig.savefig(tmp, dpi=dpi, format=fmt)
        out.append(target)
    return out
