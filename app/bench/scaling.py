"""Bench scaling: frame time against pixels, the lighting pass against triangles, and
memory per pixel for each encoding and precision."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from tqdm import tqdm

from app.bench.configs import AXES
from app.paths import SCENE_DIR, shipped_scene
from app.renderer import Renderer
from app.scene import Scene, load_scene
from app.shared import TEMPORAL_FILTERS


def _frame_ms(ctx, scene: Scene, size, frames: int = 3, **changes) -> dict[str, float]:
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=size[0],
                                                        height=size[1], **changes))
    try:
        renderer.run(frames + 1)
        passes = renderer.timers.median_ms()
        return {"frame": sum(passes.values()), **passes}
    finally:
        renderer.release()


# (name, mesh file, scale, times split in four). The bunnies are one shape at 16k to 278k
# triangles, so their rows isolate the triangle count from screen coverage.
MESHES = (("teapot", "../meshes/teapot/teapot.obj", 0.35, 0),
          ("bunny_16k", "../meshes/bunny/bunny_16k.ply", 6.0, 0),
          ("sponza", "../meshes/sponza/sponza.obj", 0.1, 0),
          ("bunny_69k", "../meshes/bunny/stanford-bunny.obj", 6.0, 0),
          ("bunny_278k", "../meshes/bunny/stanford-bunny.obj", 6.0, 1))
TRIANGLE_SCENE = """
[render]
bounces = 1
[camera]
position = [0.0, 1.5, 3.0]
target = [0.0, 0.5, 0.0]
fov = 50.0
[materials.grey]
albedo = [0.6, 0.6, 0.6]
[[meshes]]
primitive = "plane"
size = [8.0, 8.0]
material = "grey"
[[meshes]]
file = "{file}"
scale = {scale}
material = "grey"
[sun]
direction = [0.3, 1.0, 0.2]
irradiance = [3.0, 3.0, 3.0]
[sky]
type = "constant"
radiance = [0.2, 0.25, 0.3]
"""


def subdivided(source: Path, splits: int, out: Path) -> Path:
    """The mesh with every triangle split in four `splits` times: same shape, 4^n faces.
    Returns the absolute path: a scene resolves relative mesh paths from its own folder."""
    import trimesh  # only here: it is a large share of tlight's start-up

    mesh = trimesh.load(source, force="mesh", process=False)
    for _ in range(splits):
        mesh = mesh.subdivide()
    tmp = out.with_suffix(".tmp.ply")
    mesh.export(tmp)
    tmp.replace(out)
    return out.resolve()


# The passes whose textures are the denoiser's own (moments, variance, history length,
# the edges' history, gradients), counted with the signal's.
DENOISER_PASSES = ("gradient", "temporal", "variance", "atrous")


def memory_per_pixel(ctx, scene: Scene) -> dict[str, dict[str, float]]:
    """Per encoding/precision, the bytes per pixel of the frame's textures (each texture
    once, aliases sharing it not counted again; a texture of a coarser grid by its share of
    a pixel): the signal's (T_*), the signal's and the denoiser's own, and every texture,
    with the frame as the bench and the viewer's display render it, and every texture when
    the EXR's denoiser stage layers are kept. Then the t/fp16 frame with each temporal
    filter (t/fp16/svgf, t/fp16/asvgf), whichever the scene's default is."""
    rows = {f"{encoding}/{precision}": {"encoding": encoding, "precision": precision}
            for encoding in AXES["encoding"] for precision in AXES["precision"]}
    rows |= {f"t/fp16/{temporal}": {"encoding": "t", "precision": "fp16", "temporal": temporal}
             for temporal in TEMPORAL_FILTERS}
    return {key: frame_memory(ctx, scene, changes) for key, changes in rows.items()}


def frame_memory(ctx, scene: Scene, changes: dict[str, str]) -> dict[str, float]:
    """memory_per_pixel's row for the scene's settings with these changes."""
    sizes = {}
    for stage_layers in (False, True):
        renderer = Renderer(ctx, scene, dataclasses.replace(
            scene.settings, width=8, height=8, **changes), stage_layers=stage_layers)
        pool = renderer.pool
        denoiser = {name for p, spec in zip(renderer.passes, renderer.plan.passes, strict=True)
                    if spec.kind in DENOISER_PASSES for name in {*p.outputs, *p.history}}
        sizes[stage_layers] = tuple(round(pool.bytes_per_pixel(names), 1) for names in (
            [n for n in pool.names if n.startswith("T_")],
            [n for n in pool.names if n.startswith("T_") or n in denoiser],
            None))
        renderer.release()
    signal, denoised, total = sizes[False]
    return {"signal_bytes": signal, "denoiser_bytes": denoised, "all_bytes": total,
            "all_with_stages_bytes": sizes[True][2]}


def scaling(ctx, quick: bool, work: Path) -> dict:
    """Frame time against pixel count (Cornell box) and the lighting pass against triangle
    count (one mesh on a floor under sun and sky, one bounce)."""
    cornell = load_scene(shipped_scene("cornell"))
    sides = (64, 128) if quick else (128, 256, 512, 1024)
    pixels = {side: _frame_ms(ctx, cornell, (side, side), frames=1 if side > 512 else 3)
              for side in tqdm(sides, desc="pixel scaling", leave=False)}
    triangles = {}
    for name, file, scale, splits in tqdm(MESHES[:1] if quick else MESHES,
                                          desc="triangle scaling", leave=False):
        path = work / "cache" / f"triangles_{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        mesh = (SCENE_DIR / file).resolve()
        if splits:
            mesh = subdivided(mesh, splits, path.with_suffix(".ply"))
        path.write_text(TRIANGLE_SCENE.format(file=mesh, scale=scale))
        scene = load_scene(path)
        triangles[name] = {"triangles": scene.triangle_count,
                           "lighting_ms": _frame_ms(ctx, scene, (128, 128), denoise="none")[
                               "lighting"]}
    memory = memory_per_pixel(ctx, cornell)
    return {"pixels": pixels, "triangles": triangles, "memory_per_pixel": memory}

