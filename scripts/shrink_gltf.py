"""Copy a glTF file (.gltf or .glb) as a .gltf with its buffer as one .bin file and every
image as a file of its own, downscaled (Pillow, Lanczos) to at most --max-size pixels a
side: how assets/meshes' glTF models were made small enough to ship (assets/README.md).

    .venv/bin/python scripts/shrink_gltf.py IN.glb OUT_DIR [--max-size 512]

Images held in the buffer are written out and their bytes stay in the .bin unused
(accessors keep their offsets).
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path

from PIL import Image

from app.gltf import read_buffers, read_header, uri_bytes


def shrink(source: Path, folder: Path, max_size: int) -> Path:
    header, binary = read_header(source)
    buffers = read_buffers(header, binary, source.parent)
    if len(buffers) != 1:
        raise SystemExit(f"{source}: expected one buffer, got {len(buffers)}")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{source.stem}.bin").write_bytes(buffers[0])
    header["buffers"] = [{"byteLength": len(buffers[0]), "uri": f"{source.stem}.bin"}]
    for i, image in enumerate(header.get("images", [])):
        if "uri" in image:
            data, name = uri_bytes(image["uri"], source.parent, f"images[{i}]"), image["uri"]
        else:
            view = header["bufferViews"][image.pop("bufferView")]
            start = view.get("byteOffset", 0)
            data = buffers[view["buffer"]][start:start + view["byteLength"]]
            name = f"{source.stem}_{i}.{'jpg' if image.get('mimeType') == 'image/jpeg' else 'png'}"
        image.pop("mimeType", None)
        picture = Image.open(io.BytesIO(data))
        picture.thumbnail((max_size, max_size), Image.Resampling.LANCZOS)
        picture.save(folder / name, **({"quality": 90} if name.endswith(".jpg") else {}))
        image["uri"] = name
    out = folder / f"{source.stem}.gltf"
    out.write_text(json.dumps(header, indent=1))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--max-size", type=int, default=512)
    args = parser.parse_args()
    print(shrink(args.source, args.folder, args.max_size))


if __name__ == "__main__":
    main()
