"""The bench's ground truth: the unbiased rgb encoding accumulated in two independent halves,
whose difference measures the reference's own noise, plus t's accumulation (each encoding's
converged bias). t shares the first half's seeds: the same rays and the same samples, only
encoded differently, so the noise common to both cancels in their difference and the bias is
measured at a precision no independent accumulation of these many samples reaches (where
N = Ng the exact projection's luma equals rgb's sample for sample). `refine` doubles the
samples of all three; the bench refines until the noise is far below every error it scores.
Cached on disk per scene, size and renderer.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app import __version__, tmath
from app.metrics import rel_mse
from app.paths import SHADER_DIR
from app.renderer import Renderer
from app.scene import Scene
from app.settings import RenderSettings
from app.shared import PROJECTIONS, SH_IRRADIANCES

# Lighting samples per pixel in one reference frame: per sample, 4 per dispatch is 7% faster
# than 1 (llvmpipe, Cornell box 256x256) and the estimator is the same.
SPP_PER_FRAME = 4
# The two halves of the truth; t for the biases, with the scene's chroma weighting and with
# the document's (so that the document's T is measured as written).
STREAMS = ("rgb_a", "rgb_b", "t", "t_document")
# Chunk k of rgb_a, t and t_document uses SEED_BASE + 3k, rgb_b SEED_BASE + 3k + 1.
SEED_BASE = 1001
T_LAYERS = ("T.v_I", "T.CoCg", "normal", "normal_geometric")
# Modules that cannot change a pixel: editing the report or the CLI keeps the cache.
NOT_RENDERING = ("bench", "cli.py", "viewer")


def renderer_version() -> str:
    """Changes whenever a shader or the Python that renders changes."""
    digest = hashlib.sha256(__version__.encode())
    package = Path(__file__).parent
    for root in (SHADER_DIR, package):
        for path in sorted(root.rglob("*")):
            if root == package and path.relative_to(package).parts[0] in NOT_RENDERING:
                continue
            if path.suffix in (".glsl", ".comp", ".vert", ".frag", ".py"):
                digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_key(scene: Scene, size: tuple[int, int]) -> str:
    digest = hashlib.sha256(scene.path.read_bytes())
    digest.update(f"{size}{renderer_version()}".encode())
    return digest.hexdigest()[:16]


def irradiance_with_projection(layers: dict[str, np.ndarray], encoding: str,
                               projection: str, chroma: str,
                               sh_irradiance: str | None = None) -> np.ndarray:
    """The T signal of rendered layers (T.v_I, T.CoCg, normals), accumulated with `chroma`,
    evaluated as irradiance with another encoding's projection (not motion reprojection):
    t and sh store the same signal, so one accumulation serves both. `projection` is t's,
    `sh_irradiance` sh's (None: the setting's default)."""
    signal = tmath.T(layers["T.v_I"].astype(np.float64), layers["T.CoCg"].astype(np.float64))
    return tmath.signal_irradiance(signal, layers["normal"], layers["normal_geometric"],
                                   encoding, projection, chroma,
                                   sh_irradiance=sh_irradiance or RenderSettings.sh_irradiance)


@dataclass
class Reference:
    path: Path                       # the cache file
    time: float                      # animation time
    spp: int                         # samples per pixel in each stream
    chunks: int                      # accumulations merged per stream (seeds used)
    beauty_halves: np.ndarray        # (2, H, W, 3)
    irradiance_halves: np.ndarray    # (2, H, W, 3)
    t_layers: dict[str, np.ndarray]  # t's accumulation: T_LAYERS
    t_document_layers: dict[str, np.ndarray]  # the same with the document's chroma
    chroma: str                      # t_layers' chroma weighting
    covered: np.ndarray              # (H, W) pixels with geometry
    flicker_beauty: list[np.ndarray] = field(default_factory=list)

    @property
    def beauty(self) -> np.ndarray:
        return self.beauty_halves.mean(axis=0)

    @property
    def irradiance(self) -> np.ndarray:
        return self.irradiance_halves.mean(axis=0)

    def noise(self, quantity: str) -> float:
        """The relMSE of the truth itself, "beauty" or "irradiance": independent halves give
        relMSE(a, b) ~ 2 var(half) ~ 4 var(mean of both)."""
        a, b = getattr(self, f"{quantity}_halves")
        return rel_mse(a[self.covered], b[self.covered]) / 4

    def converged(self) -> dict[str, np.ndarray]:
        """Each encoding's own converged lighting: "rgb", "sh", "t/<projection>" (with the
        scene's chroma weighting) and "t/document as written" (the document's chroma)."""
        layers, chroma = self.t_layers, self.chroma
        return {"rgb": self.irradiance,
                "sh": irradiance_with_projection(layers, "sh", "document", chroma),
                **{f"sh/{k}": irradiance_with_projection(layers, "sh", "document", chroma, k)
                   for k in SH_IRRADIANCES if k != RenderSettings.sh_irradiance},
                **{f"t/{p}": irradiance_with_projection(layers, "t", p, chroma)
                   for p in PROJECTIONS},
                "t/document as written": irradiance_with_projection(
                    self.t_document_layers, "t", "document", "document")}

    def biases(self) -> dict[str, float]:
        """Each encoding's converged bias, lighting relMSE against the truth's first half
        (the same samples: see the module's docstring); rgb's is 0 by construction."""
        paired = self.irradiance_halves[0][self.covered]
        return {k: rel_mse(v[self.covered], paired) for k, v in self.converged().items()
                if k != "rgb"}

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, time=self.time, spp=self.spp, chunks=self.chunks,
                            beauty_halves=self.beauty_halves,
                            irradiance_halves=self.irradiance_halves, covered=self.covered,
                            chroma=self.chroma,
                            **{f"t_{k}": v for k, v in self.t_layers.items()},
                            **{f"t_document_{k}": v for k, v in self.t_document_layers.items()},
                            **{f"flicker_{i}": f for i, f in enumerate(self.flicker_beauty)})
        tmp.replace(self.path)


def _accumulated(ctx, scene: Scene, size, spp: int, time: float, seed: int,
                 encoding: str, chroma: str | None = None) -> dict[str, np.ndarray]:
    settings = dataclasses.replace(scene.settings, width=size[0], height=size[1],
                                   encoding=encoding, seed=seed, precision="fp32",
                                   spp=SPP_PER_FRAME,
                                   chroma=chroma or scene.settings.chroma)
    # Pixel centres, unjittered: the truth of the real-time path, which samples them (and
    # the mean of T, projected once, is then each t projection's converged image).
    renderer = Renderer(ctx, scene, settings, accumulate=True, jitter=False)
    try:
        renderer.run(max(spp // SPP_PER_FRAME, 1), time=time)
        return {k: v for k, (v, _) in renderer.layers().items()}
    finally:
        renderer.release()


def _chunk(ctx, scene: Scene, size, spp: int, time: float, chunk: int) -> list[dict]:
    seeds = {"rgb_a": 0, "rgb_b": 1, "t": 0, "t_document": 0}  # t paired with rgb_a
    return [_accumulated(ctx, scene, size, spp, time, SEED_BASE + 3 * chunk + seeds[name],
                         "rgb" if name.startswith("rgb") else "t",
                         "document" if name == "t_document" else None) for name in STREAMS]


def reference(ctx, scene: Scene, size, spp: int, time: float, cache: Path,
              flicker_times: list[float]) -> Reference:
    """The cached reference with at least `spp` samples per stream (rendered or extended)."""
    path = cache / f"{scene.path.stem}_{size[0]}x{size[1]}_{cache_key(scene, size)}.npz"
    if path.exists():
        data = np.load(path)
        ref = Reference(path, float(data["time"]), int(data["spp"]), int(data["chunks"]),
                        data["beauty_halves"], data["irradiance_halves"],
                        {k: data[f"t_{k}"] for k in T_LAYERS},
                        {k: data[f"t_document_{k}"] for k in T_LAYERS}, str(data["chroma"]),
                        data["covered"],
                        [data[f"flicker_{i}"] for i in range(len(flicker_times))])
        while ref.spp < spp:
            ref = refine(ctx, scene, ref)
        return ref
    spp = max(spp // SPP_PER_FRAME, 1) * SPP_PER_FRAME
    a, b, t, t_document = _chunk(ctx, scene, size, spp, time, 0)
    # One seed for every flicker time: common random numbers, so the reference sequence's
    # frame-to-frame change is the scene's, not its noise's.
    flicker = [_accumulated(ctx, scene, size, max(spp // 4, 64), ft, SEED_BASE - 1,
                            "rgb")["beauty"] for ft in flicker_times]
    ref = Reference(path, time, spp, 1, np.stack([a["beauty"], b["beauty"]]),
                    np.stack([a["irradiance"], b["irradiance"]]),
                    {k: t[k] for k in T_LAYERS}, {k: t_document[k] for k in T_LAYERS},
                    scene.settings.chroma, a["mesh_id"][..., 0] >= 0, flicker)
    ref.save()
    return ref


def refine(ctx, scene: Scene, ref: Reference) -> Reference:
    """Doubles the samples of every stream with fresh seeds (an equal-weight merge of two
    independent accumulations of ref.spp samples each), and saves it."""
    size = (ref.covered.shape[1], ref.covered.shape[0])
    a, b, t, t_document = _chunk(ctx, scene, size, ref.spp, ref.time, ref.chunks)

    def merged_t(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> dict:
        return {k: (old[k] + new[k]) / 2 if k.startswith("T.") else old[k] for k in T_LAYERS}

    merged = dataclasses.replace(
        ref, spp=2 * ref.spp, chunks=ref.chunks + 1,
        beauty_halves=(ref.beauty_halves + np.stack([a["beauty"], b["beauty"]])) / 2,
        irradiance_halves=(ref.irradiance_halves
                           + np.stack([a["irradiance"], b["irradiance"]])) / 2,
        t_layers=merged_t(ref.t_layers, t),
        t_document_layers=merged_t(ref.t_document_layers, t_document))
    merged.save()
    return merged
