"""`tlight bench --peers`: tlight's denoiser, traversal and start-up beside their peers.

Every round measures each quantity once, in the same order (SVGF, OIDN, tlight's closest-hit
rays, Embree's, tlight's shadow rays, Embree's, the first pixel), so that load from other
processes falls on all of them alike; each figure is the median over the rounds, and every
round's value is kept with the 1-minute load average read right after it.

- svgf_ms: every denoiser pass of the Cornell box's frame (scaling.DENOISER_PASSES: the
  temporal gradients where --temporal asvgf has them, temporal, variance, every a-trous
  step), GL timer queries, the median over the round's frames of a
  renderer kept warm across rounds (default settings, a static camera with its history).
- oidn_ms: pyoidn (OIDN's RT filter, HDR, colour + albedo + normal of a 1-spp rgb frame of
  the same scene and size), wall clock of the call, median over the round's calls; the first
  call (device and filter creation) is left out.
- closest_mrays / shadow_mrays: shaders/tests/bvh_trace.comp in Sponza (app/bench/rays.py),
  rays over the wall clock of a dispatch with glFinish (llvmpipe's timer query reports ~0
  for a compute dispatch; see rays.pick_timing).
- embree_closest_mrays / embree_shadow_mrays: embreex on the same rays and triangles, the
  wall clock of its single-ray loop (rtcIntersect1 / rtcOccluded1; embreex holds the GIL,
  so one thread).
- first_pixel_s: a fresh `python -m app.cli render cornell.toml --frames 1 --quiet -o X.exr`
  (the scene's own size) from spawning the process to its exit: import, scene load, GL
  context, shader compilation, one frame, its readback and the EXR + PNG written. An untimed
  identical run before the first round warms Mesa's shader disk cache, tlight's mesh cache
  (app/mesh_cache.py), Python's bytecode cache and the file cache. The bytecode cache is
  warm as in any installed Python program: the child runs without PYTHONDONTWRITEBYTECODE
  (which this sandbox's environment sets, so that every run would recompile tlight's
  modules) and keeps its cache in the run's work folder (PYTHONPYCACHEPREFIX), never in the
  checkout.
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.bench.rays import (
    SPONZA_PATH,
    Tracer,
    closest_rays,
    load_triangles,
    pack_rays,
    shadow_rays,
)
from app.bench.report import update_readme
from app.bench.scaling import DENOISER_PASSES, frame_memory
from app.bvh import build_bvh
from app.gl.context import describe
from app.output import write_text
from app.paths import shipped_scene
from app.renderer import Renderer
from app.scene import load_scene

KEYS = {  # key -> unit, as `tlight bench --peers` reports them
    "svgf_ms": "ms", "oidn_ms": "ms", "closest_mrays": "Mrays/s", "shadow_mrays": "Mrays/s",
    "embree_closest_mrays": "Mrays/s", "embree_shadow_mrays": "Mrays/s", "first_pixel_s": "s"}


@dataclass(frozen=True)
class PeerPlan:
    side: int          # image side for svgf_ms and oidn_ms
    rounds: int
    frames: int        # SVGF frames and OIDN calls per round
    ray_side: int      # rays = ray_side ** 2

    @classmethod
    def of(cls, quick: bool) -> PeerPlan:
        return cls(64, 1, 2, 32) if quick else cls(256, 5, 5, 256)


def _missing(module: str) -> str | None:
    """Why an optional peer cannot run (None when it can)."""
    try:
        __import__(module)
    except ImportError as exc:
        return f"{module} not installed ({exc}); `pip install tlight[peer]` adds it"
    return None


class _Svgf:
    """A warm renderer of the Cornell box; each call renders `frames` more frames."""

    def __init__(self, ctx, side: int, **changes: object) -> None:
        scene = load_scene(shipped_scene("cornell"))
        settings = dataclasses.replace(scene.settings, width=side, height=side, **changes)
        self.renderer = Renderer(ctx, scene, settings)
        self.renderer.run(2)  # JIT and uploads, then a history for the static camera
        self.denoiser = {spec.name for spec in self.renderer.plan.passes
                         if spec.kind in DENOISER_PASSES}

    def __call__(self, frames: int) -> float:
        timers = self.renderer.timers
        timers.clear()
        for _ in range(frames):
            self.renderer.render(0.0)
        passes = timers.median_ms(skip_warmup=False)
        return sum(v for k, v in passes.items() if k in self.denoiser)

    def release(self) -> None:
        self.renderer.release()


def _oidn_inputs(ctx, side: int) -> dict[str, np.ndarray]:
    """Colour, albedo and normal of one noisy 1-spp rgb frame of the Cornell box."""
    scene = load_scene(shipped_scene("cornell"))
    settings = dataclasses.replace(scene.settings, width=side, height=side, encoding="rgb",
                                   denoise="none")
    renderer = Renderer(ctx, scene, settings, jitter=False)
    try:
        renderer.run(1)
        layers = renderer.layers()
    finally:
        renderer.release()
    return {k: np.ascontiguousarray(layers[layer][0], np.float32)
            for k, layer in (("color", "beauty"), ("albedo", "albedo"), ("normal", "normal"))}


def _oidn(images: dict[str, np.ndarray], calls: int) -> float:
    import pyoidn

    times = []
    for _ in range(calls):
        start = time.perf_counter()
        pyoidn.denoise(images["color"], albedo=images["albedo"], normal=images["normal"],
                       hdr=True)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


class _Embree:
    def __init__(self, triangles: np.ndarray) -> None:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.scene = rtcore_scene.EmbreeScene()
        self.mesh = TriangleMesh(self.scene, np.ascontiguousarray(triangles, np.float32))
        tiny = np.zeros((1, 3), np.float32)
        self.scene.run(tiny, tiny + np.float32([0.0, 0.0, 1.0]))  # commits: builds its BVH

    def run(self, origins: np.ndarray, dirs: np.ndarray, t_max: np.ndarray | None,
            ) -> tuple[float, np.ndarray]:
        """Seconds and, per ray, the hit's triangle (-1: miss) or, with t_max (a shadow
        ray), whether anything blocks it (0) or not (-1)."""
        origins = np.ascontiguousarray(origins, np.float32)
        dirs = np.ascontiguousarray(dirs, np.float32)
        start = time.perf_counter()
        if t_max is None:
            result = self.scene.run(origins, dirs)
        else:
            result = self.scene.run(origins, dirs, dists=np.ascontiguousarray(t_max, np.float32),
                                    query="OCCLUDED")
        return time.perf_counter() - start, np.asarray(result)


def _first_pixel(work: Path) -> float:
    """Seconds from spawning `tlight render cornell.toml --frames 1` to its exit."""
    command = [sys.executable, "-m", "app.cli", "render", str(shipped_scene("cornell")),
               "--frames", "1", "--quiet", "-o", str(work / "first_pixel.exr")]
    root = str(Path(__file__).resolve().parents[2])  # this checkout's `app`, not another's
    env = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
    env |= {"PYTHONPATH": os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])]),
            "PYTHONPYCACHEPREFIX": str(work / "pycache")}
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"first_pixel_s: {' '.join(command)} failed: {done.stderr.strip()}")
    return seconds


def run_peers(ctx, out: Path, quick: bool, command: str, readme: Path | None = None) -> Path:
    """Measures KEYS, writes out/peers.json and out/peers.md (and the table into readme's
    peers section); returns peers.md."""
    plan = PeerPlan.of(quick)
    skipped = {key: why for keys, why in (
        (("oidn_ms",), _missing("pyoidn")),
        (("embree_closest_mrays", "embree_shadow_mrays"), _missing("embreex")))
        if why for key in keys}
    for key, why in skipped.items():
        print(f"tlight bench --peers: {key} skipped: {why}", file=sys.stderr)

    triangles = load_triangles(SPONZA_PATH)
    bvh_start = time.perf_counter()
    bvh = build_bvh(triangles)
    bvh_build_s = time.perf_counter() - bvh_start
    n = plan.ray_side ** 2
    origins, dirs = closest_rays(n)
    tracer = Tracer(ctx, bvh)
    svgf = _Svgf(ctx, plan.side)
    embree = _Embree(triangles) if "embree_closest_mrays" not in skipped else None
    oidn_images = _oidn_inputs(ctx, plan.side) if "oidn_ms" not in skipped else None
    if oidn_images is not None:
        _oidn(oidn_images, 1)  # device and filter creation
    work = Path(tempfile.mkdtemp(prefix="tlight_peers_"))
    _first_pixel(work)  # warms the shader disk cache and the bytecode cache

    # The shadow rays start at tlight's closest hits: one set for both tracers, every round.
    _, closest = tracer.run(pack_rays(origins, dirs, np.full(n, np.inf)), closest=True,
                            dispatches=1)
    shadow_origins, shadow_dirs, shadow_t = shadow_rays(origins, dirs, closest[:, 0])
    closest_packed = pack_rays(origins, dirs, np.full(n, np.inf))
    shadow_packed = pack_rays(shadow_origins, shadow_dirs, shadow_t)
    hits: dict[str, np.ndarray] = {}

    def tlight_rays(packed: bytes, kind: str) -> float:
        timing, result = tracer.run(packed, closest=kind == "closest", dispatches=1)
        hits[kind] = (result[:, 1].view(np.int32) if kind == "closest"
                      else np.where(result[:, 3].view(np.uint32) == 1, 0, -1))
        return n / timing["seconds"] * 1e-6

    def embree_rays(kind: str) -> float:
        seconds, result = (embree.run(origins, dirs, None) if kind == "closest"
                           else embree.run(shadow_origins, shadow_dirs, shadow_t))
        hits[f"embree_{kind}"] = result
        return n / seconds * 1e-6

    steps: dict[str, Callable[[], float]] = {
        "svgf_ms": lambda: svgf(plan.frames),
        "oidn_ms": lambda: _oidn(oidn_images, plan.frames),
        "closest_mrays": lambda: tlight_rays(closest_packed, "closest"),
        "embree_closest_mrays": lambda: embree_rays("closest"),
        "shadow_mrays": lambda: tlight_rays(shadow_packed, "shadow"),
        "embree_shadow_mrays": lambda: embree_rays("shadow"),
        "first_pixel_s": lambda: _first_pixel(work),
    }
    rounds: list[dict[str, dict[str, float]]] = []
    try:
        for _ in range(plan.rounds):
            measured = {}
            for key, step in steps.items():
                if key not in skipped:
                    measured[key] = {"value": step(), "load": os.getloadavg()[0]}
            rounds.append(measured)
    finally:
        svgf.release()
        tracer.release()
    results = {key: (statistics.median(r[key]["value"] for r in rounds)
                     if key not in skipped else None) for key in KEYS}
    agreement = ({kind: float((hits[kind] == hits[f"embree_{kind}"]).mean())
                  for kind in ("closest", "shadow")} if embree is not None else None)
    # Issue 15's memory figures beside its times: the default t/fp16 frame (no stage layers).
    memory = frame_memory(ctx, load_scene(shipped_scene("cornell")),
                          {"encoding": "t", "precision": "fp16"})
    report = {
        "command": command, "device": describe(ctx), "cpu_count": os.cpu_count(),
        "memory_per_pixel": memory,
        "image": f"{plan.side}x{plan.side}", "rounds": plan.rounds,
        "frames_per_round": plan.frames, "rays": n,
        "sponza_triangles": len(triangles), "bvh_build_s": bvh_build_s,
        "closest_hit_fraction": float((hits["closest"] >= 0).mean()),
        "shadow_blocked_fraction": float((hits["shadow"] == 0).mean()),
        "embree_agreement": agreement, "units": KEYS, "skipped": skipped,
        **results, "ratios": paired_ratios(rounds, skipped), "per_round": rounds,
    }
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "peers.json", json.dumps(report, indent=1) + "\n")
    table = peers_table(report)
    write_text(out / "peers.md", "\n".join(table) + "\n")
    if readme is not None:
        update_readme(readme, table[2:], command, section="peers")  # no title line
    return out / "peers.md"


# The ratios issue 15 states its targets in, each tlight's figure over its peer's.
RATIOS = (("svgf_ms", "oidn_ms"), ("closest_mrays", "embree_closest_mrays"),
          ("shadow_mrays", "embree_shadow_mrays"))


def paired_ratios(rounds: list[dict[str, dict[str, float]]], skipped: dict[str, str]
                  ) -> dict[str, dict[str, object] | None]:
    """Per RATIOS pair, the ratio in each round (the two measured back to back, so a
    change of the machine's speed between rounds cancels: docs/bench/atrous_kernel.md
    "Stop 24") and their median; None where a peer was skipped."""
    ratios: dict[str, dict[str, object] | None] = {}
    for mine, theirs in RATIOS:
        if mine in skipped or theirs in skipped:
            ratios[f"{mine}/{theirs}"] = None
            continue
        each = [r[mine]["value"] / r[theirs]["value"] for r in rounds]
        ratios[f"{mine}/{theirs}"] = {"median": statistics.median(each), "per_round": each}
    return ratios


def _ratio(report: dict, mine: str, theirs: str) -> str:
    ratio = report["ratios"][f"{mine}/{theirs}"]
    if ratio is None:
        return "-"
    each = ", ".join(f"{r:.2f}" for r in ratio["per_round"])
    return (f"{ratio['median']:.2f} (the median of the rounds' {each}; of the medians "
            f"{report[mine] / report[theirs]:.2f})")


def peers_table(report: dict) -> list[str]:
    """peers.md: the command, the medians with every round's value and load, the ratios."""
    lines = [f"# tlight and its peers ({report['device']}, {report['cpu_count']} CPUs)", "",
             f"Made by `{report['command']}`: {report['rounds']} interleaved round(s), "
             f"medians; SVGF and OIDN at {report['image']}, {report['frames_per_round']} "
             f"frames/calls per round; {report['rays']} rays in Sponza "
             f"({report['sponza_triangles']} triangles, tlight's BVH built in "
             f"{report['bvh_build_s']:.2f} s). Definitions: app/bench/peers.py.", "",
             "| key | median | unit | per round (1-min load average) |", "|---|---|---|---|"]
    for key, unit in KEYS.items():
        if report[key] is None:
            lines.append(f"| {key} | - | {unit} | skipped: {report['skipped'][key]} |")
            continue
        rounds = ", ".join(f"{r[key]['value']:.3g} ({r[key]['load']:.2f})"
                           for r in report["per_round"])
        lines.append(f"| {key} | {report[key]:.3g} | {unit} | {rounds} |")
    agreement, memory = report["embree_agreement"], report["memory_per_pixel"]
    lines += ["", *(f"- {mine} / {theirs} = {_ratio(report, mine, theirs)}"
                    for mine, theirs in RATIOS),
              f"- closest hits: {report['closest_hit_fraction']:.1%} of the rays; shadow rays "
              f"blocked: {report['shadow_blocked_fraction']:.1%}",
              "- the same hits as Embree (same triangle or both miss; same blocked or not): "
              + (f"closest {agreement['closest']:.2%}, shadow {agreement['shadow']:.2%}"
                 if agreement else "(Embree skipped)"),
              f"- memory per pixel, the Cornell box's default t/fp16 frame (the bench's "
              f"memory table, docs/memory.md): {memory['all_bytes']:g} bytes, of them "
              f"{memory['denoiser_bytes']:g} the signal's and the denoiser's own"]
    return lines
