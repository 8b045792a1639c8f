"""Neighbour search: a cell list for grains and wall particles, brute force for large bodies.

Builds the half `ContactList` (pairs i < j within r_i + r_j + skin; a larger skin for pairs
with a large body such as the intruder; a shaped body's bounding circle is refined by its
polygon distance, `contact_polygon.polygon_within`) and carries each pair's tangential spring
over from the previous list by pair of body ids, so contact history survives every rebuild and
the appending of a body (ids of existing bodies never change). `pair_history` and
`place_history` turn the springs into a (i, j, spring) list and back, for bed files.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .contact import WALL
from .contact_polygon import polygon_within
from .periodic import min_image
from .state import ContactList


@nb.njit(inline="always", cache=True)
def _within(pos, radius, i, m, width, skin):
    """Whether bodies i and m are closer than r_i + r_m + skin (minimum image in x)."""
    dx = min_image(pos[i, 0] - pos[m, 0], width)
    dy = pos[i, 1] - pos[m, 1]
    cut = radius[i] + radius[m] + skin
    return dx * dx + dy * dy < cut * cut


@nb.njit(inline="always", cache=True)
def _within_big(pos, radius, i, m, width, skin_big, theta, shape_of, vstart, verts, normals,
                rounding, core_radius):
    """`_within` with the large skin; for a shaped member the polygon distance decides (two
    shaped bodies never interact)."""
    if not _within(pos, radius, i, m, width, skin_big):
        return False
    if shape_of[i] < 0 and shape_of[m] < 0:
        return True
    if shape_of[i] >= 0 and shape_of[m] >= 0:
        return False
    # two calls rather than a swap: the parallel loop's index may be unsigned, and unifying it
    # with a signed index would make a float
    if shape_of[i] >= 0:
        return _polygon_cut(i, m, pos, radius, width, skin_big, theta, shape_of, vstart, verts,
                            normals, rounding, core_radius)
    return _polygon_cut(m, i, pos, radius, width, skin_big, theta, shape_of, vstart, verts,
                        normals, rounding, core_radius)


@nb.njit(inline="always", cache=True)
def _polygon_cut(body, disk, pos, radius, width, skin_big, theta, shape_of, vstart, verts,
                 normals, rounding, core_radius):
    sid = shape_of[body]
    th = theta[body]
    v0 = vstart[sid]
    v1 = vstart[sid + 1]
    return polygon_within(min_image(pos[disk, 0] - pos[body, 0], width),
                          pos[disk, 1] - pos[body, 1], math.cos(th), math.sin(th),
                          verts[v0:v1], normals[v0:v1], core_radius[sid],
                          radius[disk] + rounding[sid] + skin_big)


@nb.njit(inline="always", cache=True)
def _scan_row(i, pos, radius, kind, width, is_big, bigs, cell_of, cell_start, cell_items,
              ncx, ncy, xoffs, skin, skin_big, out, o, theta, shape_of, vstart, verts, normals,
              rounding, core_radius):
    """Count the partners j > i of body i and write the first len(out) - o of them into out.
    Wall-wall pairs never interact and are left out."""
    cap = out.shape[0] - o
    c = 0
    wall_i = kind[i] == WALL
    if is_big[i]:
        for m in range(i + 1, pos.shape[0]):
            if not (wall_i and kind[m] == WALL) and \
                    _within_big(pos, radius, i, m, width, skin_big, theta, shape_of, vstart,
                                verts, normals, rounding, core_radius):
                if c < cap:
                    out[o + c] = m
                c += 1
        return c
    cell = cell_of[i]
    cx = cell % ncx
    cy = cell // ncx
    for oy in range(-1, 2):
        yy = cy + oy
        if yy < 0 or yy >= ncy:
            continue
        for ox in xoffs:
            # ox in [0, ncx): one subtraction wraps the column (no integer division here)
            xx = cx + ox
            if xx >= ncx:
                xx -= ncx
            cc = yy * ncx + xx
            # a cell lists its members by increasing index: the partners m > i are its tail
            q0 = cell_start[cc]
            for q in range(cell_start[cc + 1] - 1, q0 - 1, -1):
                m = cell_items[q]
                if m <= i:
                    break
                if not (wall_i and kind[m] == WALL) and _within(pos, radius, i, m, width, skin):
                    if c < cap:
                        out[o + c] = m
                    c += 1
    for b in bigs:
        if b > i and _within_big(pos, radius, i, b, width, skin_big, theta, shape_of, vstart,
                                 verts, normals, rounding, core_radius):
            if c < cap:
                out[o + c] = b
            c += 1
    return c


ROW_BUFFER = 24  # partners kept per row in the single-pass build; longer rows use a second pass


@nb.njit(parallel=True, cache=True)
def _build_rows(pos, radius, kind, width, is_big, bigs, cell_of, cell_start, cell_items,
                ncx, ncy, xoffs, skin, skin_big, theta, shape_of, vstart, verts, normals,
                rounding, core_radius):
    n = pos.shape[0]
    counts = np.zeros(n, np.int64)
    buf = np.empty((n, ROW_BUFFER), np.int32)
    dummy = np.zeros(0, np.int32)
    for i in nb.prange(n):
        if is_big[i]:
            counts[i] = _scan_row(i, pos, radius, kind, width, is_big, bigs, cell_of,
                                  cell_start, cell_items, ncx, ncy, xoffs, skin, skin_big,
                                  dummy, 0, theta, shape_of, vstart, verts, normals, rounding,
                                  core_radius)
        else:
            counts[i] = _scan_row(i, pos, radius, kind, width, is_big, bigs, cell_of,
                                  cell_start, cell_items, ncx, ncy, xoffs, skin, skin_big,
                                  buf[i], 0, theta, shape_of, vstart, verts, normals, rounding,
                                  core_radius)
    start = np.zeros(n + 1, np.int64)
    for i in range(n):
        start[i + 1] = start[i] + counts[i]
    pj = np.empty(start[n], np.int32)
    for i in nb.prange(n):
        o = start[i]
        c = counts[i]
        if c <= ROW_BUFFER and not is_big[i]:
            for a in range(c):
                pj[o + a] = buf[i, a]
        else:  # long row: scan again straight into place
            _scan_row(i, pos, radius, kind, width, is_big, bigs, cell_of, cell_start,
                      cell_items, ncx, ncy, xoffs, skin, skin_big, pj, o, theta, shape_of, vstart, verts,
                      normals, rounding, core_radius)
        # insertion sort of the row: partner order fixes the summation order
        for a in range(o + 1, o + c):
            v = pj[a]
            b = a - 1
            while b >= o and pj[b] > v:
                pj[b + 1] = pj[b]
                b -= 1
            pj[b + 1] = v
    return start, pj


@nb.njit(parallel=True, cache=True)
def _carry_springs(start, pj, ostart, oj, ospring):
    """Springs of the new rows from the old list, matched by (i, j); bodies appended since
    the old build (i beyond its rows) start without history."""
    n = start.shape[0] - 1
    n_old = ostart.shape[0] - 1
    spring = np.zeros((pj.shape[0], 2))
    for i in nb.prange(n):
        if i >= n_old:
            continue
        q = ostart[i]
        qe = ostart[i + 1]
        for p in range(start[i], start[i + 1]):
            j = pj[p]
            while q < qe and oj[q] < j:
                q += 1
            if q < qe and oj[q] == j:
                spring[p, 0] = ospring[q, 0]
                spring[p, 1] = ospring[q, 1]
    return spring


@nb.njit(cache=True)
def _place(start, pj, spring, hi, hj, hs):
    """Put the springs hs of the pairs (hi, hj), i < j, into their slots; returns how many
    pairs had no slot (farther apart than the list's cut-off)."""
    missing = 0
    for a in range(hi.shape[0]):
        i = hi[a]
        found = False
        if i < start.shape[0] - 1:
            for p in range(start[i], start[i + 1]):
                if pj[p] == hj[a]:
                    spring[p, 0] = hs[a, 0]
                    spring[p, 1] = hs[a, 1]
                    found = True
                    break
        if not found:
            missing += 1
    return missing


def pair_history(clist: ContactList) -> dict:
    """The pairs with a nonzero tangential spring: {"i", "j" (int32, i < j), "spring" (P, 2),
    in d}; the list-independent form of the contact history."""
    keep = np.flatnonzero(np.any(clist.spring != 0.0, axis=1))
    return {"i": clist.first()[keep].astype(np.int32), "j": clist.j[keep].astype(np.int32),
            "spring": clist.spring[keep].copy()}


def place_history(clist: ContactList, history: dict) -> int:
    """Set the springs of ``history`` (as from `pair_history`) in ``clist``; returns the
    number of pairs that are no longer neighbours (their springs are dropped)."""
    hi = np.ascontiguousarray(history["i"], dtype=np.int64)
    hj = np.ascontiguousarray(history["j"], dtype=np.int32)
    hs = np.ascontiguousarray(history["spring"], dtype=np.float64).reshape(-1, 2)
    if len(hi) != len(hj) or len(hi) != len(hs):
        raise ValueError("contact history: i, j and spring must have the same length")
    if len(hi) and (np.any(hi >= hj) or hi.min() < 0):
        raise ValueError("contact history: pairs must have 0 <= i < j")
    return int(_place(clist.start, clist.j, clist.spring, hi, hj, hs))


@nb.njit(cache=True)
def _reverse(start, pj, n):
    rstart = np.zeros(n + 1, np.int64)
    for p in range(pj.shape[0]):
        rstart[pj[p] + 1] += 1
    for i in range(n):
        rstart[i + 1] += rstart[i]
    fill = rstart[:-1].copy()
    rev = np.empty(pj.shape[0], np.int64)
    for p in range(pj.shape[0]):
        j = pj[p]
        rev[fill[j]] = p
        fill[j] += 1
    return rstart, rev


@nb.njit(cache=True)
def _cell_sort(pos, small_idx, width, ncx, ncy, cs, ymin, ncell):
    n = pos.shape[0]
    cell_of = np.full(n, -1, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    wx = width / ncx
    for i in small_idx:
        cx = int(pos[i, 0] / wx)
        cx = min(max(cx, 0), ncx - 1)
        cy = int((pos[i, 1] - ymin) / cs)
        cy = min(max(cy, 0), ncy - 1)
        c = cy * ncx + cx
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    items = np.empty(small_idx.shape[0], np.int64)
    for i in small_idx:  # increasing index: cells list their members in index order
        c = cell_of[i]
        items[fill[c]] = i
        fill[c] += 1
    return cell_of, counts, items


class NeighborSearch:
    """Rebuilds the contact list; bodies with radius > ``big_radius`` are searched brute force."""

    def __init__(self, skin: float = 0.3, skin_big: float = 1.0, big_radius: float = 2.0):
        self.skin = float(skin)
        self.skin_big = float(max(skin_big, skin))
        self.big_radius = float(big_radius)

    def build(self, state, old: ContactList | None = None) -> ContactList:
        pos, radius, kind, width = state.pos, state.radius, state.kind, state.width
        n = state.n
        is_big = radius > self.big_radius
        small_idx = np.flatnonzero(~is_big).astype(np.int64)
        bigs = np.flatnonzero(is_big).astype(np.int64)
        rmax = radius[small_idx].max() if small_idx.size else 0.5
        cs = 2.0 * rmax + self.skin
        ncx = max(1, int(width // cs))
        xoffs = np.unique(np.array([(-1) % ncx, 0, 1 % ncx], np.int64))
        if small_idx.size:
            ymin = pos[small_idx, 1].min()
            ymax = pos[small_idx, 1].max()
        else:
            ymin = ymax = 0.0
        ncy = int((ymax - ymin) // cs) + 1
        cell_of, cell_start, items = _cell_sort(pos, small_idx, width, ncx, ncy, cs, ymin, ncx * ncy)
        t = state.shape_table()
        start, pj = _build_rows(pos, radius, kind, width, is_big, bigs, cell_of, cell_start,
                                items, ncx, ncy, xoffs, self.skin, self.skin_big, state.theta,
                                state.shape_id, t.vstart, t.verts, t.normals, t.rounding,
                                t.core_radius)
        if old is not None and len(old.start) <= n + 1:
            spring = _carry_springs(start, pj, old.start, old.j, old.spring)
            builds = old.builds + 1
        else:
            spring = np.zeros((len(pj), 2))
            builds = 1
        fpair = np.zeros((len(pj), 8))  # recomputed by the force pass before any use
        rstart, rev = _reverse(start, pj, n)
        return ContactList(start, pj, spring, fpair, rstart, rev, pos.copy(), builds,
                           state.theta.copy())
