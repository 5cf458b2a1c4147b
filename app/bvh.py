"""Bounding volume hierarchy for ray casts in GLSL (shaders/include/bvh.glsl).

Built on the CPU with a binned surface-area heuristic, level by level: all nodes of one depth
are binned, costed and partitioned together with numpy segment operations, so the Python loop
runs once per tree level, not once per node.

Node layout, `Bvh.nodes` (M, 8) float32 = two std430 vec4 per node, node 0 is the root:

    [min.x, min.y, min.z, a, max.x, max.y, max.z, b]     a, b: int32 bit patterns
    leaf:      a = first triangle slot, b = triangle count (> 0)
    interior:  a = left child node, right child = a + 1, b = 0

Leaf triangles are the slots a .. a + b - 1 of the triangle buffer; slot s holds the original
triangle `order[s]`. No leaf is deeper than MAX_DEPTH (the root is depth 0), which is the
traversal stack size BVH_STACK_SIZE in bvh.glsl.

The GPU traverses a 4-wide tree collapsed from this binary one (`Bvh.wide`, see collapse_wide):
each wide node's children are binary nodes below it, up to two levels down, the child of
largest area opened first. `Bvh.wide` (W, 16) uint32 = 64 bytes per node, wide node 0 is the
root, children's boxes quantised to 8 bits per axis against the node's own box:

    word 0-2   origin.xyz (float bits): the node's box minimum
    word 3     bytes 0-2: per axis the biased float exponent E of the step 2**(E - 127)
    word 4-9   lo.x, lo.y, lo.z, hi.x, hi.y, hi.z: byte i = child i's bound in steps
    word 10-13 child i's link (int32): >= 0 a wide node; WIDE_EMPTY no child; else a leaf,
               ~(first slot << WIDE_COUNT_BITS | triangle count)
    word 14-15 0

A child's bound decodes as origin + q * step in float32; q * step is exact (a power of two
times a byte), so the one rounding is the add's, and the builder picks each q so that the
decoded box contains the child's box (conservative in float32, as bvh.glsl computes it).

Triangle buffer: three std430 vec4 per slot, (v0.xyz, material as int bits), (v1 - v0, 0),
(v2 - v0, 0). (bvh.glsl reads both buffers through dvec4 views of the same bytes, which is
faster on llvmpipe; the layout is as above.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.shared import BVH_DET_EPSILON, BVH_MAX_DEPTH

MAX_DEPTH = BVH_MAX_DEPTH  # the GLSL traversal stack's size (app/shared.py)
SAH_BINS = 16  # a power of two: bins are the top bits of a finer centroid key
_KEY_BITS = 20  # centroid position quantised to 2**20 steps per node; bin = key >> _BIN_SHIFT
_BIN_SHIFT = _KEY_BITS - (SAH_BINS.bit_length() - 1)
DET_EPSILON = BVH_DET_EPSILON  # |det| at or below: parallel ray or degenerate triangle
_BRUTE_CHUNK = 1 << 16  # ray-triangle pairs per step of intersect_brute (cache-sized)
WIDE = 4  # children per node of the GPU's tree
WIDE_COUNT_BITS = 4  # a leaf link's triangle count field: leaves hold at most 15
WIDE_EMPTY = -1  # link of an unused child slot (= ~0: a leaf of no triangles at slot 0)
_QUANT_STEPS = 255  # a child bound is 0 .. 255 steps from the node's origin


@dataclass(frozen=True)
class Bvh:
    """A built hierarchy: see the module docstring for the node layout."""

    nodes: np.ndarray  # (M, 8) float32, int32 bits in columns 3 and 7
    order: np.ndarray  # (F,) int32: BVH triangle slot -> original triangle index
    triangles: np.ndarray  # (F, 3, 3) float32, original order
    wide: np.ndarray  # (W, 16) uint32: the 4-wide tree that bvh.glsl traverses

    @property
    def link_a(self) -> np.ndarray:
        """Leaf: first triangle slot; interior: left child."""
        return self.nodes[:, 3].view(np.int32)

    @property
    def link_b(self) -> np.ndarray:
        """Leaf: triangle count (> 0); interior: 0."""
        return self.nodes[:, 7].view(np.int32)

    @property
    def bounds_min(self) -> np.ndarray:
        return self.nodes[:, 0:3]

    @property
    def bounds_max(self) -> np.ndarray:
        return self.nodes[:, 4:7]

    def node_buffer(self) -> bytes:
        """The 4-wide nodes, bvh.glsl's node buffer."""
        return np.ascontiguousarray(self.wide, np.uint32).tobytes()

    def triangle_buffer(self, materials: np.ndarray | None = None) -> bytes:
        """Three vec4 per slot in BVH order; materials is (F,) int per original triangle."""
        tris = self.triangles[self.order]
        if materials is None:
            materials = np.zeros(len(self.order), np.int32)
        elif np.shape(materials) != self.order.shape:
            raise ValueError(f"materials: expected shape {self.order.shape}, "
                             f"got {np.shape(materials)}")
        packed = np.zeros((len(tris), 3, 4), np.float32)
        packed[:, 0, :3] = tris[:, 0]
        packed[:, 0, 3] = np.asarray(materials, np.int32)[self.order].view(np.float32)
        packed[:, 1, :3] = tris[:, 1] - tris[:, 0]
        packed[:, 2, :3] = tris[:, 2] - tris[:, 0]
        return packed.tobytes()


@dataclass(frozen=True)
class BvhStats:
    node_count: int
    leaf_count: int
    depth: int  # deepest leaf, root = 0
    leaf_size_mean: float
    leaf_size_max: int
    sah_cost: float  # traversal = intersection = 1, relative to the root's area


def _half_area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Half the surface area of boxes; empty boxes (lo = +inf, hi = -inf) give 0, not NaN."""
    e = np.maximum(hi.astype(np.float64) - lo, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


def _median_levels(counts: np.ndarray, leaf_size: int) -> np.ndarray:
    """Levels that halving needs until no part holds more than leaf_size: ceil(log2(n/leaf))."""
    leaves = -(-counts // leaf_size)  # ceil
    return np.frexp(np.maximum(leaves - 1, 0).astype(np.float64))[1]  # bit length of leaves-1


def _segments(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For nodes owning perm[start:start+count]: each item's position in perm, its node, and
    each node's first item in that concatenation."""
    first = np.cumsum(counts) - counts
    seg = np.repeat(np.arange(len(counts)), counts)
    positions = np.arange(len(seg)) - first[seg] + starts[seg]
    return positions, seg, first


def _split_counts(prims: np.ndarray, seg: np.ndarray, first: np.ndarray, counts: np.ndarray,
                  use_median: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort each node's triangles along its centroids' longest axis and pick where to cut:
    the cheapest of SAH_BINS - 1 bin planes, or the middle (use_median, or all centroids
    equal). Returns the sorted triangles and each node's left count (1 .. count - 1)."""
    c = centroids[prims]
    cmin = np.minimum.reduceat(c, first, axis=0)
    extent = np.maximum.reduceat(c, first, axis=0) - cmin
    axis = extent.argmax(axis=1)
    longest = extent[np.arange(len(axis)), axis]
    scale = np.divide(float(1 << _KEY_BITS), longest, out=np.zeros_like(longest),
                      where=longest > 0)
    item_axis = axis[seg]
    key = (c[np.arange(len(prims)), item_axis] - cmin[seg, item_axis]) * scale[seg]
    key = np.minimum(key.astype(np.int64), (1 << _KEY_BITS) - 1)
    order = np.argsort((seg.astype(np.int64) << _KEY_BITS) | key)
    prims, key = prims[order], key[order]

    # Per (node, bin): triangle count and bounds; the sort made each group contiguous.
    n_nodes = len(counts)
    group = seg * SAH_BINS + (key >> _BIN_SHIFT)
    bin_counts = np.bincount(group, minlength=n_nodes * SAH_BINS).reshape(n_nodes, SAH_BINS)
    group_start = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    bin_lo = np.full((n_nodes * SAH_BINS, 3), np.inf, np.float32)
    bin_hi = np.full((n_nodes * SAH_BINS, 3), -np.inf, np.float32)
    bin_lo[group[group_start]] = np.minimum.reduceat(lo[prims], group_start, axis=0)
    bin_hi[group[group_start]] = np.maximum.reduceat(hi[prims], group_start, axis=0)
    bin_lo = bin_lo.reshape(n_nodes, SAH_BINS, 3)
    bin_hi = bin_hi.reshape(n_nodes, SAH_BINS, 3)

    # Cost of the plane after bin i: area(bins <= i) * count + area(bins > i) * count.
    left_area = _half_area(np.minimum.accumulate(bin_lo, axis=1),
                           np.maximum.accumulate(bin_hi, axis=1))[:, :-1]
    right_area = _half_area(np.minimum.accumulate(bin_lo[:, ::-1], axis=1),
                            np.maximum.accumulate(bin_hi[:, ::-1], axis=1))[:, -2::-1]
    left_n = np.cumsum(bin_counts, axis=1)[:, :-1]
    cost = left_area * left_n + right_area * (counts[:, None] - left_n)
    sah_left = left_n[np.arange(n_nodes), cost.argmin(axis=1)]
    # With distinct centroids the first and last bins are never empty, so 1 <= sah_left < count.
    median = use_median | (longest == 0)
    return prims, np.where(median, counts // 2, sah_left)


def build_bvh(triangles: np.ndarray, leaf_size: int = 4) -> Bvh:
    """Binned-SAH BVH over (F, 3, 3) world-space triangles; leaves hold at most leaf_size.

    Every node with more than leaf_size triangles is split. A node whose SAH split could
    push a leaf below MAX_DEPTH is split at its centroid median instead, which bounds the depth.
    """
    tris = np.ascontiguousarray(triangles, np.float32)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3) or len(tris) == 0:
        raise ValueError(f"triangles: expected a non-empty (F, 3, 3) array, got {tris.shape}")
    if leaf_size < 1:
        raise ValueError(f"leaf_size: expected >= 1, got {leaf_size}")
    n_tris = len(tris)
    if _median_levels(np.array([n_tris]), leaf_size)[0] > MAX_DEPTH:
        raise ValueError(f"{n_tris} triangles need a tree deeper than MAX_DEPTH={MAX_DEPTH}")
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    centroids = (lo.astype(np.float64) + hi) * 0.5

    max_nodes = 2 * n_tris - 1
    node_lo = np.empty((max_nodes, 3), np.float32)
    node_hi = np.empty((max_nodes, 3), np.float32)
    link_a = np.empty(max_nodes, np.int32)
    link_b = np.empty(max_nodes, np.int32)
    perm = np.arange(n_tris)
    ids, starts, counts = np.zeros(1, np.int64), np.zeros(1, np.int64), np.full(1, n_tris)
    n_nodes, depth = 1, 0
    while len(ids):
        positions, seg, first = _segments(starts, counts)
        prims = perm[positions]
        node_lo[ids] = np.minimum.reduceat(lo[prims], first, axis=0)
        node_hi[ids] = np.maximum.reduceat(hi[prims], first, axis=0)
        split = counts > leaf_size
        link_a[ids[~split]], link_b[ids[~split]] = starts[~split], counts[~split]
        if not split.any():
            break
        inner = split[seg]
        s_counts, s_starts = counts[split], starts[split]
        s_seg = (np.cumsum(split) - 1)[seg[inner]]
        # An SAH child may hold count - 1 triangles; halving from here keeps depth bounded.
        use_median = depth + 1 + _median_levels(s_counts - 1, leaf_size) > MAX_DEPTH
        sorted_prims, left = _split_counts(prims[inner], s_seg, np.cumsum(s_counts) - s_counts,
                                           s_counts, use_median, lo, hi, centroids)
        perm[positions[inner]] = sorted_prims
        children = n_nodes + 2 * np.arange(len(s_counts))
        link_a[ids[split]], link_b[ids[split]] = children, 0
        ids = np.stack([children, children + 1], axis=1).ravel()
        starts = np.stack([s_starts, s_starts + left], axis=1).ravel()
        counts = np.stack([left, s_counts - left], axis=1).ravel()
        n_nodes += len(ids)
        depth += 1

    nodes = np.empty((n_nodes, 8), np.float32)
    nodes[:, 0:3], nodes[:, 4:7] = node_lo[:n_nodes], node_hi[:n_nodes]
    nodes[:, 3], nodes[:, 7] = link_a[:n_nodes].view(np.float32), link_b[:n_nodes].view(np.float32)
    return Bvh(nodes=nodes, order=perm.astype(np.int32), triangles=tris,
               wide=collapse_wide(nodes, leaf_size))


def _wide_children(link_a: np.ndarray, link_b: np.ndarray, area: np.ndarray,
                   parents: np.ndarray) -> np.ndarray:
    """(P, WIDE) binary nodes under each binary interior node of parents, -1 padded: its two
    children, then twice the interior child of largest area replaced by its two children."""
    children = np.full((len(parents), WIDE), -1, np.int64)
    children[:, 0] = link_a[parents]
    children[:, 1] = children[:, 0] + 1
    rows = np.arange(len(parents))
    for count in range(2, WIDE):
        valid = children >= 0
        inner = valid & (link_b[np.where(valid, children, 0)] == 0)
        score = np.where(inner, area[np.where(valid, children, 0)], -1.0)
        pick = score.argmax(axis=1)
        opens = score[rows, pick] >= 0
        r, c = rows[opens], pick[opens]
        left = link_a[children[r, c]].astype(np.int64)
        children[r, c], children[r, count] = left, left + 1
    return children


def _quantise(origin: np.ndarray, step: np.ndarray, bound: np.ndarray, up: bool) -> np.ndarray:
    """Steps q in 0 .. 255 whose float32 decoding origin + q * step lies at or below bound
    (up: at or above), the nearest such; origin, step (..., 3) broadcast against bound.

    Exact in float64 (a float32 difference, a power-of-two step), q * step is on the right
    side of bound - origin; rounding to float32 is monotonic and bound is a float32, so the
    decoding stays on that side (at worst it rounds onto bound itself)."""
    q = (bound.astype(np.float64) - origin) / step
    return np.clip(np.ceil(q) if up else np.floor(q), 0, _QUANT_STEPS).astype(np.uint32)


def collapse_wide(nodes: np.ndarray, leaf_size: int) -> np.ndarray:
    """The (W, 16) uint32 4-wide tree of a binary one (layout: module docstring), level by
    level. Every wide node stands for a binary interior node (the root for a binary root
    that is a leaf: then it has that one leaf child)."""
    if leaf_size >= 1 << WIDE_COUNT_BITS:
        raise ValueError(f"leaf_size: at most {(1 << WIDE_COUNT_BITS) - 1} for the 4-wide "
                         f"tree, got {leaf_size}")
    link_a, link_b = nodes[:, 3].view(np.int32), nodes[:, 7].view(np.int32)
    lo, hi = nodes[:, 0:3], nodes[:, 4:7]
    area = _half_area(lo, hi)
    rows = []  # per level: (binary parents, their children)
    if link_b[0] > 0:
        level_parents, level_children = np.zeros(1, np.int64), np.array([[0, -1, -1, -1]])
    else:
        level_parents = np.zeros(1, np.int64)
        level_children = _wide_children(link_a, link_b, area, level_parents)
    while True:
        rows.append((level_parents, level_children))
        inner = (level_children >= 0) & (link_b[np.maximum(level_children, 0)] == 0)
        if not inner.any():
            break
        level_parents = level_children[inner]
        level_children = _wide_children(link_a, link_b, area, level_parents)
    parents = np.concatenate([p for p, _ in rows])
    children = np.concatenate([c for _, c in rows])
    # Rows are in breadth-first order: interior children, row-major, are the rows after
    # the root, which is what the level loop appended. The nodes are stored depth-first
    # (preorder), the order in which a traversal meets them: fewer cache misses.
    valid = children >= 0
    safe = np.maximum(children, 0)
    inner = valid & (link_b[safe] == 0)
    bfs = np.zeros(children.shape, np.int64)
    bfs[inner] = np.arange(1, inner.sum() + 1)
    preorder = _preorder(bfs, inner, np.cumsum([0] + [len(p) for p, _ in rows]))
    links = np.full(children.shape, WIDE_EMPTY, np.int64)
    links[inner] = preorder[bfs[inner]]
    leaf = valid & ~inner
    links[leaf] = ~((link_a[safe[leaf]].astype(np.int64) << WIDE_COUNT_BITS) | link_b[safe[leaf]])

    # The node's box: its binary node's (for a leaf root, the leaf's); step = 2**(E - 127),
    # the least with 255 steps reaching the box's maximum in float32.
    origin, top = lo[parents], hi[parents]
    extent = top.astype(np.float64) - origin
    exponent = np.ceil(np.log2(np.maximum(extent / _QUANT_STEPS, 2.0 ** -126)))
    exponent = np.clip(exponent, -126, 127)
    step = np.exp2(exponent).astype(np.float32)  # 255 steps reach top, as in _quantise
    child_lo = np.where(valid[..., None], lo[safe], origin[:, None])
    child_hi = np.where(valid[..., None], hi[safe], origin[:, None])
    q_lo = _quantise(origin[:, None], step[:, None], child_lo, up=False)
    q_hi = _quantise(origin[:, None], step[:, None], child_hi, up=True)
    shifts = np.arange(WIDE, dtype=np.uint32) * 8
    wide_bfs = np.zeros((len(parents), 16), np.uint32)
    wide_bfs[:, 0:3] = origin.view(np.uint32)
    wide_bfs[:, 3] = ((exponent.astype(np.int64) + 127).astype(np.uint32) << shifts[:3]).sum(axis=1)
    for axis in range(3):
        wide_bfs[:, 4 + axis] = (q_lo[..., axis] << shifts).sum(axis=1)
        wide_bfs[:, 7 + axis] = (q_hi[..., axis] << shifts).sum(axis=1)
    wide_bfs[:, 10:14] = links.astype(np.int32).view(np.uint32)
    wide = np.empty_like(wide_bfs)
    wide[preorder] = wide_bfs
    return wide


def _preorder(children: np.ndarray, inner: np.ndarray, level_starts: np.ndarray) -> np.ndarray:
    """Depth-first (preorder) ids of a tree given breadth-first: children (W, WIDE) ids where
    inner, each level the rows level_starts[k] .. level_starts[k + 1]."""
    levels = [np.arange(a, b) for a, b in zip(level_starts[:-1], level_starts[1:], strict=True)]
    sizes = np.ones(len(children), np.int64)
    for rows in reversed(levels):  # subtree sizes, deepest level first
        sizes[rows] += np.where(inner[rows], sizes[children[rows]], 0).sum(axis=1)
    preorder = np.zeros(len(children), np.int64)
    for rows in levels:  # a child follows its parent and its earlier siblings' subtrees
        sub = np.where(inner[rows], sizes[children[rows]], 0)
        first = preorder[rows, None] + 1 + np.cumsum(sub, axis=1) - sub
        preorder[children[rows][inner[rows]]] = first[inner[rows]]
    return preorder


def node_depths(bvh: Bvh) -> np.ndarray:
    """Depth of every node (root = 0), one numpy step per level."""
    depths = np.full(len(bvh.nodes), -1, np.int64)
    level = np.zeros(1, np.int64)
    depth = 0
    while len(level):
        depths[level] = depth
        inner = level[bvh.link_b[level] == 0]
        left = bvh.link_a[inner].astype(np.int64)
        level = np.concatenate([left, left + 1])
        depth += 1
    return depths


def bvh_stats(bvh: Bvh) -> BvhStats:
    leaf = bvh.link_b > 0
    area = _half_area(bvh.bounds_min, bvh.bounds_max)
    root_area = area[0] if area[0] > 0 else 1.0
    leaf_sizes = bvh.link_b[leaf]
    cost = (area[~leaf].sum() + (area[leaf] * leaf_sizes).sum()) / root_area
    return BvhStats(node_count=len(bvh.nodes), leaf_count=int(leaf.sum()),
                    depth=int(node_depths(bvh)[leaf].max()),
                    leaf_size_mean=float(leaf_sizes.mean()), leaf_size_max=int(leaf_sizes.max()),
                    sah_cost=float(cost))


def _cross(a: tuple, b: tuple) -> tuple:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: tuple, b: tuple) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _closest_in_chunk(v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, origins: np.ndarray,
                      dirs: np.ndarray, t_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Möller–Trumbore of rays (R, 3) against triangles (F, 3), two-sided, with the same
    operations and tests as bvh_hit_triangle in bvh.glsl; (R, F) arrays per component."""
    d = tuple(dirs[:, k, None] for k in range(3))
    e1, e2 = tuple(e1[:, k] for k in range(3)), tuple(e2[:, k] for k in range(3))
    p = _cross(d, e2)
    det = _dot(e1, p)
    valid = np.abs(det) > DET_EPSILON
    inv_det = np.float32(1.0) / np.where(valid, det, np.float32(1.0))
    s = tuple(origins[:, k, None] - v0[:, k] for k in range(3))
    q = _cross(s, e1)
    u = _dot(s, p) * inv_det
    v = _dot(d, q) * inv_det
    t = _dot(e2, q) * inv_det
    valid &= (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < t_max[:, None])
    t = np.where(valid, t, np.float32(np.inf))
    index = t.argmin(axis=1)
    t_best = t[np.arange(len(index)), index]
    return t_best, np.where(np.isfinite(t_best), index, -1)


def intersect_brute(triangles: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                    t_max: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit with 0 < t < t_max of each ray against every triangle, in float32.

    Returns t (inf on a miss) and the original triangle index (-1 on a miss); of equal t the
    lowest index wins. Works on chunks of rays so that memory stays near _BRUTE_CHUNK pairs.
    """
    tris = np.asarray(triangles, np.float32)
    origins = np.asarray(origins, np.float32).reshape(-1, 3)
    dirs = np.asarray(directions, np.float32).reshape(-1, 3)
    t_max = np.broadcast_to(np.asarray(t_max, np.float32), (len(origins),))
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    t_out = np.full(len(origins), np.inf, np.float32)
    index_out = np.full(len(origins), -1, np.int64)
    step = max(1, _BRUTE_CHUNK // max(len(tris), 1))
    with np.errstate(over="ignore", invalid="ignore"):
        for begin in range(0, len(origins), step):
            rays = slice(begin, begin + step)
            t_out[rays], index_out[rays] = _closest_in_chunk(v0, e1, e2, origins[rays],
                                                             dirs[rays], t_max[rays])
    return t_out, index_out
