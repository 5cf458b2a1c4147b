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

# The scenes shipped in assets/scenes (README "Shipped scenes" describes each); the bench,
# the scripts and the tests iterate this, and tests/test_scene.py checks it matches the
# folder.
SHIPPED_SCENES = ("cornell", "sponza", "normalmap", "animated", "dynamic", "helmet", "truck",
                  "spot")


def shipped_scene(name: str) -> Path:
    """The file of the shipped scene `name` (one of SHIPPED_SCENES)."""
    if name not in SHIPPED_SCENES:
        raise ValueError(f"{name}: not a shipped scene; shipped: {', '.join(SHIPPED_SCENES)}")
    return SCENE_DIR / f"{name}.toml"
