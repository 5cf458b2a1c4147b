"""Running shaders/tests/t_hard_cases.comp on arrays of inputs."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from app.gl.shaders import ProgramCache

PROJECTION_ORDER = ("document", "quarter", "hemisphere", "document_scale_free", "sh")


@dataclass
class HardCaseResult:
    projections: dict[str, np.ndarray]  # name -> (n, 3)
    blend_v_I: np.ndarray  # storable_T(mix_T(a, b, s)) as stored: (n, 4)
    blend_CoCg: np.ndarray
    encoded_v_I: np.ndarray  # storable_T(irradiance_to_T(rgb, N)) as stored
    encoded_CoCg: np.ndarray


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
    dtype = "f4" if fp32 else "f2"
    v_I = ctx.texture((n, 2), 4, dtype=dtype)
    CoCg = ctx.texture((n, 2), 2, dtype=dtype)
    buffer = ctx.buffer(items.tobytes())
    out = ctx.buffer(reserve=n * 5 * 16)
    buffer.bind_to_storage_buffer(0)
    out.bind_to_storage_buffer(1)
    v_I.bind_to_image(0, read=False, write=True)
    CoCg.bind_to_image(1, read=False, write=True)
    shader = programs.compute("tests/t_hard_cases.comp", {"T_PRECISION_FP32": int(fp32)})
    shader["count"] = n
    shader.run((n + 63) // 64)
    ctx.memory_barrier()
    np_dtype = np.float32 if fp32 else np.float16
    stored_v = np.frombuffer(v_I.read(), np_dtype).reshape(2, n, 4).astype(np.float64)
    stored_c = np.frombuffer(CoCg.read(), np_dtype).reshape(2, n, 2).astype(np.float64)
    projected = np.frombuffer(out.read(), np.float32).reshape(n, 5, 4)[:, :, :3]
    for obj in (v_I, CoCg, buffer, out):
        obj.release()
    return HardCaseResult({name: projected[:, k].astype(np.float64)
                           for k, name in enumerate(PROJECTION_ORDER)},
                          stored_v[0], stored_c[0], stored_v[1], stored_c[1])
