"""The cell-list neighbour search against an all-pairs search.

Independent reference: every pair i < j whose centres are closer than r_i + r_j + skin
(skin_big for a pair with a large body or a grain searched as one, 2 skin_big - skin for a
pair of two such bodies: each may move skin_big - skin/2), minimum image in x, wall-wall
pairs left out. The cell list must find exactly these pairs, each row sorted by partner, and
the reverse index must list every slot of a body's second member in slot order.
"""

from __future__ import annotations

import numpy as np
import pytest

from granimpact.dem import State
from granimpact.dem.neighbors import NeighborSearch


def random_system(n=600, width=12.3, seed=0):
    rng = np.random.default_rng(seed)
    nw = 24
    pos = np.column_stack([rng.uniform(0, width, n), rng.uniform(1.0, 30.0, n)])
    wall = np.column_stack([(np.arange(nw) + 0.5) * width / nw, np.full(nw, 0.5)])
    radius = np.concatenate([np.full(nw, 0.5), rng.uniform(0.4, 0.6, n)])
    kind = np.concatenate([np.ones(nw, np.int8), np.zeros(n, np.int8)])
    s = State(pos=np.vstack([wall, pos]), vel=np.zeros((n + nw, 2)), omega=np.zeros(n + nw),
              radius=radius, mass=4 * radius**2, kind=kind, width=width)
    s.append(pos=(width - 0.2, 15.0), vel=(0, 0), omega=0, radius=2.5, mass=25.0, kind=2)
    return s


def brute_force(s, skin, skin_big, big_radius, fast=None):
    n = s.n
    big = s.radius > big_radius
    if fast is not None:
        big = big | fast
    dx = s.pos[:, None, 0] - s.pos[None, :, 0]
    dx -= s.width * np.round(dx / s.width)
    dy = s.pos[:, None, 1] - s.pos[None, :, 1]
    sk = np.where(big[:, None] | big[None, :], skin_big, skin)
    sk = np.where(big[:, None] & big[None, :], 2 * skin_big - skin, sk)
    cut = s.radius[:, None] + s.radius[None, :] + sk
    near = dx**2 + dy**2 < cut**2
    wall = s.kind == 1
    near &= ~(wall[:, None] & wall[None, :])
    near &= np.arange(n)[:, None] < np.arange(n)[None, :]
    return {(int(i), int(j)) for i, j in zip(*np.nonzero(near))}


# widths: 8 cell columns, and 3 and 2 (with 2 the grid falls back to one column: the half
# stencil needs three distinct columns)
@pytest.mark.parametrize("seed,skin,width,n", [(0, 0.3, 12.3, 600), (1, 0.1, 12.3, 600),
                                              (2, 1.0, 12.3, 600), (3, 0.3, 4.6, 250),
                                              (4, 0.3, 3.2, 180)])
def test_cell_list_finds_exactly_the_pairs_within_the_cut(seed, skin, width, n):
    s = random_system(n=n, width=width, seed=seed)
    search = NeighborSearch(skin=skin, skin_big=max(1.0, skin), big_radius=1.5)
    c = search.build(s)
    rows = [c.j[c.start[i]:c.start[i + 1]] for i in range(s.n)]
    assert all(np.all(np.diff(r) > 0) for r in rows)  # sorted, no duplicates
    found = {(i, int(j)) for i, r in enumerate(rows) for j in r}
    expected = brute_force(s, search.skin, search.skin_big, search.big_radius)
    assert len(expected) > 2 * n  # a dense enough system to exercise every cell neighbour
    assert found == expected
    first = c.first()
    for b in range(s.n):
        slots = c.rev[c.rstart[b]:c.rstart[b + 1]]
        assert np.all(np.diff(slots) > 0)
        assert np.all(c.j[slots] == b)
        assert len(slots) == np.count_nonzero(c.j == b)
        assert np.all(first[slots] < b)


# widths as above; the fast grains include some far above the grid, some at the periodic
# edge, some next to each other and some next to the large body
@pytest.mark.parametrize("seed,width,n", [(0, 12.3, 600), (3, 4.6, 250), (4, 3.2, 180)])
def test_fast_grains_are_searched_with_the_large_skin(seed, width, n):
    s = random_system(n=n, width=width, seed=seed)
    rng = np.random.default_rng(seed + 10)
    fast = np.zeros(s.n, bool)
    pick = rng.choice(np.arange(24, s.n - 1), 14, replace=False)
    fast[pick] = True
    s.pos[pick[:3], 1] = [40.0, 41.0, 33.0]  # off the grid (above every cell)
    s.pos[pick[3], 0], s.pos[pick[4], 0] = 0.05, width - 0.05  # across the periodic edge
    s.pos[pick[4], 1] = s.pos[pick[3], 1]
    s.pos[pick[5]] = s.pos[pick[6]] + [0.9, 0.3]  # two fast grains close together
    s.pos[pick[7]] = s.pos[-1] + [0.0, -3.2]  # next to the large body
    search = NeighborSearch(skin=0.3, skin_big=1.0, big_radius=1.5)
    c = search.build(s, fast=fast)
    rows = [c.j[c.start[i]:c.start[i + 1]] for i in range(s.n)]
    assert all(np.all(np.diff(r) > 0) for r in rows)
    found = {(i, int(j)) for i, r in enumerate(rows) for j in r}
    expected = brute_force(s, search.skin, search.skin_big, search.big_radius, fast)
    assert any(fast[i] and fast[j] for i, j in expected)
    assert any(fast[i] != fast[j] and s.n - 1 in (i, j) for i, j in expected)
    assert found == expected
    assert np.array_equal(c.big, fast | (s.radius > 1.5))


@pytest.mark.parametrize("threads", [1, 2])
def test_dense_bed_under_sparse_ejecta(threads):
    # the threads share the cells out by their number of candidates: a dense layer under a
    # tall, nearly empty region (splashed grains) puts most of the cell rows above the work
    import numba

    rng = np.random.default_rng(7)
    s = random_system(n=500, width=12.3, seed=5)
    s.pos[24:, 1] = rng.uniform(1.0, 12.0, s.n - 24)  # packed at the bottom
    s.pos[24:44, 1] = rng.uniform(40.0, 120.0, 20)  # a few far above
    search = NeighborSearch(skin=0.3, skin_big=1.0, big_radius=1.5)
    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        c = search.build(s)
    finally:
        numba.set_num_threads(old)
    found = {(i, int(j)) for i in range(s.n) for j in c.j[c.start[i]:c.start[i + 1]]}
    expected = brute_force(s, search.skin, search.skin_big, search.big_radius)
    assert len(expected) > 2 * 480
    assert found == expected


def test_springs_follow_their_pair_or_start_at_zero_without_carry():
    # each listed pair gets a spring that encodes its ids; after the bodies move, a rebuild
    # must give each pair still listed its own spring back, and zero to new pairs; with
    # carry=False (a law with no tangential springs) the same pairs, every spring zero
    s = random_system(n=400, width=12.3, seed=11)
    search = NeighborSearch(skin=0.3, skin_big=1.0, big_radius=1.5)
    old = search.build(s)
    first = old.first()
    old.spring[:, 0] = first + 1.0
    old.spring[:, 1] = old.j + 0.5
    s.pos[:, 1] += np.random.default_rng(3).normal(0.0, 0.05, s.n)
    new = search.build(s, old)
    bare = search.build(s, old, carry=False)
    assert np.array_equal(new.start, bare.start) and np.array_equal(new.j, bare.j)
    assert not bare.spring.any()
    was = {(int(i), int(j)) for i, j in zip(first, old.j)}
    nfirst = new.first()
    kept = np.array([(int(i), int(j)) in was for i, j in zip(nfirst, new.j)])
    assert 0 < kept.sum() < len(kept)  # some pairs kept, some new
    assert np.array_equal(new.spring[kept, 0], nfirst[kept] + 1.0)
    assert np.array_equal(new.spring[kept, 1], new.j[kept] + 0.5)
    assert not new.spring[~kept].any()
    assert new.builds == old.builds + 1 == bare.builds


def test_a_small_shaped_body_takes_the_large_skin():
    # a shaped body may move skin_big - skin/2 before a rebuild, whatever its size: one
    # smaller than big_radius must still be searched with skin_big, not paired in the cells
    # with the small skin. A grain 0.6 d off a unit square's edge: beyond the small cut of
    # its bounding circle (0.707 + 0.5 + 0.3 = 1.507 < 1.6 between the centres), within the
    # large one, and within r + skin_big = 1.5 of the edge itself
    from granimpact.dem.spheropolygon import Spheropolygon

    s = random_system(n=300, width=12.3, seed=8)
    s.pos[24:, 1] += 20.0  # the grains well away from the square
    s.append(pos=(6.0, 8.0), vel=(0, 0), omega=0, radius=0.5, mass=1.0, kind=0)
    s.append(pos=(6.0 - 1.6, 8.0), vel=(0, 0), omega=0, radius=0.5, mass=1.0, kind=0)
    square = Spheropolygon.rectangle(1.0, 1.0)
    s.append(pos=(6.0 - 1.6 - 1.6, 8.0), vel=(0, 0), omega=0, radius=square.bounding_radius,
             mass=1.0, kind=2, shape=square)
    search = NeighborSearch(skin=0.3, skin_big=1.0, big_radius=1.5)
    assert square.bounding_radius < search.big_radius
    c = search.build(s)
    sq, near = s.n - 1, s.n - 2
    found = {(i, int(j)) for i in range(s.n) for j in c.j[c.start[i]:c.start[i + 1]]}
    assert (near, sq) in found
    assert c.big[sq] and not c.big[near]
    # the cells still pair the grains: the two disks 1.6 apart are beyond r_i + r_j + skin
    assert (near, near - 1) not in found and (near - 1, near) not in found
