"""Writing results: a multi-layer EXR and its tonemapped sRGB PNG, as one result.

The EXR and the PNG of a render are one result and carry the same render id (the EXR header
attribute `tlightRenderId`, the PNG text chunk `tlight:render_id`). `write_result` writes
both to temporaries in the output's folder (same filesystem, so a rename is atomic), then
renames the PNG first and the EXR last: a reader that finds an EXR finds a complete one, and
one killed between the two renames leaves the new PNG beside the old EXR, which their ids
tell apart (`pair_matches`). On any failure before the renames both temporaries are removed
and the old pair is left as it was.

EXR layout (OpenEXR's "Technical Introduction", channel naming): the beauty is the default
layer (`R`, `G`, `B`), so tools that read only RGB show the picture; every other layer is
`layer.R/G/B` (colours) or `layer.X/Y/Z` (vectors); single channels are `layer.Y`, the
convention for single-channel (luminance) data, and depth is `depth.Z`, OpenEXR's depth
channel name. T keeps its names (`T.v_I.X/Y/Z/W`, `T.CoCg.Co/Cg`). `read_layer` also
reads the earlier layout (`beauty.R`, `depth.Z`, `mesh_id.id`, ...) the goldens use.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import tempfile
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import OpenEXR
from PIL import Image, PngImagePlugin

from app.shared import aces_filmic, linear_to_srgb

# Channel names per layer, by component count.
_CHANNELS = {1: ("Y",), 2: ("X", "Y"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}
DEFAULT_LAYER = "beauty"          # written as the bare channels R, G, B
RENDER_ID_EXR = "tlightRenderId"  # EXR header attribute
RENDER_ID_PNG = "tlight:render_id"  # PNG tEXt chunk
_ORDER = "RGBAXYZW"

Layers = Mapping[str, tuple[np.ndarray, tuple[str, ...] | None]]

# Where `TLIGHT_CRASH_AT=<point>` kills the process with SIGKILL (tests/test_outputs.py:
# a kill at any of them never leaves a truncated file under an output name).
WRITE_POINTS = ("exr.tmp_created", "exr.written", "exr.synced", "png.tmp_created",
                "png.chunk0", "png.chunk1", "png.chunk2", "png.chunk3", "png.synced",
                "png.renamed", "exr.renamed", "dir.synced")
_PNG_CHUNKS = 4


class OutputError(RuntimeError):
    """An output cannot be written; one line naming the user's path."""


def crash_point(name: str) -> None:
    """Test hook: SIGKILL this process here when TLIGHT_CRASH_AT names this point."""
    if os.environ.get("TLIGHT_CRASH_AT") == name:
        os.kill(os.getpid(), signal.SIGKILL)


def new_render_id() -> str:
    return uuid.uuid4().hex


def _temporary(path: Path) -> Path:
    """A new empty file beside `path` (same filesystem, so the rename is atomic)."""
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix,
                                dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    return Path(name)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def exr_channels(layers: Layers) -> dict[str, np.ndarray]:
    """Full channel name -> (H, W) float32, in the layout the module docstring gives."""
    channels: dict[str, np.ndarray] = {}
    for layer, (pixels, names) in layers.items():
        names = names or _CHANNELS[pixels.shape[2]]
        for index, channel in enumerate(names):
            full = channel if layer == DEFAULT_LAYER else f"{layer}.{channel}"
            channels[full] = np.ascontiguousarray(pixels[..., index], np.float32)
    return channels


def _write_exr_file(path: Path, layers: Layers, render_id: str | None) -> None:
    # ZIP compresses each 16-line block on its own, so OpenEXR's thread pool (none by
    # default) splits them over the cores: the same bytes, 27 channels at 256x256 in about
    # half the time on 2 cores (docs/bench/peers.md, first_pixel_s).
    if OpenEXR.global_thread_count() == 0:
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    if render_id is not None:
        header[RENDER_ID_EXR] = render_id
    OpenEXR.File(header, exr_channels(layers)).write(str(path))


def _png_bytes(rgb8: np.ndarray, render_id: str | None) -> bytes:
    info = PngImagePlugin.PngInfo()
    info.add(b"sRGB", b"\x00")  # sRGB, perceptual intent: the pixels are sRGB-encoded
    if render_id is not None:
        info.add_text(RENDER_ID_PNG, render_id)
    buffer = io.BytesIO()
    Image.fromarray(rgb8).save(buffer, format="PNG", pnginfo=info)
    return buffer.getvalue()


def _write_chunked(path: Path, data: bytes, point: str) -> None:
    step = max(1, -(-len(data) // _PNG_CHUNKS))
    with open(path, "wb") as file:
        for index in range(_PNG_CHUNKS):
            file.write(data[index * step:(index + 1) * step])
            file.flush()
            crash_point(f"{point}.chunk{index}")


def _describe(exc: OSError) -> str:
    return exc.strerror or str(exc)


def write_result(exr: Path, layers: Layers, rgb8: np.ndarray, render_id: str,
                 critical: Callable[[], object] | None = None) -> Path:
    """The EXR (every layer) and the PNG beside it (`rgb8`) as one result with `render_id`;
    returns the PNG's path. OutputError naming `exr` or the PNG when either cannot be
    written; then neither output changed. `critical` (a context manager factory) wraps the
    two renames, so a caller can defer signals there (app/cli.py)."""
    png = exr.with_suffix(".png")
    temporaries: list[Path] = []
    current = exr
    try:
        exr_tmp = _temporary(exr)
        temporaries.append(exr_tmp)
        crash_point("exr.tmp_created")
        _write_exr_file(exr_tmp, layers, render_id)
        crash_point("exr.written")
        _fsync(exr_tmp)
        crash_point("exr.synced")
        current = png
        png_tmp = _temporary(png)
        temporaries.append(png_tmp)
        crash_point("png.tmp_created")
        _write_chunked(png_tmp, _png_bytes(rgb8, render_id), "png")
        _fsync(png_tmp)
        crash_point("png.synced")
        with critical() if critical is not None else contextlib.nullcontext():
            png_tmp.replace(png)
            crash_point("png.renamed")
            exr_tmp.replace(exr)
            temporaries.clear()
        crash_point("exr.renamed")
    except OSError as exc:
        raise OutputError(f"{current}: cannot write ({_describe(exc)})") from None
    finally:
        for tmp in temporaries:
            tmp.unlink(missing_ok=True)
    try:
        _fsync(exr.parent)  # the renames themselves survive a power cut
    except OSError:
        pass
    crash_point("dir.synced")
    return png


def write_text(path: Path, text: str) -> None:
    """`text` to `path` atomically (temporary then rename): a crash or a reader never sees
    half a report."""
    tmp = _temporary(path)
    try:
        tmp.write_text(text)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_exr(path: Path, layers: Layers, render_id: str | None = None) -> None:
    """One EXR, atomically (temporary then rename). layers: name -> ((H, W, C) float32,
    channel names or None for the default names)."""
    tmp = _temporary(path)
    try:
        _write_exr_file(tmp, layers, render_id)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def write_png(path: Path, rgb8: np.ndarray, render_id: str | None = None) -> None:
    """One sRGB-tagged PNG, atomically (temporary then rename)."""
    tmp = _temporary(path)
    try:
        tmp.write_bytes(_png_bytes(rgb8, render_id))
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an EXR by full name ("R", "albedo.R", "T.v_I.X", ...)."""
    with OpenEXR.File(str(path), separate_channels=True) as exr:
        return {name: np.array(ch.pixels) for name, ch in exr.parts[0].channels.items()}


def exr_render_id(path: Path) -> str | None:
    with OpenEXR.File(str(path), header_only=True) as exr:
        value = exr.parts[0].header.get(RENDER_ID_EXR)
    return value.decode() if isinstance(value, bytes) else value


def png_render_id(path: Path) -> str | None:
    with Image.open(path) as image:
        return image.text.get(RENDER_ID_PNG)


def pair_matches(exr: Path) -> bool:
    """Whether the EXR and the PNG beside it are one render's (the same render id)."""
    exr_id = exr_render_id(exr)
    return exr_id is not None and exr_id == png_render_id(exr.with_suffix(".png"))


def read_layer(channels: Mapping[str, np.ndarray], layer: str) -> np.ndarray:
    """One layer as (H, W, C): `layer.*` channels, and for the beauty the default layer's
    bare R, G, B (or the earlier layout's `beauty.R/G/B`)."""
    names = [n for n in channels if "." in n and n.rsplit(".", 1)[0] == layer]
    if not names and layer == DEFAULT_LAYER:
        names = [n for n in channels if n in ("R", "G", "B")]
    if not names:
        raise KeyError(f"no layer {layer!r} (channels: {', '.join(sorted(channels))})")
    names.sort(key=lambda n: _ORDER.find(n.rsplit(".", 1)[-1]))
    return np.stack([channels[n] for n in names], axis=-1)


def tonemap(radiance: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """ACES filmic (Narkowicz 2015 fit) then the sRGB transfer curve, as 8-bit."""
    x = np.nan_to_num(radiance[..., :3] * exposure, nan=0.0, posinf=1e4, neginf=0.0)
    x = np.clip(x, 0.0, None)
    srgb = linear_to_srgb(aces_filmic(x))
    return (srgb * 255.0 + 0.5).astype(np.uint8)
