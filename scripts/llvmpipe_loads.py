"""What one load costs on this GL implementation: texelFetch, an SSBO load, a shared-memory
load, each at a per-invocation (hashed) index (docs/bench/llvmpipe_loads.md).

One compute shader per kind, 256x256 invocations, 64 dependent-index loads of a vec4 each;
the data small enough for the cache (1024 vec4) or not (1M vec4, 16 MiB). Wall clock of a
dispatch with glFinish, the best of 5 after a warm-up (llvmpipe's timer query reports ~0 for
compute dispatches).

    PYTHONPATH=. .venv/bin/python scripts/llvmpipe_loads.py
"""

from __future__ import annotations

import time

import numpy as np

from app.gl.context import create_context, describe

SIDE, LOADS = 256, 64
HEADER = """#version 430
layout(local_size_x = 8, local_size_y = 8) in;
layout(std430, binding = 1) writeonly buffer Out { vec4 result[]; };
uint hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352du; x ^= x >> 15; x *= 0x846ca68bu; return x ^ (x >> 16);
}
"""
LOOP = """
void main() {
    uint i = gl_GlobalInvocationID.y * %(side)du + gl_GlobalInvocationID.x, k = hash(i);
    %(prologue)s
    vec4 sum = vec4(0.0);
    for (int j = 0; j < %(loads)d; ++j) { k = hash(k); uint a = k & MASK; sum += %(load)s; }
    result[i] = sum;
}
"""
KINDS = {
    "texelFetch": ("uniform sampler2D data;", "",
                   "texelFetch(data, ivec2(a & 1023u, a >> 10), 0)"),
    "SSBO": ("layout(std430, binding = 0) readonly buffer Data { vec4 data[]; };", "",
             "data[a]"),
    "shared": ("layout(std430, binding = 0) readonly buffer Data { vec4 data[]; };\n"
               "shared vec4 tile[1024];",
               "for (uint q = gl_LocalInvocationIndex; q < 1024u; q += 64u) tile[q] = data[q];"
               " barrier();", "tile[a & 1023u]"),
}


def main() -> None:
    ctx = create_context()
    count = 1 << 20
    data = np.random.default_rng(0).random(count * 4, np.float32).tobytes()
    buffer, out = ctx.buffer(data), ctx.buffer(reserve=SIDE * SIDE * 16)
    texture = ctx.texture((1024, count // 1024), 4, data, dtype="f4")
    print(f"{describe(ctx)}: {SIDE * SIDE * LOADS / 1e6:.1f} M loads per dispatch, ms")
    for mask, what in ((0x3FF, "1024 vec4 (in cache)"), (count - 1, "1M vec4 (16 MiB)")):
        row = []
        for name, (declarations, prologue, load) in KINDS.items():
            source = (HEADER + f"#define MASK {mask}u\n" + declarations
                      + LOOP % {"side": SIDE, "prologue": prologue, "loads": LOADS,
                                "load": load})
            program = ctx.compute_shader(source)
            buffer.bind_to_storage_buffer(0)
            out.bind_to_storage_buffer(1)
            texture.use(0)
            if "data" in program and name == "texelFetch":
                program["data"].value = 0
            times = []
            for _ in range(6):
                start = time.perf_counter()
                program.run(SIDE // 8, SIDE // 8)
                ctx.finish()
                times.append(time.perf_counter() - start)
            row.append(f"{name} {min(times[1:]) * 1e3:.1f}")
            program.release()
        print(f"  {what}: " + ", ".join(row))


if __name__ == "__main__":
    main()
