"""The a-trous steps' cost per `atrous_staging`, side by side in one process (issue 15).

The peers' SVGF (app/bench/peers.py: the Cornell box at 256x256, default settings, warm),
one renderer per variant, interleaved: each round renders a frame of every variant in turn
and times every a-trous step with a GL timer query and, between glFinish calls, in process
CPU ms (llvmpipe's threads included). Prints the medians per step and the whole denoiser.

    PYTHONPATH=. .venv/bin/python scripts/atrous_staging.py [--rounds 5] [--side 256]
"""

from __future__ import annotations

import argparse
import statistics

from app.bench.peers import _Svgf
from app.gl.context import create_context
from scripts.peers_cpu import cpu_timed

VARIANTS = {"textures": {"atrous_staging": "textures"}, "shared": {"atrous_staging": "shared"}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--side", type=int, default=256)
    args = parser.parse_args()
    ctx = create_context()
    runs = {name: _Svgf(ctx, args.side, **changes) for name, changes in VARIANTS.items()}
    cpu = {name: cpu_timed(svgf) for name, svgf in runs.items()}
    gl_ms: dict[str, list[dict]] = {name: [] for name in runs}
    cpu_ms: dict[str, list[dict]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, svgf in runs.items():
            svgf(1)  # its timers now hold this frame's GL ms
            gl_ms[name].append(svgf.renderer.timers.median_ms(skip_warmup=False))
            cpu_ms[name].append(dict(cpu[name]))
    for name, svgf in runs.items():
        steps = sorted(k for k in svgf.denoiser if k.startswith("atrous"))
        gl_step = statistics.median(r[k] for r in gl_ms[name] for k in steps)
        cpu_step = statistics.median(r[k] for r in cpu_ms[name] for k in steps)
        gl_total = statistics.median(sum(r[k] for k in svgf.denoiser) for r in gl_ms[name])
        cpu_total = statistics.median(sum(r[k] for k in svgf.denoiser) for r in cpu_ms[name])
        print(f"{name:9s} a-trous step: GL {gl_step:6.1f} ms, CPU {cpu_step:6.1f} ms; "
              f"denoiser: GL {gl_total:6.1f} ms, CPU {cpu_total:6.1f} ms")
        svgf.release()


if __name__ == "__main__":
    main()
