"""Running the T test kernels (shaders/tests/*.comp) on arrays of inputs."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from app.gl.shaders import ProgramCache

PROJECTION_ORDER = ("document", "quarter", "hemisphere", "document_scale_free", "sh_linear",
                    "hemisphere_ring", "sh_nonlinear")


@dataclass
class HardCaseResult:
    projections: dict[str, np.ndarray]  # name -> (n, 3)
    blend_v_I: np.ndarray  # storable_T(mix_T(a, b, s)) as stored: (n, 4)
    blend_CoCg: np.ndarray
    encoded_v_I: np.ndarray  # storable_T(irradiance_to_T(rgb, N)) as stored
    encoded_CoCg: np.ndarray


def run_t_kernel(ctx: moderngl.Context, programs: ProgramCache, shader: str,
                 inputs: np.ndarray, *, rows: int, outputs: int, fp32: bool,
                 stages: tuple[dict, ...] = ({},)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs `shader` once per stage (extra defines) over n items: `inputs` (n, k, 4) at
    storage buffer 0, `outputs` vec4 per item at buffer 1, T images of `rows` rows in the
    storage precision (v_I at image 0, CoCg at 1). Returns the stored v_I (rows, n, 4) and
    CoCg (rows, n, 2) as float64 and the outputs' xyz (n, outputs, 3)."""
    n = len(inputs)
    dtype = "f4" if fp32 else "f2"
    v_I = ctx.texture((n, rows), 4, dtype=dtype)
    CoCg = ctx.texture((n, rows), 2, dtype=dtype)
    buffer = ctx.buffer(inputs.astype(np.float32).tobytes())
    out = ctx.buffer(reserve=n * outputs * 16)
    buffer.bind_to_storage_buffer(0)
    out.bind_to_storage_buffer(1)
    v_I.bind_to_image(0, read=True, write=True)
    CoCg.bind_to_image(1, read=True, write=True)
    for defines in stages:
        program = programs.compute(shader, {**defines, "T_PRECISION_FP32": int(fp32)})
        program["count"] = n
        program.run((n + 63) // 64)
        ctx.memory_barrier()
    np_dtype = np.float32 if fp32 else np.float16
    stored_v = np.frombuffer(v_I.read(), np_dtype).reshape(rows, n, 4).astype(np.float64)
    stored_c = np.frombuffer(CoCg.read(), np_dtype).reshape(rows, n, 2).astype(np.float64)
    projected = np.frombuffer(out.read(), np.float32).reshape(n, outputs, 4)[:, :, :3]
    for obj in (v_I, CoCg, buffer, out):
        obj.release()
    return stored_v, stored_c, projected


def run_hard_cases(ctx: moderngl.Context, programs: ProgramCache, *, a_v_I, a_CoCg,
                   b_v_I=None, b_CoCg=None, s=None, N=None, Ng=None, rgb=None,
                   fp32: bool = False) -> HardCaseResult:
    n = len(a_v_I)
    zeros = np.zeros((n, 4))
    items = np.zeros((n, 7, 4), np.float32)
    items[:, 0] = a_v_I
    items[:, 1, :2] = a_CoCg
    items[:, 1, 2] = 0.0 if s is None else s
    items[:, 2] = zeros if b_v_I is None else b_v_I
    items[:, 3, :2] = 0.0 if b_CoCg is None else b_CoCg
    items[:, 4, :3] = [0.0, 0.0, 1.0] if N is None else N
    items[:, 5, :3] = [0.0, 0.0, 1.0] if Ng is None else Ng
    items[:, 6, :3] = 0.0 if rgb is None else rgb
    stored_v, stored_c, projected = run_t_kernel(
        ctx, programs, "tests/t_hard_cases.comp", items, rows=2,
        outputs=len(PROJECTION_ORDER), fp32=fp32)
    return HardCaseResult({name: projected[:, k].astype(np.float64)
                           for k, name in enumerate(PROJECTION_ORDER)},
                          stored_v[0], stored_c[0], stored_v[1], stored_c[1])


def run_items(ctx: moderngl.Context, programs: ProgramCache, shader: str, items: np.ndarray,
              outputs: int) -> np.ndarray:
    """Runs `shader` (no defines) over n items: `items` (n, k, 4) float32 at storage buffer 0,
    `outputs` vec4 per item at buffer 1, returned as (n, outputs, 4) float32."""
    n = len(items)
    program = programs.compute(shader, {})
    source, result = ctx.buffer(items.tobytes()), ctx.buffer(reserve=n * outputs * 16)
    try:
        source.bind_to_storage_buffer(0)
        result.bind_to_storage_buffer(1)
        program["count"] = n
        program.run((n + 63) // 64)
        ctx.memory_barrier()
        return np.frombuffer(result.read(), np.float32).reshape(n, outputs, 4).copy()
    finally:
        for obj in (source, result):
            obj.release()


@dataclass
class Packing:
    encoded: np.ndarray  # octahedral_encode: (n, 2)
    texels: np.ndarray  # pack_edge: (n, 4) float32 (the depth's two halves, the word's two)
    normals: np.ndarray  # unpack_edge's normal: (n, 3)
    mesh: np.ndarray  # unpack_edge's mesh class: (n,)
    normal_texels: np.ndarray  # normal_texel, the G-buffer's: (n, 2)
    half: np.ndarray  # nearest_float for fp16: (n, 3)
    r11g11b10: np.ndarray  # nearest_float for r11f_g11f_b10f: (n, 3)


def run_packing(ctx: moderngl.Context, programs: ProgramCache, normals: np.ndarray,
                mesh: np.ndarray, values: np.ndarray, depth: np.ndarray) -> Packing:
    """shaders/tests/packing.comp on n normals (n, 3), position.w values (n,), values
    to round (n, 3) and depths (n,)."""
    n = len(normals)
    items = np.zeros((n, 2, 4), np.float32)
    items[:, 0, :3], items[:, 0, 3], items[:, 1, :3], items[:, 1, 3] = normals, mesh, values, depth
    out = run_items(ctx, programs, "tests/packing.comp", items, 6)
    return Packing(out[:, 0, :2].copy(), out[:, 5].copy(), out[:, 1, :3].copy(),
                   out[:, 1, 3].astype(np.int64), out[:, 2, :2].copy(), out[:, 3, :3].copy(),
                   out[:, 4, :3].copy())


def run_ray_offset(ctx: moderngl.Context, programs: ProgramCache, points: np.ndarray,
                   normals: np.ndarray, floor_offset: np.ndarray) -> np.ndarray:
    """shaders/tests/ray_offset.comp: offset_ray_origin of n points (n, 3), normals (n, 3)
    and floors (n,), float32 (n, 3)."""
    n = len(points)
    items = np.zeros((n, 2, 4), np.float32)
    items[:, 0, :3], items[:, 0, 3], items[:, 1, :3] = points, floor_offset, normals
    return run_items(ctx, programs, "tests/ray_offset.comp", items, 1)[:, 0, :3]
