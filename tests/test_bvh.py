"""BVH: the built tree's invariants, and GLSL traversal (bvh.glsl) equals numpy brute force."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from app import bvh as bvh_module
from app.bvh import MAX_DEPTH, Bvh, build_bvh, bvh_stats, intersect_brute, node_depths
from app.gl.shaders import ProgramCache, compose
from app.gpu_scene import bvh_textures
from app.passes.base import bind_samplers
from app.paths import ASSET_DIR, SHADER_DIR

BUNNY_PATHS = [ASSET_DIR / "meshes/bunny/bunny_16k.ply",
               Path("/work/shared/assets/stanford_bunny/bunny_16k.ply")]
# Closest t, GLSL against numpy (both float32, but the GPU may fuse multiply-adds): relative,
# plus an absolute part of float32 rounding at the scene's size for hits right at the origin.
T_RTOL = 1e-5
T_ATOL_PER_SIZE = 1e-6
RESULT_DTYPE = np.dtype([("t", "f4"), ("triangle", "i4"), ("material", "i4"),
                         ("any_hit", "u4"), ("normal", "f4", 4), ("barycentric", "f4", 2),
                         ("unused", "f4", 2)])


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def _soup(rng: np.random.Generator, n: int, size: float = 0.05) -> np.ndarray:
    centers = rng.uniform(0, 1, (n, 1, 3))
    return (centers + rng.normal(scale=size, size=(n, 3, 3))).astype(np.float32)


def _with_degenerates(tris: np.ndarray) -> np.ndarray:
    """Every third triangle made zero-area: a point, or three collinear vertices."""
    tris = tris.copy()
    tris[0::6, 1] = tris[0::6, 2] = tris[0::6, 0]
    tris[3::6, 2] = 2 * tris[3::6, 1] - tris[3::6, 0]
    return tris


def _bunny() -> np.ndarray:
    trimesh = pytest.importorskip("trimesh")
    path = next((p for p in BUNNY_PATHS if p.is_file()), None)
    if path is None:
        pytest.skip("bunny_16k.ply not found")
    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, np.float32)[np.asarray(mesh.faces)]


def _mixed_rays(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A quarter each: inside the scene box, outside aimed at it, outside in any direction
    (mostly misses), and axis-aligned (zero direction components) inside; some rays short."""
    q = n // 4
    size = hi - lo
    inside = rng.uniform(lo, hi, (n, 3))
    outside = lo + size * (0.5 + _unit(rng, n) * 1.5)
    origins = np.concatenate([inside[:q], outside[q:3 * q], inside[3 * q:]])
    aimed = rng.uniform(lo, hi, (q, 3)) - outside[q:2 * q]
    axes = np.eye(3)[rng.integers(0, 3, n - 3 * q)] * rng.choice([-1, 1], (n - 3 * q, 1))
    dirs = np.concatenate([_unit(rng, q), aimed, _unit(rng, q), axes]).astype(np.float32)
    t_max = np.where(rng.uniform(size=n) < 0.2, rng.uniform(0, 1, n) * size.max(), np.inf)
    return origins.astype(np.float32), dirs, t_max.astype(np.float32)


def _trace_gpu(ctx, programs: ProgramCache, bvh: Bvh, materials: np.ndarray,
               origins: np.ndarray, dirs: np.ndarray, t_max: np.ndarray,
               defines: dict[str, int] | None = None) -> np.ndarray:
    n = len(origins)
    rays = np.zeros((n, 2, 4), np.float32)
    rays[:, 0, :3], rays[:, 0, 3], rays[:, 1, :3] = origins, t_max, dirs
    buffers = [ctx.buffer(rays.tobytes()), ctx.buffer(reserve=n * RESULT_DTYPE.itemsize),
               ctx.buffer(bvh.order.tobytes())]
    for binding, buffer in enumerate(buffers):
        buffer.bind_to_storage_buffer(binding)
    textures = bvh_textures(ctx, bvh, materials)
    shader = programs.compute("tests/bvh_trace.comp", defines)
    bind_samplers(shader, {name: t for name, t in textures.items() if name in shader})
    shader["count"] = n
    shader.run((n + 63) // 64)
    ctx.memory_barrier()
    results = np.frombuffer(buffers[1].read(), RESULT_DTYPE).copy()
    for obj in (*buffers, *textures.values()):
        obj.release()
    return results


def _assert_matches_brute(tris: np.ndarray, materials: np.ndarray, origins: np.ndarray,
                          dirs: np.ndarray, t_max: np.ndarray, gpu: np.ndarray) -> None:
    t_ref, index_ref = intersect_brute(tris, origins, dirs, t_max)
    atol = T_ATOL_PER_SIZE * np.ptp(tris.reshape(-1, 3), axis=0).max()
    hit = index_ref >= 0
    np.testing.assert_array_equal(gpu["triangle"] >= 0, hit, err_msg="hit or miss")
    np.testing.assert_allclose(gpu["t"][hit], t_ref[hit], rtol=T_RTOL, atol=atol)
    assert np.all(np.isinf(gpu["t"][~hit]))
    # A different triangle is only allowed where it is hit at the same t (shared edges).
    for ray in np.flatnonzero(hit & (gpu["triangle"] != index_ref)):
        t_other, _ = intersect_brute(tris[gpu["triangle"][ray]][None], origins[ray],
                                     dirs[ray], t_max[ray])
        np.testing.assert_allclose(t_other[0], t_ref[ray], rtol=T_RTOL, atol=atol,
                                   err_msg=f"ray {ray}")
    with np.errstate(invalid="ignore"):  # inf - inf for misses of unbounded rays
        near_t_max = np.abs(t_ref - t_max) <= T_RTOL * t_max + atol
    np.testing.assert_array_equal(gpu["any_hit"][~near_t_max] == 1, hit[~near_t_max],
                                  err_msg="any-hit")
    hit_tris = tris[gpu["triangle"][hit]].astype(np.float64)  # tiny triangles' n.n underflows
    normals = np.cross(hit_tris[:, 1] - hit_tris[:, 0], hit_tris[:, 2] - hit_tris[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_allclose(gpu["normal"][hit, :3], normals, atol=1e-4)
    np.testing.assert_array_equal(gpu["material"][hit], materials[gpu["triangle"][hit]])
    bary = gpu["barycentric"][hit]
    assert np.all(bary >= 0) and np.all(bary.sum(axis=1) <= 1 + 1e-6)


def _assert_valid_tree(bvh: Bvh, leaf_size: int) -> None:
    n_tris, n_nodes = len(bvh.order), len(bvh.nodes)
    np.testing.assert_array_equal(np.sort(bvh.order), np.arange(n_tris), err_msg="permutation")
    leaf = bvh.link_b > 0
    inner = np.flatnonzero(~leaf)
    left = bvh.link_a[inner].astype(np.int64)
    # Every node but the root is the child of exactly one interior node.
    np.testing.assert_array_equal(np.sort(np.concatenate([left, left + 1])),
                                  np.arange(1, n_nodes), err_msg="child links")
    # Leaves' slot ranges tile 0 .. F-1: every triangle in exactly one leaf.
    first, count = bvh.link_a[leaf], bvh.link_b[leaf]
    by_first = np.argsort(first)
    ends = np.cumsum(count[by_first])
    np.testing.assert_array_equal(first[by_first], np.r_[0, ends[:-1]], err_msg="leaf ranges")
    assert ends[-1] == n_tris and count.max() <= leaf_size
    lo, hi = bvh.bounds_min, bvh.bounds_max
    for child in (left, left + 1):
        assert np.all(lo[inner] <= lo[child]) and np.all(hi[inner] >= hi[child]), "child box"
    slots_leaf = np.repeat(np.flatnonzero(leaf), count)
    slots = np.concatenate([np.arange(f, f + c) for f, c in zip(first, count, strict=True)])
    verts = bvh.triangles[bvh.order[slots]]
    assert np.all(lo[slots_leaf, None] <= verts) and np.all(hi[slots_leaf, None] >= verts)
    depths = node_depths(bvh)
    assert depths.min() == 0 and depths.max() <= MAX_DEPTH
    _assert_valid_wide(bvh)


def _decode_wide(wide: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Children's boxes (W, 4, 3) lo and hi as float32 decodes them, and links (W, 4)."""
    origin = wide[:, 0:3].view(np.float32)
    exponent = (wide[:, 3:4] >> np.uint32([0, 8, 16])) & 0xFF
    step = (exponent << 23).astype(np.uint32).view(np.float32)
    q = (wide[:, 4:10, None] >> np.uint32([0, 8, 16, 24])) & 0xFF  # (W, 6, 4)
    bounds = origin[:, None].repeat(2, axis=1).reshape(-1, 6)[..., None] \
        + q.astype(np.float32) * np.tile(step, 2)[..., None]
    bounds = bounds.transpose(0, 2, 1)  # (W, 4, 6)
    return bounds[..., 0:3], bounds[..., 3:6], wide[:, 10:14].view(np.int32)


def _assert_valid_wide(bvh: Bvh) -> None:
    """The 4-wide tree: every wide node but the root is one node's child, every leaf of the
    binary tree is exactly one child, and a leaf child's decoded box contains its triangles
    (an interior child's box may not hold its own children's decoded boxes: those round up
    on a finer grid, which can end past it; only triangles need to be inside)."""
    lo, hi, links = _decode_wide(bvh.wide)
    n_wide = len(bvh.wide)
    inner = links >= 0
    np.testing.assert_array_equal(np.sort(links[inner]), np.arange(1, n_wide),
                                  err_msg="wide child links")
    leaf = links < bvh_module.WIDE_EMPTY
    code = ~links[leaf]
    first, count = code >> bvh_module.WIDE_COUNT_BITS, code & 15
    binary_leaf = bvh.link_b > 0
    np.testing.assert_array_equal(np.sort(first), np.sort(bvh.link_a[binary_leaf]))
    assert np.all(count >= 1) and count.sum() == len(bvh.order)
    leaf_w, leaf_c = np.nonzero(leaf)
    slots = np.repeat(first, count) + np.concatenate([np.arange(c) for c in count])
    verts = bvh.triangles[bvh.order[slots]]
    owner = np.repeat(np.arange(len(first)), count)
    assert np.all(lo[leaf_w, leaf_c][owner, None] <= verts)
    assert np.all(hi[leaf_w, leaf_c][owner, None] >= verts)
    parent_w, parent_c = np.nonzero(inner)
    target = links[inner]
    # Depth-first (preorder) ids: a node's first interior child comes right after it, each
    # later one after the subtree of the one before; depth <= MAX_DEPTH.
    assert np.all(target > parent_w)
    has_inner = inner.any(axis=1)
    first_child = np.where(inner, links, n_wide).min(axis=1)
    np.testing.assert_array_equal(first_child[has_inner], np.flatnonzero(has_inner) + 1)
    depth = np.zeros(n_wide, np.int64)
    for w, t in zip(parent_w, target, strict=True):  # ascending parents: depths known
        depth[t] = depth[w] + 1
    assert depth.max() <= MAX_DEPTH


def test_stack_size_is_max_depth() -> None:
    """The builder's limits are the ones every program is compiled with."""
    glsl = (SHADER_DIR / "include/bvh.glsl").read_text()
    assert "#define BVH_STACK_SIZE (3 * BVH_MAX_DEPTH)" in glsl
    assert f"#define BVH_EMPTY ({bvh_module.WIDE_EMPTY})" in glsl
    assert f"#define BVH_COUNT_BITS {bvh_module.WIDE_COUNT_BITS}" in glsl
    text = compose("tests/bvh_trace.comp").text
    assert int(re.search(r"#define BVH_MAX_DEPTH (\d+)", text).group(1)) == MAX_DEPTH
    det = float(re.search(r"#define BVH_DET_EPSILON (\S+)", text).group(1))
    assert det == bvh_module.DET_EPSILON


@pytest.mark.parametrize("leaf_size", [1, 4, 8])
def test_tree_invariants(leaf_size: int) -> None:
    rng = np.random.default_rng(10)
    tris = _with_degenerates(_soup(rng, 2000))
    _assert_valid_tree(build_bvh(tris, leaf_size), leaf_size)


def _shrinking_chain() -> np.ndarray:
    """Triangles 2**(-i/5) in size stacked at one corner: SAH peels off a few big ones per
    split, which makes a tree deeper than MAX_DEPTH."""
    scale = 2.0 ** (-np.arange(600) / 5)
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    return (base[None] * scale[:, None, None] + scale[:, None, None]).astype(np.float32)


def test_depth_stays_bounded_where_sah_would_make_a_chain(monkeypatch) -> None:
    tris = _shrinking_chain()
    bvh = build_bvh(tris, leaf_size=1)
    _assert_valid_tree(bvh, 1)
    monkeypatch.setattr(bvh_module, "MAX_DEPTH", 10_000)
    assert bvh_stats(build_bvh(tris, leaf_size=1)).depth > MAX_DEPTH, "no longer a deep input"


def test_deepest_tree_traces(ctx, programs) -> None:
    """Rays into the chain's nest at every scale reach leaves at depth MAX_DEPTH, where the
    traversal stack can be full."""
    rng = np.random.default_rng(16)
    tris = _shrinking_chain()
    bvh = build_bvh(tris, leaf_size=1)
    assert bvh_stats(bvh).depth == MAX_DEPTH
    size = 2.0 ** -rng.uniform(0, 110, 1024)[:, None]
    targets = size * rng.uniform([1, 1, 1], [1.6, 1.6, 1], (1024, 3))
    dirs = _unit(rng, 1024)
    origins = (targets - dirs * 3 * size).astype(np.float32)
    materials = np.zeros(len(tris), np.int32)
    t_max = np.full(1024, np.inf, np.float32)
    gpu = _trace_gpu(ctx, programs, bvh, materials, origins, dirs, t_max)
    _assert_matches_brute(tris, materials, origins, dirs, t_max, gpu)
    assert np.mean(gpu["triangle"] >= 0) > 0.2


def test_equal_centroids_fall_back_to_median() -> None:
    rng = np.random.default_rng(11)
    tris = np.repeat(_soup(rng, 1), 100, axis=0)
    bvh = build_bvh(tris)
    _assert_valid_tree(bvh, 4)
    assert bvh_stats(bvh).depth == 5  # 100 -> 50 -> 25 -> 13 -> 7 -> 4


def test_brute_force_reference() -> None:
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32)
    origins = np.array([[0.25, 0.25, 1], [0.25, 0.25, -1], [2, 2, 1], [0.25, 0.25, 1]])
    dirs = np.array([[0, 0, -1], [0, 0, 2], [0, 0, -1], [1, 0, 0]])
    t, index = intersect_brute(tri, origins, dirs, np.array([np.inf, np.inf, np.inf, 5]))
    np.testing.assert_allclose(t, [1, 0.5, np.inf, np.inf])
    np.testing.assert_array_equal(index, [0, 0, -1, -1])
    t, _ = intersect_brute(tri, origins[:1], dirs[:1], 0.5)  # beyond t_max
    assert np.isinf(t[0])


def test_random_soup_matches_brute_force(ctx, programs) -> None:
    rng = np.random.default_rng(12)
    tris = _soup(rng, 3000)
    materials = rng.integers(0, 50, len(tris)).astype(np.int32)
    origins, dirs, t_max = _mixed_rays(rng, tris.min(axis=(0, 1)), tris.max(axis=(0, 1)), 4096)
    gpu = _trace_gpu(ctx, programs, build_bvh(tris), materials, origins, dirs, t_max)
    _assert_matches_brute(tris, materials, origins, dirs, t_max, gpu)
    assert 0.2 < np.mean(gpu["triangle"] >= 0) < 0.9, "rays should both hit and miss"


def test_far_from_origin_matches_brute_force(ctx, programs) -> None:
    """Triangles at coordinates around 3000: a child box's decoded bounds round at
    that magnitude, and must still contain the box (else rays grazing it lose hits)."""
    rng = np.random.default_rng(17)
    tris = (_soup(rng, 2000) + np.float32(3000.0)).astype(np.float32)
    materials = np.zeros(len(tris), np.int32)
    origins, dirs, t_max = _mixed_rays(rng, tris.min(axis=(0, 1)), tris.max(axis=(0, 1)), 4096)
    gpu = _trace_gpu(ctx, programs, build_bvh(tris), materials, origins, dirs, t_max)
    _assert_matches_brute(tris, materials, origins, dirs, t_max, gpu)
    assert np.mean(gpu["triangle"] >= 0) > 0.1


def test_bunny_matches_brute_force(ctx, programs) -> None:
    rng = np.random.default_rng(13)
    tris = _bunny()
    materials = np.arange(len(tris), dtype=np.int32)
    origins, dirs, t_max = _mixed_rays(rng, tris.min(axis=(0, 1)), tris.max(axis=(0, 1)), 1024)
    gpu = _trace_gpu(ctx, programs, build_bvh(tris), materials, origins, dirs, t_max)
    _assert_matches_brute(tris, materials, origins, dirs, t_max, gpu)
    assert np.mean(gpu["triangle"] >= 0) > 0.3


def test_degenerate_triangles(ctx, programs) -> None:
    rng = np.random.default_rng(14)
    tris = _with_degenerates(_soup(rng, 600))
    materials = np.zeros(len(tris), np.int32)
    origins, dirs, t_max = _mixed_rays(rng, tris.min(axis=(0, 1)), tris.max(axis=(0, 1)), 1024)
    # Rays straight at the zero-area triangles: 100 points, then 100 segment midpoints.
    targets = tris[np.r_[0:600:6, 3:600:6]].mean(axis=1)
    origins[:200] = targets + _unit(rng, 200)
    dirs[:200] = targets - origins[:200]
    t_max[:200] = np.inf
    gpu = _trace_gpu(ctx, programs, build_bvh(tris), materials, origins, dirs, t_max)
    # A segment's det is rounding noise, so whether a ray exactly at it hits is arbitrary
    # (for numpy as for the GPU); such hits must still be well formed.
    at_segment = np.arange(100, 200)
    others = np.r_[0:100, 200:len(origins)]
    _assert_matches_brute(tris, materials, origins[others], dirs[others], t_max[others],
                          gpu[others])
    assert not np.isin(gpu["triangle"][others] % 6, [0, 3]).any(), "a zero-area triangle hit"
    segment_hits = gpu[at_segment][gpu["triangle"][at_segment] >= 0]
    assert np.all((segment_hits["t"] > 0) & np.isfinite(segment_hits["t"]))
    np.testing.assert_allclose(np.linalg.norm(segment_hits["normal"], axis=1), 1, rtol=1e-5)


def test_slot_normals_and_materials(ctx, programs) -> None:
    """triangle_normal is the unit geometric normal of every slot, +y where cross(e1, e2) is
    zero, and never NaN."""
    rng = np.random.default_rng(15)
    tris = _with_degenerates(_soup(rng, 300))
    materials = rng.integers(0, 1000, len(tris)).astype(np.int32)
    bvh = build_bvh(tris)
    n = len(tris)
    gpu = _trace_gpu(ctx, programs, bvh, materials, np.zeros((n, 3)), np.zeros((n, 3)),
                     np.zeros(n), {"QUERY_SLOTS": 1})
    np.testing.assert_array_equal(gpu["material"], materials[bvh.order])
    normals = gpu["normal"][:, :3]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, rtol=1e-5)
    kind = bvh.order % 6
    np.testing.assert_array_equal(normals[kind == 0], np.tile([0, 1, 0], (50, 1)))
    # Collinear vertices after float rounding: some unit vector is all that is asked for.
    proper = ~np.isin(kind, [0, 3])
    slot_tris = tris[bvh.order[proper]]
    expected = np.cross(slot_tris[:, 1] - slot_tris[:, 0], slot_tris[:, 2] - slot_tris[:, 0])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(normals[proper], expected, atol=1e-4)


@pytest.mark.parametrize(("n_tris", "leaf_size", "n_nodes"), [(1, 4, 1), (2, 4, 1), (2, 1, 3)])
def test_tiny_scenes(ctx, programs, n_tris: int, leaf_size: int, n_nodes: int) -> None:
    """A root that is a leaf, and a root with two one-triangle leaves."""
    rng = np.random.default_rng(15 + n_tris)
    tris = _soup(rng, n_tris, size=0.3)
    materials = np.arange(n_tris, dtype=np.int32) + 3
    bvh = build_bvh(tris, leaf_size)
    assert len(bvh.nodes) == n_nodes
    _assert_valid_tree(bvh, leaf_size)
    origins, dirs, t_max = _mixed_rays(rng, tris.min(axis=(0, 1)), tris.max(axis=(0, 1)), 512)
    gpu = _trace_gpu(ctx, programs, bvh, materials, origins, dirs, t_max)
    _assert_matches_brute(tris, materials, origins, dirs, t_max, gpu)
    assert (gpu["triangle"] >= 0).any()
