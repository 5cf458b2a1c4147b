"""The geometry of mesh files as it was last loaded, kept as .npz files: importing trimesh
(with scipy and networkx) is about half a second, most of tlight's start-up, and a scene
that loads the same files again needs none of it.

An entry is keyed by the mesh file's bytes, those of the material libraries an OBJ names
(trimesh's visuals, hence UVs, follow them), the loader's source (app/scene.py,
app/primitives.py, this module) and the installed trimesh, so changing any of them loads the
file anew. Only successful loads are stored; a file's errors are always trimesh's. Where the cache
folder cannot be written, files are loaded as if there were none.

The folder: $TLIGHT_MESH_CACHE if set (an empty value turns the cache off), else
$XDG_CACHE_HOME/tlight/meshes or ~/.cache/tlight/meshes.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import zipfile
from collections.abc import Callable
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from app.primitives import Geometry

_LOADER = [Path(__file__).with_name(n) for n in ("scene.py", "primitives.py", "mesh_cache.py")]
_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", re.MULTILINE)


def cache_folder() -> Path | None:
    """Where entries live; None when $TLIGHT_MESH_CACHE is set empty or there is no home
    folder (no cache)."""
    configured = os.environ.get("TLIGHT_MESH_CACHE")
    if configured is not None:
        return Path(configured) if configured else None
    try:
        base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    except RuntimeError:  # no home folder to be found: no cache
        return None
    return Path(base) / "tlight" / "meshes"


def cache_key(path: Path) -> str:
    data = path.read_bytes()
    digest = hashlib.sha256(data)
    if path.suffix.lower() == ".obj":
        for name in _MTLLIB.findall(data):
            library = path.parent / name.decode("utf-8", "replace")
            digest.update(library.read_bytes() if library.is_file() else b"missing")
    for source in _LOADER:
        digest.update(source.read_bytes())
    # The installed trimesh, without importing it (or its metadata, 50 ms): its package's
    # __init__.py, which a reinstall rewrites.
    spec = find_spec("trimesh")
    stat = Path(spec.origin).stat() if spec is not None and spec.origin else None
    digest.update(f"{spec and spec.origin} {stat and (stat.st_size, stat.st_mtime_ns)}".encode())
    return digest.hexdigest()[:24]


def cached_geometry(path: Path, load: Callable[[], Geometry]) -> Geometry:
    """The file's geometry from the cache, or from load() (then stored)."""
    folder = cache_folder()
    if folder is None:
        return load()
    entry = folder / f"{path.stem}_{cache_key(path)}.npz"
    try:
        with np.load(entry) as stored:
            return Geometry(positions=stored["positions"], normals=stored["normals"],
                            uvs=stored["uvs"] if "uvs" in stored else None,
                            indices=stored["indices"])
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile):
        # absent, or not a whole entry: load it anew
        pass
    geometry = load()
    arrays = {k: v for k, v in geometry._asdict().items() if v is not None}
    temporary = entry.with_name(f".{entry.name}.{os.getpid()}.tmp")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with temporary.open("wb") as f:
            np.savez(f, **arrays)
        temporary.replace(entry)  # readers see a whole entry or none
    except OSError:
        with contextlib.suppress(OSError):
            temporary.unlink()
    return geometry
