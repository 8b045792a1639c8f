"""Intruder outlines in image coordinates (px; col to the right, row down) and their pose.

A pose is (col, row, theta): the centre in px and the angle theta in radians, counter-clockwise
as seen on the image (the world's sense, y up). Body-frame vertices (u, v) have v up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Outline:
    """A disk (``radius`` px) or a polygon (``vertices`` (n, 2) px in the body frame, v up,
    about the centre that is tracked, e.g. the centre of mass)."""

    radius: float | None = None
    vertices: np.ndarray | None = None

    def __post_init__(self):
        if (self.radius is None) == (self.vertices is None):
            raise InputError("outline: give exactly one of radius (disk) or vertices (polygon)")
        if self.radius is not None and not self.radius > 1:
            raise InputError(f"radius: must be > 1 px, got {self.radius}")
        if self.vertices is not None:
            v = np.asarray(self.vertices, float)
            if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
                raise InputError(f"vertices: need (n >= 3, 2) px, got shape {v.shape}")
            object.__setattr__(self, "vertices", v)

    @classmethod
    def disk(cls, radius: float) -> "Outline":
        return cls(radius=float(radius))

    @classmethod
    def triangle(cls, width: float, height: float) -> "Outline":
        """Isosceles triangle, tip down, base ``width`` and ``height`` (px), about its centroid."""
        v = np.array([[-width / 2, height / 3], [width / 2, height / 3], [0.0, -2 * height / 3]])
        return cls(vertices=v)

    @property
    def is_disk(self) -> bool:
        return self.radius is not None

    @property
    def extent(self) -> tuple[float, float]:
        """(smallest, largest) distance from the centre to the outline, px."""
        if self.is_disk:
            return self.radius, self.radius
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        d = w - v
        t = np.clip(np.einsum("ij,ij->i", -v, d) / np.einsum("ij,ij->i", d, d), 0, 1)
        near = np.hypot(*(v + t[:, None] * d).T).min()
        return float(near), float(np.hypot(*v.T).max())

    def polygon(self, pose) -> np.ndarray:
        """Vertices (n, 2) as (col, row) at ``pose``."""
        c, r, th = pose
        ct, st = math.cos(th), math.sin(th)
        u, v = self.vertices[:, 0], self.vertices[:, 1]
        return np.column_stack([c + u * ct - v * st, r - (u * st + v * ct)])

    def lowest_row(self, pose) -> float:
        """Row (px) of the lowest point of the outline at ``pose``."""
        if self.is_disk:
            return float(pose[1] + self.radius)
        return float(self.polygon(pose)[:, 1].max())

    def boundary_distance(self, pose, pts: np.ndarray) -> np.ndarray:
        """Distance (px) of points (m, 2) (col, row) to the outline at ``pose`` (unsigned)."""
        if self.is_disk:
            return np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) - self.radius
        P = self.polygon(pose)
        A, B = P, np.roll(P, -1, axis=0)
        d = B - A
        rel = pts[:, None, :] - A[None]
        t = np.clip(np.einsum("mnk,nk->mn", rel, d) / np.einsum("nk,nk->n", d, d), 0, 1)
        diff = rel - t[..., None] * d[None]
        return np.sqrt((diff ** 2).sum(-1)).min(axis=1)

    def coverage(self, pose, shape, supersample: int = 4) -> np.ndarray:
        """Fraction of each pixel of an image of ``shape`` covered by the outline at ``pose``."""
        rows, cols = shape
        s = supersample
        off = (np.arange(s) + 0.5) / s
        cc = (np.arange(cols)[:, None] + off[None]).ravel()
        rr = (np.arange(rows)[:, None] + off[None]).ravel()
        if self.is_disk:
            inside = (cc[None] - pose[0]) ** 2 + (rr[:, None] - pose[1]) ** 2 < self.radius ** 2
        else:
            from matplotlib.path import Path as MPath

            C, R = np.meshgrid(cc, rr)
            inside = MPath(self.polygon(pose)).contains_points(
                np.column_stack([C.ravel(), R.ravel()])).reshape(C.shape)
        return inside.reshape(rows, s, cols, s).mean(axis=(1, 3))
