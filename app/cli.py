"""`tlight` command line: render a scene to a multi-layer EXR and a tonemapped PNG."""

from __future__ import annotations

import signal
import sys

# A SIGINT or SIGTERM before main() runs (the imports below take a few tenths of a second)
# is recorded here and acted on by main(), never lost and never a traceback. Installed only
# when this process is the command (python -m app.cli, the tlight script), not on import.
_EARLY_SIGNALS: list[int] = []


def _record_early(signum: int, frame: object) -> None:
    _EARLY_SIGNALS.append(signum)


if __name__ == "__main__" or sys.argv[0].rsplit("/", 1)[-1] == "tlight":
    for _signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_signum, _record_early)

import argparse  # noqa: E402
import contextlib  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import time as wallclock  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

# Only light modules here: main() installs its signal handlers before the heavy imports
# (numpy, moderngl, OpenEXR, trimesh: a Ctrl-C during them must end the run, and trimesh
# swallows exceptions raised while it imports its optional parts).
from app import __version__  # noqa: E402
from app.settings import (  # noqa: E402
    OPTIONS,
    Option,
    RenderSettings,
    add_flags,
    changes_from_args,
    setting,
)

if TYPE_CHECKING:
    from tqdm import tqdm

    from app.renderer import Renderer
    from app.scene import Scene


class UsageError(RuntimeError):
    pass


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (a BaseException: no library's `except Exception` keeps it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _Run:
    """What the signal handlers and the closing line need: the signal received (kept even
    where a library swallowed the exception: checked again between steps), the frames
    rendered, whether the outputs were written, and whether to defer (the renames)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.frames = 0
        self.written = ""
        self._deferring = False

    def handle(self, signum: int, frame: object) -> None:
        self.signum = signum
        if not self._deferring:
            raise Interrupted(signum)

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """Signals wait until the block ends (the two renames of a result happen together)."""
        self._deferring = True
        try:
            yield
        finally:
            self._deferring = False


_run = _Run()
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
    parser.add_argument("--version", action="version", version=f"tlight {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    render = commands.add_parser("render", help="render a scene to EXR + PNG")
    render.add_argument("scene", type=Path, help="scene TOML file, or a glTF file (.gltf, .glb)")
    render.add_argument("-o", "--output", type=Path,
                        help="output EXR; the tonemapped PNG is written beside it, both with "
                             "one render id, the PNG renamed first and the EXR last")
    render.add_argument("--accumulate", action="store_true",
                        help="average all frames in T space at one animation time: the "
                             "converged reference of this renderer")
    render.add_argument("--time", type=float,
                        help="animation time in seconds, with --accumulate only (default 0)")
    render.add_argument("--sequence", type=Path, metavar="DIR",
                        help="also write every frame as DIR/frame_NNNN.exr and .png")
    render.add_argument("--backend", choices=("egl", "osmesa", "auto"), default="auto",
                        help="headless GL: EGL, OSMesa, or auto (EGL, else OSMesa; default)")
    render.add_argument("--max-memory", metavar="SIZE",
                        help="the most the frame's textures may take, in MiB or GiB "
                             "(512MiB, 8GiB; a plain number is MiB; default 4GiB)")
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
                       help="also rewrite this README's bench section with the headline table "
                            "(with --peers: its peers section with the peers' table)")
    bench.add_argument("--peers", action="store_true",
                       help="instead: SVGF against OIDN, tlight's rays against Embree's, and "
                            "the time to the first pixel, in interleaved rounds: peers.json "
                            "and peers.md (app/bench/peers.py defines each figure)")
    bench.add_argument("--events", action="store_true",
                       help="instead: the temporal filter when a light switches off and an "
                            "object moves, svgf against asvgf (lag, ghost, flicker, the "
                            "temporal part's GPU time) on one scene (default dynamic; "
                            "--reference-spp: the truth's samples per half, default 128, 32 "
                            "with --quick): events.json and events.md "
                            "(app/bench/events.py defines each figure)")
    bench.add_argument("--backend", choices=("egl", "osmesa", "auto"), default="auto",
                       help="headless GL: EGL, OSMesa, or auto (EGL, else OSMesa; default)")

    view = commands.add_parser("view", help="the same pipeline in a window (glfw)")
    view.add_argument("scene", type=Path, help="scene TOML file, or a glTF file (.gltf, .glb)")
    view.add_argument("--size", type=_size, help="window WxH (default: the scene's size)")
    view.add_argument("--scale", type=float, default=1.0,
                      help="render at this fraction of the window and upscale (default 1)")
    view.add_argument("--frames", type=_positive,
                      help="render this many frames, then exit (with --screenshot)")
    view.add_argument("--screenshot", type=Path, help="with --frames: write the view here")
    view.add_argument("--script", type=Path, help=SCRIPT_HELP.replace("%", "%%"))
    add_flags(view.add_argument_group("settings (a scene's [render] table sets them too)"),
              VIEW_OPTIONS)
    return parser


def settings_from_args(base: RenderSettings, args: argparse.Namespace,
                       options: tuple[Option, ...] = OPTIONS) -> RenderSettings:
    """`base` (the scene's settings) with the setting flags given; a value out of its
    bounds is a one-line UsageError naming the flag, as the [render] table's reader says."""
    from app.scene import SceneError

    try:
        return dataclasses.replace(base, **changes_from_args(args, options))
    except SceneError as exc:
        raise UsageError(str(exc)) from None


def _summary(renderer: Renderer, seconds: float) -> str:
    frames = renderer.frame_index
    w, h = renderer.size
    gpu = renderer.timers.median_ms()
    wall = renderer.stats.wall_ms.median(skip_first=True)
    lines = [f"{frames} frame{'s' if frames != 1 else ''} at {w}x{h} in {seconds:.2f} s; "
             f"median {wall:.1f} ms/frame wall"
             + (" (first frame, with shader JIT, left out)" if frames > 1 else ""),
             "GPU ms/frame per pass (timer queries, median): "
             + ", ".join(f"{k} {v:.2f}" for k, v in gpu.items())]
    if renderer.lighting is not None and gpu.get("lighting", 0) > 0:
        rays_per_frame = renderer.stats.rays / frames
        lines.append(f"rays: {rays_per_frame:.0f}/frame, "
                     f"{rays_per_frame / (gpu['lighting'] * 1e-3) / 1e6:.3f} Mrays/s in the "
                     "lighting pass")
    return "\n".join(lines)


def _write_outputs(renderer: Renderer, exr: Path, render_id: str) -> Path:
    """The frame's EXR with every layer and its tonemapped PNG, one result (app/output.py
    write_result: temporaries, then the PNG renamed, then the EXR); returns the PNG."""
    from app.output import tonemap, write_result

    layers = renderer.layers()
    return write_result(exr, layers, tonemap(layers["beauty"][0]), render_id,
                        critical=_run.deferred)


def _scene_inputs(scene: Scene) -> set[Path]:
    """The files a scene reads that an output must not replace."""
    paths = {scene.path}
    for material in scene.materials:
        textures = [material.albedo_texture, material.emission_texture]
        if material.normal_map is not None:
            textures.append(material.normal_map.texture)
        # An image decoded from a glTF file came from the file it names.
        paths.update(getattr(texture, "source", texture) for texture in textures)
    return {p.resolve() for p in paths if p is not None}


def _check_output(flag: str, exr: Path, inputs: set[Path]) -> None:
    """Before the first frame: the EXR and the PNG beside it can be created there, neither
    is a folder nor a file the scene reads. One line naming the path given."""
    for path in (exr, exr.with_suffix(".png")):
        if path.is_dir():
            raise UsageError(f"{flag} {exr}: {path} is a folder")
        if path.exists() and not path.is_file():
            raise UsageError(f"{flag} {exr}: {path} is not a regular file")
        if path.resolve() in inputs:
            raise UsageError(f"{flag} {exr}: {path} is a file the scene reads")
    try:
        exr.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{flag} {exr}: cannot create its folder "
                         f"({exc.strerror or exc})") from None
    probe = exr.parent / f".{exr.name}.{os.getpid()}.probe"
    try:  # the real test: create (and remove) a file where the temporaries will be
        with _run.deferred():  # a signal here must not leave the probe behind
            probe.open("xb").close()
            probe.unlink()
    except OSError as exc:
        raise UsageError(f"{flag} {exr}: cannot write in {exr.parent} "
                         f"({exc.strerror or exc})") from None


_UNITS = {"mib": 2**20, "m": 2**20, "mb": 2**20, "gib": 2**30, "g": 2**30, "gb": 2**30}


def parse_memory(text: str) -> int:
    """'512MiB', '8GiB', '8G', '512' (MiB) -> bytes; UsageError naming --max-memory."""
    lowered = text.strip().lower()
    digits = lowered.rstrip("abcdefghijklmnopqrstuvwxyz")
    unit = lowered[len(digits):].strip() or "mib"
    try:
        value = float(digits)
    except ValueError:
        value = float("nan")
    if unit not in _UNITS or not (value > 0 and value < 2**44):
        raise UsageError(f"--max-memory: expected a size such as 512MiB or 8GiB, got {text!r}")
    return int(value * _UNITS[unit])


def _check_conflicts(args: argparse.Namespace) -> None:
    """Flags that contradict each other, refused instead of one silently winning."""
    if args.time is not None and not args.accumulate:
        raise UsageError("--time: only with --accumulate (otherwise frame i is at time "
                         "i / fps)")
    if args.time is not None and not math.isfinite(args.time):
        raise UsageError(f"--time: expected a finite number of seconds, got {args.time}")
    if args.accumulate and args.denoise == "svgf":
        raise UsageError("--denoise svgf: not with --accumulate (accumulation averages the "
                         "frames instead of denoising them)")


class _Silent:
    """--quiet's progress bar: nothing shown, and tqdm (about 15 ms) never imported."""

    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(frames: int, quiet: bool) -> _Silent | tqdm:
    if quiet:
        return _Silent()
    from tqdm import tqdm

    return tqdm(total=frames, desc="frames", unit="frame", file=sys.stderr)


def command_render(args: argparse.Namespace) -> int:
    from app.gl.context import create_context, describe
    from app.output import new_render_id
    from app.renderer import DEFAULT_MAX_MEMORY, Renderer
    from app.scene import load_scene

    _check_conflicts(args)
    max_memory = (parse_memory(args.max_memory) if args.max_memory is not None
                  else DEFAULT_MAX_MEMORY)
    scene = load_scene(args.scene)
    _run.check()  # a signal a library swallowed (trimesh's imports)
    _crash_point("scene_loaded")
    settings = settings_from_args(scene.settings, args)
    if args.explain:
        from app.features import explain, plan_frame
        print(explain(scene, plan_frame(scene, settings, args.accumulate)))
        return 0
    if args.output is None:
        raise UsageError("-o/--output: required unless --explain is given")
    if args.output.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: expected a path ending in .exr")
    inputs = _scene_inputs(scene)
    _check_output("-o", args.output, inputs)
    if args.sequence is not None:
        _check_output("--sequence", args.sequence / "frame_0000.exr", inputs)
    _run.check()
    with contextlib.ExitStack() as cleanup:  # GL released on every way out
        ctx = create_context(args.backend)
        cleanup.callback(ctx.release)
        renderer = Renderer(ctx, scene, settings, accumulate=args.accumulate,
                            max_memory=max_memory)
        cleanup.callback(renderer.release)
        _run.check()
        _crash_point("context")
        if not args.quiet:
            print(f"{describe(ctx)}; exposure {renderer.exposure:.4g}", file=sys.stderr)
        start = wallclock.perf_counter()
        progress = _progress(settings.frames, args.quiet)

        def frame_done(index: int) -> None:
            _run.frames = index + 1
            _run.check()
            progress.update(1)
            if args.sequence is not None:
                _write_outputs(renderer, args.sequence / f"frame_{index:04d}.exr", new_render_id())
            _crash_point(f"frame{index}")

        try:
            _crash_point("start")
            renderer.run(settings.frames, time=(args.time or 0.0) if args.accumulate else None,
                         on_frame=frame_done)
        finally:
            progress.close()
        seconds = wallclock.perf_counter() - start
        render_id = new_render_id()
        _crash_point("before_write")
        png = _write_outputs(renderer, args.output, render_id)
        _run.written = f"{args.output} and {png}"
        _crash_point("after_write")
        if not args.quiet:
            print(_summary(renderer, seconds), file=sys.stderr)
            print(f"wrote {args.output} and {png} (render id {render_id})", file=sys.stderr)
    _run.check()
    return 0


def _check_writable(path: Path) -> None:
    """Fail before rendering, not after, when the output cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{path}: cannot create its folder ({exc.strerror})") from None
    if not os.access(path.parent, os.W_OK):
        raise UsageError(f"{path}: its folder is not writable")


# Where TLIGHT_CRASH_AT kills a render outside the writer (app/output.py WRITE_POINTS).
RENDER_POINTS = ("scene_loaded", "context", "start", "frame0", "frame1", "before_write",
                 "after_write")


def _crash_point(name: str) -> None:
    from app.output import crash_point

    crash_point(name)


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
        for index, action in enumerate(actions):
            _check_action(f"--script {args.script}: action {index}", action)
        return actions
    if args.screenshot is not None and args.frames is None:
        raise UsageError("--screenshot: needs --frames N")
    if args.frames is None:
        return None
    return [{"frames": args.frames}] + ([{"screenshot": str(args.screenshot)}]
                                        if args.screenshot else [])


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value))


# An image side, as the width and height settings declare it (the window's too).
_SIDE = setting("width").bounds
_SIDE_RANGE = f"[{_SIDE.low:g}, {_SIDE.high:g}]"

# --script actions: name -> (what the value must be, a check). `tlight view --help` and
# the README list them (SCRIPT_HELP).
SCRIPT_ACTIONS = {
    "frames": ("an integer >= 0 (render that many frames)",
               lambda v: _is_int(v) and v >= 0),
    "poll": ("a number of seconds >= 0 (render while taking real input events)",
             lambda v: _is_number(v) and v >= 0),
    "key": ("a key name, as the viewer's keys (\"1\", \"T\", \"space\", ...)",
            lambda v: isinstance(v, str) and v != ""),
    "drag": ('[button, dx, dy]: button "left" (orbit) or "middle" (pan), dx, dy in pixels',
             lambda v: isinstance(v, list) and len(v) == 3 and v[0] in ("left", "middle")
             and _is_number(v[1]) and _is_number(v[2])),
    "scroll": ("a number of wheel clicks (zoom)", _is_number),
    "resize": (f"[width, height], integers in {_SIDE_RANGE} (the window's new size)",
               lambda v: isinstance(v, list) and len(v) == 2
               and all(_is_int(x) and _SIDE.contains(x) for x in v)),
    "minimise": ("true or false (the 0x0 framebuffer of a minimised window)",
                 lambda v: isinstance(v, bool)),
    "screenshot": ("a PNG path (the view at the render size)",
                   lambda v: isinstance(v, str) and v != ""),
    "exr": ("an EXR path (the frame's layers)", lambda v: isinstance(v, str) and v != ""),
    "state": ("a JSON path (the viewer's state)", lambda v: isinstance(v, str) and v != ""),
}
SCRIPT_HELP = ("JSON list of one-key actions run instead of the interactive loop: "
               + "; ".join(f"{{\"{name}\": {what}}}"
                           for name, (what, _) in SCRIPT_ACTIONS.items()))


def _check_action(where: str, action: dict) -> None:
    """One --script action: a known name and a value of the kind it takes."""
    (name, value), = action.items()
    if name not in SCRIPT_ACTIONS:
        raise UsageError(f"{where}: unknown action {name!r}; expected one of "
                         + ", ".join(SCRIPT_ACTIONS))
    what, check = SCRIPT_ACTIONS[name]
    if not check(value):
        raise UsageError(f"{where}: {name}: expected {what}, got {json.dumps(value)}")


def command_view(args: argparse.Namespace) -> int:
    from app.scene import load_scene
    from app.viewer.app import Viewer

    if not (math.isfinite(args.scale) and 0.0 < args.scale <= 1.0):
        raise UsageError(f"--scale: expected a number in (0, 1], got {args.scale}")
    if args.size is not None and not all(_SIDE.contains(side) for side in args.size):
        raise UsageError(f"--size {args.size[0]}x{args.size[1]}: expected each side in "
                         f"{_SIDE_RANGE}")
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
    from app.paths import SHIPPED_SCENES, shipped_scene

    if text.suffix == "" and str(text) in SHIPPED_SCENES:
        return shipped_scene(str(text))
    if not text.exists():
        raise UsageError(f"{text}: no such scene file (or shipped scene name: "
                         f"{', '.join(SHIPPED_SCENES)})")
    return text


def command_bench(args: argparse.Namespace, argv: list[str] | None) -> int:
    from app.bench import run_bench
    from app.gl.context import create_context
    from app.paths import SHIPPED_SCENES, shipped_scene
    from app.scene import load_scene

    command = "tlight bench " + " ".join(argv if argv is not None else sys.argv[2:])
    if args.peers and args.events:
        raise UsageError("--peers and --events: one benchmark at a time")
    if args.peers:
        return _bench_peers(args, command.strip())
    if args.events:
        return _bench_events(args, argv, command.strip())
    scenes = [_scene_path(p) for p in args.scenes] or (
        [shipped_scene("cornell")] if args.quick else [shipped_scene(n)
                                                        for n in SHIPPED_SCENES])
    for path in scenes:
        load_scene(path)  # bad scenes fail before anything renders
    size = _bench_size(args, argv)
    _check_writable(args.out / "report.md")
    ctx = create_context(args.backend)
    report = run_bench(ctx, scenes, size, args.out, args.quick, command.strip(), args.readme,
                       args.reference_spp, args.max_reference_spp)
    print(f"wrote {report}, {args.out / 'results.csv'} and one plot per scene", file=sys.stderr)
    return 0


def _bench_size(args: argparse.Namespace, argv: list[str] | None) -> tuple[int, int]:
    """--size, or 64x64 for --quick unless --size was given."""
    return (64, 64) if args.quick and "--size" not in (argv or sys.argv) else args.size


def _bench_peers(args: argparse.Namespace, command: str) -> int:
    """`tlight bench --peers`: its own scenes and sizes, so the accuracy bench's are refused."""
    from app.bench.peers import run_peers
    from app.gl.context import create_context

    for flag, given in (("scenes", args.scenes), ("--size", args.size != (256, 256)),
                        ("--reference-spp", args.reference_spp),
                        ("--max-reference-spp", args.max_reference_spp)):
        if given:
            raise UsageError(f"--peers: {flag} is not used by the peer benchmark (its scenes "
                             "and sizes are fixed: app/bench/peers.py)")
    _check_writable(args.out / "peers.json")
    if args.readme is not None and "<!-- peers:begin -->" not in args.readme.read_text():
        raise UsageError(f"--readme {args.readme}: no <!-- peers:begin --> ... "
                         "<!-- peers:end --> section to update")
    ctx = create_context(args.backend)
    try:
        report = run_peers(ctx, args.out, args.quick, command, args.readme)
    finally:
        ctx.release()
    print(f"wrote {report} and {args.out / 'peers.json'}", file=sys.stderr)
    return 0


def _bench_events(args: argparse.Namespace, argv: list[str] | None, command: str) -> int:
    """`tlight bench --events`: one scene with a light that switches off and a moving mesh."""
    from app.bench.events import EventsError, run_events, scene_events
    from app.gl.context import create_context
    from app.paths import shipped_scene
    from app.scene import load_scene

    for flag, given in (("--max-reference-spp", args.max_reference_spp),
                        ("--readme", args.readme)):
        if given:
            raise UsageError(f"--events: {flag} is not used by the events benchmark")
    if len(args.scenes) > 1:
        raise UsageError("--events: one scene at a time")
    scene = load_scene(_scene_path(args.scenes[0]) if args.scenes else shipped_scene("dynamic"))
    size = _bench_size(args, argv)
    spp = args.reference_spp or (32 if args.quick else 128)
    try:
        events = scene_events(scene)
    except EventsError as exc:
        raise UsageError(str(exc)) from None
    _check_writable(args.out / "events.md")
    ctx = create_context(args.backend)
    try:
        report = run_events(ctx, scene, events, size, args.out, spp, 1 if args.quick else 3,
                            command)
    finally:
        ctx.release()
    print(f"wrote {report} and {args.out / 'events.json'}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line; SIGINT and SIGTERM end it with one line and 130 / 143."""
    global _run
    _run = _Run()
    previous = {}
    if _in_main_thread():
        previous = {signum: signal.signal(signum, _run.handle) for signum in _SIGNALS}
    if _EARLY_SIGNALS:
        _run.signum = _EARLY_SIGNALS[0]
    try:
        _run.check()
        return _main(argv)
    except (Interrupted, KeyboardInterrupt) as exc:
        return _interrupted(exc.signum if isinstance(exc, Interrupted) else signal.SIGINT)
    except Exception:
        # A library turned the handler's Interrupted into an error of its own: an extension
        # module whose initialisation it interrupted raises ImportError ("initialization
        # failed", OpenEXR's during start-up imports). The signal is what ended the run.
        if _run.signum is None:
            raise
        return _interrupted(_run.signum)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _interrupted(signum: int) -> int:
    """The one line a signal ends the run with, and its exit status (128 + signum)."""
    print(f"tlight: interrupted after {_run.frames} frame{'s' if _run.frames != 1 else ''}"
          f"; {'wrote ' + _run.written if _run.written else 'nothing written'}",
          file=sys.stderr)
    return 128 + int(signum)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    from app.gl.context import ContextError
    from app.gl.shaders import ShaderError
    from app.output import OutputError
    from app.renderer import RenderError
    from app.scene import SceneError

    _run.check()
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
    except (SceneError, ContextError, RenderError, UsageError, OutputError) as exc:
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
