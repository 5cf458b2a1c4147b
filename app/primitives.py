"""Built-in meshes for scene files: plane, box and UV sphere, centred on the origin.

Each comes with exact normals and UVs in [0, 1] (v up, as OBJ files have it), and
triangles wound counter-clockwise seen from the side the normal points to.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Geometry(NamedTuple):
    positions: np.ndarray  # (V, 3) float32
    normals: np.ndarray  # (V, 3) float32, unit
    uvs: np.ndarray | None  # (V, 2) float32
    indices: np.ndarray  # (F, 3) uint32


def _quad(center: np.ndarray, edge_u: np.ndarray, edge_v: np.ndarray) -> Geometry:
    """A rectangle spanned by the two edges, facing normalize(cross(edge_u, edge_v))."""
    # float64: float32 scene sizes near the float32 limit would overflow in the cross product
    edge_u, edge_v = np.asarray(edge_u, dtype=np.float64), np.asarray(edge_v, dtype=np.float64)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32)
    corners = center + (uvs - 0.5) @ np.array([edge_u, edge_v])
    normal = np.cross(edge_u, edge_v)
    normal /= np.linalg.norm(normal)
    return Geometry(
        positions=corners.astype(np.float32),
        normals=np.tile(normal, (4, 1)).astype(np.float32),
        uvs=uvs,
        indices=np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32),
    )


def _concatenate(parts: list[Geometry]) -> Geometry:
    offsets = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    return Geometry(
        positions=np.concatenate([p.positions for p in parts]),
        normals=np.concatenate([p.normals for p in parts]),
        uvs=np.concatenate([p.uvs for p in parts]),
        indices=np.concatenate([p.indices + np.uint32(offset)
                                for p, offset in zip(parts, offsets, strict=True)]),
    )


def plane(size_x: float, size_z: float) -> Geometry:
    """The XZ plane facing +y; u runs along +x and v along -z."""
    return _quad(np.zeros(3), np.array([size_x, 0.0, 0.0]), np.array([0.0, 0.0, -size_z]))


def box(size: np.ndarray) -> Geometry:
    """An axis-aligned box with one flat-shaded, fully UV-mapped quad per side."""
    half = np.asarray(size, dtype=np.float64) / 2.0
    faces = []
    # (outward normal, u direction); v = cross(normal, u) makes cross(u, v) == normal
    for normal, u in [((1, 0, 0), (0, 0, -1)), ((-1, 0, 0), (0, 0, 1)),
                      ((0, 1, 0), (1, 0, 0)), ((0, -1, 0), (1, 0, 0)),
                      ((0, 0, 1), (1, 0, 0)), ((0, 0, -1), (-1, 0, 0))]:
        n, u_dir = np.array(normal, dtype=np.float64), np.array(u, dtype=np.float64)
        v_dir = np.cross(n, u_dir)
        faces.append(_quad(n * half, u_dir * half * 2.0, v_dir * half * 2.0))
    return _concatenate(faces)


def sphere(radius: float, rings: int) -> Geometry:
    """A UV sphere: `rings` latitude bands and twice as many longitude segments.

    The seam column is duplicated so u can run from 0 to 1, and the pole bands get one
    triangle per segment, since the other one of each quad would have zero area.
    """
    segments = 2 * rings
    theta = np.linspace(0.0, np.pi, rings + 1)[:, None]  # 0 at the +y pole
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)[None, :]
    normals = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.cos(theta),
                                           np.sin(theta) * np.sin(phi)), axis=-1).reshape(-1, 3)
    u, v = np.meshgrid(np.linspace(0.0, 1.0, segments + 1), np.linspace(1.0, 0.0, rings + 1))

    ring, segment = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = ring * (segments + 1) + segment  # this ring's vertex; b is the one below it
    b = a + segments + 1
    # Winding (a, a+1, b): increasing phi, then increasing theta, turns outward.
    upper = np.stack([a, a + 1, b], axis=-1)[1:]  # degenerate in the top band
    lower = np.stack([a + 1, b + 1, b], axis=-1)[:-1]  # degenerate in the bottom band
    indices = np.concatenate([upper.reshape(-1, 3), lower.reshape(-1, 3)])
    return Geometry(
        positions=(normals * radius).astype(np.float32),
        normals=normals.astype(np.float32),
        uvs=np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float32),
        indices=indices.astype(np.uint32),
    )
