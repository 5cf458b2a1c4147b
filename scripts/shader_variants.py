"""Time the denoiser with other shader trees, in one process: the a-trous steps' and the
temporal part's GL time over the lighting pass's (which none of the variants touches), so
that the machine's changing speed cancels (docs/bench/atrous_kernel.md "Stop 24").

    PYTHONPATH=. .venv/bin/python scripts/shader_variants.py base=/tmp/shaders_a \\
        ablated=/tmp/shaders_b [--rounds 3] [--size 256]

Each NAME=DIR is a copy of shaders/ (DIR replaces the shader root; this checkout's Python
runs them all), edited as the experiment needs; the Cornell box at its default settings,
a warm renderer per variant per round, the variants interleaved, 2 x 3 frames each per
round. A variant may compile a uniform out (an ablated weight): setting it is skipped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import app.passes.base as base
from app.bench.peers import _Svgf
from app.gl import shaders
from app.gl.context import create_context


class _Unused:
    value = 0


def _lenient() -> None:
    """Uniforms and samplers a variant compiled out are skipped, not an error."""
    strict_set, strict_uniform = base.set_uniforms, base.uniform

    def set_uniforms(program, values, compiled_out=None) -> None:
        strict_set(program, {k: v for k, v in values.items() if k in program}, compiled_out)

    def uniform(program, name):
        return strict_uniform(program, name) if name in program else _Unused()

    base.set_uniforms, base.uniform = set_uniforms, uniform
    for name, module in list(sys.modules.items()):  # the passes imported it by name
        if name.startswith("app.passes.") and getattr(module, "set_uniforms", None) is strict_set:
            module.set_uniforms = set_uniforms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("variants", nargs="+", metavar="NAME=DIR")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    roots = dict(v.split("=", 1) for v in args.variants)
    _lenient()
    ctx = create_context()
    ratios: dict[str, dict[str, list[float]]] = {n: {"atrous": [], "temporal": []} for n in roots}
    for _ in range(args.rounds):
        for name, root in roots.items():
            shaders.ProgramCache.__init__.__defaults__ = (Path(root),)
            svgf = _Svgf(ctx, args.size)
            for _ in range(2):
                svgf(3)
                ms = svgf.renderer.timers.median_ms(skip_warmup=False)
                atrous = sum(v for k, v in ms.items() if k.startswith("atrous"))
                temporal = sum(ms.get(k, 0.0) for k in ("gradient", "temporal", "variance"))
                ratios[name]["atrous"].append(atrous / ms["lighting"])
                ratios[name]["temporal"].append(temporal / ms["lighting"])
            svgf.release()
    print("| variant | a-trous / lighting | gradient + temporal + variance / lighting |")
    print("|---|---|---|")
    for name, r in ratios.items():
        print(f"| {name} | {np.median(r['atrous']):.3f} | {np.median(r['temporal']):.3f} |")


if __name__ == "__main__":
    main()
