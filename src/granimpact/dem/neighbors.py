"""Neighbour search: a cell list for grains and wall particles, brute force for large bodies.

Builds the half `ContactList` (pairs i < j within r_i + r_j + skin; a larger skin for pairs
with a large body such as the intruder; a shaped body's bounding circle is refined by its
polygon distance, `contact_polygon.polygon_within`) and carries each pair's tangential spring
over from the previous list by pair of body ids, so contact history survives every rebuild and
the appending of a body (ids of existing bodies never change). `pair_history` and
`place_history` turn the springs into a (i, j, spring) list and back, for bed files.
`tile_order` is the spatial order in which the engine keeps scattered bodies in memory, and
`carry_permuted` carries the pairs' springs and forces across such a re-sort.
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


@nb.njit(cache=True)
def _polygon_pair(i, m, pos, radius, width, skin_big, theta, shape_of, vstart, verts, normals,
                  rounding, core_radius):
    """Whether a pair within the large skin's circle, one of them shaped, is within the cut
    by the polygon distance (two shaped bodies never interact)."""
    if shape_of[i] >= 0 and shape_of[m] >= 0:
        return False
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


#: runs of cells the threads share out in `_cell_pairs`
CELL_CHUNKS = 64


@nb.njit(parallel=True, cache=True)
def _cell_pairs(pos, radius, kind, width, cell_start, items, ncx, ncy, skin):
    """The pairs of small bodies within the cut, from a half stencil of cells: each cell
    with itself and with (+1, 0), (-1, +1), (0, +1), (+1, +1) (x periodic), so that each
    pair of cells is visited once; with fewer than 3 columns the grid is one column wide.
    Returns (bound, got, pa, pb): cell c's pairs are (pa, pb)[bound[c]:bound[c] + got[c]],
    in either order. Every candidate is written and the cursor moves on only for a kept
    pair: a branch on the distance test mispredicts and cost more than the test."""
    ncell = ncx * ncy
    wide = ncx >= 3
    bound = np.zeros(ncell + 1, np.int64)
    for cy in range(ncy):
        for cx in range(ncx):
            c = cy * ncx + cx
            nn = 0
            for seg in range(1, 5):
                q0, q1 = _stencil(seg, c, cx, cy, ncx, ncy, wide, cell_start)
                nn += q1 - q0
            nc = cell_start[c + 1] - cell_start[c]
            bound[c + 1] = bound[c] + nc * (nc - 1) // 2 + nc * nn
    pa = np.empty(bound[ncell], np.int32)
    pb = np.empty(bound[ncell], np.int32)
    got = np.zeros(ncell, np.int64)
    # the threads take runs of cells with equal numbers of candidates, not equal numbers of
    # cell rows: rows above a bed (ejecta) are nearly empty. Each cell writes its own range,
    # so the split does not change the result
    chunk = np.searchsorted(bound, np.linspace(0.0, bound[ncell], CELL_CHUNKS + 1)[1:-1])
    edges = np.empty(CELL_CHUNKS + 1, np.int64)
    edges[0] = 0
    edges[1:-1] = chunk
    edges[-1] = ncell
    for k in nb.prange(CELL_CHUNKS):
        for c in range(edges[k], edges[k + 1]):
            cy = c // ncx
            cx = c - cy * ncx
            o = bound[c]
            s1, e1 = _stencil(1, c, cx, cy, ncx, ncy, wide, cell_start)
            s2, e2 = _stencil(2, c, cx, cy, ncx, ncy, wide, cell_start)
            s3, e3 = _stencil(3, c, cx, cy, ncx, ncy, wide, cell_start)
            s4, e4 = _stencil(4, c, cx, cy, ncx, ncy, wide, cell_start)
            for qa in range(cell_start[c], cell_start[c + 1]):
                a = items[qa]
                xa = pos[a, 0]
                ya = pos[a, 1]
                ra = radius[a]
                wall_a = kind[a] == WALL
                for seg in range(5):
                    if seg == 0:  # the later members of the cell (members are in index order)
                        q0 = qa + 1
                        q1 = cell_start[c + 1]
                    elif seg == 1:
                        q0, q1 = s1, e1
                    elif seg == 2:
                        q0, q1 = s2, e2
                    elif seg == 3:
                        q0, q1 = s3, e3
                    else:
                        q0, q1 = s4, e4
                    for q in range(q0, q1):
                        b = items[q]
                        # `_within` with body a's data held in registers (calling it measured
                        # 10-30 % slower); the same numbers for (a, b) as for (min, max): the
                        # minimum image is odd in dx and the radii are added first
                        dx = min_image(xa - pos[b, 0], width)
                        dy = ya - pos[b, 1]
                        cut = ra + radius[b] + skin
                        near = dx * dx + dy * dy < cut * cut
                        pa[o] = a
                        pb[o] = b
                        o += np.int64(near & ~(wall_a & (kind[b] == WALL)))
            got[c] = o - bound[c]
    return bound, got, pa, pb


@nb.njit(inline="always", cache=True)
def _stencil(seg, c, cx, cy, ncx, ncy, wide, cell_start):
    """Item range of neighbour cell ``seg`` (1: (+1, 0), 2-4: (-1, +1), (0, +1), (+1, +1))
    of cell c = (cx, cy); empty where it is off the grid or the same as another."""
    if seg == 1:
        if not wide:
            return 0, 0
        xx = cx + 1 if cx + 1 < ncx else 0
        u = cy * ncx + xx
    else:
        if cy + 1 >= ncy or (not wide and seg != 3):
            return 0, 0
        if seg == 2:
            xx = cx - 1 if cx > 0 else ncx - 1
        elif seg == 3:
            xx = cx
        else:
            xx = cx + 1 if cx + 1 < ncx else 0
        u = (cy + 1) * ncx + xx
    return cell_start[u], cell_start[u + 1]


@nb.njit(inline="always", cache=True)
def _pair_within(i, j, pos, radius, width, cut, theta, shape_of, vstart, verts, normals,
                 rounding, core_radius):
    """Whether bodies i < j are within the cut: `_within`, refined by the polygon distance
    when one is shaped. The circle test here, the polygon test as a call: inlined, its code
    made the large bodies' loop many times slower even when no body is shaped."""
    return _within(pos, radius, i, j, width, cut) and (
        (shape_of[i] < 0 and shape_of[j] < 0)
        or _polygon_pair(i, j, pos, radius, width, cut, theta, shape_of, vstart, verts,
                         normals, rounding, core_radius))


@nb.njit(inline="always", cache=True)
def _big_pair(b, m, pos, radius, kind, width, is_big, fast, cut_one, cut_two, theta, shape_of,
              vstart, verts, normals, rounding, core_radius):
    """Whether large body b and body m make a pair of `_big_pairs` (found once: a pair of two
    large bodies from the first, one with a fast grain from the grain: `_fast_pairs`)."""
    if m == b or fast[m] or (is_big[m] and m < b) or (kind[b] == WALL and kind[m] == WALL):
        return False
    return _pair_within(min(b, m), max(b, m), pos, radius, width,
                        cut_two if is_big[m] else cut_one, theta, shape_of, vstart, verts,
                        normals, rounding, core_radius)


@nb.njit(parallel=True, cache=True)
def _big_pairs(pos, radius, kind, width, is_big, fast, bigs, skin_big, skin, theta, shape_of,
               vstart, verts, normals, rounding, core_radius):
    """The pairs with a large body, brute force over all bodies: (i, j), i < j. A large body
    may move skin_big - skin/2 before a rebuild, so a pair of two of them needs the skin
    2 skin_big - skin. Counted first, then written, each large body in parallel."""
    n = pos.shape[0]
    cut_two = 2.0 * skin_big - skin
    count = np.zeros(bigs.shape[0] + 1, np.int64)
    for k in nb.prange(bigs.shape[0]):
        b = bigs[k]
        c = 0
        for m in range(n):
            if _big_pair(b, m, pos, radius, kind, width, is_big, fast, skin_big, cut_two,
                         theta, shape_of, vstart, verts, normals, rounding, core_radius):
                c += 1
        count[k + 1] = c
    for k in range(bigs.shape[0]):
        count[k + 1] += count[k]
    pa = np.empty(count[-1], np.int32)
    pb = np.empty(count[-1], np.int32)
    for k in nb.prange(bigs.shape[0]):
        b = bigs[k]
        o = count[k]
        for m in range(n):
            if _big_pair(b, m, pos, radius, kind, width, is_big, fast, skin_big, cut_two,
                         theta, shape_of, vstart, verts, normals, rounding, core_radius):
                pa[o] = min(b, m)
                pb[o] = max(b, m)
                o += 1
    return pa, pb


@nb.njit(inline="always", cache=True)
def _fast_scan(k, fast_idx, bigs, pos, radius, width, cell_start, items, ncx, ncy, cs, ymin,
               rmax, skin_big, cut_two, theta, shape_of, vstart, verts, normals, rounding,
               core_radius, write, pa, pb, o):
    """The pairs of fast grain fast_idx[k] (`_fast_pairs`), written to (pa, pb)[o:] with
    ``write``; returns how many."""
    f = fast_idx[k]
    c0 = o
    # the small bodies: the cells within reach (the cell nearest to a grain off the grid
    # covers at least the part of its reach that lies on the grid)
    reach = radius[f] + rmax + skin_big
    wx = width / ncx
    rx = int(reach // wx) + 1
    ry = int(reach // cs) + 1
    cx = min(max(int(pos[f, 0] / wx), 0), ncx - 1)
    cy = min(max(int((pos[f, 1] - ymin) / cs), 0), ncy - 1)
    if 2 * rx + 1 >= ncx:
        x0 = 0
        nx = ncx
    else:
        x0 = cx - rx
        nx = 2 * rx + 1
    for yy in range(max(cy - ry, 0), min(cy + ry, ncy - 1) + 1):
        for t in range(nx):
            xx = (x0 + t) % ncx
            c = yy * ncx + xx
            for q in range(cell_start[c], cell_start[c + 1]):
                m = items[q]
                i = min(f, m)
                j = max(f, m)
                if _pair_within(i, j, pos, radius, width, skin_big, theta, shape_of, vstart,
                                verts, normals, rounding, core_radius):
                    if write:
                        pa[o] = i
                        pb[o] = j
                    o += 1
    # the large bodies, and the later fast grains
    for r in range(bigs.shape[0] + fast_idx.shape[0] - k - 1):
        m = bigs[r] if r < bigs.shape[0] else fast_idx[k + 1 + r - bigs.shape[0]]
        i = min(f, m)
        j = max(f, m)
        if _pair_within(i, j, pos, radius, width, cut_two, theta, shape_of, vstart, verts,
                        normals, rounding, core_radius):
            if write:
                pa[o] = i
                pb[o] = j
            o += 1
    return o - c0


@nb.njit(parallel=True, cache=True)
def _fast_pairs(pos, radius, width, fast_idx, bigs, cell_start, items, ncx, ncy, cs, ymin, rmax,
                skin_big, skin, theta, shape_of, vstart, verts, normals, rounding, core_radius):
    """The pairs of the fast grains (`NeighborSearch`): not in the cells, they take the skin
    skin_big (2 skin_big - skin with a large body or another fast grain) and are found from
    the cells within reach of each and from the few large bodies, not by brute force over
    all bodies. Counted, then written, each grain in parallel: (i, j), i < j."""
    cut_two = 2.0 * skin_big - skin
    nf = fast_idx.shape[0]
    none = np.empty(0, np.int32)
    count = np.zeros(nf + 1, np.int64)
    for k in nb.prange(nf):
        count[k + 1] = _fast_scan(k, fast_idx, bigs, pos, radius, width, cell_start, items,
                                  ncx, ncy, cs, ymin, rmax, skin_big, cut_two, theta, shape_of,
                                  vstart, verts, normals, rounding, core_radius, False, none,
                                  none, 0)
    for k in range(nf):
        count[k + 1] += count[k]
    pa = np.empty(count[nf], np.int32)
    pb = np.empty(count[nf], np.int32)
    for k in nb.prange(nf):
        _fast_scan(k, fast_idx, bigs, pos, radius, width, cell_start, items, ncx, ncy, cs, ymin,
                   rmax, skin_big, cut_two, theta, shape_of, vstart, verts, normals, rounding,
                   core_radius, True, pa, pb, count[k])
    return pa, pb


@nb.njit(parallel=True, cache=True)
def _build_rows(n, bound, got, pa, pb, ba, bb):
    """The rows of the half list from the cell pairs (`_cell_pairs`) and the pairs with a
    large body (`_big_pairs`): partners j > i of each body i, sorted by index."""
    counts = np.zeros(n, np.int64)
    for c in range(got.shape[0]):
        for q in range(bound[c], bound[c] + got[c]):
            counts[min(pa[q], pb[q])] += 1
    for q in range(ba.shape[0]):
        counts[ba[q]] += 1
    start = np.zeros(n + 1, np.int64)
    for i in range(n):
        start[i + 1] = start[i] + counts[i]
    pj = np.empty(start[n], np.int32)
    fill = start[:-1].copy()
    for c in range(got.shape[0]):
        for q in range(bound[c], bound[c] + got[c]):
            i = min(pa[q], pb[q])
            pj[fill[i]] = max(pa[q], pb[q])
            fill[i] += 1
    for q in range(ba.shape[0]):
        pj[fill[ba[q]]] = bb[q]
        fill[ba[q]] += 1
    for i in nb.prange(n):
        # insertion sort of the row: partner order fixes the summation order
        o = start[i]
        for a in range(o + 1, start[i + 1]):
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
def _place(start, pj, spring, hi, hj, hs, line, tangent):
    """Put the spring vectors hs of the pairs (hi, hj), i < j, into their slots (a slot with
    ``line`` set takes the vector's component along its ``tangent``); returns how many pairs
    had no slot (farther apart than the list's cut-off)."""
    missing = 0
    for a in range(hi.shape[0]):
        i = hi[a]
        found = False
        if i < start.shape[0] - 1:
            for p in range(start[i], start[i + 1]):
                if pj[p] == hj[a]:
                    if line[p]:
                        spring[p, 0] = hs[a, 0] * tangent[p, 0] + hs[a, 1] * tangent[p, 1]
                        spring[p, 1] = 0.0
                    else:
                        spring[p, 0] = hs[a, 0]
                        spring[p, 1] = hs[a, 1]
                    found = True
                    break
        if not found:
            missing += 1
    return missing


def tile_order(pos: np.ndarray, tile: float = 32.0) -> np.ndarray:
    """An order of the points that keeps neighbours close in memory in wide beds too: columns
    ``tile`` d wide, rows of 1 d within a column, x within a row."""
    return np.lexsort((pos[:, 0], np.floor(pos[:, 1]), np.floor(pos[:, 0] / tile)))


@nb.njit(parallel=True, cache=True)
def carry_permuted(start, pj, perm, ostart, oj, ospring, ofpair, oepair, oline):
    """The springs, pair forces and elastic energies of a list built after the bodies were
    permuted (new body k was old body perm[k]), taken from the old list's slots. A pair whose
    members swapped order takes its force on the first member negated, its shaped-body
    torques swapped and (a disk pair whose spring is a vector) its spring negated; a spring
    stored along the tangent (``oline``, per old slot) keeps its sign, as the spring and the
    tangent both turn round. A pair new to the list starts at zero."""
    n = start.shape[0] - 1
    spring = np.zeros((pj.shape[0], 2))
    fpair = np.zeros((pj.shape[0], ofpair.shape[1]))
    epair = np.zeros(pj.shape[0])
    for k in nb.prange(n):
        for p in range(start[k], start[k + 1]):
            a = perm[k]
            b = perm[pj[p]]
            sgn = 1.0
            if a > b:
                a, b = b, a
                sgn = -1.0
            for q in range(ostart[a], ostart[a + 1]):
                if oj[q] == b:
                    # a shaped pair's spring is in its grain-body frame, whatever the order
                    ss = 1.0 if ofpair[q, 7] != 0.0 or oline[q] else sgn
                    spring[p, 0] = ss * ospring[q, 0]
                    spring[p, 1] = ss * ospring[q, 1]
                    fpair[p, 0] = sgn * ofpair[q, 0]
                    fpair[p, 1] = sgn * ofpair[q, 1]
                    for c in range(2, 5):
                        fpair[p, c] = ofpair[q, c]
                    if sgn > 0.0:
                        fpair[p, 5] = ofpair[q, 5]
                        fpair[p, 6] = ofpair[q, 6]
                    else:
                        fpair[p, 5] = ofpair[q, 6]
                        fpair[p, 6] = ofpair[q, 5]
                    fpair[p, 7] = ofpair[q, 7]
                    epair[p] = oepair[q]
                    break
    return spring, fpair, epair


def pair_index_span(clist: ContactList) -> float:
    """Median of |i - j| over the listed pairs: small (tens to a few hundred) when bodies that
    are neighbours in space are near each other in memory, about 0.29 N for a random order."""
    if clist.n_pairs == 0:
        return 0.0
    return float(np.median(np.abs(clist.j.astype(np.int64) - clist.first())))


def pair_history(clist: ContactList, vectors: np.ndarray) -> dict:
    """The pairs with a nonzero tangential spring: {"i", "j" (int32, i < j), "spring" (P, 2),
    in d}, the list-independent form of the contact history; ``vectors``: the list's springs
    as vectors (`Simulation.spring_vectors`)."""
    keep = np.flatnonzero(np.any(vectors != 0.0, axis=1))
    return {"i": clist.first()[keep].astype(np.int32), "j": clist.j[keep].astype(np.int32),
            "spring": vectors[keep].copy()}


def place_history(clist: ContactList, history: dict, line: np.ndarray,
                  tangent: np.ndarray) -> int:
    """Set the spring vectors of ``history`` (as from `pair_history`) in ``clist``, as their
    component along ``tangent`` in the slots with ``line`` set (`Simulation._tangents`);
    returns the number of pairs that are no longer neighbours (their springs are dropped)."""
    hi = np.ascontiguousarray(history["i"], dtype=np.int64)
    hj = np.ascontiguousarray(history["j"], dtype=np.int32)
    hs = np.ascontiguousarray(history["spring"], dtype=np.float64).reshape(-1, 2)
    if len(hi) != len(hj) or len(hi) != len(hs):
        raise ValueError("contact history: i, j and spring must have the same length")
    if len(hi) and (np.any(hi >= hj) or hi.min() < 0):
        raise ValueError("contact history: pairs must have 0 <= i < j")
    return int(_place(clist.start, clist.j, clist.spring, hi, hj, hs, line, tangent))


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
def _grid(pos, radius, is_big, skin, width):
    """The cell grid of the bodies not ``is_big`` (those searched with the large skin):
    (small bodies, large bodies, cells along x, cells along y, cell size, lowest y, largest
    radius of a small body). One pass instead of the numpy masks, index lists and reductions
    it replaces, which cost a rebuild about as much as the sort into cells."""
    n = pos.shape[0]
    nsmall = 0
    rmax = 0.0
    ymin = np.inf
    ymax = -np.inf
    for i in range(n):
        if not is_big[i]:
            nsmall += 1
            rmax = max(rmax, radius[i])
            ymin = min(ymin, pos[i, 1])
            ymax = max(ymax, pos[i, 1])
    small_idx = np.empty(nsmall, np.int64)
    bigs = np.empty(n - nsmall, np.int64)
    a = 0
    b = 0
    for i in range(n):
        if is_big[i]:
            bigs[b] = i
            b += 1
        else:
            small_idx[a] = i
            a += 1
    if nsmall == 0:
        rmax = 0.5
        ymin = ymax = 0.0
    cs = 2.0 * rmax + skin
    ncx = int(width // cs)
    if ncx < 3:  # the half stencil needs three distinct columns; else one column
        ncx = 1
    ncy = int((ymax - ymin) // cs) + 1
    return small_idx, bigs, ncx, ncy, cs, ymin, rmax


@nb.njit(cache=True)
def _cell_sort(pos, small_idx, width, ncx, ncy, cs, ymin, ncell):
    """The small bodies sorted into cells: (cell_start, items), cell c's members being
    items[cell_start[c]:cell_start[c + 1]]."""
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
    return counts, items


class NeighborSearch:
    """Rebuilds the contact list; bodies with radius > ``big_radius`` are searched brute force
    (with the skin ``skin_big``), and so are the grains named ``fast`` at a build: a few fast
    grains (ejecta) would otherwise set how often the whole list is rebuilt."""

    def __init__(self, skin: float = 0.3, skin_big: float = 1.0, big_radius: float = 2.0):
        self.skin = float(skin)
        self.skin_big = float(max(skin_big, skin))
        self.big_radius = float(big_radius)

    def large(self, state) -> np.ndarray:
        """The bodies searched with the large skin whatever their speed: by size or shape."""
        return (state.radius > self.big_radius) | (state.shape_id >= 0)

    def build(self, state, old: ContactList | None = None, carry: bool = True,
              fast: np.ndarray | None = None) -> ContactList:
        """The contact list of ``state``, with the springs of ``old`` carried over by pair
        (``carry`` False: all springs start at zero, for a law without tangential springs,
        whose springs are all zero anyway). ``fast``: grains (bool per body) searched as
        large bodies; the list's ``big`` says which bodies were."""
        pos, radius, kind, width = state.pos, state.radius, state.kind, state.width
        n = state.n
        if fast is None:
            fast = np.zeros(n, np.bool_)
        # one rule for the cells and for the list's displacement limits (``big``): a body
        # that may move skin_big - skin/2 before a rebuild is never paired in the cells
        is_big = self.large(state) | fast
        small_idx, bigs, ncx, ncy, cs, ymin, rmax = _grid(pos, radius, is_big, self.skin, width)
        cell_start, items = _cell_sort(pos, small_idx, width, ncx, ncy, cs, ymin, ncx * ncy)
        t = state.shape_table()
        cells = _cell_pairs(pos, radius, kind, width, cell_start, items, ncx, ncy, self.skin)
        large = bigs[~fast[bigs]]
        big = _big_pairs(pos, radius, kind, width, is_big, fast, large, self.skin_big,
                         self.skin, state.theta, state.shape_id, t.vstart, t.verts, t.normals,
                         t.rounding, t.core_radius)
        if fast.any():
            quick = _fast_pairs(pos, radius, width, bigs[fast[bigs]], large, cell_start, items,
                                ncx, ncy, cs, ymin, rmax, self.skin_big, self.skin,
                                state.theta, state.shape_id, t.vstart, t.verts, t.normals,
                                t.rounding, t.core_radius)
            big = tuple(np.concatenate([a, b]) for a, b in zip(big, quick))
        start, pj = _build_rows(n, *cells, *big)
        follows = old is not None and len(old.start) <= n + 1
        if follows and carry:
            spring = _carry_springs(start, pj, old.start, old.j, old.spring)
        else:
            spring = np.zeros((len(pj), 2))
        builds = old.builds + 1 if follows else 1
        fpair = np.zeros((len(pj), 8))  # recomputed by the force pass before any use
        rstart, rev = _reverse(start, pj, n)
        return ContactList(start, pj, spring, fpair, rstart, rev, pos.copy(), builds,
                           state.theta.copy(), is_big)
