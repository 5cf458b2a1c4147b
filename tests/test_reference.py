"""The bench's ground truth (app/reference.py): independent halves, refinement by doubling,
the cache, and the refinement loop's stopping rule (app/bench/run.py converge)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from tqdm import tqdm

from app import reference
from app.bench import run as bench
from app.paths import SCENE_DIR
from app.scene import load_scene
from app.settings import RenderSettings

SIZE = (24, 24)


def pcg_hash(v: np.ndarray) -> np.ndarray:
    """numpy mirror of shaders/include/rng.glsl pcg_hash."""
    v = v.astype(np.uint64)
    state = (v * 747796405 + 2891336453) & 0xFFFFFFFF
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & 0xFFFFFFFF
    return (word >> 22) ^ word


def test_reference_streams_never_share_random_numbers() -> None:
    """rng_init hashes frame ^ pcg_hash(seed): two (frame, seed) pairs give one stream only if
    their frames differ by the xor of the seeds' hashes, so that xor must exceed any frame."""
    seeds = [reference.SEED_BASE - 1, RenderSettings().seed,
             *(reference.SEED_BASE + 3 * chunk + s for chunk in range(16) for s in range(3))]
    hashes = pcg_hash(np.array(seeds))
    xor = hashes[:, None] ^ hashes[None, :]
    assert xor[~np.eye(len(seeds), dtype=bool)].min() > 2 ** 16  # frames per accumulation


@pytest.fixture(scope="module")
def cornell():
    return load_scene(SCENE_DIR / "cornell.toml")


def test_refine_merges_a_fresh_chunk_with_equal_weight(ctx, cornell, tmp_path) -> None:
    ref = reference.reference(ctx, cornell, SIZE, 8, 0.0, tmp_path, [])
    assert (ref.spp, ref.chunks) == (8, 1)
    refined = reference.refine(ctx, cornell, ref)
    assert (refined.spp, refined.chunks) == (16, 2)
    # Chunk 1: rgb_a and t accumulated with seed SEED_BASE + 3, rgb_b with SEED_BASE + 4.
    a, b, t = (reference._accumulated(ctx, cornell, SIZE, 8, 0.0, reference.SEED_BASE + 3 + s,
                                      encoding) for s, encoding in ((0, "rgb"), (1, "rgb"),
                                                                    (0, "t")))
    np.testing.assert_allclose(refined.beauty_halves[0], (ref.beauty_halves[0] + a["beauty"]) / 2,
                               rtol=1e-6)
    np.testing.assert_allclose(refined.irradiance_halves[1],
                               (ref.irradiance_halves[1] + b["irradiance"]) / 2, rtol=1e-6)
    np.testing.assert_allclose(refined.t_layers["T.v_I"], (ref.t_layers["T.v_I"] + t["T.v_I"]) / 2,
                               rtol=1e-6)
    # Fresh seeds: the new chunk is not the old one again.
    assert not np.allclose(a["beauty"], ref.beauty_halves[0])
    # Four times the samples: the measured noise falls (1/spp expected; heavy-tailed here).
    more = reference.refine(ctx, cornell, refined)
    for quantity in ("beauty", "irradiance"):
        assert 1.5 < ref.noise(quantity) / more.noise(quantity) < 10, quantity


def test_the_bias_is_measured_on_the_same_samples(ctx, cornell, tmp_path) -> None:
    """t shares the first half's random numbers: where N = Ng (the Cornell box has no normal
    maps) the exact projection with the irradiance chroma is rgb's sample for sample, every
    channel, so its paired bias is far below the noise an independent accumulation adds."""
    ref = reference.reference(ctx, cornell, SIZE, 8, 0.0, tmp_path, [])
    assert ref.chroma == "irradiance"
    converged = ref.converged()
    flat = ref.covered & (np.abs(ref.t_layers["normal"] - ref.t_layers["normal_geometric"])
                          .max(axis=-1) < 1e-4)
    assert flat.mean() > 0.3
    np.testing.assert_allclose(converged["t/hemisphere_ring"][flat],
                               ref.irradiance_halves[0][flat],
                               rtol=1e-3, atol=1e-6)  # fp32 sums in another order
    biases = ref.biases()
    assert "rgb" not in biases
    assert biases["t/hemisphere_ring"] < ref.noise("irradiance") / 10
    assert biases["t/document as written"] > 10 * biases["t/hemisphere_ring"]


def test_the_cache_is_reused_and_extended(ctx, cornell, tmp_path, monkeypatch) -> None:
    first = reference.reference(ctx, cornell, SIZE, 8, 0.0, tmp_path, [])
    calls: list[int] = []
    real = reference._accumulated

    def counting(*args, **kwargs):
        calls.append(args[3])
        return real(*args, **kwargs)

    monkeypatch.setattr(reference, "_accumulated", counting)
    again = reference.reference(ctx, cornell, SIZE, 8, 0.0, tmp_path, [])
    assert calls == [] and np.array_equal(again.beauty_halves, first.beauty_halves)
    bigger = reference.reference(ctx, cornell, SIZE, 16, 0.0, tmp_path, [])
    assert calls == [8] * 4 and bigger.spp == 16  # one doubling of the four streams, saved
    assert reference.reference(ctx, cornell, SIZE, 16, 0.0, tmp_path, []).chunks == 2
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_renderer_version_ignores_the_report_and_cli_only(monkeypatch) -> None:
    version = reference.renderer_version()
    real = Path.read_bytes

    def edited(name: str):
        def read_bytes(path: Path) -> bytes:
            return real(path) + (b"# edited" if path.name == name else b"")
        return read_bytes

    for name, changes in (("report.py", False), ("cli.py", False), ("renderer.py", True),
                          ("app.py", False), ("lighting.comp", True), ("t_encoding.glsl", True)):
        monkeypatch.setattr(Path, "read_bytes", edited(name))
        assert (reference.renderer_version() != version) == changes, name
    monkeypatch.undo()


def synthetic_truth(noise: float, spp: int = 4) -> reference.Reference:
    """A flat truth of 1.0 whose halves differ so that noise() is `noise` within 20%."""
    shape = (8, 8, 3)
    offset = np.sqrt(noise * 4)
    halves = np.stack([np.full(shape, 1.0 + offset / 2), np.full(shape, 1.0 - offset / 2)])
    return reference.Reference(Path("unused.npz"), 0.0, spp, 1, halves, halves.copy(), {}, {},
                               "irradiance",
                               np.ones(shape[:2], bool))


def test_converge_stops_at_the_margin_or_the_cap(monkeypatch) -> None:
    # One configuration 1e-2 (relMSE) off the truth on both quantities.
    rendered = [bench.Rendered({}, np.full((8, 8, 3), 1.1), np.full((8, 8, 3), 1.1))]
    refined: list[int] = []

    def fake_refine(ctx, scene, truth):
        refined.append(truth.spp)
        return synthetic_truth(truth.noise("beauty") / 2, 2 * truth.spp)

    monkeypatch.setattr(bench, "refine", fake_refine)
    scene = dataclasses.make_dataclass("S", [("path", Path)])(Path("x.toml"))
    progress = tqdm(disable=True)
    error = 0.1 ** 2 / 1.01  # the relMSE of 1.1 against 1.0
    done = bench.converge(None, scene, synthetic_truth(error / 2), rendered, 4096, progress)
    assert refined == [4, 8, 16]  # noise error/2, /4, /8, then /16: the first under /10
    assert min(bench.noise_ratios(done, rendered).values()) >= bench.NOISE_MARGIN
    refined.clear()
    capped = bench.converge(None, scene, synthetic_truth(error / 2), rendered, 16, progress)
    assert refined == [4, 8] and capped.spp == 16
