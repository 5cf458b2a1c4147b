"""Scene inputs the loader used to get wrong (issue 14): a camera path through its
target, a 16-bit greyscale texture, an OBJ with a Latin-1 byte, a junk OBJ."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from app.images import read_image, rgba8_image
from app.paths import SCENE_DIR
from app.scene import SceneError, load_scene

CAMERA = """
[camera]
position = [0, 1, 5]
target = [0, 1, 0]
fov = 40
"""
LIGHT = """
[[lights]]
type = "sphere"
center = [0, 3, 0]
radius = 0.2
radiance = [10, 10, 10]

[materials.white]
albedo = [0.8, 0.8, 0.8]

[[meshes]]
file = "tri.obj"
material = "white"
"""
TRIANGLE = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def _scene(tmp_path, text: str):
    (tmp_path / "tri.obj").write_bytes(TRIANGLE)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("keys, words", [
    # keyframes on both sides of the target: the path passes through it at t = 0.5
    ("[[camera.keyframes]]\ntime = 0\nposition = [0, 1, 5]\n"
     "[[camera.keyframes]]\ntime = 1\nposition = [0, 1, -5]\n",
     "camera.keyframes[0] and [1]: expected the camera's path to keep off its target, but "
     "the position reaches the target at time 0.5 s"),
    # the second segment moves the target through the position
    ("[[camera.keyframes]]\ntime = 0\n[[camera.keyframes]]\ntime = 2\n"
     "[[camera.keyframes]]\ntime = 4\ntarget = [0, 1, 10]\n",
     "camera.keyframes[1] and [2]: expected the camera's path to keep off its target"),
    # the view turns through straight down: along up in the middle
    ("[[camera.keyframes]]\ntime = 0\nposition = [-1, 5, 0]\ntarget = [0, 0, 0]\n"
     "[[camera.keyframes]]\ntime = 1\nposition = [1, 5, 0]\ntarget = [0, 0, 0]\n",
     "expected the view direction to stay off camera.up"),
])
def test_camera_path_through_its_target_is_refused(tmp_path, keys, words) -> None:
    with pytest.raises(SceneError) as error:
        load_scene(_scene(tmp_path, CAMERA + keys + LIGHT))
    message = str(error.value)
    assert "\n" not in message and words in message, message


def test_camera_path_beside_its_target_loads(tmp_path) -> None:
    keys = ("[[camera.keyframes]]\ntime = 0\nposition = [0, 1, 5]\n"
            "[[camera.keyframes]]\ntime = 1\nposition = [3, 1, -5]\n")
    camera = load_scene(_scene(tmp_path, CAMERA + keys + LIGHT)).camera
    assert camera.animated


def test_16_bit_greyscale_png_reads_its_values(tmp_path) -> None:
    values = (np.arange(64, dtype=np.uint16).reshape(8, 8) * 1000)
    path = tmp_path / "grey16.png"
    Image.fromarray(values).save(path)
    assert Image.open(path).mode in ("I;16", "I")
    image = read_image(path)
    assert image.shape == (8, 8, 4)
    np.testing.assert_allclose(image[..., 0], values / 65535.0, atol=1e-6)
    np.testing.assert_array_equal(image[..., 0], image[..., 2])
    assert (image[..., 3] == 1).all()
    eight = np.asarray(rgba8_image(path))
    assert eight.dtype == np.uint8 and eight[0, 1, 0] == round(1000 / 65535 * 255)
    assert eight[..., 0].max() < 255 or values.max() == 65535  # not clipped to white
    # and the renderer's texture loader reads it so
    from app.gpu_scene import _read_image
    np.testing.assert_array_equal(np.asarray(_read_image(path)), eight)


def test_8_bit_images_read_as_before(tmp_path) -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    path = tmp_path / "rgb.png"
    Image.fromarray(rgb).save(path)
    np.testing.assert_array_equal(np.asarray(rgba8_image(path))[..., :3], rgb)
    np.testing.assert_allclose(read_image(path)[..., :3], rgb / 255.0)


def _mesh_scene(tmp_path, obj: bytes):
    (tmp_path / "m.obj").write_bytes(obj)
    return _scene(tmp_path, CAMERA + LIGHT
                  + "\n[[meshes]]\nfile = \"m.obj\"\nmaterial = \"white\"\n")



def test_obj_with_a_latin1_byte_in_a_comment_loads(tmp_path) -> None:
    scene = load_scene(_mesh_scene(tmp_path, b"# caf\xe9 (Latin-1)\n" + TRIANGLE))
    assert len(scene.meshes) == 2 and len(scene.meshes[1].indices) == 1


@pytest.mark.parametrize("junk", [b"\x00\x01\x02\xff" * 64, b"hello world\nnot an obj\n",
                                  b"v 0 0\nf 1 2 3 4 5\n"])
def test_junk_obj_is_one_clear_line(tmp_path, junk) -> None:
    with pytest.raises(SceneError) as error:
        load_scene(_mesh_scene(tmp_path, junk))
    message = str(error.value)
    assert "\n" not in message and "m.obj" in message, message
    assert "charset_normalizer" not in message and "ModuleNotFoundError" not in message


def test_shipped_scenes_still_load() -> None:
    for name in ("cornell", "animated", "normalmap"):
        load_scene(SCENE_DIR / f"{name}.toml")
