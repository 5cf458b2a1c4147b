"""svgf_ms / oidn_ms in process CPU ms, for a machine too loaded for the wall-clock figures.

`tlight bench --peers` times both in wall clock (GL timer queries; the OIDN call), which
other jobs on the machine inflate by more than most changes; process CPU time (all threads,
llvmpipe's and OIDN's) they change far less. Alternating in one process, on the peers' own
inputs (app/bench/peers.py: the Cornell box at 256x256, default settings, warm): one OIDN
call, then one frame with every denoiser pass timed between glFinish calls.

    PYTHONPATH=. .venv/bin/python scripts/peers_cpu.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import pyoidn

from app.bench.peers import _oidn_inputs, _Svgf
from app.gl.context import create_context


def cpu_timed(svgf: _Svgf) -> dict[str, float]:
    """From now on each of `svgf`'s passes, run between glFinish calls, leaves its process
    CPU ms in the returned dict under its name."""
    ctx = svgf.renderer.ctx
    cpu: dict[str, float] = {}
    for p in svgf.renderer.passes:
        def timed(pool, frame, run=p.run, name=p.name) -> None:
            ctx.finish()
            start = time.process_time()
            run(pool, frame)
            ctx.finish()
            cpu[name] = (time.process_time() - start) * 1e3
        p.run = timed
    return cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    ctx = create_context()
    images = _oidn_inputs(ctx, 256)
    svgf = _Svgf(ctx, 256)
    cpu = cpu_timed(svgf)

    def oidn() -> float:
        start = time.process_time()
        pyoidn.denoise(images["color"], albedo=images["albedo"], normal=images["normal"],
                       hdr=True)
        return (time.process_time() - start) * 1e3

    oidn()  # device and filter creation
    oidn_ms, svgf_ms = [], []
    for _ in range(args.rounds):
        oidn_ms.append(oidn())
        svgf.renderer.render(0.0)
        svgf_ms.append(sum(v for k, v in cpu.items() if k in svgf.denoiser))
    svgf.release()
    o, s = statistics.median(oidn_ms), statistics.median(svgf_ms)
    print(f"CPU ms, medians of {args.rounds}: svgf {s:.1f} ({sorted(svgf.denoiser)}), "
          f"oidn {o:.1f}, svgf / oidn = {s / o:.2f}")


if __name__ == "__main__":
    main()
