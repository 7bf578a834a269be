"""The shells' spatial hash of the strands (fxval.fur_strands): from a point of the skin, the strands whose
squares may hold it. One grid per size of square the shells ask for (the preset's strands, the seed's squares
as wide as the spacing), each with cells as small as its squares' reach, so that a lookup visits few strands
(``benchmarks/bench_fur.py`` prints how many); every grid lists, per bucket, every strand within reach of
the bucket's cells in index order, so any grid finds the same strand (the lowest index whose square holds
the point) and the choice of grid changes the lookup's cost, never its result. fur_common.glsl reads the
grids through :func:`grid_buffers`; :func:`cell_bucket` is its hash bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fxval.errors import InputError
from fxval.fur_strands import FurPreset, Strands

# How far from its root a square of half-side h may hold a point of the skin, in h: its corners with the point
# up to h off its tangent plane, sqrt(3), and 4% more for float32.
REACH = 1.04 * np.sqrt(3.0)
# A grid's cell side, in reaches. On the torus a lookup then visits 6.2 strands (mean) for the seed's squares
# and 1.4 for long_uncombed's, where one grid of cells a spacing wide made both visit 8.4 (bench_fur.py).
# Cells of 3/4 of the reach visit 5.1 and 1.2 but hold 1.7 times the items, and were no faster here.
CELL_PER_REACH = 1.0
# Buckets per occupied cell (at least): fewer buckets share cells (and their strands), more cost memory.
BUCKETS_PER_CELL = 4

_M1, _M2 = np.uint32(0x7FEB352D), np.uint32(0x846CA68B)
_CELL_PRIMES = (np.uint32(73856093), np.uint32(19349663), np.uint32(83492791))


def fx_hash(x: np.ndarray) -> np.ndarray:
    """The 32-bit integer hash of fur_common.glsl, bit for bit (uint32 arithmetic wraps in both)."""
    x = np.asarray(x, dtype=np.uint32)
    with np.errstate(over="ignore"):
        x = x ^ (x >> np.uint32(16))
        x = x * _M1
        x = x ^ (x >> np.uint32(15))
        x = x * _M2
        x = x ^ (x >> np.uint32(16))
    return x


def cell_bucket(cells: np.ndarray, mask: int) -> np.ndarray:
    """The hash bucket of integer grid cells (..., 3), as fur_common.glsl's ``cell_bucket``."""
    c = np.asarray(cells).astype(np.int64).astype(np.uint32)  # negative cells wrap, as GLSL's uint()
    with np.errstate(over="ignore"):
        key = (c[..., 0] * _CELL_PRIMES[0]) ^ (c[..., 1] * _CELL_PRIMES[1]) ^ (c[..., 2] * _CELL_PRIMES[2])
    return fx_hash(key) & np.uint32(mask)


@dataclass(frozen=True)
class StrandGrid:
    """A spatial hash of the strands for squares of half-side up to ``half_side``: cells of side ``cell``
    from ``origin``, hashed into ``mask + 1`` buckets (:func:`cell_bucket`); ``items[start[b]:start[b + 1]]``
    are the strands, in index order, whose squares may hold a point of a cell of bucket b (every strand
    within ``REACH x half_side`` of the cell). A shared bucket only adds strands that the exact square test
    then rejects."""

    half_side: float  # metres: the widest square the grid finds every strand of
    origin: np.ndarray  # (3,) float32
    cell: float
    mask: int
    start: np.ndarray  # (mask + 2,) uint32
    items: np.ndarray  # uint32 strand indices


def strand_grid(strands: Strands, half_side: float) -> StrandGrid:
    """The grid of ``strands`` serving squares of half-side up to ``half_side`` (metres)."""
    reach = REACH * half_side
    cell = CELL_PER_REACH * reach
    origin = (strands.root.min(axis=0) - reach - cell).astype(np.float32)
    lo = np.floor((strands.root - reach - origin) / cell).astype(np.int64)
    hi = np.floor((strands.root + reach - origin) / cell).astype(np.int64)
    span = int(np.max(hi - lo)) + 1 if len(lo) else 0
    cells, owners = [], []
    for offset in np.ndindex(span, span, span):
        c = lo + np.asarray(offset)
        corner = origin + c * cell  # the cell's box; a strand is listed where its reach meets it
        nearest = np.clip(strands.root, corner, corner + cell)
        near = np.all(c <= hi, axis=1) & (np.sum((strands.root - nearest) ** 2, axis=1) <= reach * reach)
        cells.append(c[near])
        owners.append(np.nonzero(near)[0])
    cells, owners = np.concatenate(cells), np.concatenate(owners)
    extent = cells.max(axis=0) + 1 if len(cells) else np.ones(3, np.int64)
    distinct = len(np.unique(np.ravel_multi_index(cells.T, extent))) if len(cells) else 0
    size = 1 << int(np.ceil(np.log2(max(BUCKETS_PER_CELL * distinct, 16))))
    n = max(len(strands.length), 1)
    keys = np.unique(cell_bucket(cells, size - 1).astype(np.int64) * n + owners)  # by bucket, then strand
    start = np.zeros(size + 1, dtype=np.uint32)
    start[1:] = np.cumsum(np.bincount(keys // n, minlength=size))
    return StrandGrid(half_side=float(half_side), origin=origin, cell=float(cell), mask=size - 1, start=start,
                      items=(keys % n).astype(np.uint32))


def strand_grids(strands: Strands, preset: FurPreset) -> tuple[StrandGrid, ...]:
    """The two grids the shells search (fur_common.glsl's GRIDS), narrowest first: for the preset's strands
    (half-side ``thickness x spacing / 2``) and for the seed's squares (half the spacing); a lookup takes
    the first that serves its square, the last where none does."""
    half_sides = sorted((0.5 * preset.thickness * preset.spacing, 0.5 * preset.spacing))
    return tuple(strand_grid(strands, h) for h in half_sides)


def grid_buffers(strands: Strands, grids) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The grids as the shells read them: every grid's bucket starts one after another (uint32, each grid's
    counting on from the items before it), the items as (root, strand index) float32 (an index is exact in
    float32 below 2^24 strands), and where each grid's buckets begin in the starts."""
    if len(strands.length) >= 1 << 24:
        raise InputError(f"fur: {len(strands.length)} strands, more than the shells can index (2^24)")
    starts, items, base, first_item = [], [], [], 0
    for grid in grids:
        base.append(sum(len(s) for s in starts))
        starts.append(grid.start + np.uint32(first_item))
        items.append(grid.items)
        first_item += len(grid.items)
    index = np.concatenate(items)
    entries = np.hstack([strands.root[index], index[:, None]]).astype(np.float32)
    return np.concatenate(starts).astype(np.uint32), entries, base
