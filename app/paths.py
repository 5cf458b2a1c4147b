"""Where shaders and assets live, in a checkout and in an installed wheel."""

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    installed = _PACKAGE / "_data" / name  # laid out by pyproject's force-include
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / name  # a source checkout


SHADER_DIR = _data_dir("shaders")
ASSET_DIR = _data_dir("assets")
SCENE_DIR = ASSET_DIR / "scenes"
