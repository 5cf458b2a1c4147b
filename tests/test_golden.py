"""Golden images at 64x64 with a fixed seed: each shipped scene with 8 frames accumulated in
T space, and the Cornell box and the normal-mapped scene after 16 frames of SVGF.

Regenerate (after a deliberate change; explain it in the commit):
    scripts/test.sh tests/test_golden.py --regenerate-goldens
On failure the rendered EXR and a diff PNG go to tests/_failures/.

Tolerances: the same llvmpipe through EGL or OSMesa gives the same bits, but another driver
(a GPU) traces slightly different paths, so images are compared after a 4x4 box filter
(noise down 4x) by relMSE = mean((a - b)^2 / (b^2 + 0.01)) and by the image means.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.metrics import rel_mse
from app.output import read_exr, read_layer, tonemap, write_exr, write_png
from app.paths import SCENE_DIR
from tests.helpers import render_layers

GOLDEN_DIR = Path(__file__).parent / "golden"
FAILURE_DIR = Path(__file__).parent / "_failures"
SIZE = 64
# golden -> (scene, accumulate (8 frames) or SVGF (16 frames), animation time,
#            max relMSE after 4x4 filtering, max relative error of the mean)
CASES = {
    "cornell": ("cornell", True, 0.0, 0.01, 0.02),
    "sponza": ("sponza", True, 0.0, 0.02, 0.03),
    "normalmap": ("normalmap", True, 0.0, 0.01, 0.02),
    "animated": ("animated", True, 1.0, 0.01, 0.02),
    "helmet": ("helmet", True, 0.0, 0.01, 0.02),
    "truck": ("truck", True, 0.0, 0.01, 0.02),
    "spot": ("spot", True, 0.0, 0.01, 0.02),
    "cornell_svgf": ("cornell", False, 0.0, 0.01, 0.02),
    "normalmap_svgf": ("normalmap", False, 0.0, 0.01, 0.02),
}


def _box4(image: np.ndarray) -> np.ndarray:
    h, w, c = image.shape
    return image.reshape(h // 4, 4, w // 4, 4, c).mean(axis=(1, 3))


@pytest.mark.parametrize("golden", sorted(CASES))
def test_golden(ctx, request, golden: str) -> None:
    scene, accumulate, time, max_rel_mse, max_mean_error = CASES[golden]
    layers = render_layers(ctx, SCENE_DIR / f"{scene}.toml", accumulate=accumulate,
                           time=time if accumulate else None, width=SIZE, height=SIZE,
                           frames=8 if accumulate else 16, seed=7)
    beauty = layers["beauty"]
    golden_path = GOLDEN_DIR / f"{golden}.exr"
    if request.config.getoption("--regenerate-goldens"):
        write_exr(golden_path, {"beauty": (beauty, None)})
        pytest.skip(f"regenerated {golden_path}")
    assert golden_path.exists(), f"{golden_path} missing: run with --regenerate-goldens"
    reference = read_layer(read_exr(golden_path), "beauty")
    assert np.isfinite(beauty).all()
    error = rel_mse(_box4(beauty), _box4(reference))
    mean_error = float(np.max(np.abs(beauty.mean(axis=(0, 1)) / reference.mean(axis=(0, 1))
                                  - 1)))
    if error > max_rel_mse or mean_error > max_mean_error:
        FAILURE_DIR.mkdir(exist_ok=True)
        write_exr(FAILURE_DIR / f"{golden}.exr", {"beauty": (beauty, None)})
        diff = np.abs(beauty - reference).sum(axis=-1, keepdims=True).repeat(3, axis=-1)
        write_png(FAILURE_DIR / f"{golden}_diff.png", tonemap(diff * 4.0))
        write_png(FAILURE_DIR / f"{golden}_actual.png", tonemap(beauty))
    assert error <= max_rel_mse, f"{golden}: relMSE {error:.4g} > {max_rel_mse} ({FAILURE_DIR})"
    assert mean_error <= max_mean_error, f"{golden}: mean off by {mean_error:.2%}"
