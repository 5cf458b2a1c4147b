"""app/mesh_cache.py: a mesh file loaded before comes back identical without trimesh."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app import mesh_cache
from app.paths import SCENE_DIR
from app.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]


def _geometry(scene) -> list[tuple[np.ndarray, ...]]:
    return [(m.positions, m.normals, m.indices, m.uvs) for m in scene.meshes]


def _same(a, b) -> None:
    for mine, theirs in zip(a, b, strict=True):
        for x, y in zip(mine, theirs, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                assert x.dtype == y.dtype
                np.testing.assert_array_equal(x, y)


def test_cached_geometry_is_the_loaded_one(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TLIGHT_MESH_CACHE", "")  # off: trimesh every time
    scene = SCENE_DIR / "normalmap.toml"  # a mesh file with UVs
    loaded = _geometry(load_scene(scene))
    monkeypatch.setenv("TLIGHT_MESH_CACHE", str(tmp_path))
    stored = _geometry(load_scene(scene))
    assert list(tmp_path.glob("*.npz"))
    _same(stored, loaded)
    _same(_geometry(load_scene(scene)), loaded)  # from the cache
    assert any(uvs is not None for *_, uvs in loaded)


def test_a_second_load_imports_no_trimesh(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TLIGHT_MESH_CACHE", str(tmp_path))
    code = ("import sys; from app.scene import load_scene; "
            f"load_scene({str(SCENE_DIR / 'cornell.toml')!r}); "
            "print('trimesh' in sys.modules)")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=ROOT, check=True).stdout.strip() for _ in range(2)]
    assert runs == ["True", "False"]


def test_editing_the_file_or_its_material_library_loads_it_anew(tmp_path,
                                                                monkeypatch) -> None:
    monkeypatch.setenv("TLIGHT_MESH_CACHE", str(tmp_path / "cache"))
    obj = tmp_path / "quad.obj"
    obj.write_text("mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    (tmp_path / "quad.mtl").write_text("newmtl a\nKd 1 1 1\n")
    key = mesh_cache.cache_key(obj)
    (tmp_path / "quad.mtl").write_text("newmtl a\nKd 0 1 1\n")
    assert mesh_cache.cache_key(obj) != key
    key = mesh_cache.cache_key(obj)
    obj.write_text(obj.read_text().replace("v 1 1 0", "v 2 1 0"))
    assert mesh_cache.cache_key(obj) != key


@pytest.mark.parametrize("broken", ["", "not a number"])
def test_an_unreadable_entry_or_folder_falls_back_to_loading(tmp_path, monkeypatch,
                                                             broken: str) -> None:
    scene = load_scene(SCENE_DIR / "cornell.toml")
    path = next(SCENE_DIR.parent.joinpath("meshes/cornell").glob("cbox_back.obj"))
    folder = tmp_path / "cache"
    folder.mkdir()
    (folder / f"{path.stem}_{mesh_cache.cache_key(path)}.npz").write_text(broken)
    monkeypatch.setenv("TLIGHT_MESH_CACHE", str(folder))
    _same(_geometry(load_scene(SCENE_DIR / "cornell.toml")), _geometry(scene))
    file_in_the_way = tmp_path / "file"
    file_in_the_way.write_text("")
    monkeypatch.setenv("TLIGHT_MESH_CACHE", str(file_in_the_way / "sub"))  # cannot be made
    _same(_geometry(load_scene(SCENE_DIR / "cornell.toml")), _geometry(scene))
