"""`tlight` command line: render a scene to a multi-layer EXR and a tonemapped PNG."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time as wallclock
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app.gl.context import ContextError, create_context, describe
from app.gl.shaders import ShaderError
from app.output import tonemap, write_exr, write_png
from app.paths import SHIPPED_SCENES, shipped_scene
from app.renderer import Renderer, RenderError
from app.scene import SceneError, load_scene
from app.settings import OPTIONS, Option, RenderSettings, add_flags, changes_from_args


class UsageError(RuntimeError):
    pass


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH such as 256x256, got {text!r}") from None
    return w, h


# `tlight view`'s --size is the window's and its --frames says when to exit, so those two
# settings are the scene's there.
VIEW_OPTIONS = tuple(o for o in OPTIONS if o.key not in ("size", "frames"))


def _integer(minimum: int):
    """An argparse type: an integer >= minimum."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value
    return parse


_positive = _integer(1)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tlight", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    render = commands.add_parser("render", help="render a scene to EXR + PNG")
    render.add_argument("scene", type=Path, help="scene TOML file")
    render.add_argument("-o", "--output", type=Path, help="output EXR (a PNG is written beside)")
    render.add_argument("--accumulate", action="store_true",
                        help="average all frames in T space at one animation time: the "
                             "converged reference of this renderer")
    render.add_argument("--time", type=float, default=0.0,
                        help="animation time in seconds for --accumulate (default 0)")
    render.add_argument("--sequence", type=Path, metavar="DIR",
                        help="also write every frame as DIR/frame_NNNN.exr and .png")
    render.add_argument("--backend", choices=("egl", "osmesa", "auto"), default="auto")
    render.add_argument("--explain", action="store_true",
                        help="print each effect (on/off and why) and the passes, then exit")
    render.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    add_flags(render.add_argument_group("settings (a scene's [render] table sets them too)"),
              OPTIONS)

    bench = commands.add_parser("bench", help="accuracy against time over encodings and "
                                "settings: results.csv, report.md and plots")
    bench.add_argument("scenes", nargs="*", type=Path,
                       help="scene files or names of shipped scenes (default: all shipped)")
    bench.add_argument("--size", type=_size, default=(256, 256), help="WxH (default 256x256)")
    bench.add_argument("--out", type=Path, default=Path("out/bench"), help="output folder")
    bench.add_argument("--quick", action="store_true",
                       help="a small subset (one scene at 64x64 unless given) in about a minute")
    bench.add_argument("--reference-spp", type=_integer(4), dest="reference_spp",
                       help="samples per pixel in each half of the ground truth to start "
                            "from (default 256; 64 with --quick)")
    bench.add_argument("--max-reference-spp", type=_integer(4), dest="max_reference_spp",
                       help="the most it may be refined to, doubling, until its noise is 10x "
                            "below the smallest error (default 4096; 256 with --quick)")
    bench.add_argument("--readme", type=Path,
                       help="also rewrite this README's bench section with the headline table")
    bench.add_argument("--backend", choices=("egl", "osmesa", "auto"), default="auto")

    view = commands.add_parser("view", help="the same pipeline in a window (glfw)")
    view.add_argument("scene", type=Path, help="scene TOML file")
    view.add_argument("--size", type=_size, help="window WxH (default: the scene's size)")
    view.add_argument("--scale", type=float, default=1.0,
                      help="render at this fraction of the window and upscale (default 1)")
    view.add_argument("--frames", type=_positive,
                      help="render this many frames, then exit (with --screenshot)")
    view.add_argument("--screenshot", type=Path, help="with --frames: write the view here")
    view.add_argument("--script", type=Path,
                      help="JSON list of actions to run instead of the interactive loop")
    add_flags(view.add_argument_group("settings (a scene's [render] table sets them too)"),
              VIEW_OPTIONS)
    return parser


def settings_from_args(base: RenderSettings, args: argparse.Namespace,
                       options: tuple[Option, ...] = OPTIONS) -> RenderSettings:
    """`base` (the scene's settings) with the setting flags given; a value out of its
    bounds is a one-line UsageError naming the flag, as the [render] table's reader says."""
    try:
        return dataclasses.replace(base, **changes_from_args(args, options))
    except SceneError as exc:
        raise UsageError(str(exc)) from None


def _summary(renderer: Renderer, seconds: float) -> str:
    frames = renderer.frame_index
    w, h = renderer.size
    gpu = renderer.timers.median_ms()
    wall = renderer.stats.wall_ms[1:] or renderer.stats.wall_ms
    lines = [f"{frames} frame{'s' if frames != 1 else ''} at {w}x{h} in {seconds:.2f} s; "
             f"median {np.median(wall):.1f} ms/frame wall"
             + (" (first frame, with shader JIT, left out)" if frames > 1 else ""),
             "GPU ms/frame per pass (timer queries, median): "
             + ", ".join(f"{k} {v:.2f}" for k, v in gpu.items())]
    if renderer.lighting is not None and gpu.get("lighting", 0) > 0:
        rays_per_frame = renderer.stats.rays / frames
        lines.append(f"rays: {rays_per_frame:.0f}/frame, "
                     f"{rays_per_frame / (gpu['lighting'] * 1e-3) / 1e6:.3f} Mrays/s in the "
                     "lighting pass")
    return "\n".join(lines)


def _write_outputs(renderer: Renderer, exr: Path) -> Path:
    """The frame's EXR with every layer and its tonemapped PNG; returns the PNG's path."""
    layers = renderer.layers()
    write_exr(exr, layers)
    png = exr.with_suffix(".png")
    write_png(png, tonemap(layers["beauty"][0]))
    return png


def _check_writable(path: Path) -> None:
    """Fail before rendering, not after, when the output cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"-o {path}: cannot create its folder ({exc.strerror})") from None
    if not os.access(path.parent, os.W_OK):
        raise UsageError(f"-o {path}: its folder is not writable")


def command_render(args: argparse.Namespace) -> int:
    if not np.isfinite(args.time):
        raise UsageError(f"--time: expected a finite number of seconds, got {args.time}")
    scene = load_scene(args.scene)
    settings = settings_from_args(scene.settings, args)
    if args.explain:
        from app.features import explain, plan_frame
        print(explain(scene, plan_frame(scene, settings, args.accumulate)))
        return 0
    if args.output is None:
        raise UsageError("-o/--output: required unless --explain is given")
    if args.output.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: expected a path ending in .exr")
    _check_writable(args.output)
    if args.sequence is not None:
        _check_writable(args.sequence / "frame_0000.exr")
    ctx = create_context(args.backend)
    renderer = Renderer(ctx, scene, settings, accumulate=args.accumulate)
    if not args.quiet:
        print(f"{describe(ctx)}; exposure {renderer.exposure:.4g}", file=sys.stderr)
    start = wallclock.perf_counter()
    progress = tqdm(total=settings.frames, desc="frames", unit="frame", disable=args.quiet,
                    file=sys.stderr)

    def frame_done(index: int) -> None:
        progress.update(1)
        if args.sequence is not None:
            _write_outputs(renderer, args.sequence / f"frame_{index:04d}.exr")

    renderer.run(settings.frames, time=args.time if args.accumulate else None,
                 on_frame=frame_done)
    progress.close()
    seconds = wallclock.perf_counter() - start
    png = _write_outputs(renderer, args.output)
    if not args.quiet:
        print(_summary(renderer, seconds), file=sys.stderr)
        print(f"wrote {args.output} and {png}", file=sys.stderr)
    renderer.release()
    ctx.release()
    return 0


def _script(args: argparse.Namespace) -> list[dict] | None:
    if args.script is not None:
        if args.frames is not None or args.screenshot is not None:
            raise UsageError("--script: give either --script or --frames/--screenshot")
        try:
            actions = json.loads(args.script.read_text())
        except OSError as exc:
            raise UsageError(f"--script {args.script}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise UsageError(f"--script {args.script}: invalid JSON ({exc})") from None
        if not (isinstance(actions, list)
                and all(isinstance(a, dict) and len(a) == 1 for a in actions)):
            raise UsageError(f"--script {args.script}: expected a list of one-key objects")
        return actions
    if args.screenshot is not None and args.frames is None:
        raise UsageError("--screenshot: needs --frames N")
    if args.frames is None:
        return None
    return [{"frames": args.frames}] + ([{"screenshot": str(args.screenshot)}]
                                        if args.screenshot else [])


def command_view(args: argparse.Namespace) -> int:
    from app.viewer.app import Viewer

    if not (np.isfinite(args.scale) and 0.0 < args.scale <= 1.0):
        raise UsageError(f"--scale: expected a number in (0, 1], got {args.scale}")
    actions = _script(args)
    scene = load_scene(args.scene)
    settings = settings_from_args(scene.settings, args, VIEW_OPTIONS)
    size = args.size or (settings.width, settings.height)
    viewer = Viewer(scene, settings, size, args.scale)
    try:
        if actions is None:
            viewer.run()
        else:
            viewer.run_script(actions)
    finally:
        viewer.release()
    return 0


def _scene_path(text: Path) -> Path:
    if text.suffix == "" and str(text) in SHIPPED_SCENES:
        return shipped_scene(str(text))
    if not text.exists():
        raise UsageError(f"{text}: no such scene file (or shipped scene name: "
                         f"{', '.join(SHIPPED_SCENES)})")
    return text


def command_bench(args: argparse.Namespace, argv: list[str] | None) -> int:
    from app.bench import run_bench

    scenes = [_scene_path(p) for p in args.scenes] or (
        [shipped_scene("cornell")] if args.quick else [shipped_scene(n)
                                                        for n in SHIPPED_SCENES])
    for path in scenes:
        load_scene(path)  # bad scenes fail before anything renders
    size = (64, 64) if args.quick and "--size" not in (argv or sys.argv) else args.size
    _check_writable(args.out / "report.md")
    ctx = create_context(args.backend)
    command = "tlight bench " + " ".join(argv if argv is not None else sys.argv[2:])
    report = run_bench(ctx, scenes, size, args.out, args.quick, command.strip(), args.readme,
                       args.reference_spp, args.max_reference_spp)
    print(f"wrote {report}, {args.out / 'results.csv'} and one plot per scene", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "bench":
            return command_bench(args, argv[1:] if argv is not None else None)
        if args.command == "view":
            from app.viewer.app import ViewerError
            try:
                return command_view(args)
            except ViewerError as exc:
                raise UsageError(str(exc)) from None
        return command_render(args)
    except (SceneError, ContextError, RenderError, UsageError) as exc:
        print(f"tlight: error: {exc}", file=sys.stderr)
        return 2
    except ShaderError as exc:  # a bug in our shaders, reported where it is
        print(f"tlight: shader error:\n{exc}", file=sys.stderr)
        return 3
    except OSError as exc:
        print(f"tlight: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
