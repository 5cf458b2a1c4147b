"""G-buffer: motion vectors reproject to where a point was, depth is view depth, normals are
unit and face the camera."""

from __future__ import annotations

import dataclasses

import numpy as np

from app import packing
from app.paths import SCENE_DIR
from app.renderer import Renderer
from app.scene import load_scene

SIZE = (48, 32)


def _pixel_of(view_projection: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Pixel coordinates (x right, y down from the top row) of world points."""
    clip = np.concatenate([points, np.ones((*points.shape[:-1], 1))], -1) @ view_projection.T
    ndc = clip[..., :2] / clip[..., 3:4]
    w, h = SIZE
    return np.stack([(ndc[..., 0] + 1) * 0.5 * w, (1 - ndc[..., 1]) * 0.5 * h], -1)


def test_motion_vectors_match_a_known_camera_motion(ctx) -> None:
    scene = load_scene(SCENE_DIR / "animated.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=SIZE[0],
                                                        height=SIZE[1]))
    try:
        t0, t1 = 0.5, 0.6
        renderer.render(t0)
        renderer.render(t1)
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        previous = renderer.camera_at(t0).view_projection
    finally:
        renderer.release()
    covered = layers["mesh_id"][..., 0] >= 0
    ys, xs = np.mgrid[0:SIZE[1], 0:SIZE[0]]
    centres = np.stack([xs + 0.5, ys + 0.5], -1)
    expected = _pixel_of(previous, layers["position"].astype(np.float64)) - centres
    motion = layers["motion"]  # in the rows' order, y down, as _pixel_of
    assert np.abs(expected[covered][:, 1]).max() > 1.0, "the camera must move by pixels in y"
    np.testing.assert_allclose(motion[covered], expected[covered], atol=0.05)


def test_depth_and_normals(ctx) -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=SIZE[0],
                                                        height=SIZE[1]))
    try:
        renderer.render(0.0)
        layers = {k: v for k, (v, _) in renderer.layers().items()}
        camera = renderer.camera_at(0.0)
    finally:
        renderer.release()
    covered = layers["mesh_id"][..., 0] >= 0
    assert covered.mean() > 0.5  # a wide frame sees past the box's open front
    view_depth = -(np.concatenate([layers["position"], np.ones((*SIZE[::-1], 1))], -1)
                   @ camera.view.T)[..., 2]
    np.testing.assert_allclose(layers["depth"][..., 0][covered], view_depth[covered], rtol=1e-4)
    for name in ("normal", "normal_geometric"):
        lengths = np.linalg.norm(layers[name][covered], axis=-1)
        np.testing.assert_allclose(lengths, 1.0, atol=2e-3)
    to_camera = camera.position - layers["position"]
    facing = np.sum(layers["normal_geometric"] * to_camera, axis=-1)
    assert (facing[covered] > 0).all()
    assert (layers["motion"] == 0).all()  # nothing moves in the Cornell box: no motion work


def test_emission_target_holds_the_nearest_r11g11b10_value(ctx) -> None:
    """The emission target (r11f_g11f_b10f) holds, where an emitter is seen, the value of its
    material's emission nearest in that format (the shader rounds; a truncating driver
    would store the value below)."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=16, height=16))
    try:
        renderer.render(0.0)
        emission = renderer.read("emission")
        mesh_id = renderer.read("position")[..., 3].astype(int) - 1
        emitted = {m.mesh_id: m.emission_at(0.0) for m in renderer.gpu_scene.meshes}
    finally:
        renderer.release()
    lit = emission.max(-1) > 0
    assert lit.sum() >= 2
    for pixel in zip(*np.nonzero(lit), strict=True):
        expected = packing.nearest_float(emitted[mesh_id[pixel]], (6, 6, 5), (-20, -20, -19))
        step = np.ldexp(1.0, np.maximum(np.frexp(expected)[1] - np.array([7, 7, 6]), -20))
        np.testing.assert_array_equal(emission[pixel], np.floor(expected / step) * step)


def test_edges_pack_the_depth_normal_and_mesh_and_the_derivative_is_rounded(ctx) -> None:
    """The G-buffer's edges (include/edges.glsl) hold the depth layer's depth, the stored
    geometric normal within the 12-bit encoding's 0.06 degrees and the mesh class (0 where
    no surface); the depth derivative target holds half floats, between the depth's forward
    and backward one-pixel differences inside a surface (dFdx/dFdy of the view depth, which
    is not affine on the screen)."""
    scene = load_scene(SCENE_DIR / "cornell.toml")
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=SIZE[0],
                                                        height=SIZE[1]))
    try:
        renderer.render(0.0)
        edges, derivative = renderer.read("edges"), renderer.read("depth_derivative")[..., 0]
        normal, position = renderer.read("normal_geometric"), renderer.read("position")
    finally:
        renderer.release()
    depth, edge_normal, classes = packing.unpack_edges(edges)
    np.testing.assert_array_equal(classes, packing.edge_mesh(position[..., 3]))
    covered = position[..., 3] > 0
    cosine = np.clip(np.sum(edge_normal * normal, axis=-1)[covered], -1.0, 1.0)
    assert np.degrees(np.arccos(cosine)).max() < 0.07
    np.testing.assert_array_equal(derivative, derivative.astype(np.float16))
    # inside a surface (the 3x3 around on one mesh): the larger one-pixel difference
    mesh = position[..., 3]
    inside = covered[1:-1, 1:-1].copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inside &= mesh[1 + dy:mesh.shape[0] - 1 + dy, 1 + dx:mesh.shape[1] - 1 + dx] \
                == mesh[1:-1, 1:-1]
    # (dFdx/dFdy are differences within the 2x2 quad: the forward or the backward one, of
    # the quad's first row or column where they are coarse, 2% off on the slanted walls)
    c = depth[1:-1, 1:-1]
    dx = np.abs(np.stack([depth[1:-1, 2:] - c, c - depth[1:-1, :-2]]))
    dy = np.abs(np.stack([depth[2:, 1:-1] - c, c - depth[:-2, 1:-1]]))
    low = np.maximum(dx.min(0), dy.min(0))[inside]
    high = np.maximum(dx.max(0), dy.max(0))[inside]
    assert inside.sum() > 200 and (low > 1e-3).mean() > 0.5  # slanted walls are seen
    stored = derivative[1:-1, 1:-1][inside]
    assert np.all(stored >= low * 0.95 - 1e-4) and np.all(stored <= high * 1.05 + 1e-4)
