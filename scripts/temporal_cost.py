"""The temporal part's cost against a baseline checkout (issue 12: gradients, rectification,
blend and variance at most 1.5x the temporal + variance time of the issue's day).

Each round runs, for every checkout in turn (this one and --baseline, interleaved: A, B, A,
B), one fresh process per scene that renders --frames frames at --size with the scene's
own settings (that checkout's defaults) and reports, per pass, the median GL timer ms and
the median process CPU ms (glFinish on both sides of the pass: on llvmpipe the CPU seconds
of all its threads, which other load on the machine changes far less than wall time). The
temporal part is every pass named gradient, temporal or variance. Medians over rounds;
prints a table and writes --json.

    git worktree add /tmp/base df977d7
    PYTHONPATH=. .venv/bin/python scripts/temporal_cost.py --baseline /tmp/base \
        [--scenes cornell sponza animated] [--size 256] [--rounds 3] [--json out.json]

The measuring half (`--measure SCENE`) uses only what every checkout since the issue has:
Renderer(ctx, scene, settings), run(frames), the passes' run() and timers.median_ms().
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

TEMPORAL_PART = ("gradient", "temporal", "variance")


def measure(scene_name: str, size: int, frames: int) -> dict[str, dict[str, float]]:
    """Run inside the checkout under test (PYTHONPATH): per pass, GL ms and CPU ms."""
    import dataclasses

    import numpy as np

    from app.gl.context import create_context
    from app.paths import shipped_scene
    from app.renderer import Renderer
    from app.scene import load_scene

    ctx = create_context()
    scene = load_scene(shipped_scene(scene_name))
    renderer = Renderer(ctx, scene, dataclasses.replace(scene.settings, width=size,
                                                        height=size))
    cpu: dict[str, list[float]] = {}
    for p in renderer.passes:
        def timed(*args, run=p.run, name=p.name, **kwargs) -> None:
            ctx.finish()
            start = time.process_time()
            run(*args, **kwargs)
            ctx.finish()
            cpu.setdefault(name, []).append((time.process_time() - start) * 1e3)
        p.run = timed
    try:
        renderer.run(frames + 1)  # the first frame (JIT compile, uploads) is left out
        gl = renderer.timers.median_ms()
    finally:
        renderer.release()
    return {name: {"gl_ms": gl.get(name, 0.0), "cpu_ms": float(np.median(ms[1:]))}
            for name, ms in cpu.items()}


def _spawn(checkout: Path, scene: str, size: int, frames: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--measure", scene,
                           "--size", str(size), "--frames", str(frames)],
                          cwd=checkout, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"temporal_cost: {checkout} {scene} failed: {done.stderr.strip()}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _part(passes: dict, key: str) -> float:
    return sum(v[key] for name, v in passes.items() if name in TEMPORAL_PART)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--baseline", type=Path, help="a checkout of the issue's day")
    parser.add_argument("--scenes", nargs="+", default=["cornell", "sponza", "animated"])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--frames", type=int, default=8, help="timed frames per process")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--measure", metavar="SCENE", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.size, args.frames)))
        return
    if args.baseline is None or not (args.baseline / "app").is_dir():
        parser.error(f"--baseline: expected a tlight checkout, got {args.baseline}")
    checkouts = {"this": Path.cwd(), "baseline": args.baseline.resolve()}
    runs: dict[str, dict[str, list[dict]]] = {c: {s: [] for s in args.scenes} for c in checkouts}
    loads = []
    for _ in range(args.rounds):
        for scene in args.scenes:
            for name, path in checkouts.items():
                runs[name][scene].append(_spawn(path, scene, args.size, args.frames))
        loads.append(os.getloadavg()[0])
    rows = {}
    print(f"| scene | key | this: {' + '.join(TEMPORAL_PART)} | baseline | this / baseline |")
    print("|---|---|---|---|---|")
    for scene in args.scenes:
        for key in ("gl_ms", "cpu_ms"):
            this, base = (statistics.median(_part(r, key) for r in runs[c][scene])
                          for c in checkouts)
            rows[f"{scene}/{key}"] = {"this": this, "baseline": base, "ratio": this / base}
            print(f"| {scene} | {key} | {this:.2f} | {base:.2f} | {this / base:.2f} |")
    print(f"1-min load average after each round: {', '.join(f'{x:.2f}' for x in loads)}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "loads": loads, "runs": runs,
                                         "size": args.size, "frames": args.frames}, indent=1))


if __name__ == "__main__":
    main()
