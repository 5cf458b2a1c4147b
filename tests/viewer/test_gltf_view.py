"""`tlight view model.glb`: the viewer opens a glTF file on its own, as `tlight render`
does (a subprocess under Xvfb, as tests/viewer/test_viewer.py)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from PIL import Image

from tests.gltf_files import GltfFile

CLI = [sys.executable, "-m", "app.cli"]


def test_viewer_opens_a_glb(viewer_env, tmp_path) -> None:
    gltf = GltfFile()
    gltf.node(mesh=gltf.quad(2.0, gltf.material(pbrMetallicRoughness={
        "baseColorFactor": [0.9, 0.3, 0.2, 1.0], "metallicFactor": 0.0})))
    path = gltf.write(tmp_path / "quad.glb")
    common = ["--size", "32x24", "--frames", "3"]
    subprocess.run([*CLI, "view", str(path), *common, "--screenshot", str(tmp_path / "v.png")],
                   check=True, env=viewer_env, timeout=300)
    subprocess.run([*CLI, "render", str(path), *common, "-o", str(tmp_path / "r.exr"),
                    "--quiet"], check=True, env=viewer_env, timeout=300)
    view = np.asarray(Image.open(tmp_path / "v.png")).astype(int)
    render = np.asarray(Image.open(tmp_path / "r.png")).astype(int)
    assert view.shape == render.shape == (24, 32, 3)
    assert np.abs(view - render).max() <= 1
    # The framing camera has the red quad in the middle.
    red, green, _ = view[12, 16]
    assert red > green + 20, view[12, 16]
