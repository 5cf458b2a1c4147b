"""Tiny glTF files written by the tests: hand-built JSON with the buffer as a base64 data
URI (.gltf) or the GLB binary chunk (.glb), so that every loader path has a file whose
content the test states."""

from __future__ import annotations

import base64
import io
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

_FLOAT, _UINT32 = 5126, 5125


def png_bytes(pixels: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="PNG")
    return out.getvalue()


class GltfFile:
    """A glTF document being built: add accessors, meshes, images, nodes; then write."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.header: dict[str, Any] = {
            "asset": {"version": "2.0"}, "accessors": [], "bufferViews": [], "meshes": [],
            "nodes": [], "scenes": [{"nodes": []}], "scene": 0}

    def _view(self, payload: bytes) -> int:
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.header["bufferViews"].append({"buffer": 0, "byteOffset": len(self.data),
                                           "byteLength": len(payload)})
        self.data.extend(payload)
        return len(self.header["bufferViews"]) - 1

    def accessor(self, array: np.ndarray, kind: str) -> int:
        component = _UINT32 if array.dtype == np.uint32 else _FLOAT
        array = array.astype(np.uint32 if component == _UINT32 else np.float32)
        accessor = {"bufferView": self._view(array.tobytes()), "componentType": component,
                    "count": len(array), "type": kind}
        if kind == "VEC3" and component == _FLOAT:
            accessor |= {"min": array.min(axis=0).tolist(), "max": array.max(axis=0).tolist()}
        self.header["accessors"].append(accessor)
        return len(self.header["accessors"]) - 1

    def quad(self, size: float, material: int | None = None, height: float = 0.0,
             facing: float = 1.0, **extra: Any) -> int:
        """A size x size square in the xz plane at y = height, normals (0, facing, 0), UVs
        0..1 (u along +x, glTF's v along +z); returns the mesh index. `extra` goes into
        the primitive (mode, further attributes)."""
        h = size / 2.0
        positions = np.array([[-h, height, -h], [h, height, -h], [h, height, h],
                              [-h, height, h]])
        uvs = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        attributes = {"POSITION": self.accessor(positions, "VEC3"),
                      "NORMAL": self.accessor(np.tile([0.0, facing, 0.0], (4, 1)), "VEC3"),
                      "TEXCOORD_0": self.accessor(uvs, "VEC2")}
        primitive: dict[str, Any] = {
            "attributes": attributes,
            "indices": self.accessor(np.array([0, 2, 1, 0, 3, 2], np.uint32), "SCALAR")}
        if material is not None:
            primitive["material"] = material
        primitive |= extra
        self.header["meshes"].append({"primitives": [primitive]})
        return len(self.header["meshes"]) - 1

    def texture(self, pixels: np.ndarray, uri: str | None = None) -> int:
        """A texture of the image (embedded in the buffer, or the file `uri` names)."""
        image: dict[str, Any] = ({"uri": uri} if uri is not None else
                                 {"bufferView": self._view(png_bytes(pixels)),
                                  "mimeType": "image/png"})
        self.header.setdefault("images", []).append(image)
        self.header.setdefault("textures", []).append(
            {"source": len(self.header["images"]) - 1})
        return len(self.header["textures"]) - 1

    def material(self, **material: Any) -> int:
        self.header.setdefault("materials", []).append(material)
        return len(self.header["materials"]) - 1

    def node(self, root: bool = True, **node: Any) -> int:
        self.header["nodes"].append(node)
        index = len(self.header["nodes"]) - 1
        if root:
            self.header["scenes"][0]["nodes"].append(index)
        return index

    def light(self, **light: Any) -> int:
        extension = self.header.setdefault("extensions", {}).setdefault(
            "KHR_lights_punctual", {"lights": []})
        extension["lights"].append(light)
        return len(extension["lights"]) - 1

    def write(self, path: Path) -> Path:
        """.glb: the buffer as the binary chunk; otherwise a .gltf with a data URI."""
        header = json.loads(json.dumps(self.header))
        data = bytes(self.data) + b"\0" * (-len(self.data) % 4)
        if path.suffix == ".glb":
            header["buffers"] = [{"byteLength": len(data)}]
            text = json.dumps(header).encode()
            text += b" " * (-len(text) % 4)
            chunks = (struct.pack("<II", len(text), 0x4E4F534A) + text
                      + struct.pack("<II", len(data), 0x004E4942) + data)
            path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
        else:
            header["buffers"] = [{"byteLength": len(data), "uri": "data:application/"
                                  "octet-stream;base64," + base64.b64encode(data).decode()}]
            path.write_text(json.dumps(header))
        return path
